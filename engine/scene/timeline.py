"""The animation timeline: a scene with keys and animators -> a static scene at a time.

This is the one evaluation of keys: the renderer's frames (through
``anim.timeline``, which re-exports it) and the validation of keyed states
(:func:`states`, used by :mod:`engine.scene.schema`) both build their
:class:`Track` objects with :func:`build_tracks`.

Semantics (docs/scene-format.md, "Animation"):

- A field's *track* is the set of keys that set it, sorted by time.  The
  field's base value (given outside the keys) is a key at time 0 unless a key
  at time 0 sets the field.
- Before the first key a field has the first key's value; after the last key
  it holds.  Between keys k0 (time t0) and k1 (time t1) the ease of **k1**
  decides how the value gets there, with s = (t - t0) / (t1 - t0):
  ``"linear"`` uses s, ``"smooth"`` uses smoothstep s*s*(3 - 2s) and
  ``"step"`` keeps k0's value until t reaches t1 exactly.
- Fields whose interpolation is ``"step"`` in the table
  (:data:`engine.scene.fields.STEP_FIELDS`: ``visible``, ``resolution``, ``caps``,
  ``material.shading``, ``material.checker.checks``) always step: the value
  is that of the latest key with time <= t.  Tuples interpolate
  component-wise (nested ones too, for example bezier control points or hair
  strands) when both keys have the same shape; otherwise the segment steps.
  A surface's ``quaternion`` interpolates spherically (:func:`engine.kinds.surfaces.slerp`, the
  shorter arc), after the ease.
- An animator (Python scene modules: field path -> function of time) overrides
  the keys of its field.

Values are exact at key times: at t == a key's time the field is that key's
value itself, and a component equal in both keys stays bit-identical in
between (so the driver, which diffs states with ``==``, sees no change).
Sequences come out as (nested) tuples.

Field paths are those of :data:`engine.scene.fields.FIELDS` whose interpolation is
not None: for surfaces, the kind's geometry fields, ``scale``, ``rotate``, ``quaternion``,
``translate``, ``pivot``, ``visible``, ``resolution``, ``material.<field>``
``material.checker.<field>`` and ``material.texture.repeat``; for the camera ``eye``, ``look_at``, ``up``,
``fov`` (the image size is not keyable); for lights ``direction``,
``position``, ``color``, ``intensity``.
"""

from __future__ import annotations

import heapq
import math
from bisect import bisect_right
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from numbers import Real
from typing import Any, Callable

from engine.kinds.surfaces import slerp
from engine.scene.fields import EASES, FIELDS, SLERP, STEP, STEP_FIELDS, keyable
from engine.scene.model import Checker, Key, Scene, Surface

__all__ = ["MISSING", "Timeline", "Track", "build_tracks", "evaluate", "frame_label",
           "interpolable", "lerp", "slerp", "smoothstep", "states"]


# --------------------------------------------------------------------------
# one field


def _is_real(x) -> bool:
    return isinstance(x, Real) and not isinstance(x, bool)


def interpolable(a, b) -> bool:
    """Whether a key's value blends with the next (docs/scene-format.md "Animation"):
    finite numbers, or tuples of one nested shape of them; the rest steps."""
    if _is_real(a) and _is_real(b):
        return math.isfinite(a) and math.isfinite(b)
    if isinstance(a, tuple) and isinstance(b, tuple):
        return len(a) == len(b) and all(interpolable(x, y) for x, y in zip(a, b))
    return False


def lerp(a, b, s: float):
    """(1 - s) a + s b component-wise; components equal in a and b stay as they are."""
    if isinstance(a, tuple):
        return tuple(lerp(x, y, s) for x, y in zip(a, b))
    if a == b:
        return a
    return (1.0 - s) * a + s * b


def smoothstep(s: float) -> float:
    """The "smooth" ease."""
    return s * s * (3.0 - 2.0 * s)


#: A track's base value when the field has none (a key must set it).
MISSING = object()


