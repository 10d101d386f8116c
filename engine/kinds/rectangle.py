"""``kind = "rectangle"``: a corner and two edges, two-sided.

P = corner + u edge_u + v edge_v, N = normalize(edge_u x edge_v)
(docs/scene-format.md, docs/surfaces.md).
"""

from __future__ import annotations

import numpy as np

from engine.kinds.surfaces import Kind, KindField, cross, full, grid_mesh_size, normalize, one_grid, row, vec3

#: The reference tracer's code of an exact parallelogram (engine.reference._kernels).
PRIMITIVE = 1


def evaluate(corner, edge_u, edge_v, u, v):
    """Rectangle: P = corner + u edge_u + v edge_v; N = normalize(edge_u x edge_v).

    Parameters
    ----------
    corner, edge_u, edge_v : array_like of shape (3,)
    u, v : array_like, broadcasting to shape S

    Returns
    -------
    positions, normals : ndarray of shape S + (3,), float64
    """
    u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
    eu, ev = vec3(edge_u), vec3(edge_v)
    p = vec3(corner) + u[..., None] * eu + v[..., None] * ev
    return p, full(u.shape, normalize(cross(eu, ev)))


def grids(g, u, v):
    return [evaluate(g["corner"], g["edge_u"], g["edge_v"], u[:, None], v[None, :])]


def bounds(g):
    """The rectangle itself: a flat box."""
    return np.stack([row(g["corner"]), row(g["edge_u"]), row(g["edge_v"]), np.zeros((1, 3))], axis=1)


def primitive(corner, eu, ev):
    """One exact parallelogram (corner, edges, unit normal ``edge_u x edge_v``)
    and its four corners: a rectangle's, and each face of a box."""
    corner, eu, ev = (np.asarray(x, dtype=np.float64) for x in (corner, eu, ev))
    n = np.cross(eu, ev)
    return PRIMITIVE, [corner, eu, ev, n / np.linalg.norm(n)], [corner, corner + eu, corner + ev, corner + eu + ev]


def primitives(g):
    return [primitive(g["corner"], g["edge_u"], g["edge_v"])]


def relations(where, label, g):
    """The edges span a plane."""
    from engine.scene.checks import parallel, show

    if parallel(g["edge_u"], g["edge_v"]):
        raise where.error(f"{label}edge_u and edge_v must not be parallel, got "
                          f"edge_u = {show(g['edge_u'])}, edge_v = {show(g['edge_v'])}")


KIND = Kind(
    name="rectangle",
    fields={"corner": KindField("point"), "edge_u": KindField("direction"), "edge_v": KindField("direction")},
    closed=False,
    bounds=bounds,
    mesh_size=grid_mesh_size(one_grid),
    grids=grids,
    primitives=primitives,
    relations=relations,
)
