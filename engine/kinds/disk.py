"""``kind = "disk"``: a centre, a normal and a radius, one-sided.

P = center + v radius rho(u) in the frame of ``normal`` (u around it, v from
the centre to the rim), N = normal (docs/scene-format.md, docs/surfaces.md).
"""

from __future__ import annotations

import numpy as np

from engine.kinds.surfaces import (Kind, KindField, around, axis_frame, centre_row, full, grid_mesh_size,
                                   one_grid, perpendiculars, row, vec3)

#: The reference tracer's code of an exact disk (engine.reference._kernels).
PRIMITIVE = 2


def evaluate(center, normal, radius, u, v):
    """Disk: P = center + v radius rho(u) with the frame of ``normal``; N = normal.

    Parameters
    ----------
    center, normal : array_like of shape (3,)
    radius : float
    u, v : array_like, broadcasting to shape S

    Returns
    -------
    positions, normals : ndarray of shape S + (3,), float64
    """
    u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
    e0, e1, ahat = axis_frame(normal)
    p = vec3(center) + (v * float(radius))[..., None] * around(e0, e1, u)
    return p, full(u.shape, ahat)


def grids(g, u, v):
    """One grid; v = 0 is the one exact centre point, u closes."""
    p, n = evaluate(g["center"], g["normal"], g["radius"], u[:, None], v[None, :])
    centre_row(p, n, vec3(g["center"]))
    return [(p, n)]


def bounds(g):
    """The square around the disk in its plane."""
    axis = row(g["normal"])
    e0, e1 = perpendiculars(axis)
    c, r = row(g["center"]), float(g["radius"])
    return np.stack([c - r * (e0 + e1), 2 * r * e0, 2 * r * e1, np.zeros((1, 3))], axis=1)


def primitive(center, e0, e1, normal, radius, points):
    """One exact disk (centre, frame, normal, radius) and the points that bound
    it: a disk's, and a cylinder's caps."""
    return PRIMITIVE, [center, e0, e1, normal, [radius]], points


def primitives(g):
    c, r = np.asarray(g["center"], dtype=np.float64), float(g["radius"])
    e0, e1, n = axis_frame(g["normal"])
    return [primitive(c, e0, e1, n, r, [c + r * e0, c - r * e0, c + r * e1, c - r * e1])]


KIND = Kind(
    name="disk",
    fields={"center": KindField("point"), "normal": KindField("direction"), "radius": KindField("positive")},
    closed=False,
    bounds=bounds,
    mesh_size=grid_mesh_size(one_grid),
    grids=grids,
    primitives=primitives,
)
