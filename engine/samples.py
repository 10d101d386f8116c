"""Adaptive anti-aliasing and the render outputs (AOVs) of a frame
(docs/scene-format.md "Adaptive anti-aliasing" and "Render outputs").

With ``[camera] samples = N`` a pixel's *base sample* is its sub-pixel
(N // 2, N // 2) (column, row) of the sample grid (:func:`base_offset`; the
pixel itself with one sample).  ``aa = "adaptive"`` gives a pixel the mean
of its N x N samples only where it is **refined* (:func:`refine_samples`), its base
sample elsewhere (:func:`adaptive_image`).  A pixel is refined when, for
any of its 8 neighbours inside the image, the two base samples differ by
more than ``aa_threshold`` in a channel of the displayed value e (after
exposure and view), or their first points' surfaces differ (one meeting
none counts as different).

The render outputs come from the base sample's eye ray, whose first point is
the first of its store sequence (the nearest): its view depth, its normal
(the surface's own, outward), its surface, and the share of the pixel's
samples whose sequence is not empty.  :class:`FirstPoints` holds them per
pixel; :func:`update_first_points` brings them up to date for the sample
tiles a trace traced (a store pixel that changed always makes its own tile
traced again), so they are incremental like the colour.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from engine._sample_kernels import adaptive_rows, display_rows, first_points, refine_rows
from engine.color import VIEWS, exposure_scale
from engine.jit import split_run

__all__ = ["AOVS", "FirstPoints", "adaptive_image", "aovs_of", "base_offset", "base_samples", "empty_first_points",
           "refine_samples", "update_first_points"]

#: Rows per thread of the adaptive kernels (below that a thread costs more than it saves).
_ROWS = 16

#: The render outputs, in the order the command line lists them (``--aov``).
AOVS = ("depth", "normal", "surface", "alpha")


def base_offset(n: int) -> int:
    """The base sample's sub-pixel column (and row) in an n x n grid: n // 2."""
    return int(n) // 2


def base_samples(samples: np.ndarray, n: int) -> np.ndarray:
    """The base samples of a sample-grid image (N h, N w, ...) -> (h, w, ...) (a view)."""
    b = base_offset(n)
    return samples[b::n, b::n]


def refine_samples(samples: np.ndarray, n: int, view: str, exposure: float, surface: np.ndarray,
                   threshold: float) -> np.ndarray:
    """:func:`refined` of a sample-grid image's base samples, by the kernels
    (:func:`engine._sample_kernels.display_rows` and ``refine_rows``, on the
    numba threads): the displayed values e of the base samples
    (:func:`engine.color.display1`), then the rule.

    Parameters
    ----------
    samples : ndarray of shape (n h, n w, 3), float32 or float64
        Only the base samples are read.
    n : int
    view : {"raw", "srgb"}
    exposure : float
    surface : ndarray of shape (h, w), int32
        The base samples' first points' surfaces (-1: none).
    threshold : float

    Returns
    -------
    ndarray of shape (h, w), bool
    """
    if view not in VIEWS:
        raise ValueError(f"view must be one of {VIEWS}, got {view!r}")
    samples = np.ascontiguousarray(samples)
    surface = np.ascontiguousarray(surface, np.int32)
    h, w = surface.shape
    e = np.empty((h, w, 3))
    srgb, scale = view == "srgb", exposure_scale(exposure)
    split_run(h, lambda lo, hi: display_rows(samples, int(n), srgb, scale, lo, hi, e), _ROWS)
    out = np.empty((h, w), np.bool_)
    split_run(h, lambda lo, hi: refine_rows(e, surface, float(threshold), lo, hi, out), _ROWS)
    return out


def adaptive_image(samples: np.ndarray, n: int, refine: np.ndarray, dtype=np.float32) -> np.ndarray:
    """The adaptive frame: the N x N mean where ``refine``, summed and
    rounded as :func:`engine.camera.block_mean` does (the same bits), the base
    sample elsewhere.

    ``samples`` (N h, N w, 3) need only hold the refined pixels' samples and
    every base sample.
    """
    samples = np.ascontiguousarray(samples)
    refine = np.ascontiguousarray(refine, np.bool_)
    h, w = refine.shape
    out = np.empty((h, w, samples.shape[2]), dtype)
    split_run(h, lambda lo, hi: adaptive_rows(samples, int(n), refine, lo, hi, out), _ROWS)
    return out


class FirstPoints(NamedTuple):
    """The render outputs per pixel (docs/scene-format.md "Render outputs").

    Attributes
    ----------
    depth : ndarray of shape (h, w), float32
        View-space z of the base sample's first point; +inf where none.
    normal : ndarray of shape (3, h, w), float32
        Its world-space unit normal, outward (not turned to the viewer); 0
        where none; planar (x, y, z planes), as OpenEXR writes them.
    surface : ndarray of shape (h, w), int32
        Its surface's index in the scene's surface list; -1 where none.
    hits : ndarray of shape (h, w), int32
        How many of the pixel's N x N samples meet a surface.
    """

    depth: np.ndarray
    normal: np.ndarray
    surface: np.ndarray
    hits: np.ndarray


def empty_first_points(width: int, height: int) -> FirstPoints:
    """:class:`FirstPoints` of an image that meets nothing."""
    return FirstPoints(np.full((height, width), np.inf, np.float32), np.zeros((3, height, width), np.float32),
                       np.full((height, width), -1, np.int32), np.zeros((height, width), np.int32))


def update_first_points(out: FirstPoints, pixels: np.ndarray | None, n: int, store, guard_x: int,
                        guard_y: int) -> None:
    """Rewrite ``out`` for the pixels ``pixels`` names ((h, w) bool; None:
    every pixel) from ``store`` (:class:`engine.trace.refract.StoreArrays` of
    the sample grid, with this guard band), on the numba threads."""
    mask = np.zeros((0, 0), np.bool_) if pixels is None else np.ascontiguousarray(pixels, np.bool_)
    h = out.depth.shape[0]
    split_run(h, lambda lo, hi: first_points(mask, int(n), store, int(guard_x), int(guard_y), lo, hi, out), _ROWS)


def aovs_of(points: FirstPoints, n: int) -> dict[str, np.ndarray]:
    """The render outputs by name (:data:`AOVS`), new arrays: ``depth``
    (h, w) float32, ``normal`` (h, w, 3) float32 (a view of planar (3, h, w)
    data), ``surface`` (h, w) int32 (-1: none), ``alpha`` (h, w) float32
    (the share of the samples that meet a surface)."""
    return {"depth": points.depth.copy(), "normal": np.moveaxis(points.normal.copy(), 0, -1),
            "surface": points.surface.copy(),
            "alpha": (points.hits.astype(np.float64) / (n * n)).astype(np.float32)}
