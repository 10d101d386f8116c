"""``kind = "torus"``: a centre, an axis and two radii, major > minor.

P = center + (major + minor cos(2 pi v)) rho(u) + minor sin(2 pi v) ahat:
u around the axis, v around the tube from the outer equator
(docs/scene-format.md, docs/surfaces.md).  The reference tracer traces it as
fine triangles.
"""

from __future__ import annotations

import numpy as np

from engine.kinds.surfaces import (TAU, Kind, KindField, around, axis_frame, close_u, close_v, grid_mesh_size,
                                   normalize, one_grid, perpendiculars, row, vec3)


def evaluate(center, axis, major, minor, u, v):
    """Torus: P = center + (major + minor cos(2 pi v)) rho(u) + minor sin(2 pi v) ahat.

    v = 0 is the outer equator; v = 1/4 the side towards +ahat.  Outward
    normal cos(2 pi v) rho(u) + sin(2 pi v) ahat.

    Parameters
    ----------
    center, axis : array_like of shape (3,)
    major, minor : float
        major > minor > 0.
    u, v : array_like, broadcasting to shape S

    Returns
    -------
    positions, normals : ndarray of shape S + (3,), float64
    """
    u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
    e0, e1, ahat = axis_frame(axis)
    rho = around(e0, e1, u)
    cv = np.cos(TAU * v)[..., None]
    sv = np.sin(TAU * v)[..., None]
    p = vec3(center) + (float(major) + float(minor) * cv) * rho + (float(minor) * sv) * ahat
    return p, normalize(cv * rho + sv * ahat)


def grids(g, u, v):
    """One grid, closed in u and in v."""
    p, n = evaluate(g["center"], g["axis"], g["major"], g["minor"], u[:, None], v[None, :])
    close_u(p, n)
    close_v(p, n)
    return [(p, n)]


def bounds(g):
    """The flat square prism around the torus."""
    axis = row(g["axis"])
    e0, e1 = perpendiculars(axis)
    ahat = axis / np.linalg.norm(axis)
    c, big, m = row(g["center"]), float(g["major"]), float(g["minor"])
    w = big + m
    return np.stack([c - w * (e0 + e1) - m * ahat, 2 * w * e0, 2 * w * e1, 2 * m * ahat], axis=1)


def relations(where, label, g):
    """The tube does not reach the axis."""
    from engine.scene.checks import show

    if not g["major"] > g["minor"]:
        raise where.error(f"{label}major must be > minor, got "
                          f"major = {show(g['major'])}, minor = {show(g['minor'])}")


KIND = Kind(
    name="torus",
    fields={"center": KindField("point"), "axis": KindField("direction"), "major": KindField("positive"),
            "minor": KindField("positive")},
    closed=True,
    bounds=bounds,
    mesh_size=grid_mesh_size(one_grid),
    grids=grids,
    reference_resolution=(256, 128),
    relations=relations,
)
