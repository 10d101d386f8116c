"""The preview's camera: the scene's own, orbited and dollied around ``look_at``.

A drag in the page turns the eye around ``look_at`` (``yaw`` about the
camera's up vector, ``pitch`` up or down towards it); the wheel moves the
eye nearer or farther (``dolly``, a factor on its distance).  The orbit is
applied to each frame's camera after the timeline has evaluated it, so an
animated camera keeps its motion, and it is a camera change for the
renderer (the store is rebuilt, docs/how-it-works.md "Incremental frames").
The identity orbit gives back the scene's camera object itself, so the
frames then equal ``render_frame``'s bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import NamedTuple

import numpy as np

from anim.timeline import Timeline
from engine.scene import Scene

__all__ = ["DOLLY_RANGE", "MAX_ELEVATION", "Orbit", "OrbitTimeline", "PITCH_RANGE", "YAW_RANGE"]

#: Elevation of the eye above the plane normal to ``up`` is kept within
#: +-this (degrees): at 90 the view direction would be parallel to ``up``.
MAX_ELEVATION = 89.0
#: The values a request may ask for (degrees, degrees, factor); outside: 400.
YAW_RANGE = (-1e6, 1e6)
PITCH_RANGE = (-180.0, 180.0)
DOLLY_RANGE = (0.01, 100.0)


class Orbit(NamedTuple):
    """An orbit of the camera around its ``look_at``.

    Attributes
    ----------
    yaw : float
        Degrees about the camera's ``up`` through ``look_at``.
    pitch : float
        Degrees added to the eye's elevation (towards ``up``), the result
        clipped to +-:data:`MAX_ELEVATION`.
    dolly : float
        Factor on the distance from ``look_at`` to the eye.
    """

    yaw: float = 0.0
    pitch: float = 0.0
    dolly: float = 1.0

    @property
    def identity(self) -> bool:
        return self.yaw == 0.0 and self.pitch == 0.0 and self.dolly == 1.0

    def apply(self, camera):
        """``camera`` with its eye moved by this orbit (``camera`` itself for the identity)."""
        if self.identity:
            return camera
        look = np.asarray(camera.look_at, np.float64)
        d = np.asarray(camera.eye, np.float64) - look
        r = float(np.linalg.norm(d))
        u = np.asarray(camera.up, np.float64)
        u /= np.linalg.norm(u)
        h = d - (d @ u) * u  # the part of the eye's offset across up
        across = float(np.linalg.norm(h))
        if across <= 1e-12 * max(r, 1e-300):  # looking along up: any direction across it
            h = np.cross(u, (1.0, 0.0, 0.0) if abs(u[0]) < 0.9 else (0.0, 0.0, 1.0))
            across = float(np.linalg.norm(h))
        e1 = h / across
        e2 = np.cross(u, e1)
        elevation = math.atan2(float(d @ u), across) + math.radians(self.pitch)
        limit = math.radians(MAX_ELEVATION)
        elevation = min(max(elevation, -limit), limit)
        yaw = math.radians(self.yaw)
        direction = math.cos(elevation) * (math.cos(yaw) * e1 + math.sin(yaw) * e2) + math.sin(elevation) * u
        eye = look + (r * self.dolly) * direction
        return replace(camera, eye=tuple(float(c) for c in eye))


class OrbitTimeline:
    """A scene's timeline whose states have the orbit applied to their camera.

    Stands in for :class:`anim.timeline.Timeline` in :class:`anim.driver.Driver`
    (which uses ``at``, ``frame_time`` and ``frame_count``); ``orbit`` may be
    changed between frames.
    """

    def __init__(self, scene: Scene, orbit: Orbit = Orbit()):
        self.scene = scene
        self.base = Timeline(scene)
        self.orbit = orbit

    @property
    def frame_count(self) -> int:
        return self.base.frame_count

    def frame_time(self, k: int) -> float:
        return self.base.frame_time(k)

    def at(self, t: float) -> Scene:
        state = self.base.at(t)
        if self.orbit.identity:
            return state
        return replace(state, camera=self.orbit.apply(state.camera))
