"""Fig. 13 of the paper (Wang & Pang 2003, section 3): hair.

A head-like opaque sphere covered by a few thousand thin strands, each a
``hair`` tube along a Catmull-Rom curve through a handful of control points.
The strands are generated procedurally from a seeded RNG, so the scene is the
same on every run.  Render it with::

    python -m anim render scenes/paper_hair.py -o hair.png

:func:`make_strands` is shared with ``scenes/hair_sway.py``.
"""

from __future__ import annotations

import numpy as np

from engine.color import from_srgb
from engine.scene import Camera, Checker, Light, Material, Scene, Surface

HEAD_CENTER = np.array([0.0, 1.0, 0.0])
HEAD_RADIUS = 0.75


def make_strands(count: int, points: int = 7, seed: int = 2003, length: float = 1.1):
    """Polylines that grow out of the scalp, lie along the head and hang down.

    Each strand steps from its root along gravity made tangent to the head
    (so it combs over the scalp, radiating from the crown, and strands in
    front are swept aside off the face), then hangs straight down below the
    head's widest part, with a little per-strand curl.

    Parameters
    ----------
    count : int
        Number of strands.
    points : int
        Control points per strand (root first).
    seed : int
        Seed of the numpy RNG: the same arguments give the same strands.
    length : float
        Mean strand length (scene units).

    Returns
    -------
    ndarray of shape (count, points, 3), float64
    """
    rng = np.random.default_rng(seed)
    # roots: uniform on the sphere, kept on the scalp (not the face at +z, not below the ears)
    found, total = [], 0
    while total < count:
        n = rng.normal(size=(4 * count, 3))
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        n = n[(n[:, 1] > -0.05) & ~((n[:, 2] > 0.0) & (n[:, 1] < 0.5 + 0.3 * n[:, 2]))]
        found.append(n)
        total += len(n)
    roots = np.concatenate(found)[:count]
    horizontal = roots * np.array([1.0, 0.0, 1.0])
    horizontal /= np.linalg.norm(horizontal, axis=1, keepdims=True) + 1e-12
    comb = np.array([0.0, -1.0, 0.0]) + 0.6 * horizontal  # radiate from the crown
    front = np.clip(roots[:, 2], 0.0, None)[:, None]
    comb += 1.5 * front * np.stack([np.sign(roots[:, 0] + 1e-12), np.zeros(count), np.zeros(count)], axis=1)
    lift = HEAD_RADIUS * (1.01 + 0.07 * rng.random(count))[:, None]  # volume: layers over the scalp
    step = (length * rng.uniform(0.75, 1.25, size=count) / (points - 1))[:, None]
    strands = np.empty((count, points, 3))
    p = HEAD_CENTER + HEAD_RADIUS * roots
    strands[:, 0] = p
    down = np.array([0.0, -1.0, 0.0])
    for k in range(1, points):
        r = p - HEAD_CENTER
        nr = r / np.linalg.norm(r, axis=1, keepdims=True)
        t = comb - np.sum(comb * nr, axis=1, keepdims=True) * nr  # along the scalp
        t /= np.linalg.norm(t, axis=1, keepdims=True) + 1e-12
        hug = np.clip((nr[:, 1:2] + 0.1) / 0.4, 0.0, 1.0)  # 1 on the scalp, 0 below the head
        d = hug * t + (1.0 - hug) * down + 0.12 * rng.normal(size=(count, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        p = p + step * d
        r = p - HEAD_CENTER
        dist = np.linalg.norm(r, axis=1, keepdims=True)
        # on the scalp a strand stays on its layer; below the head it only keeps out
        target = np.maximum(lift, hug * lift + (1.0 - hug) * dist)
        p = HEAD_CENTER + r * (target / dist)
        strands[:, k] = p
    return strands


def hair_surface(strands, resolution=(3, 8), radius=0.006) -> Surface:
    """The ``hair`` surface of ``strands`` (count, points, 3): thin brown tubes.

    ``resolution`` is per strand: 3 quads around (a triangular tube is round
    enough at a pixel or two across) and 8 along.
    """
    return Surface(
        "hair", "hair",
        {"strands": tuple(tuple(tuple(float(c) for c in pt) for pt in s) for s in strands),
         "radius": radius},
        resolution,
        material=Material(color=from_srgb(0.42, 0.25, 0.12), specular=0.35, shininess=24.0),
    )


def base_surfaces() -> tuple[Surface, ...]:
    """The head and the patterned backdrop."""
    c = tuple(float(x) for x in HEAD_CENTER)
    return (
        Surface("head", "sphere", {"center": c, "radius": HEAD_RADIUS}, (48, 24),
                material=Material(color=from_srgb(0.93, 0.75, 0.62), specular=0.2, shininess=16.0)),
        Surface("backdrop", "rectangle", {"corner": (-4.0, -2.0, -2.5), "edge_u": (8.0, 0.0, 0.0),
                                          "edge_v": (0.0, 6.0, 0.0)}, (2, 2),
                material=Material(color=from_srgb(0.30, 0.42, 0.55), shading="lambert",
                                  checker=Checker((16, 12), from_srgb(0.24, 0.34, 0.46)))),
    )


def camera() -> Camera:
    return Camera(eye=(0.6, 1.35, 4.3), look_at=(0.0, 0.85, 0.0), fov=40.0, width=640, height=480)


def lights() -> tuple[Light, ...]:
    return (Light(direction=(-0.5, -0.8, -0.6), intensity=0.9),
            Light(direction=(0.8, -0.2, -0.4), intensity=0.35))


def scene(strands: int = 3000) -> Scene:
    """The still of fig. 13 with ``strands`` strands of 7 control points."""
    return Scene(
        format=2,  # linear colours (picked in sRGB: from_srgb), shown through the sRGB view
        camera=camera(),
        surfaces=base_surfaces() + (hair_surface(make_strands(strands)),),
        lights=lights(),
        name="hair (paper fig. 13)",
        background=from_srgb(0.2, 0.25, 0.3),
        ambient=0.05,
    )
