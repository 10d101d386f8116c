"""``kind = "cylinder"``: a base, an axis (its length the height) and a radius, with caps or not.

Side P = base + v axis + radius rho(u), outward normal rho(u); the caps
(``caps = true``) are disks with the side's rho(u), v from the centre to the
rim, bottom at ``base`` facing -ahat, top at ``base + axis`` facing +ahat
(docs/scene-format.md, docs/surfaces.md).  Patches: side, bottom, top.
"""

from __future__ import annotations

import numpy as np

import engine.kinds.disk as disk
from engine.kinds.surfaces import (Kind, KindField, around, axis_frame, centre_row, close_u, full,
                                   grid_mesh_size, normalize, perpendiculars, row, vec3)

#: The reference tracer's code of an exact cylinder side (engine.reference._kernels).
PRIMITIVE = 3


def side(base, axis, radius, u, v):
    """Cylinder side: P = base + v axis + radius rho(u); outward N = rho(u).

    Parameters
    ----------
    base, axis : array_like of shape (3,)
    radius : float
    u, v : array_like, broadcasting to shape S

    Returns
    -------
    positions, normals : ndarray of shape S + (3,), float64
    """
    u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
    e0, e1, _ = axis_frame(axis)
    rho = around(e0, e1, u)
    p = vec3(base) + v[..., None] * vec3(axis) + float(radius) * rho
    return p, normalize(rho)


def cap(base, axis, radius, top, u, v):
    """Cylinder cap: a disk with the side's rho(u) (so the rims meet), v centre -> rim.

    The bottom cap is centred on ``base`` with normal -ahat, the top cap on
    ``base + axis`` with normal +ahat.

    Parameters
    ----------
    base, axis : array_like of shape (3,)
    radius : float
    top : bool
    u, v : array_like, broadcasting to shape S

    Returns
    -------
    positions, normals : ndarray of shape S + (3,), float64
    """
    u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
    e0, e1, ahat = axis_frame(axis)
    center = vec3(base) + vec3(axis) if top else vec3(base)
    p = center + (v * float(radius))[..., None] * around(e0, e1, u)
    return p, full(u.shape, ahat if top else -ahat)


def grids(g, u, v):
    """The side (u closes), then the caps: centre rows exact, rims copied
    from the side's bottom and top rows."""
    base, axis, radius = g["base"], g["axis"], g["radius"]
    wall = side(base, axis, radius, u[:, None], v[None, :])
    close_u(*wall)
    patches = [wall]
    if g.get("caps", True):
        for top, rim in ((False, 0), (True, -1)):
            p, n = cap(base, axis, radius, top, u[:, None], v[None, :])
            centre_row(p, n, vec3(base) + vec3(axis) if top else vec3(base))
            p[:, -1] = wall[0][:, rim]
            patches.append((p, n))
    return patches


def bounds(g):
    """The square prism around the cylinder."""
    axis = row(g["axis"])
    e0, e1 = perpendiculars(axis)
    b, r = row(g["base"]), float(g["radius"])
    return np.stack([b - r * (e0 + e1), 2 * r * e0, 2 * r * e1, axis], axis=1)


def primitives(g):
    """The exact side (base, frame, radius, height) and the caps as exact disks."""
    base, axis, r = np.asarray(g["base"], dtype=np.float64), np.asarray(g["axis"], dtype=np.float64), float(g["radius"])
    e0, e1, ahat = axis_frame(axis)
    height = float(np.linalg.norm(axis))
    top = base + axis
    rim = [p + s * r * e for p in (base, top) for e in (e0, e1) for s in (-1, 1)]
    out = [(PRIMITIVE, [base, e0, e1, ahat, [r, height]], rim)]
    if g.get("caps", True):
        out.append(disk.primitive(base, e0, e1, -ahat, r, rim[:4]))
        out.append(disk.primitive(top, e0, e1, ahat, r, rim[4:]))
    return out


def _patches(g) -> int:
    return 3 if g.get("caps", True) else 1


KIND = Kind(
    name="cylinder",
    fields={"base": KindField("point"), "axis": KindField("direction"), "radius": KindField("positive"),
            "caps": KindField("boolean", interpolation="step", default=True)},
    closed=True,
    bounds=bounds,
    mesh_size=grid_mesh_size(_patches),
    grids=grids,
    primitives=primitives,
)
