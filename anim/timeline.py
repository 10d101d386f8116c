"""The animation timeline: a scene with keys and animators -> a static scene at a time.

Semantics (SCENE_FORMAT.md, "Animation"):

- A field's *track* is the set of keys that set it, sorted by time.  The
  field's base value (given outside the keys) is a key at time 0 unless a key
  at time 0 sets the field.
- Before the first key a field has the first key's value; after the last key
  it holds.  Between keys k0 (time t0) and k1 (time t1) the ease of **k1**
  decides how the value gets there, with s = (t - t0) / (t1 - t0):
  ``"linear"`` uses s, ``"smooth"`` uses smoothstep s*s*(3 - 2s) and
  ``"step"`` keeps k0's value until t reaches t1 exactly.
- Booleans, strings and counts (``visible``, ``resolution``, ``caps``,
  ``material.shading``, ``material.checker.checks``) always step: the value is
  that of the latest key with time <= t.  Tuples interpolate component-wise
  (nested ones too, for example bezier control points or hair strands) when
  both keys have the same shape; otherwise the segment steps.
- An animator (Python scene modules: field path -> function of time) overrides
  the keys of its field.

Values are exact at key times: at t == a key's time the field is that key's
value itself, and a component equal in both keys stays bit-identical in
between (so the driver, which diffs states with ``==``, sees no change).
Sequences come out as (nested) tuples.

Field paths
-----------
surfaces
    the kind's geometry fields (``"center"``, ``"radius"``, ``"control"``, ...),
    ``"scale"``, ``"rotate"``, ``"translate"``, ``"pivot"``, ``"visible"``,
    ``"resolution"``, ``"material.<field>"`` (color, opacity, ior, specular,
    shininess, shading), ``"material.checker"`` (whole, steps),
    ``"material.checker.color"``, ``"material.checker.checks"``
camera
    ``"eye"``, ``"look_at"``, ``"up"``, ``"fov"`` (the image size is not keyable)
lights
    ``"direction"``, ``"position"``, ``"color"``, ``"intensity"``
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, replace
from numbers import Real
from typing import Any

from engine.scene import EASES, KIND_FIELDS, MISSING, STEP_FIELDS, Checker, Key, Scene, Surface, Track

__all__ = [
    "CAMERA_FIELDS",
    "LIGHT_FIELDS",
    "MATERIAL_FIELDS",
    "STEP_FIELDS",
    "SURFACE_FIELDS",
    "Timeline",
    "Track",
    "evaluate",
]

SURFACE_FIELDS = ("scale", "rotate", "translate", "pivot", "visible", "resolution")
MATERIAL_FIELDS = ("color", "opacity", "ior", "specular", "shininess", "shading")
CHECKER_FIELDS = ("color", "checks")
CAMERA_FIELDS = ("eye", "look_at", "up", "fov")
LIGHT_FIELDS = ("direction", "position", "color", "intensity")


# --------------------------------------------------------------------------
# values


def _norm(value):
    """Lists, tuples and arrays -> nested tuples; numpy scalars -> Python."""
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
        value = value.tolist()  # ndarray or numpy scalar
    if isinstance(value, (list, tuple)):
        return tuple(_norm(v) for v in value)
    return value


def _is_number(x) -> bool:
    return isinstance(x, Real) and not isinstance(x, bool)


def _coerce(path: str, value):
    value = _norm(value)
    if path == "scale" and _is_number(value):
        value = (value, value, value)  # SCENE_FORMAT.md: a number or [sx, sy, sz]
    return value


# --------------------------------------------------------------------------
# one object (camera, light or surface)


def _surface_paths(surface: Surface) -> set[str]:
    paths = set(SURFACE_FIELDS) | set(KIND_FIELDS.get(surface.kind, ())) | set(surface.geometry)
    paths |= {f"material.{f}" for f in MATERIAL_FIELDS}
    paths |= {"material.checker"} | {f"material.checker.{f}" for f in CHECKER_FIELDS}
    return paths


def _surface_base(surface: Surface, path: str):
    if path.startswith("material.checker."):
        checker = surface.material.checker
        return MISSING if checker is None else getattr(checker, path.rsplit(".", 1)[1])
    if path.startswith("material."):
        return getattr(surface.material, path.split(".", 1)[1])
    if path in SURFACE_FIELDS:
        return getattr(surface, path)
    return surface.geometry.get(path, MISSING)


def _surface_apply(surface: Surface, values: dict[str, Any]) -> Surface:
    top, geometry, material, checker = {}, {}, {}, {}
    for path, value in values.items():
        if path.startswith("material.checker."):
            checker[path.rsplit(".", 1)[1]] = value
        elif path.startswith("material."):
            material[path.split(".", 1)[1]] = value
        elif path in SURFACE_FIELDS:
            top[path] = value
        else:
            geometry[path] = value
    if "checker" in material and isinstance(material["checker"], Mapping):
        material["checker"] = Checker(**{k: _norm(v) for k, v in material["checker"].items()})
    if checker:
        base = material.get("checker", surface.material.checker)
        material["checker"] = replace(base if base is not None else Checker(), **checker)
    if material:
        top["material"] = replace(surface.material, **material)
    if geometry:
        top["geometry"] = {**surface.geometry, **geometry}
    return replace(surface, keys=(), animators={}, **top)


def _attr_base(obj, path: str):
    return getattr(obj, path)


def _attr_apply(obj, values: dict[str, Any]):
    return replace(obj, keys=(), animators={}, **values)


@dataclass(frozen=True)
class _Animated:
    """An object's tracks and animators, ready to evaluate."""

    obj: Any
    tracks: tuple[Track, ...]
    animators: tuple[tuple[str, Any], ...]
    apply: Any

    def at(self, time: float):
        if not self.tracks and not self.animators and not self.obj.keys:
            return self.obj
        values = {track.path: track.at(time) for track in self.tracks}
        for path, fn in self.animators:
            values[path] = _coerce(path, fn(time))
        return self.apply(self.obj, values)


