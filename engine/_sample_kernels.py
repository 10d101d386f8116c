"""numba: the box filter of anti-aliasing and the render outputs of the
first points (arrays in, arrays out).

:func:`engine.camera.block_mean` validates and allocates; :func:`block_mean_rows`
sums each pixel's n x n samples in float64, in a fixed order (sample rows,
then columns), and rounds the mean once to the output's dtype.
:func:`first_points` reads the render outputs (depth, normal, surface,
coverage) off the store for :mod:`engine.samples`.
"""

import numpy as np

from engine.color import display1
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
def first_points(mask, n, store, gx, gy, lo, hi, out):
    """Rows ``lo..hi-1`` of the render outputs, from the store's sequences
    (docs/scene-format.md "Render outputs"), for the pixels ``mask`` names.

    Parameters
    ----------
    mask : ndarray of shape (h, w), bool
        The pixels to write (the others keep their values); shape (0, 0): all.
    n : int
        Store pixels per image pixel side (N over a store of the N x N
        sample grid, 1 over a store of the base samples); a pixel's base
        sample is its store pixel (n // 2, n // 2).
    store : engine.trace.refract.StoreArrays
    gx, gy : int
        The store's guard band in store pixels.
    lo, hi : int
        The rows this call writes (disjoint between threads).
    out : engine.samples.FirstPoints
        The base sample's first point's depth (+inf: none), normal (0: none)
        and surface (-1: none), and how many of the pixel's samples meet a
        surface.
    """
    seq, seq_start, seq_len, z, nrm, sid = store.seq, store.seq_start, store.seq_len, store.z, store.nrm, store.sid
    w = out.depth.shape[1]
    W = w * n + 2 * gx
    b = n // 2
    every = mask.shape[0] == 0
    for pj in range(lo, hi):
        for pi in range(w):
            if not every and not mask[pj, pi]:
                continue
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


@njit
def display_rows(samples, n, srgb, scale, lo, hi, e):
    """Rows ``lo..hi-1`` of ``e`` (h, w, 3) float64: the displayed values
    (:func:`engine.color.display1`) of the base samples (sub-pixel
    (n // 2, n // 2)) of ``samples`` (n h, n w, 3)."""
    w = e.shape[1]
    b = n // 2
    for j in range(lo, hi):
        row = samples[n * j + b]
        for i in range(w):
            for k in range(3):
                e[j, i, k] = display1(np.float64(row[n * i + b, k]), srgb, scale)


@njit
def refine_rows(e, surface, threshold, lo, hi, out):
    """Rows ``lo..hi-1`` of ``out`` (h, w) bool: whether a pixel's base
    sample differs from one of its 8 neighbours inside the image by more
    than ``threshold`` in a channel of ``e``, or in its ``surface``."""
    h, w = surface.shape
    for j in range(lo, hi):
        for i in range(w):
            hit = False
            for dj in range(-1, 2):
                y = j + dj
                if y < 0 or y >= h:
                    continue
                for di in range(-1, 2):
                    x = i + di
                    if (dj == 0 and di == 0) or x < 0 or x >= w:
                        continue
                    if surface[y, x] != surface[j, i]:
                        hit = True
                    for k in range(3):
                        if abs(e[j, i, k] - e[y, x, k]) > threshold:
                            hit = True
                if hit:
                    break
            out[j, i] = hit


@njit
def adaptive_rows(samples, n, refine, lo, hi, out):
    """Rows ``lo..hi-1`` of ``out`` (h, w, c): the mean of a refined pixel's
    n x n samples, summed in :func:`block_mean_rows`'s order (so the same
    bits), else its base sample."""
    w, c = out.shape[1], out.shape[2]
    count = float(n * n)
    b = n // 2
    for j in range(lo, hi):
        for i in range(w):
            if refine[j, i]:
                for k in range(c):
                    acc = 0.0
                    for a in range(n):
                        for bb in range(n):
                            acc += samples[n * j + a, n * i + bb, k]
                    out[j, i, k] = acc / count
            else:
                for k in range(c):
                    out[j, i, k] = samples[n * j + b, n * i + b, k]
