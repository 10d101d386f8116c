"""Opaque images against the exact analytic ray cast (engine.reference):
at least 99 % of the pixels within 2/255, silhouette pixels excluded."""

import numpy as np
import pytest

from engine.reference import render_reference
from engine.render import render
from engine.scene import Camera, Checker, Light, Material, Scene, Surface
from conftest import to8

FLOOR = Surface("floor", "rectangle", {"corner": (-4.0, 0.0, 3.0), "edge_u": (8.0, 0.0, 0.0),
                                       "edge_v": (0.0, 0.0, -8.0)}, (4, 4),
                material=Material(shading="lambert", checker=Checker((16, 16), (0.1, 0.1, 0.1))))
WALL = Surface("wall", "rectangle", {"corner": (-4.0, 0.0, -3.0), "edge_u": (8.0, 0.0, 0.0),
                                     "edge_v": (0.0, 5.0, 0.0)}, (4, 4),
               material=Material(color=(0.8, 0.4, 0.2), shading="unlit",
                                 checker=Checker((10, 6), (0.9, 0.9, 0.4))))
CAMERA = Camera(eye=(0.0, 1.2, 4.0), look_at=(0.0, 0.7, 0.0), fov=50.0, width=160, height=120)
LIGHTS = (Light(direction=(-1.0, -2.0, -1.0), intensity=0.8),
          Light(kind="point", position=(2.0, 3.0, 2.0), intensity=0.4, color=(1.0, 0.9, 0.8)))

SCENES = {
    "spheres": (
        Surface("ball", "sphere", {"center": (-0.8, 0.6, 0.0), "radius": 0.6}, (96, 48),
                material=Material(color=(0.2, 0.5, 0.9), shading="phong", specular=0.3, shininess=8.0)),
        Surface("egg", "sphere", {"center": (0.0, 0.0, 0.0), "radius": 0.4}, (96, 48),
                scale=(1.0, 1.5, 1.0), translate=(0.9, 0.6, -0.3),
                material=Material(color=(0.9, 0.8, 0.2), shading="lambert",
                                  checker=Checker((12, 6), (0.3, 0.1, 0.1)))),
    ),
    "box_and_disk": (
        Surface("box", "box", {"center": (-0.7, 0.5, -0.2), "size": (0.8, 1.0, 0.7)}, (2, 2),
                rotate=(0.0, 35.0, 0.0), pivot=(-0.7, 0.5, -0.2),
                material=Material(color=(0.8, 0.2, 0.2), shading="lambert",
                                  checker=Checker((4, 4), (0.9, 0.9, 0.9)))),
        Surface("disk", "disk", {"center": (0.9, 0.8, 0.0), "normal": (0.3, 0.2, 1.0), "radius": 0.5},
                (48, 4), material=Material(color=(0.3, 0.8, 0.3), shading="lambert",
                                           checker=Checker((8, 2), (0.1, 0.3, 0.1)))),
    ),
    "cylinder": (
        Surface("can", "cylinder", {"base": (0.0, 0.0, 0.0), "axis": (0.2, 1.3, 0.1), "radius": 0.45,
                                    "caps": True}, (96, 4),
                material=Material(color=(0.6, 0.6, 0.9), shading="lambert",
                                  checker=Checker((12, 4), (0.2, 0.2, 0.5)))),
    ),
}


def _silhouettes(hit):
    """Pixels whose 3x3 neighbourhood sees more than one surface (or none and one)."""
    h, w = hit.shape
    pad = np.pad(hit, 1, mode="edge")
    edge = np.zeros((h, w), bool)
    for dj in (-1, 0, 1):
        for di in (-1, 0, 1):
            edge |= pad[1 + dj:1 + dj + h, 1 + di:1 + di + w] != hit
    return edge


@pytest.mark.parametrize("name", sorted(SCENES))
def test_opaque_image_matches_the_exact_ray_cast(name):
    scene = Scene(camera=CAMERA, surfaces=(FLOOR, WALL) + SCENES[name], lights=LIGHTS,
                  background=(0.3, 0.4, 0.6), ambient=0.15)
    ours = to8(render(scene))
    ref = render_reference(scene)
    inside = ~_silhouettes(ref.hit_surface)
    close = np.abs(ours - to8(ref.image)).max(axis=-1) <= 2
    share = close[inside].mean()
    assert inside.mean() > 0.8
    assert share >= 0.99, f"{name}: {share:.2%} of the non-silhouette pixels within 2/255"