@dataclass(frozen=True)
class Track:
    """The keys of one field, sorted by time.

    Attributes
    ----------
    path : str
        The field path, e.g. ``"material.opacity"``.
    times : tuple of float
        Key times, strictly increasing.
    values : tuple
        The value at each key time.
    eases : tuple of str
        ``eases[i]`` is how the field reaches key ``i`` from key ``i - 1``
        (``eases[0]`` is unused).
    lerp : tuple of bool
        ``lerp[i]``: the segment from key ``i - 1`` to key ``i`` interpolates
        (false for stepping fields and for values of unlike shapes).
    spherical : bool
        The values are rotation quaternions: they interpolate with
        :func:`slerp` instead of component by component.
    """

    path: str
    times: tuple[float, ...]
    values: tuple[Any, ...]
    eases: tuple[str, ...]
    lerp: tuple[bool, ...]
    spherical: bool = False

    @classmethod
    def build(cls, path: str, base, keys: list[tuple[float, Any, str]], *,
              step: bool | None = None, spherical: bool = False) -> "Track":
        """Make the track from the base value (or ``MISSING``) and (time, value, ease) keys.

        ``step``: the field always steps (default: ``path`` in
        :data:`engine.scene.fields.STEP_FIELDS`); ``spherical``: its values
        are quaternions (:func:`slerp`).
        """
        by_time: dict[float, tuple[Any, str]] = {}
        if base is not MISSING:
            by_time[0.0] = (base, "linear")
        for time, value, ease in sorted(keys, key=lambda k: k[0]):  # stable: later duplicates win
            by_time[time] = (value, ease)
        times = tuple(sorted(by_time))
        values = tuple(by_time[t][0] for t in times)
        eases = tuple(by_time[t][1] for t in times)
        stepping = path in STEP_FIELDS if step is None else step
        lerp = (False,) + tuple(
            not stepping and eases[i] != "step" and interpolable(values[i - 1], values[i])
            for i in range(1, len(times)))
        return cls(path, times, values, eases, lerp, spherical)

    def at(self, time: float):
        """The field's value at ``time`` (seconds)."""
        times, values = self.times, self.values
        i = bisect_right(times, time)  # keys with time <= t
        if i == 0:
            return values[0]  # before the first key
        if i == len(times):
            return values[-1]  # at or after the last key: hold
        t0 = times[i - 1]
        if time == t0 or not self.lerp[i]:
            return values[i - 1]
        s = (time - t0) / (times[i] - t0)
        if self.eases[i] == "smooth":
            s = smoothstep(s)
        if self.spherical:
            return slerp(values[i - 1], values[i], s)
        return lerp(values[i - 1], values[i], s)

    def between(self, time: float) -> bool:
        """Whether ``time`` lies strictly inside a segment the field blends over
        (its value there is no key's own)."""
        i = bisect_right(self.times, time)
        return 0 < i < len(self.times) and time != self.times[i - 1] and self.lerp[i]

    def segments(self) -> list[tuple[float, float]]:
        """``(t0, t1)`` of each pair of keys the field blends between."""
        return [(self.times[i - 1], self.times[i]) for i in range(1, len(self.times)) if self.lerp[i]]


def _norm(value):
    """Lists, tuples and arrays -> nested tuples; numpy scalars -> Python."""
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):
        value = value.tolist()  # ndarray or numpy scalar
    if isinstance(value, (list, tuple)):
        return tuple(_norm(v) for v in value)
    return value


def _coerce(path: str, value):
    value = _norm(value)
    if path == "scale" and _is_real(value):
        value = (value, value, value)  # docs/scene-format.md: a number or [sx, sy, sz]
    return value


