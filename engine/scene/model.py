"""The scene model: plain, immutable dataclasses (docs/scene-format.md, formats 1 and 2).

A :class:`Scene` holds the base values of every field plus animation
``keys``; evaluating a scene at a time is the timeline's job
(:mod:`engine.scene.timeline`, re-exported by ``anim.timeline``).  Python scene
modules build these objects directly; TOML files go through
:func:`engine.scene.loader.load_scene`, which builds the same objects and validates
them.  Which check each field gets, which fields can be keyed and which step
is the table :mod:`engine.scene.fields`; the defaults are the dataclasses' below.

Vectors are tuples of floats so that states compare with ``==`` (the driver
diffs consecutive frames that way).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from numbers import Real
from typing import Any, Callable, Mapping

from engine.scene.fields import EASES, KIND_DEFAULTS, KIND_FIELDS, SHADINGS, STEP_FIELDS
from engine.scene.formats import FORMAT_DEFAULTS, default_colorspace, known_format

Vec3 = tuple[float, float, float]

# The table of the fields (engine.scene.fields) owns these; the model re-exports them.
__all__ = ["AUTO_GUARD_BAND", "DEFAULT_RESOLUTION", "FORMAT_DEFAULTS", "default_colorspace", "EASES", "KIND_DEFAULTS", "KIND_FIELDS",
           "SHADINGS", "STEP_FIELDS", "Animator", "Camera", "Checker", "Environment", "Key",
           "Light", "Material", "Scene", "Surface", "Texture", "Vec3", "default_guard_band"]

DEFAULT_RESOLUTION = (32, 16)


@dataclass(frozen=True)
class Checker:
    """Checker pattern: cell (floor(u*cu) + floor(v*cv)) odd takes ``color``."""

    checks: tuple[int, int] = (8, 8)
    color: Vec3 = (0.1, 0.1, 0.1)


@dataclass(frozen=True)
class Texture:
    """An image as the material colour (docs/scene-format.md ``texture``).

    C at (u, v) is the image sampled bilinearly at
    (fract(u * repeat[0]) W - 0.5, fract(v * repeat[1]) H - 0.5), wrapping;
    :mod:`engine.trace.texture`.
    """

    path: str  # absolute, or relative to the scene file (resolved by validation)
    repeat: tuple[float, float] = (1.0, 1.0)
    #: "srgb" | "linear" (docs/scene-format.md "Colour management"); None: the
    #: format's default for the image, resolved by validation
    #: (:func:`engine.scene.schema.check_scene`); glTF base colours are "srgb"
    colorspace: str | None = None
    #: multiplies the texel colour (glTF's baseColorFactor); (1, 1, 1) changes nothing
    factor: Vec3 = (1.0, 1.0, 1.0)
    #: an image inside a glTF file ``path`` (its index in the file's images);
    #: None: ``path`` is an image file
    image: int | None = None


@dataclass(frozen=True)
class Material:
    color: Vec3 = (1.0, 1.0, 1.0)
    opacity: float = 1.0  # the paper's t: 1 opaque, 0 fully transparent
    ior: float = 1.5
    shading: str = "phong"
    specular: float = 0.5
    shininess: float = 32.0
    checker: Checker | None = None
    #: instead of ``color`` and ``checker``: the colour is the image's
    texture: Texture | None = None
    #: docs/scene-format.md "Reflection, Fresnel and absorption": the share m of
    #: the mirror-reflected ray's find in the point's colour
    mirror: float = 0.0
    #: transparent surfaces: I_far = F R + (1 - F) T, F the Fresnel reflectance
    fresnel: bool = False
    #: per channel, per scene unit: rays inside the surface take exp(-a d)
    absorption: Vec3 = (0.0, 0.0, 0.0)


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
    #: a rotation (x, y, z, w), any non-zero length, applied after the scale and
    #: before ``rotate``, around pivot; its keys interpolate spherically
    quaternion: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)

    def geometry_state(self):
        """Everything that decides this surface's points (not its material).

        Compared with ``==`` by the driver each frame; the geometry values
        are compared as they are (nested tuples compare natively, fast also
        for thousands of hair strands), and hash once validated (tuples).
        """
        return (self.kind, tuple(sorted(self.geometry.items())), self.resolution, self.visible,
                self.scale, self.rotate, self.translate, self.pivot, self.quaternion)


@dataclass(frozen=True)
class Camera:
    eye: Vec3 = (0.0, 0.0, 0.0)
    look_at: Vec3 = (0.0, 0.0, -1.0)
    up: Vec3 = (0.0, 1.0, 0.0)
    fov: float = 40.0
    width: int = 640
    height: int = 480
    #: N x N samples per pixel (docs/scene-format.md "Anti-aliasing"): the trace
    #: runs at N width x N height (:func:`engine.camera.sample_view_of`), and the
    #: store too with aa = "full"; not keyable, like the size
    samples: int = 1
    #: "full" | "adaptive" (docs/scene-format.md "Adaptive anti-aliasing");
    #: None: the scene's format's default, resolved by :class:`Scene`
    aa: str | None = None
    #: adaptive: neighbouring base samples differing by more than this in a
    #: channel of the displayed value e refine a pixel
    aa_threshold: float = 2.0 / 255.0
    keys: tuple[Key, ...] = ()
    animators: Mapping[str, Animator] = field(default_factory=dict)


@dataclass(frozen=True)
class Light:
    kind: str = "directional"  # "directional" | "point"
    direction: Vec3 = (-1.0, -1.0, -1.0)  # the way the light travels
    position: Vec3 = (0.0, 5.0, 0.0)
    color: Vec3 = (1.0, 1.0, 1.0)
    intensity: float = 1.0
    #: point lights: "none" (E as given) | "inverse_square" (E / r^2); glTF's
    #: point lights are "inverse_square"
    falloff: str = "none"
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
    #: image: "srgb" | "linear"; None: the format's default for the image (as a texture's)
    colorspace: str | None = None


#: ``[scene] shadow_resolution`` when a scene does not set it: pixels per
#: side of each light's store face.  Measured on the shadow accuracy scenes at
#: 640x480: 512 keeps 99.3-99.9 % of pixels within 8/255 of the exact shadow
#: rays (1024: 99.3-99.97 %) and costs a quarter of 1024's light-store build
#: (docs/accuracy.md, docs/performance.md).
DEFAULT_SHADOW_RESOLUTION = 512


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
    #: None: not set, resolved at construction by :func:`default_guard_band`
    #: (so every Scene holds a number, from a TOML file or a Python module).
    guard_band: float | None = None
    environment: Environment | None = None
    shadows: bool = False
    #: Pixels per side of each light's store face (docs/scene-format.md "Shadows").
    shadow_resolution: int = DEFAULT_SHADOW_RESOLUTION
    #: The format version the scene follows (docs/scene-format.md "Format 2"):
    #: it decides the defaults of ``view``, ``[camera] aa`` and images' ``colorspace``.
    format: int = 1
    #: "raw" | "srgb": the view transform from linear colour to the stored
    #: value e (:func:`engine.color.display`); None: the format's default.
    view: str | None = None
    #: EV: the linear image is scaled by 2^exposure before the view transform
    exposure: float = 0.0
    source: str = "<python>"  # file the scene came from, for messages

    def __post_init__(self):
        # frozen: the one place these defaults are resolved
        if self.guard_band is None:
            object.__setattr__(self, "guard_band", default_guard_band(self))
        if self.view is None:
            object.__setattr__(self, "view", FORMAT_DEFAULTS[known_format(self.format)]["view"])
        if isinstance(self.camera, Camera) and self.camera.aa is None:
            object.__setattr__(self, "camera", replace(
                self.camera, aa=FORMAT_DEFAULTS[known_format(self.format)]["aa"]))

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

    def with_samples(self, samples: int) -> "Scene":
        """The scene with ``[camera] samples`` replaced (``--samples``)."""
        return replace(self, camera=replace(self.camera, samples=int(samples)))




#: The guard band a scene gets when it does not set one and any surface
#: is (or becomes) transparent: measured on tools.accuracy --guard-bands, it
#: recovers half to four fifths of what 0.5 would for 1.2-1.4x the time and
#: 2x the store (docs/guard-band.md).  Opaque scenes get 0: there a band
#: changes no pixel and only costs.
AUTO_GUARD_BAND = 0.25


def default_guard_band(scene: "Scene") -> float:
    """:data:`AUTO_GUARD_BAND` if any surface is transparent at any key (or
    has an opacity animator), else 0.

    Runs on scenes not yet validated (``Scene.__post_init__``): values that
    are not numbers count as opaque (validation then reports them), and key
    values may still be nested (``{"material": {"opacity": 0.5}}``).
    """
    surfaces = scene.surfaces if isinstance(scene.surfaces, (list, tuple)) else ()
    for s in surfaces:
        if _transparent(getattr(getattr(s, "material", None), "opacity", None)):
            return AUTO_GUARD_BAND
        keys = getattr(s, "keys", ())
        for k in keys if isinstance(keys, (list, tuple)) else ():
            values = getattr(k, "values", None)
            if not isinstance(values, Mapping):
                continue
            material = values.get("material")
            nested = material.get("opacity") if isinstance(material, Mapping) else None
            if _transparent(values.get("material.opacity")) or _transparent(nested):
                return AUTO_GUARD_BAND
        animators = getattr(s, "animators", {})
        if isinstance(animators, Mapping) and "material.opacity" in animators:
            return AUTO_GUARD_BAND
    return 0.0


def _transparent(opacity: Any) -> bool:
    if hasattr(opacity, "tolist") and not isinstance(opacity, (str, bytes)):
        try:
            opacity = opacity.tolist()  # a numpy scalar
        except TypeError:  # a class, not an instance
            return False
    return isinstance(opacity, Real) and not isinstance(opacity, bool) and opacity < 1.0
