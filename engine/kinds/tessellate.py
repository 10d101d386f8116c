"""Uniform (u, v) grids of every surface kind, watertight by construction.

Grid index ``[i, j]`` is at ``u = i / nu``, ``v = j / nv`` with
``(nu, nv) = surface.resolution``; quads are ``(i, j), (i+1, j), (i+1, j+1),
(i, j+1)``.  Each kind's module builds its object-space grids
(:attr:`engine.kinds.surfaces.Kind.grids`); this module lays out the
parameters, applies the transform and wraps them as :class:`Patch`.  The
rasteriser relies on vertices that two quads share being bit-identical, so
every seam is made by copying, never by evaluating twice:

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

from engine.kinds import kind_of
from engine.kinds.surfaces import Mesh, _is_identity, transform_normals, transform_points

__all__ = ["CURVED", "Mesh", "Patch", "tessellate", "tessellate_many"]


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


def _params(nu, nv):
    u = np.arange(nu + 1, dtype=np.float64) / nu
    v = np.arange(nv + 1, dtype=np.float64) / nv
    return u, v


def tessellate(surface) -> list[Patch]:
    """Tessellate a surface into world-space (u, v) grid patches.

    Parameters
    ----------
    surface : engine.scene.Surface
        Any kind with a (u, v) grid (docs/scene-format.md); ``resolution =
        (nu, nv)`` quads per patch (per face for a box, per strand for hair).

    Returns
    -------
    list of Patch
        One patch, except: box, six (+x, -x, +y, -y, +z, -z); cylinder,
        side then bottom cap then top cap (caps only if ``caps``); hair, one
        per strand.  See docs/surfaces.md.

    Raises
    ------
    ValueError
        An unknown kind, a kind whose triangles are given (a mesh:
        :func:`engine.store.raster.surface_mesh`), or a resolution < 1.
    """
    kind = kind_of(surface)
    if kind.grids is None:
        raise ValueError(f"surface {surface.id!r}: a {surface.kind} has no (u, v) grid; its triangles are "
                         "engine.store.raster.surface_mesh(surface)")
    nu, nv = (int(r) for r in surface.resolution)
    if nu < 1 or nv < 1:
        raise ValueError(f"surface {surface.id!r}: resolution must be >= 1 each, "
                         f"got {tuple(surface.resolution)}")
    u, v = _params(nu, nv)
    uv = np.empty((nu + 1, nv + 1, 2))
    uv[..., 0] = u[:, None]
    uv[..., 1] = v[None, :]
    grids = kind.grids(surface.geometry, u, v)
    if not grids:
        return []
    if len({p.shape for p, _ in grids}) == 1:
        # one transform call for all patches (hair: thousands of strands); the
        # transform is elementwise, so each point's result is the same
        ps = transform_points(surface, np.stack([p for p, _ in grids]))
        ns = transform_normals(surface, np.stack([n for _, n in grids]))
        uv.flags.writeable = False  # shared by the patches
        return [Patch(ps[k], ns[k], uv) for k in range(len(grids))]
    return [Patch(np.ascontiguousarray(transform_points(surface, p)),
                  np.ascontiguousarray(transform_normals(surface, n)), uv.copy())
            for p, n in grids]


def tessellate_many(surfaces) -> list[list[Patch]]:
    """:func:`tessellate` of many surfaces, bit for bit, one pass per kind
    and resolution where the kind evaluates many at once
    (:attr:`engine.kinds.surfaces.Kind.grids_many`), else one by one.

    Parameters
    ----------
    surfaces : sequence of engine.scene.Surface
        Of kinds with a (u, v) grid.

    Returns
    -------
    list of list of Patch
        Each surface's patches, in the order given.
    """
    out: list = [None] * len(surfaces)
    groups: dict = {}
    for k, surface in enumerate(surfaces):
        kind = kind_of(surface)
        nu, nv = (int(r) for r in surface.resolution)
        if kind.grids_many is None or nu < 1 or nv < 1:
            out[k] = tessellate(surface)
        else:
            groups.setdefault((kind.name, nu, nv), []).append(k)
    for (name, nu, nv), ks in groups.items():
        kind = kind_of(surfaces[ks[0]])
        u, v = _params(nu, nv)
        uv = np.empty((nu + 1, nv + 1, 2))
        uv[..., 0] = u[:, None]
        uv[..., 1] = v[None, :]
        uv.flags.writeable = False  # shared by the patches, as tessellate shares one surface's
        ps, ns = kind.grids_many([surfaces[k].geometry for k in ks], u, v)
        for i, k in enumerate(ks):
            surface = surfaces[k]
            if _is_identity(surface):  # tessellate's copy: these rows are the batch's own
                p, n = ps[i], ns[i]
            else:
                p, n = transform_points(surface, ps[i]), transform_normals(surface, ns[i])
            out[k] = [Patch(p[g], n[g], uv) for g in range(p.shape[0])]
    return out