def build_tracks(table: str, keys: Iterable[Key], base: Callable[[str], Any], *,
                 skip: Iterable[str] = (), follow: Iterable[str] | None = None,
                 coerce: bool = True) -> tuple[Track, ...]:
    """The tracks of an object's keyed fields, in the order the keys first set them.

    Parameters
    ----------
    table : str
        The object's table in :data:`engine.scene.fields.FIELDS` (``"surface"``, ...):
        it says which fields step.
    keys : iterable of Key
    base : callable
        ``base(path)``: the field's base value, or ``MISSING``.
    skip : iterable of str
        Fields whose keys do not count (an animator overrides them).
    follow : iterable of str, optional
        Only these fields (default: every field a key sets).
    coerce : bool
        Turn values into nested tuples (and a number ``scale`` into 3) first;
        validated values already are.
    """
    skip = set(skip)
    follow = None if follow is None else set(follow)
    fields = FIELDS[table]
    per_path: dict[str, list[tuple[float, Any, str]]] = {}
    for key in keys:
        time = float(key.time)
        for path, value in key.values.items():
            if path in skip or (follow is not None and path not in follow):
                continue
            per_path.setdefault(path, []).append(
                (time, _coerce(path, value) if coerce else value, key.ease))
    tracks = []
    for path, ks in per_path.items():
        value = base(path)
        if coerce and value is not MISSING:
            value = _coerce(path, value)
        f = fields.get(path)
        tracks.append(Track.build(path, value, ks, step=f is not None and f.interpolation == STEP,
                                  spherical=f is not None and f.interpolation == SLERP))
    return tuple(tracks)


# --------------------------------------------------------------------------
# the states validation checks


def _seconds(t: float) -> str:
    text = repr(t)
    return text[:-2] if text.endswith(".0") else text


def frame_label(t: float, k: int) -> str:
    """Message prefix for frame ``k`` at time ``t``."""
    return f"at time {_seconds(float(f'{t:.6g}'))} (frame {k}): "


def states(base: Mapping[str, Any], keys: Sequence[Key], *, fps: float = 24.0, count: int = 1,
           fixed: Iterable[str] = (), table: str = "surface"):
    """``(label, values, between)`` of an object's fields, in time order: at
    time 0, at each key time, and at each frame time ``k / fps`` (``k < count``)
    where a field lies between two keys it interpolates between.

    The values are those the timeline gives (the same :class:`Track` objects,
    from :func:`build_tracks`); only fields in ``base`` are followed, and
    those in ``fixed`` (set by an animator, which overrides their keys) keep
    their base value.  ``label`` prefixes messages (``""``, ``"at time 2: "``,
    ``"at time 0.5 (frame 12): "``); ``between`` lists the fields whose value
    there is interpolated, not a key's own value.  At the other frame times
    every field holds the value it has at the latest key time before, a state
    already yielded.  ``keys`` are validated (:func:`engine.scene.schema.check_keys`)
    and ``table`` is the object's table in :data:`engine.scene.fields.FIELDS`.
    """
    tracks = build_tracks(table, keys, base.__getitem__, skip=fixed, follow=base, coerce=False)
    # frames around each interpolated segment, as disjoint ranges of k in order
    spans = sorted((max(0, math.floor(t0 * fps)), min(count, math.ceil(t1 * fps) + 1))
                   for track in tracks for t0, t1 in track.segments())
    ranges: list[list[int]] = []
    for lo, hi in spans:
        if ranges and lo <= ranges[-1][1]:
            ranges[-1][1] = max(ranges[-1][1], hi)
        elif lo < hi:
            ranges.append([lo, hi])
    frames = ((k / fps, k) for lo, hi in ranges for k in range(lo, hi))  # as Scene.frame_time
    key_times = ((t, -1) for t in sorted({0.0, *(key.time for key in keys)}))
    last = None
    for t, k in heapq.merge(key_times, frames):  # a key time before a frame at that time
        if t == last:
            continue
        last = t
        values = dict(base)
        between = []
        for track in tracks:
            values[track.path] = track.at(t)
            if track.between(t):
                between.append(track.path)
        if k < 0:
            label = f"at time {_seconds(t)}: " if t else ""
        elif between:
            label = frame_label(t, k)
        else:
            continue
        yield label, values, between


# --------------------------------------------------------------------------
# one object (camera, light or surface): where its fields live on the model


#: The material's own sub-objects whose fields keys set (``material.checker.<f>``).
_MATERIAL_PARTS = ("checker", "texture")