def _compile(obj, keys: tuple[Key, ...], animators: Mapping[str, Any], *, owner: str,
             paths: set[str], base, apply) -> _Animated:
    for path in animators:
        if path not in paths:
            raise ValueError(f"{owner}: cannot animate unknown field {path!r}")
    per_path: dict[str, list[tuple[float, Any, str]]] = {}
    for key in keys:
        time = float(key.time)
        if not math.isfinite(time):
            raise ValueError(f"{owner}: key time must be finite, got {key.time!r}")
        if key.ease not in EASES:
            raise ValueError(f"{owner}: key at time {time:g}: ease must be one of "
                             f"{', '.join(EASES)}, got {key.ease!r}")
        for path, value in key.values.items():
            if path not in paths:
                raise ValueError(f"{owner}: key at time {time:g}: cannot animate unknown field {path!r}")
            if path in animators:
                continue  # the animator overrides the keys of its field
            per_path.setdefault(path, []).append((time, _coerce(path, value), key.ease))
    tracks = tuple(Track.build(path, _coerce(path, base(obj, path)), ks)
                   for path, ks in per_path.items())
    return _Animated(obj, tracks, tuple(animators.items()), apply)


# --------------------------------------------------------------------------
# the scene


class Timeline:
    """A scene's animation, compiled once and evaluated at any time.

    Parameters
    ----------
    scene : Scene
        A scene with keys and animators on its camera, lights and surfaces.

    Raises
    ------
    ValueError
        A key or animator names a field that cannot be animated, a key's ease
        is unknown, or a key time is not finite.
    """

    def __init__(self, scene: Scene):
        self.scene = scene
        src = scene.source
        cam = scene.camera
        self._camera = _compile(cam, cam.keys, cam.animators, owner=f"{src}: camera",
                                paths=set(CAMERA_FIELDS), base=_attr_base, apply=_attr_apply)
        self._lights = tuple(
            _compile(light, light.keys, light.animators, owner=f"{src}: light {i}",
                     paths=set(LIGHT_FIELDS), base=_attr_base, apply=_attr_apply)
            for i, light in enumerate(scene.lights))
        self._surfaces = tuple(
            _compile(s, s.keys, s.animators, owner=f"{src}: surface {s.id!r}",
                     paths=_surface_paths(s), base=_surface_base, apply=_surface_apply)
            for s in scene.surfaces)

    @property
    def frame_count(self) -> int:
        """max(1, round(duration * fps))."""
        return self.scene.frame_count

    def frame_time(self, k: int) -> float:
        """Frame k is at time k / fps."""
        return self.scene.frame_time(k)

    def at(self, time: float) -> Scene:
        """The static scene at ``time`` (seconds): no keys and no animators anywhere.

        Objects that are not animated are returned as they are (the same objects).
        """
        time = float(time)
        if not math.isfinite(time):
            raise ValueError(f"time must be finite, got {time!r}")
        return replace(
            self.scene,
            camera=self._camera.at(time),
            lights=tuple(a.at(time) for a in self._lights),
            surfaces=tuple(a.at(time) for a in self._surfaces),
        )

    def frames(self, start: int = 0, stop: int | None = None) -> Iterator[tuple[int, float, Scene]]:
        """Yield (k, time, static scene) for frames ``start`` <= k < ``stop`` (default: all)."""
        stop = self.frame_count if stop is None else min(stop, self.frame_count)
        for k in range(start, stop):
            t = self.frame_time(k)
            yield k, t, self.at(t)


def evaluate(scene: Scene, time: float) -> Scene:
    """The static scene at ``time``: every key and animator resolved.

    Parameters
    ----------
    scene : Scene
    time : float
        Seconds; frame k of the scene is at ``k / scene.fps``.

    Returns
    -------
    Scene
        The same scene with ``keys=()`` and ``animators={}`` on every camera,
        light and surface.  To evaluate many times, build a :class:`Timeline`
        once.
    """
    return Timeline(scene).at(time)
