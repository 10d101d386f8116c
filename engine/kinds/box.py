"""``kind = "box"``: a centre and three side lengths, axis-aligned before the transform.

Six faces, each a rectangle with the full ``resolution``, in the order
+x, -x, +y, -y, +z, -z (:data:`FACES`); u along the face's edge_u, v along
its edge_v, edge_u x edge_v outward (docs/surfaces.md).
"""

from __future__ import annotations

import numpy as np

import engine.kinds.rectangle as rectangle
from engine.kinds.surfaces import Kind, KindField, grid_mesh_size, row, vec3

#: Box faces in patch order: (name, corner sign, edge_u axis and sign,
#: edge_v axis and sign); edge_u x edge_v is the outward normal.
FACES = (
    ("+x", (+1, -1, +1), (2, -1), (1, +1)),
    ("-x", (-1, -1, -1), (2, +1), (1, +1)),
    ("+y", (-1, +1, +1), (0, +1), (2, -1)),
    ("-y", (-1, -1, -1), (0, +1), (2, +1)),
    ("+z", (-1, -1, +1), (0, +1), (1, +1)),
    ("-z", (+1, -1, -1), (0, -1), (1, +1)),
)


def faces(center, size):
    """The six faces of a box as rectangles, in patch order +x, -x, +y, -y, +z, -z.

    Parameters
    ----------
    center : array_like of shape (3,)
    size : array_like of shape (3,)
        Side lengths (sx, sy, sz), each > 0.

    Returns
    -------
    list of 6 tuples (corner, edge_u, edge_v), each ndarray of shape (3,), float64
        u runs along edge_u, v along edge_v; edge_u x edge_v points outwards.
    """
    c, s = vec3(center), vec3(size)
    h = s / 2.0
    out = []
    for _name, sign, (au, su), (av, sv) in FACES:
        corner = c + np.asarray(sign, np.float64) * h
        eu = np.zeros(3)
        ev = np.zeros(3)
        eu[au] = su * s[au]
        ev[av] = sv * s[av]
        out.append((corner, eu, ev))
    return out


def grids(g, u, v):
    """The six faces from one shared lattice of coordinates per axis, so
    that the points of two faces that meet on an edge are the same numbers."""
    c, s = vec3(g["center"]), vec3(g["size"])
    lo = c - s / 2.0
    nu, nv = len(u) - 1, len(v) - 1

    def lattice(k, n):
        # Fraction first: equal fractions m/n give equal numbers for any n.
        return lo[k] + s[k] * (np.arange(n + 1, dtype=np.float64) / n)

    lx_u, ly_v, lz_u, lz_v = lattice(0, nu), lattice(1, nv), lattice(2, nu), lattice(2, nv)
    end = [lattice(k, 1) for k in range(3)]  # [low, high] per axis, same numbers as lattice ends
    shape = (nu + 1, nv + 1)

    def face(x, y, z, normal):
        p = np.empty(shape + (3,))
        p[..., 0], p[..., 1], p[..., 2] = x, y, z
        return p, np.broadcast_to(np.asarray(normal, np.float64), shape + (3,)).copy()

    col = (slice(None), None)  # varies with i (u)
    row_ = (None, slice(None))  # varies with j (v)
    return [
        face(end[0][1], ly_v[row_], lz_u[::-1][col], (1.0, 0.0, 0.0)),
        face(end[0][0], ly_v[row_], lz_u[col], (-1.0, 0.0, 0.0)),
        face(lx_u[col], end[1][1], lz_v[::-1][row_], (0.0, 1.0, 0.0)),
        face(lx_u[col], end[1][0], lz_v[row_], (0.0, -1.0, 0.0)),
        face(lx_u[col], ly_v[row_], end[2][1], (0.0, 0.0, 1.0)),
        face(lx_u[::-1][col], ly_v[row_], end[2][0], (0.0, 0.0, -1.0)),
    ]


def grids_many(geometries, u, v):
    """:func:`grids` of many boxes at once, bit for bit (the same lattices,
    one row per box)."""
    c = np.array([vec3(g["center"]) for g in geometries]).reshape(-1, 3)
    s = np.array([vec3(g["size"]) for g in geometries]).reshape(-1, 3)
    lo = c - s / 2.0
    nu, nv = len(u) - 1, len(v) - 1
    S = c.shape[0]

    def lattice(k, n):  # (S, n + 1), as grids' lattice
        return lo[:, k, None] + s[:, k, None] * (np.arange(n + 1, dtype=np.float64) / n)[None, :]

    lx_u, ly_v, lz_u, lz_v = lattice(0, nu), lattice(1, nv), lattice(2, nu), lattice(2, nv)
    end = [lattice(k, 1) for k in range(3)]
    shape = (S, nu + 1, nv + 1)
    col = (slice(None), slice(None), None)  # varies with i (u)
    row_ = (slice(None), None, slice(None))  # varies with j (v)
    side = (slice(None), None, None)  # one number per box

    def face(x, y, z, normal):
        p = np.empty(shape + (3,))
        p[..., 0], p[..., 1], p[..., 2] = x, y, z
        return p, np.broadcast_to(np.asarray(normal, np.float64), shape + (3,))

    faces = [
        face(end[0][:, 1][side], ly_v[row_], lz_u[:, ::-1][col], (1.0, 0.0, 0.0)),
        face(end[0][:, 0][side], ly_v[row_], lz_u[col], (-1.0, 0.0, 0.0)),
        face(lx_u[col], end[1][:, 1][side], lz_v[:, ::-1][row_], (0.0, 1.0, 0.0)),
        face(lx_u[col], end[1][:, 0][side], lz_v[row_], (0.0, -1.0, 0.0)),
        face(lx_u[col], ly_v[row_], end[2][:, 1][side], (0.0, 0.0, 1.0)),
        face(lx_u[:, ::-1][col], ly_v[row_], end[2][:, 0][side], (0.0, 0.0, -1.0)),
    ]
    return np.stack([p for p, _ in faces], axis=1), np.stack([n for _, n in faces], axis=1)


def bounds(g):
    """The box itself."""
    c, s = row(g["center"]), row(g["size"])
    return np.concatenate([(c - s / 2)[:, None], s[:, :, None] * np.eye(3)[None]], axis=1)


def primitives(g):
    """Six exact rectangles with outward normals."""
    return [rectangle.primitive(corner, eu, ev) for corner, eu, ev in faces(g["center"], g["size"])]


def _six(g) -> int:
    return 6


KIND = Kind(
    name="box",
    fields={"center": KindField("point"), "size": KindField("vec3", {"gt": 0})},
    closed=True,
    bounds=bounds,
    mesh_size=grid_mesh_size(_six),
    grids=grids,
    grids_many=grids_many,
    primitives=primitives,
)
