"""numba: the box filter of anti-aliasing and the render outputs of the
first points (arrays in, arrays out).

:func:`engine.camera.block_mean` validates and allocates; :func:`block_mean_rows`
sums each pixel's n x n samples in float64, in a fixed order (sample rows,
then columns), and rounds the mean once to the output's dtype.
:func:`first_points` reads the render outputs (depth, normal, surface,
coverage) off the store for :mod:`engine.samples`.
"""

import numpy as np

from engine.jit import njit


@njit
def block_mean_rows(samples, n, lo, hi, out):
    """Rows ``lo..hi-1`` of ``out`` (h, w, c): the means of ``samples``' n x n blocks.

    Parameters
    ----------
    samples : ndarray of shape (n h, n w, c), float32 or float64, C-contiguous
    n : int
    lo, hi : int
        The output rows this call writes (disjoint between threads).
    out : ndarray of shape (h, w, c), float32 or float64
    """
    w, c = out.shape[1], out.shape[2]
    count = float(n * n)
    acc = np.empty((w, c))
    for j in range(lo, hi):
        acc[:] = 0.0
        for a in range(n):  # the block's sample rows, read contiguously
            row = samples[n * j + a]
            for i in range(w):
                for b in range(n):
                    for k in range(c):
                        acc[i, k] += row[n * i + b, k]
        for i in range(w):
            for k in range(c):
                out[j, i, k] = acc[i, k] / count


@njit
def first_points(tile_list, tile, n, store, gx, gy, out):
    """The render outputs of the image pixels that the sample tiles in
    ``tile_list`` touch, from the store's sequences (docs/scene-format.md
    "Render outputs").

    Parameters
    ----------
    tile_list : ndarray of shape (T,), int64
        Tiles of ``tile`` x ``tile`` samples of the sample grid (row major).
    tile : int
    n : int
        Samples per pixel side; a pixel's base sample is its sub-pixel
        (n // 2, n // 2).
    store : engine.trace.refract.StoreArrays
    gx, gy : int
        The store's guard band in samples.
    out : FirstPoints
        Written for every pixel whose n x n block meets a listed tile: the
        base sample's first point's depth (+inf: none), normal (0: none)
        and surface (-1: none), and how many of the block's samples meet a
        surface.  Serial: blocks that straddle two tiles are written twice,
        with the same values.
    """
    seq, seq_start, seq_len, z, nrm, sid = store.seq, store.seq_start, store.seq_len, store.z, store.nrm, store.sid
    h, w = out.depth.shape
    W = w * n + 2 * gx
    tw = (w * n + tile - 1) // tile
    b = n // 2
    for q in range(tile_list.shape[0]):
        t = tile_list[q]
        x0 = (t % tw) * tile
        y0 = (t // tw) * tile
        x1 = min(x0 + tile, w * n)
        y1 = min(y0 + tile, h * n)
        for pj in range(y0 // n, (y1 - 1) // n + 1):
            for pi in range(x0 // n, (x1 - 1) // n + 1):
                hits = 0
                for a in range(n):
                    row = (pj * n + a + gy) * W + gx + pi * n
                    for c in range(n):
                        if seq_len[row + c] > 0:
                            hits += 1
                out.hits[pj, pi] = hits
                p = (pj * n + b + gy) * W + gx + pi * n + b
                if seq_len[p] > 0:
                    first = seq[seq_start[p]]
                    out.depth[pj, pi] = z[first]
                    out.normal[0, pj, pi] = nrm[first, 0]
                    out.normal[1, pj, pi] = nrm[first, 1]
                    out.normal[2, pj, pi] = nrm[first, 2]
                    out.surface[pj, pi] = sid[first]
                else:
                    out.depth[pj, pi] = np.inf
                    out.normal[0, pj, pi] = 0.0
                    out.normal[1, pj, pi] = 0.0
                    out.normal[2, pj, pi] = 0.0
                    out.surface[pj, pi] = -1
