"""The scene model: plain, immutable dataclasses (SCENE_FORMAT.md, version 1).

A :class:`Scene` holds the base values of every field plus animation
``keys``; :func:`engine.scene.Scene.at` is not here on purpose: evaluating a
scene at a time is the timeline's job (``anim.timeline``).  Python scene
modules build these objects directly; TOML files go through
:func:`engine.loader.load_scene`, which validates and then builds the same
objects.

Vectors are tuples of floats so that states compare with ``==`` (the driver
diffs consecutive frames that way).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from dataclasses import dataclass, field, replace
from numbers import Real
from typing import Any, Callable, Mapping

Vec3 = tuple[float, float, float]

#: Surface kinds and their geometry fields (all required), SCENE_FORMAT.md.
KIND_FIELDS: dict[str, tuple[str, ...]] = {
    "sphere": ("center", "radius"),
    "rectangle": ("corner", "edge_u", "edge_v"),
    "box": ("center", "size"),
    "disk": ("center", "normal", "radius"),
    "cylinder": ("base", "axis", "radius", "caps"),
    "torus": ("center", "axis", "major", "minor"),
    "bezier": ("control",),
    "hair": ("strands", "radius"),
}
#: Geometry fields that have a default.
KIND_DEFAULTS: dict[str, dict[str, Any]] = {"cylinder": {"caps": True}}

SHADINGS = ("unlit", "lambert", "phong")
EASES = ("linear", "smooth", "step")
#: Fields that step whatever their values are (counts, flags, names).
STEP_FIELDS = frozenset({
    "visible", "resolution", "caps",
    "material.shading", "material.checker", "material.checker.checks",
})


def _is_real(x) -> bool:
    return isinstance(x, Real) and not isinstance(x, bool)


def interpolable(a, b) -> bool:
    """Whether a key's value blends with the next (SCENE_FORMAT.md "Animation"):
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
    """

    path: str
    times: tuple[float, ...]
    values: tuple[Any, ...]
    eases: tuple[str, ...]
    lerp: tuple[bool, ...]

    @classmethod
    def build(cls, path: str, base, keys: list[tuple[float, Any, str]]) -> "Track":
        """Make the track from the base value (or ``MISSING``) and (time, value, ease) keys."""
        by_time: dict[float, tuple[Any, str]] = {}
        if base is not MISSING:
            by_time[0.0] = (base, "linear")
        for time, value, ease in sorted(keys, key=lambda k: k[0]):  # stable: later duplicates win
            by_time[time] = (value, ease)
        times = tuple(sorted(by_time))
        values = tuple(by_time[t][0] for t in times)
        eases = tuple(by_time[t][1] for t in times)
        stepping = path in STEP_FIELDS
        lerp = (False,) + tuple(
            not stepping and eases[i] != "step" and interpolable(values[i - 1], values[i])
            for i in range(1, len(times)))
        return cls(path, times, values, eases, lerp)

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
        return lerp(values[i - 1], values[i], s)

    def between(self, time: float) -> bool:
        """Whether ``time`` lies strictly inside a segment the field blends over
        (its value there is no key's own)."""
        i = bisect_right(self.times, time)
        return 0 < i < len(self.times) and time != self.times[i - 1] and self.lerp[i]

    def segments(self) -> list[tuple[float, float]]:
        """``(t0, t1)`` of each pair of keys the field blends between."""
        return [(self.times[i - 1], self.times[i]) for i in range(1, len(self.times)) if self.lerp[i]]
DEFAULT_RESOLUTION = (32, 16)


@dataclass(frozen=True)
class Checker:
    """Checker pattern: cell (floor(u*cu) + floor(v*cv)) odd takes ``color``."""

    checks: tuple[int, int] = (8, 8)
    color: Vec3 = (0.1, 0.1, 0.1)


@dataclass(frozen=True)
class Material:
    color: Vec3 = (1.0, 1.0, 1.0)
    opacity: float = 1.0  # the paper's t: 1 opaque, 0 fully transparent
    ior: float = 1.5
    shading: str = "phong"
    specular: float = 0.5
    shininess: float = 32.0
    checker: Checker | None = None


@dataclass(frozen=True)
class Key:
    """Fields set at ``time`` (seconds); ``ease`` says how they are reached.

    ``values`` maps a field path to its value: geometry and transform fields
    (``"center"``, ``"rotate"``, ...), ``"visible"``, ``"resolution"`` and
    ``"material.<field>"`` for surfaces; camera and light fields for those.
    """

    time: float
    values: Mapping[str, Any]
    ease: str = "linear"


#: A Python scene module may animate a field with a function of time.
Animator = Callable[[float], Any]


@dataclass(frozen=True)
class Surface:
    id: str
    kind: str
    geometry: Mapping[str, Any]
    resolution: tuple[int, int] = DEFAULT_RESOLUTION
    visible: bool = True
    scale: Vec3 = (1.0, 1.0, 1.0)
    rotate: Vec3 = (0.0, 0.0, 0.0)  # degrees about x, then y, then z, around pivot
    translate: Vec3 = (0.0, 0.0, 0.0)
    pivot: Vec3 = (0.0, 0.0, 0.0)
    material: Material = field(default_factory=Material)
    keys: tuple[Key, ...] = ()
    animators: Mapping[str, Animator] = field(default_factory=dict)

    def geometry_state(self):
        """Everything that decides this surface's points (not its material).

        Compared with ``==`` by the driver each frame; the geometry values
        are compared as they are (nested tuples compare natively, fast also
        for thousands of hair strands), and hash once validated (tuples).
        """
        return (self.kind, tuple(sorted(self.geometry.items())), self.resolution, self.visible,
                self.scale, self.rotate, self.translate, self.pivot)


@dataclass(frozen=True)
class Camera:
    eye: Vec3 = (0.0, 0.0, 0.0)
    look_at: Vec3 = (0.0, 0.0, -1.0)
    up: Vec3 = (0.0, 1.0, 0.0)
    fov: float = 40.0
    width: int = 640
    height: int = 480
    keys: tuple[Key, ...] = ()
    animators: Mapping[str, Animator] = field(default_factory=dict)


@dataclass(frozen=True)
class Light:
    kind: str = "directional"  # "directional" | "point"
    direction: Vec3 = (-1.0, -1.0, -1.0)  # the way the light travels
    position: Vec3 = (0.0, 5.0, 0.0)
    color: Vec3 = (1.0, 1.0, 1.0)
    intensity: float = 1.0
    keys: tuple[Key, ...] = ()
    animators: Mapping[str, Animator] = field(default_factory=dict)


@dataclass(frozen=True)
class Environment:
    """What rays that find nothing see.  ``kind`` is "gradient" or "image"."""

    kind: str
    zenith: Vec3 = (0.3, 0.5, 0.9)
    horizon: Vec3 = (0.9, 0.9, 1.0)
    nadir: Vec3 = (0.2, 0.2, 0.2)
    path: str = ""  # image: absolute, or relative to the scene file (resolved by the loader)
    rotate: float = 0.0  # degrees about +y


@dataclass(frozen=True)
class Scene:
    camera: Camera = field(default_factory=Camera)
    surfaces: tuple[Surface, ...] = ()
    lights: tuple[Light, ...] = ()
    name: str = ""
    fps: float = 24.0
    duration: float = 0.0
    background: Vec3 = (0.0, 0.0, 0.0)
    ambient_ior: float = 1.0
    ambient: float = 0.1
    max_depth: int = 8
    guard_band: float = 0.0
    environment: Environment | None = None
    shadows: bool = False
    source: str = "<python>"  # file the scene came from, for messages

    @property
    def frame_count(self) -> int:
        return max(1, round(self.duration * self.fps))

    def frame_time(self, k: int) -> float:
        return k / self.fps

    def surface(self, sid: str) -> Surface:
        for s in self.surfaces:
            if s.id == sid:
                return s
        raise KeyError(sid)

    def with_size(self, width: int, height: int) -> "Scene":
        return replace(self, camera=replace(self.camera, width=int(width), height=int(height)))


#: The guard band a scene file gets when it does not set one and any surface
#: is (or becomes) transparent: measured on tools.accuracy --guard-bands, it
#: recovers half to four fifths of what 0.5 would for 1.2-1.4x the time and
#: 2x the store (docs/guard-band.md).  Opaque scenes get 0: there a band
#: changes no pixel and only costs.
AUTO_GUARD_BAND = 0.25


def default_guard_band(scene: "Scene") -> float:
    """:data:`AUTO_GUARD_BAND` if any surface is transparent at any key, else 0."""
    for s in scene.surfaces:
        if s.material.opacity < 1.0:
            return AUTO_GUARD_BAND
        for k in s.keys:
            op = k.values.get("material.opacity")
            if op is not None and op < 1.0:
                return AUTO_GUARD_BAND
        if "material.opacity" in s.animators:
            return AUTO_GUARD_BAND
    return 0.0
