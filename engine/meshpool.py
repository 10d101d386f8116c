"""The triangles of every surface in the store, for the trace's hit refinement.

(Skeleton: :class:`MeshTable` is the shape the trace kernels read; the pool
that maintains it per surface is being written.)
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class MeshTable(NamedTuple):
    """Every stored surface's triangles, as the trace kernels read them.

    Attributes
    ----------
    v : ndarray of shape (NV, 8), float64
        Per vertex: position, normal, (u, v).
    t : ndarray of shape (NT, 3), int32
        Per triangle: its vertices' rows of ``v``.
    n : ndarray of shape (NT, 3), float64
        Per triangle: (b - a) x (c - a), unnormalised (the plane the surfel
        hit test crosses).
    tri_off : ndarray of shape (S,), int64
        Surface ``k``'s triangle ``t`` (a point's ``tri``) is row
        ``tri_off[k] + t`` of ``t`` and ``n``.
    """

    v: np.ndarray
    t: np.ndarray
    n: np.ndarray
    tri_off: np.ndarray
