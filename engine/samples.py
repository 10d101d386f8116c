"""Adaptive anti-aliasing and the render outputs (AOVs) of a frame
(docs/scene-format.md "Adaptive anti-aliasing" and "Render outputs").

With ``[camera] samples = N`` a pixel's *base sample* is its sub-pixel
(N // 2, N // 2) (column, row) of the sample grid (:func:`base_offset`; the
pixel itself with one sample).  ``aa = "adaptive"`` gives a pixel the mean
of its N x N samples only where it is *refined* (:func:`refined`), its base
sample elsewhere (:func:`adaptive_image`).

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

from engine._sample_kernels import first_points

__all__ = ["AOVS", "FirstPoints", "adaptive_image", "aovs_of", "base_offset", "base_samples", "empty_first_points",
           "refined", "update_first_points"]

#: The render outputs, in the order the command line lists them (``--aov``).
AOVS = ("depth", "normal", "surface", "alpha")


def base_offset(n: int) -> int:
    """The base sample's sub-pixel column (and row) in an n x n grid: n // 2."""
    return int(n) // 2


def base_samples(samples: np.ndarray, n: int) -> np.ndarray:
    """The base samples of a sample-grid image (N h, N w, ...) -> (h, w, ...) (a view)."""
    b = base_offset(n)
    return samples[b::n, b::n]


def refined(e: np.ndarray, surface: np.ndarray, threshold: float) -> np.ndarray:
    """Which pixels adaptive anti-aliasing refines.

    Parameters
    ----------
    e : ndarray of shape (h, w, 3), float
        The base samples' displayed values (after exposure and view,
        :func:`engine.color.display`).
    surface : ndarray of shape (h, w), int
        The surface index of each base sample's eye ray's first point, -1
        where it meets none.
    threshold : float
        ``[camera] aa_threshold``.

    Returns
    -------
    ndarray of shape (h, w), bool
        True where, for any of the 8 neighbours inside the image, the two
        base samples differ by more than ``threshold`` in a channel of e, or
        their first points' surfaces differ (one meeting none counts as
        different).
    """
    h, w = surface.shape
    out = np.zeros((h, w), bool)
    # each pair of neighbours once (right, down, down-right, down-left), marked on both sides
    for dj, di in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = (slice(0, h - dj), slice(max(0, -di), w - max(0, di)))
        b = (slice(dj, h), slice(max(0, di), w - max(0, -di) if di < 0 else w))
        differ = (np.abs(e[a] - e[b]) > threshold).any(axis=-1) | (surface[a] != surface[b])
        out[a] |= differ
        out[b] |= differ
    return out


def adaptive_image(samples: np.ndarray, n: int, refine: np.ndarray, dtype=np.float32) -> np.ndarray:
    """The adaptive frame: the N x N mean (:func:`engine.camera.block_mean`)
    where ``refine``, the base sample elsewhere.

    ``samples`` (N h, N w, 3) need only hold the refined pixels' samples and
    every base sample.
    """
    from engine.camera import block_mean

    out = np.array(base_samples(samples, n), dtype=dtype)
    if refine.any():
        means = block_mean(samples, n, dtype)
        out[refine] = means[refine]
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


def update_first_points(out: FirstPoints, tiles: np.ndarray, tile: int, n: int, store, guard_x: int,
                        guard_y: int) -> None:
    """Rewrite ``out`` for every pixel whose samples meet the sample tiles
    ``tiles`` (int64, row-major tiles of ``tile`` x ``tile`` samples), from
    ``store`` (:class:`engine.trace.refract.StoreArrays` of a sample grid
    with this guard band)."""
    if tiles.size:
        first_points(np.ascontiguousarray(tiles, np.int64), int(tile), int(n), store, int(guard_x), int(guard_y),
                     out)


def aovs_of(points: FirstPoints, n: int) -> dict[str, np.ndarray]:
    """The render outputs by name (:data:`AOVS`), new arrays: ``depth``
    (h, w) float32, ``normal`` (h, w, 3) float32 (a view of planar (3, h, w)
    data), ``surface`` (h, w) int32 (-1: none), ``alpha`` (h, w) float32
    (the share of the samples that meet a surface)."""
    return {"depth": points.depth.copy(), "normal": np.moveaxis(points.normal.copy(), 0, -1),
            "surface": points.surface.copy(),
            "alpha": (points.hits.astype(np.float64) / (n * n)).astype(np.float32)}
