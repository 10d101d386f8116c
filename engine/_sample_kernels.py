"""numba: the box filter of anti-aliasing (arrays in, arrays out).

:func:`engine.camera.block_mean` validates and allocates; this kernel sums
each pixel's n x n samples in float64, in a fixed order (sample rows, then
columns), and rounds the mean once to the output's dtype.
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
