"""A camera orbit around glass objects.

The eye goes once around a circle about the vertical axis through the
objects (an animator on the camera's ``eye``, so the path is a true circle,
not the polygon that linearly interpolated keys would give).  Every frame
moves the camera, so every frame rebuilds the store: this scene measures the
full build, the case the incremental driver cannot help with.

    python -m anim render scenes/orbit.py -o orbit.mp4
"""

from __future__ import annotations

import math

from engine.color import from_srgb
from engine.scene import Camera, Checker, Environment, Light, Material, Scene, Surface

DURATION = 3.0  # seconds for one full turn
RADIUS = 5.0  # of the eye's circle
HEIGHT = 2.2  # of the eye above the floor
LOOK_AT = (0.0, 0.7, 0.0)


def eye(time: float) -> tuple[float, float, float]:
    """The eye on its circle at ``time``: (0, HEIGHT, RADIUS) at time 0, counter-clockwise from above."""
    a = 2.0 * math.pi * time / DURATION
    return (RADIUS * math.sin(a), HEIGHT, RADIUS * math.cos(a))


def _glass(color=from_srgb(0.95, 0.98, 1.0), opacity=0.05, ior=1.5) -> Material:
    return Material(color=color, opacity=opacity, ior=ior, specular=0.9, shininess=100.0)


def scene() -> Scene:
    floor = Surface("floor", "rectangle", {"corner": (-6.0, 0.0, 6.0), "edge_u": (12.0, 0.0, 0.0),
                                           "edge_v": (0.0, 0.0, -12.0)}, (2, 2),
                    material=Material(color=from_srgb(0.92, 0.92, 0.88), shading="lambert",
                                      checker=Checker((24, 24), from_srgb(0.12, 0.12, 0.16))))
    surfaces = (
        floor,
        Surface("glass_ball", "sphere", {"center": (-0.7, 0.6, 0.4), "radius": 0.6}, (80, 40),
                material=_glass()),
        Surface("glass_cube", "box", {"center": (0.8, 0.5, 0.3), "size": (0.9, 1.0, 0.9)}, (8, 8),
                rotate=(0.0, 20.0, 0.0), pivot=(0.8, 0.5, 0.3),
                material=_glass(color=from_srgb(0.9, 0.97, 1.0), opacity=0.08)),
        Surface("torus", "torus", {"center": (0.0, 0.22, -0.9), "axis": (0.0, 1.0, 0.0),
                                   "major": 0.55, "minor": 0.2}, (64, 24),
                material=Material(color=from_srgb(0.95, 0.6, 0.1), specular=0.6, shininess=48.0)),
        Surface("pillar", "cylinder", {"base": (0.0, 0.0, -0.9), "axis": (0.0, 1.6, 0.0),
                                       "radius": 0.18, "caps": True}, (32, 4),
                material=Material(color=from_srgb(0.2, 0.5, 0.85), specular=0.6, shininess=40.0)),
        Surface("red_ball", "sphere", {"center": (0.1, 0.3, 1.3), "radius": 0.3}, (32, 16),
                material=Material(color=from_srgb(0.85, 0.15, 0.15), specular=0.6, shininess=40.0)),
    )
    return Scene(
        format=2,  # linear colours (picked in sRGB: from_srgb), shown through the sRGB view
        camera=Camera(eye=eye(0.0), look_at=LOOK_AT, fov=45.0, width=640, height=480,
                      animators={"eye": eye}),
        surfaces=surfaces,
        lights=(Light(direction=(-0.5, -1.0, -0.6), intensity=0.9),
                Light(direction=(0.6, -0.6, 0.5), intensity=0.3)),
        name="camera orbit around glass",
        fps=24.0,
        duration=DURATION,
        background=from_srgb(0.6, 0.72, 0.88),
        environment=Environment("gradient", zenith=from_srgb(0.35, 0.55, 0.9), horizon=from_srgb(0.85, 0.9, 0.97), nadir=from_srgb(0.3, 0.3, 0.3)),
        ambient=0.05,
        guard_band=0.15,
    )
