"""``kind = "bezier"``: a bicubic Bezier patch of 4 x 4 control points, two-sided.

P = sum_ij B_i(u) B_j(v) control[i][j] (cubic Bernstein), i along u, j along
v; N = normalize(dP/du x dP/dv) (docs/scene-format.md, docs/surfaces.md).
The reference tracer traces it as fine triangles.
"""

from __future__ import annotations

import numpy as np

from engine.kinds.surfaces import Kind, KindField, aligned_box, cross, grid_mesh_size, norm, normalize, one_grid


def _bernstein(t):
    """Cubic Bernstein basis and its derivative at t: two arrays of shape t.shape + (4,)."""
    s = 1.0 - t
    b = np.stack([s * s * s, 3.0 * t * s * s, 3.0 * t * t * s, t * t * t], axis=-1)
    db = np.stack([-3.0 * s * s, 3.0 * s * s - 6.0 * t * s, 6.0 * t * s - 3.0 * t * t,
                   3.0 * t * t], axis=-1)
    return b, db


def _point_and_derivatives(ctrl, u, v):
    bu, dbu = _bernstein(u)
    bv, dbv = _bernstein(v)
    p = np.einsum("...i,...j,ijk->...k", bu, bv, ctrl)
    pu = np.einsum("...i,...j,ijk->...k", dbu, bv, ctrl)
    pv = np.einsum("...i,...j,ijk->...k", bu, dbv, ctrl)
    return p, pu, pv


def evaluate(control, u, v):
    """Bicubic Bezier patch: P = sum_ij B_i(u) B_j(v) control[i][j].

    Normal normalize(dP/du x dP/dv).  Where that cross product vanishes (a
    collapsed edge or corner) the normal is taken from the nearest of a few
    evaluations moved towards the patch centre (0.5, 0.5) by 1e-6, 1e-4,
    1e-2, 0.1, then from the control polygon's diagonals, then +z.

    Parameters
    ----------
    control : array_like of shape (4, 4, 3)
        ``control[i][j]``, i along u, j along v.
    u, v : array_like, broadcasting to shape S

    Returns
    -------
    positions, normals : ndarray of shape S + (3,), float64
    """
    ctrl = np.asarray(control, dtype=np.float64).reshape(4, 4, 3)
    u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
    p, pu, pv = _point_and_derivatives(ctrl, u, v)
    n = cross(pu, pv)
    extent = float(np.max(np.ptp(ctrl.reshape(16, 3), axis=0)))
    tol = 1e-14 * extent * extent
    bad = ~(norm(n) > tol)
    for delta in (1e-6, 1e-4, 1e-2, 0.1):
        if not bad.any():
            break
        ub = u[bad] + delta * np.sign(0.5 - u[bad])
        vb = v[bad] + delta * np.sign(0.5 - v[bad])
        _, pub, pvb = _point_and_derivatives(ctrl, ub, vb)
        nb = cross(pub, pvb)
        ok = norm(nb) > tol
        idx = tuple(ix[ok] for ix in np.nonzero(bad))
        n[idx] = nb[ok]
        bad[idx] = False
    if bad.any():
        fallback = cross(ctrl[3, 3] - ctrl[0, 0], ctrl[0, 3] - ctrl[3, 0])
        if not float(norm(fallback)) > tol:
            fallback = np.array([0.0, 0.0, 1.0])
        n[bad] = fallback
    return p, normalize(n)


def grids(g, u, v):
    return [evaluate(g["control"], u[:, None], v[None, :])]


def bounds(g):
    """The box of the control points (the patch lies in their hull)."""
    p = np.asarray(g["control"], dtype=np.float64).reshape(-1, 3)
    return aligned_box(p.min(axis=0, keepdims=True), p.max(axis=0, keepdims=True))


KIND = Kind(
    name="bezier",
    fields={"control": KindField("control_points")},
    closed=False,
    bounds=bounds,
    mesh_size=grid_mesh_size(one_grid),
    grids=grids,
    reference_resolution=(64, 64),
)
