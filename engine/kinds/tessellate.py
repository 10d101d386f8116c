"""Uniform (u, v) grids of every surface kind, watertight by construction.

Grid index ``[i, j]`` is at ``u = i / nu``, ``v = j / nv`` with
``(nu, nv) = surface.resolution``; quads are ``(i, j), (i+1, j), (i+1, j+1),
(i, j+1)``.  The rasteriser relies on vertices that two quads share being
bit-identical, so every seam is made by copying, never by evaluating twice:

- closed directions (sphere, disk, cylinder, torus and hair u; torus v):
  the last row or column is a copy of the first (positions and normals);
- the sphere's pole rows and the disk's (and caps') centre row hold the one
  exact pole or centre point;
- the cylinder caps' rims are copies of the side's bottom and top rows;
- the box's faces are assembled from one shared lattice of coordinates per
  axis, so the points of two faces that meet on an edge are the same numbers.

The transform (:func:`engine.kinds.surfaces.transform_points`) is elementwise and
the same for every point, so these identities survive it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from engine.kinds import surfaces as sf
from engine.scene import Surface


class Patch(NamedTuple):
    """One (nu+1) x (nv+1) grid of a surface, in world space.

    Attributes
    ----------
    positions : ndarray of shape (nu+1, nv+1, 3), float64
        World-space points (transform applied).
    normals : ndarray of shape (nu+1, nv+1, 3), float64
        Unit normals (outward for closed kinds).
    uv : ndarray of shape (nu+1, nv+1, 2), float64
        The kind's own (u, v) in [0, 1]: ``uv[i, j] = (i / nu, j / nv)``.
    """

    positions: np.ndarray
    normals: np.ndarray
    uv: np.ndarray


#: Phong tessellation's blend for a curved surface's triangles: the point
#: (1 - b) p + b sum_i l_i pi_i(p) (p the flat point of barycentrics l_i,
#: pi_i the projection onto vertex i's tangent plane).  b = 1/2 reproduces
#: a quadric exactly to second order: on a 64 x 32 ellipsoid it lies 6e-6
#: of its size from the exact surface on average, the flat triangle 7e-4.
CURVED = 0.5


class Mesh(NamedTuple):
    """One surface's triangles in world space, as back-projection and the
    trace read them.

    Attributes
    ----------
    pos, nrm : ndarray of shape (V, 3), float64
        Vertex positions and unit normals.
    uv : ndarray of shape (V, 2), float64
    tris : ndarray of shape (T, 3), int32
        Vertex rows of each triangle.
    bend : ndarray of shape (V,), float64
        Per vertex, how far a triangle's points follow the curved surface
        its vertex normals describe (:data:`CURVED`), or 0 where the
        triangles themselves are the surface (flat patches, mesh files).
    mids : ndarray of shape (T, 9), float64
        Per triangle, the curved surface's normals at its edge midpoints
        (:func:`engine.store._curved_kernels.mid_normals`; zeros where it is flat),
        computed once with the mesh.
    """

    pos: np.ndarray
    nrm: np.ndarray
    uv: np.ndarray
    tris: np.ndarray
    bend: np.ndarray
    mids: np.ndarray


def _params(nu, nv):
    u = np.arange(nu + 1, dtype=np.float64) / nu
    v = np.arange(nv + 1, dtype=np.float64) / nv
    return u, v


def _close_u(p, n):
    p[-1] = p[0]
    n[-1] = n[0]


def _close_v(p, n):
    p[:, -1] = p[:, 0]
    n[:, -1] = n[:, 0]


def _vec(x):
    return np.asarray(x, dtype=np.float64).reshape(3)


def _sphere(g, u, v):
    p, n = sf.sphere_eval(g["center"], g["radius"], u[:, None], v[None, :])
    c, r = _vec(g["center"]), float(g["radius"])
    for j, y in ((0, 1.0), (-1, -1.0)):
        p[:, j] = c + np.array([0.0, r * y, 0.0])
        n[:, j] = (0.0, y, 0.0)
    _close_u(p, n)
    return [(p, n)]


def _rectangle(g, u, v):
    return [sf.rectangle_eval(g["corner"], g["edge_u"], g["edge_v"], u[:, None], v[None, :])]


def _box(g, u, v):
    c, s = _vec(g["center"]), _vec(g["size"])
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
    row = (None, slice(None))  # varies with j (v)
    return [
        face(end[0][1], ly_v[row], lz_u[::-1][col], (1.0, 0.0, 0.0)),
        face(end[0][0], ly_v[row], lz_u[col], (-1.0, 0.0, 0.0)),
        face(lx_u[col], end[1][1], lz_v[::-1][row], (0.0, 1.0, 0.0)),
        face(lx_u[col], end[1][0], lz_v[row], (0.0, -1.0, 0.0)),
        face(lx_u[col], ly_v[row], end[2][1], (0.0, 0.0, 1.0)),
        face(lx_u[::-1][col], ly_v[row], end[2][0], (0.0, 0.0, -1.0)),
    ]


def _centre_row(p, n, centre):
    p[:, 0] = centre
    _close_u(p, n)


def _disk(g, u, v):
    p, n = sf.disk_eval(g["center"], g["normal"], g["radius"], u[:, None], v[None, :])
    _centre_row(p, n, _vec(g["center"]))
    return [(p, n)]


def _cylinder(g, u, v):
    base, axis, radius = g["base"], g["axis"], g["radius"]
    side = sf.cylinder_side_eval(base, axis, radius, u[:, None], v[None, :])
    _close_u(*side)
    patches = [side]
    if g.get("caps", True):
        for top, rim in ((False, 0), (True, -1)):
            p, n = sf.cylinder_cap_eval(base, axis, radius, top, u[:, None], v[None, :])
            _centre_row(p, n, _vec(base) + _vec(axis) if top else _vec(base))
            p[:, -1] = side[0][:, rim]
            patches.append((p, n))
    return patches


def _torus(g, u, v):
    p, n = sf.torus_eval(g["center"], g["axis"], g["major"], g["minor"],
                         u[:, None], v[None, :])
    _close_u(p, n)
    _close_v(p, n)
    return [(p, n)]


def _bezier(g, u, v):
    return [sf.bezier_eval(g["control"], u[:, None], v[None, :])]


def _hair(g, u, v):
    strands = list(g["strands"])
    if not strands:
        return []
    ps, ns = sf.hair_tubes(strands, g["radius"], u, v)
    out = []
    for p, n in zip(ps, ns):
        p, n = np.ascontiguousarray(p), np.ascontiguousarray(n)
        _close_u(p, n)
        out.append((p, n))
    return out


_BUILDERS = {
    "sphere": _sphere,
    "rectangle": _rectangle,
    "box": _box,
    "disk": _disk,
    "cylinder": _cylinder,
    "torus": _torus,
    "bezier": _bezier,
    "hair": _hair,
}


def tessellate(surface: Surface) -> list[Patch]:
    """Tessellate a surface into world-space (u, v) grid patches.

    Parameters
    ----------
    surface : engine.scene.Surface
        Any kind of docs/scene-format.md; ``resolution = (nu, nv)`` quads per
        patch (per face for a box, per strand for hair).

    Returns
    -------
    list of Patch
        One patch, except: box, six (+x, -x, +y, -y, +z, -z); cylinder,
        side then bottom cap then top cap (caps only if ``caps``); hair, one
        per strand.  See docs/surfaces.md.
    """
    if surface.kind == "mesh":
        raise ValueError(f"surface {surface.id!r}: a mesh has no (u, v) grid; its triangles are "
                         "engine.store.raster.surface_mesh(surface)")
    builder = _BUILDERS.get(surface.kind)
    if builder is None:
        raise ValueError(f"surface {surface.id!r}: unknown kind {surface.kind!r}")
    nu, nv = (int(r) for r in surface.resolution)
    if nu < 1 or nv < 1:
        raise ValueError(f"surface {surface.id!r}: resolution must be >= 1 each, "
                         f"got {tuple(surface.resolution)}")
    u, v = _params(nu, nv)
    uv = np.empty((nu + 1, nv + 1, 2))
    uv[..., 0] = u[:, None]
    uv[..., 1] = v[None, :]
    grids = builder(surface.geometry, u, v)
    if not grids:
        return []
    if len({p.shape for p, _ in grids}) == 1:
        # one transform call for all patches (hair: thousands of strands); the
        # transform is elementwise, so each point's result is the same
        ps = sf.transform_points(surface, np.stack([p for p, _ in grids]))
        ns = sf.transform_normals(surface, np.stack([n for _, n in grids]))
        uv.flags.writeable = False  # shared by the patches
        return [Patch(ps[k], ns[k], uv) for k in range(len(grids))]
    return [Patch(np.ascontiguousarray(sf.transform_points(surface, p)),
                  np.ascontiguousarray(sf.transform_normals(surface, n)), uv.copy())
            for p, n in grids]