def _on_surface(path: str) -> str:
    """Where a surface field lives: ``"checker"`` (``material.checker.<f>``),
    ``"texture"`` (``material.texture.<f>``), ``"material"``, ``"surface"``
    (an attribute) or ``"geometry"`` (the mapping: the kinds' fields, and any
    other name the scene gives there)."""
    for part in _MATERIAL_PARTS:
        if path.startswith(f"material.{part}."):
            return part
    if path.startswith("material."):
        return "material"
    f = FIELDS["surface"].get(path)
    return "surface" if f is not None and not f.kinds else "geometry"


def _surface_base(surface: Surface, path: str):
    place, name = _on_surface(path), path.rsplit(".", 1)[-1]
    if place in _MATERIAL_PARTS:
        part = getattr(surface.material, place)
        return MISSING if part is None else getattr(part, name)
    if place == "material":
        return getattr(surface.material, name)
    if place == "surface":
        return getattr(surface, path)
    return surface.geometry.get(path, MISSING)


def _surface_apply(surface: Surface, values: dict[str, Any]) -> Surface:
    parts: dict[str, dict[str, Any]] = {"surface": {}, "geometry": {}, "material": {}, "checker": {},
                                        "texture": {}}
    for path, value in values.items():
        parts[_on_surface(path)][path.rsplit(".", 1)[-1]] = value
    top, material, checker = parts["surface"], parts["material"], parts["checker"]
    if checker:
        base = surface.material.checker
        material["checker"] = replace(base if base is not None else Checker(), **checker)
    if parts["texture"] and surface.material.texture is not None:  # validation: only then keyed
        material["texture"] = replace(surface.material.texture, **parts["texture"])
    if material:
        top["material"] = replace(surface.material, **material)
    if parts["geometry"]:
        top["geometry"] = {**surface.geometry, **parts["geometry"]}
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


def _compile(obj, *, table: str, owner: str, paths: set[str], base, apply) -> _Animated:
    """The object's tracks.  Only what the timeline cannot evaluate is an
    error here (a field it does not know, an ease it does not know); every
    other check is the validation's (engine.scene.schema)."""
    for path in obj.animators:
        if path not in paths:
            raise ValueError(f"{owner}: cannot animate unknown field {path!r}")
    for key in obj.keys:
        time = float(key.time)
        if key.ease not in EASES:
            raise ValueError(f"{owner}: key at time {time:g}: ease must be one of "
                             f"{', '.join(EASES)}, got {key.ease!r}")
        for path in key.values:
            if path not in paths:
                raise ValueError(f"{owner}: key at time {time:g}: cannot animate unknown field {path!r}")
    tracks = build_tracks(table, obj.keys, lambda path: base(obj, path), skip=obj.animators)
    return _Animated(obj, tracks, tuple(obj.animators.items()), apply)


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
        A key or animator names a field that cannot be animated, or a key's
        ease is unknown.
    """

    def __init__(self, scene: Scene):
        self.scene = scene
        src = scene.source
        cam = scene.camera
        self._camera = _compile(cam, table="camera", owner=f"{src}: camera",
                                paths=set(keyable("camera")), base=_attr_base, apply=_attr_apply)
        light_paths = set(keyable("light"))
        self._lights = tuple(
            _compile(light, table="light", owner=f"{src}: light {i}", paths=light_paths,
                     base=_attr_base, apply=_attr_apply)
            for i, light in enumerate(scene.lights))
        self._surfaces = tuple(
            _compile(s, table="surface", owner=f"{src}: surface {s.id!r}",
                     paths=set(keyable("surface", s.kind)) | set(s.geometry),
                     base=_surface_base, apply=_surface_apply)
            for s in scene.surfaces)
        # what at() gives every surface that nothing animates (the object itself),
        # so that a frame evaluates only the animated ones
        self._still = tuple(a.obj for a in self._surfaces)
        self._animated = tuple(k for k, a in enumerate(self._surfaces) if a.tracks or a.animators or a.obj.keys)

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
        surfaces = self._still
        if self._animated:
            surfaces = list(surfaces)
            for k in self._animated:
                surfaces[k] = self._surfaces[k].at(time)
            surfaces = tuple(surfaces)
        return replace(
            self.scene,
            camera=self._camera.at(time),
            lights=tuple(a.at(time) for a in self._lights),
            surfaces=surfaces,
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
