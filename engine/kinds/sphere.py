"""``kind = "sphere"``: a centre and a radius.

phi = 2 pi u from +x towards -z, theta = pi v from the north pole (+y):
P = center + radius (sin(theta) cos(phi), cos(theta), -sin(theta) sin(phi)),
outward normal (P - center) / radius (docs/scene-format.md, docs/surfaces.md).
"""

from __future__ import annotations

import math

import numpy as np

from engine.kinds.surfaces import TAU, Kind, KindField, close_u, grid_mesh_size, normalize, one_grid, row, vec3

#: The reference tracer's code of an exact sphere (engine.reference._kernels).
PRIMITIVE = 0


def evaluate(center, radius, u, v):
    """Sphere: phi = 2 pi u, theta = pi v,
    P = center + radius (sin(theta) cos(phi), cos(theta), -sin(theta) sin(phi)).

    v = 0 is the north pole (+y).  Normal (P - center) / radius.

    Parameters
    ----------
    center : array_like of shape (3,)
    radius : float
    u, v : array_like, broadcasting to shape S

    Returns
    -------
    positions, normals : ndarray of shape S + (3,), float64
    """
    u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
    phi = TAU * u
    theta = math.pi * v
    st = np.sin(theta)
    d = np.stack([st * np.cos(phi), np.cos(theta), -(st * np.sin(phi))], axis=-1)
    return vec3(center) + float(radius) * d, normalize(d)


def grids(g, u, v):
    """One grid; the pole rows hold the one exact pole point, u closes."""
    p, n = evaluate(g["center"], g["radius"], u[:, None], v[None, :])
    c, r = vec3(g["center"]), float(g["radius"])
    for j, y in ((0, 1.0), (-1, -1.0)):
        p[:, j] = c + np.array([0.0, r * y, 0.0])
        n[:, j] = (0.0, y, 0.0)
    close_u(p, n)
    return [(p, n)]


def grids_many(geometries, u, v):
    """:func:`grids` of many spheres at once, bit for bit: :func:`evaluate`'s
    unit directions once, then each centre plus radius times them."""
    phi = TAU * np.asarray(u, np.float64)[:, None]
    theta = math.pi * np.asarray(v, np.float64)[None, :]
    phi, theta = np.broadcast_arrays(phi, theta)
    st = np.sin(theta)
    d = np.stack([st * np.cos(phi), np.cos(theta), -(st * np.sin(phi))], axis=-1)
    c = np.array([vec3(g["center"]) for g in geometries]).reshape(-1, 3)
    r = np.array([float(g["radius"]) for g in geometries])
    p = c[:, None, None, :] + r[:, None, None, None] * d[None]
    n = np.broadcast_to(normalize(d), p.shape).copy()
    for j, y in ((0, 1.0), (-1, -1.0)):
        pole = np.zeros((len(r), 3))
        pole[:, 1] = r * y
        p[:, :, j] = (c + pole)[:, None, :]
        n[:, :, j] = (0.0, y, 0.0)
    p[:, -1] = p[:, 0]  # close_u
    n[:, -1] = n[:, 0]
    return p[:, None], n[:, None]


def bounds(g):
    """The cube around the sphere."""
    c, r = row(g["center"]), float(g["radius"])
    return np.concatenate([(c - r)[:, None], 2 * r * np.eye(3)[None]], axis=1)


def primitives(g):
    """One exact sphere (centre, radius), bounded by its cube's corners."""
    c, r = np.asarray(g["center"], dtype=np.float64), float(g["radius"])
    corners = [c + s * r for s in np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T]
    return [(PRIMITIVE, [c, [r]], corners)]


KIND = Kind(
    name="sphere",
    fields={"center": KindField("point"), "radius": KindField("positive")},
    closed=True,
    bounds=bounds,
    mesh_size=grid_mesh_size(one_grid),
    grids=grids,
    grids_many=grids_many,
    primitives=primitives,
)
