"""Adaptive anti-aliasing and the render outputs (AOVs) of a frame
(docs/scene-format.md "Adaptive anti-aliasing" and "Render outputs").

With ``[camera] samples = N`` a pixel's *base sample* is its sub-pixel
(N // 2, N // 2) (column, row) of the sample grid (:func:`base_offset`; the
pixel itself with one sample).  ``aa = "adaptive"`` gives a pixel the mean
of its N x N samples only where it is *refined* (:func:`refine_samples`), its base
sample elsewhere (:func:`adaptive_into`).  A pixel is refined when, for
any of its 8 neighbours inside the image, the two base samples differ by
more than ``aa_threshold`` in a channel of the displayed value e (after
exposure and view), or their first points' surfaces differ (one meeting
none counts as different).

The render outputs come from the base sample's eye ray, whose first point is
the first of its store sequence (the nearest): its view depth, its normal
(the surface's own, outward), its surface, and the share of the pixel's
samples whose eye ray meets a surface.  :class:`FirstPoints` holds them per
pixel; :func:`update_first_points` brings them up to date for the sample
tiles a trace traced (a store pixel that changed always makes its own tile
traced again), so they are incremental like the colour.  Over a store of
the full sample grid a sample meets a surface when its sequence is not
empty; over the base samples' store (``aa = "adaptive"``) the other samples'
first points are searched for among the stored points around them, for
the pixels whose count is stale (:func:`update_cover`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from engine._sample_kernels import adaptive_rows, display_rows, first_points, refine_rows
from engine.trace._refract_kernels import GROUP, TILE, sample_cover
from engine.color import VIEWS, exposure_scale
from engine.jit import split_run

__all__ = ["AOVS", "FirstPoints", "adaptive_into", "aovs_of", "base_offset", "base_samples", "display_base",
           "empty_first_points", "refine_into", "refine_samples", "update_cover", "update_first_points"]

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


def display_base(samples: np.ndarray, n: int, view: str, exposure: float, e: np.ndarray,
                 rows: tuple[int, int] | None = None) -> None:
    """The displayed values (:func:`engine.color.display1`) of a sample-grid
    image's base samples, into rows ``rows`` (lo, hi; default all) of ``e``
    (h, w, 3) float64, on the numba threads."""
    if view not in VIEWS:
        raise ValueError(f"view must be one of {VIEWS}, got {view!r}")
    lo, hi = (0, e.shape[0]) if rows is None else rows
    srgb, scale = view == "srgb", exposure_scale(exposure)
    split_run(hi - lo, lambda a, b: display_rows(samples, int(n), srgb, scale, lo + a, lo + b, e), _ROWS)


def refine_into(e: np.ndarray, surface: np.ndarray, threshold: float, out: np.ndarray,
                rows: tuple[int, int] | None = None) -> None:
    """The rule (module docstring) for rows ``rows`` (default all) of ``out``
    (h, w) bool, from the base samples' displayed values ``e`` (h, w, 3) and
    first points' ``surface`` (h, w) int32 (-1: none)."""
    lo, hi = (0, out.shape[0]) if rows is None else rows
    split_run(hi - lo, lambda a, b: refine_rows(e, surface, float(threshold), lo + a, lo + b, out), _ROWS)


def refine_samples(samples: np.ndarray, n: int, view: str, exposure: float, surface: np.ndarray,
                   threshold: float) -> np.ndarray:
    """Which pixels adaptive anti-aliasing refines, from a sample-grid image
    (n h, n w, 3) whose base samples are traced: :func:`display_base`, then
    :func:`refine_into` over every row.

    Returns
    -------
    ndarray of shape (h, w), bool
    """
    surface = np.ascontiguousarray(surface, np.int32)
    h, w = surface.shape
    e = np.empty((h, w, 3))
    display_base(np.ascontiguousarray(samples), n, view, exposure, e)
    out = np.empty((h, w), np.bool_)
    refine_into(e, surface, threshold, out)
    return out


def adaptive_into(samples: np.ndarray, n: int, refine: np.ndarray, out: np.ndarray,
                  rows: tuple[int, int] | None = None) -> None:
    """Rows ``rows`` (default all) of the adaptive frame ``out`` (h, w, 3):
    the N x N mean where ``refine``, summed and rounded as
    :func:`engine.camera.block_mean` does (the same bits), the base sample
    elsewhere.  ``samples`` (N h, N w, 3) need only hold the refined pixels'
    samples and every base sample."""
    lo, hi = (0, out.shape[0]) if rows is None else rows
    split_run(hi - lo, lambda a, b: adaptive_rows(samples, int(n), refine, lo + a, lo + b, out), _ROWS)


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
                        guard_y: int, rows: tuple[int, int] | None = None) -> None:
    """Rewrite ``out`` for the pixels ``pixels`` names ((h, w) bool; None:
    every pixel) in rows ``rows`` (lo, hi; default all) from ``store``
    (:class:`engine.trace.refract.StoreArrays`, with this guard band), on
    the numba threads.  ``n``: store pixels per image pixel side (N over a
    store of the sample grid, 1 over the base samples'; then ``hits`` is
    only the base sample's, :func:`update_cover` counts the others)."""
    mask = np.zeros((0, 0), np.bool_) if pixels is None else np.ascontiguousarray(pixels, np.bool_)
    lo, hi = (0, out.depth.shape[0]) if rows is None else rows
    split_run(hi - lo, lambda a, b: first_points(mask, int(n), store, int(guard_x), int(guard_y), lo + a, lo + b,
                                                 out), _ROWS)


def update_cover(out: FirstPoints, pixels: np.ndarray, n: int, store, mesh, view,
                 rows: tuple[int, int] | None = None) -> None:
    """Rewrite ``out.hits`` (how many of a pixel's n x n samples meet a
    surface) for the pixels ``pixels`` names ((h, w) bool) in rows ``rows``
    (default all), where the store holds one point per pixel at the base
    samples (adaptive anti-aliasing: ``view`` its
    :class:`engine.camera.ViewArrays`, ``mesh`` the mesh pool's table), on
    the numba threads (:func:`engine.trace._refract_kernels.sample_cover`)."""
    mask = np.ascontiguousarray(pixels, np.bool_)
    lo, hi = (0, out.hits.shape[0]) if rows is None else rows
    words = view.store_width // (TILE * GROUP) // 64 + 1

    def run(a, b):
        sample_cover(mask, int(n), store, mesh, view, lo + a, lo + b, out.hits, np.zeros(words, np.uint64))

    split_run(hi - lo, run, _ROWS)


def aovs_of(points: FirstPoints, n: int) -> dict[str, np.ndarray]:
    """The render outputs by name (:data:`AOVS`), new arrays: ``depth``
    (h, w) float32, ``normal`` (h, w, 3) float32 (a view of planar (3, h, w)
    data), ``surface`` (h, w) int32 (-1: none), ``alpha`` (h, w) float32
    (the share of the samples that meet a surface)."""
    return {"depth": points.depth.copy(), "normal": np.moveaxis(points.normal.copy(), 0, -1),
            "surface": points.surface.copy(),
            "alpha": (points.hits.astype(np.float64) / (n * n)).astype(np.float32)}
