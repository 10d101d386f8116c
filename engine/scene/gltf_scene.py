"""glTF 2.0 files as scenes, or as parts of a TOML scene (docs/scene-format.md "glTF 2.0 files").

:func:`import_gltf` maps one file (read by :mod:`engine.scene.gltf`) onto the
scene model: every triangle primitive of the chosen scene's nodes, in node
traversal order, becomes a ``kind = "mesh"`` :class:`~engine.scene.Surface`
whose triangles are the primitive's (geometry ``path`` = the file,
``primitive`` = (mesh, primitive): read once, cached) and whose
``scale``, ``quaternion`` and ``translate`` are its node's world transform;
its material, the first camera node and the KHR_lights_punctual lights map
as the format says.  An animated node's surfaces (and an animated camera or
light) get animators: functions of time that evaluate the file's channels
(and every animated parent's) exactly at any time, so the timeline re-places
them each frame and nothing is read again.  :func:`load_gltf_scene` makes a
scene of a file (``render model.glb``); :func:`apply_imports` adds the
``[[import]]`` tables of a TOML scene.

Features with no counterpart are ignored with one :class:`GltfWarning` each
per load, naming the file and the feature.
"""

from __future__ import annotations

import math
import os
import warnings
from collections import Counter
from dataclasses import replace
from typing import Any, Mapping, NamedTuple

import numpy as np

from engine.scene.checks import SceneError, Where, show
from engine.scene.gltf import (IDENTITY, Asset, Channel, GltfError, GltfWarning, compose, is_gltf, quat_mul,
                               quat_rotate, read_gltf)
from engine.scene.model import Camera, Light, Material, Scene, Surface, Texture

__all__ = ["Imported", "Placement", "apply_imports", "gltf_material", "import_gltf", "load_gltf_scene"]

#: glTF's photometric units to the format's E: 683 lm/W (lux and candela).
LUMENS_PER_WATT = 683.0
#: Roughness is clamped to this below (shininess = 2 / r^4 - 2), and shininess to MAX_SHININESS.
MIN_ROUGHNESS = 0.05
MAX_SHININESS = 1024.0
#: Metallic surfaces at or below this roughness are mirrors (mirror = metallic).
MIRROR_ROUGHNESS = 0.1
#: A scale factor of a node is at least this (a glTF scale key of 0 hides a node: here a speck).
MIN_SCALE = 1e-9
#: An attenuationColor channel of 0 counts as this (its absorption stays finite).
MIN_ATTENUATION = 1e-9
#: The aspect of a camera that gives none, and the width of a glTF scene's image.
DEFAULT_ASPECT = 4.0 / 3.0
DEFAULT_WIDTH = 640
#: Material extensions that map (the rest are ignored with a warning).
_MAPPED = ("KHR_materials_transmission", "KHR_materials_ior", "KHR_materials_volume", "KHR_materials_unlit")


class Placement(NamedTuple):
    """The rigid transform of an ``[[import]]``: applied to all of it, after
    the file's own (the surface transform's: scale, rotate around pivot,
    translate).  The scale is uniform: a non-uniform one would shear the
    file's rotated nodes."""

    scale: float = 1.0
    rotate: tuple[float, float, float] = (0.0, 0.0, 0.0)
    translate: tuple[float, float, float] = (0.0, 0.0, 0.0)
    pivot: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def identity(self) -> bool:
        return self == Placement()

    def _rotation(self) -> np.ndarray:
        from engine.kinds.surfaces import rotation_matrix

        return rotation_matrix(self.rotate)

    def point(self, p) -> tuple[float, float, float]:
        if self.identity:
            return tuple(p)
        r, pv = self._rotation(), np.asarray(self.pivot)
        return tuple(float(x) for x in pv + r @ (self.scale * np.asarray(p) - pv) + np.asarray(self.translate))

    def direction(self, d) -> tuple[float, float, float]:
        if self.identity:
            return tuple(d)
        return tuple(float(x) for x in self._rotation() @ np.asarray(d))

    def surface_fields(self, trs) -> dict[str, Any]:
        """A node's world transform (T, Q, S), S positive, placed: the surface's
        ``scale``, ``quaternion``, ``translate`` and ``rotate`` (pivot 0)."""
        t, q, s = trs
        if self.identity:
            return {"scale": s, "quaternion": q, "translate": t}
        r, pv = self._rotation(), np.asarray(self.pivot)
        k = self.scale
        moved = pv - r @ pv + r @ (k * np.asarray(t)) + np.asarray(self.translate)
        return {"scale": tuple(k * x for x in s), "quaternion": q,
                "translate": tuple(float(x) for x in moved), "rotate": self.rotate}


class Imported(NamedTuple):
    """What a glTF file adds to a scene (:func:`import_gltf`).

    Attributes
    ----------
    surfaces : tuple of Surface
    camera : Camera or None
        The file's first camera node (None if it has none, or not asked for).
    lights : tuple of Light
    duration : float or None
        The last key time of the chosen animation (None without one).
    name : str
        The glTF scene's name, else the file's stem.
    """

    surfaces: tuple[Surface, ...]
    camera: Camera | None
    lights: tuple[Light, ...]
    duration: float | None
    name: str


class _Notes:
    """The features of one load that have no counterpart: one warning each."""

    def __init__(self, name: str):
        self.name = name
        self.seen: dict[str, None] = {}

    def add(self, feature: str) -> None:
        self.seen.setdefault(feature, None)

    def warn(self) -> None:
        for feature in self.seen:
            warnings.warn(GltfWarning(f"{self.name}: {feature}"), stacklevel=3)


# ---------------------------------------------------------------- materials

def _factor(asset: Asset, value, n: int, default, what: str) -> tuple[float, ...]:
    if value is None:
        return tuple(default)
    if (not isinstance(value, (list, tuple)) or len(value) != n
            or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in value)):
        raise asset.error(f"{what} must be {n} finite numbers, got {value!r}")
    return tuple(float(x) for x in value)


def _number(asset: Asset, table: Mapping, key: str, default: float, what: str) -> float:
    value = table.get(key, default) if isinstance(table, Mapping) else default
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise asset.error(f"{what}.{key} must be a finite number, got {value!r}")
    return float(value)


def gltf_material(asset: Asset, index: int | None, notes: _Notes | None = None) -> Material:
    """The format's material of glTF material ``index`` (None: glTF's default
    material), docs/scene-format.md "glTF 2.0 files", Materials."""
    import pygltflib

    notes = notes if notes is not None else _Notes(asset.name)
    if index is None:
        mat = pygltflib.Material()
    else:
        if not isinstance(index, int) or not 0 <= index < len(asset.doc.materials):
            raise asset.error(f"material {index!r} does not exist ({len(asset.doc.materials)} materials)")
        mat = asset.doc.materials[index]
    what = f"material {index}"
    pbr = mat.pbrMetallicRoughness or pygltflib.PbrMetallicRoughness()
    base = _factor(asset, pbr.baseColorFactor, 4, (1.0, 1.0, 1.0, 1.0), f"{what}: baseColorFactor")
    color, alpha = base[:3], base[3]
    factors = {"metallicFactor": pbr.metallicFactor, "roughnessFactor": pbr.roughnessFactor}
    factors = {k: x for k, x in factors.items() if x is not None}
    metallic = _number(asset, factors, "metallicFactor", 1.0, f"{what}: pbrMetallicRoughness")
    roughness = _number(asset, factors, "roughnessFactor", 1.0, f"{what}: pbrMetallicRoughness")
    ext = mat.extensions or {}
    fields: dict[str, Any] = {"color": color}
    texture = None
    if pbr.baseColorTexture is not None:
        texture = _texture(asset, pbr.baseColorTexture, color, notes)
    tau = _number(asset, ext.get("KHR_materials_transmission", {}), "transmissionFactor", 0.0,
                  f"{what}: KHR_materials_transmission")
    opacity, ior, fresnel = 1.0, 1.5, False
    if "KHR_materials_ior" in ext:
        ior = _number(asset, ext["KHR_materials_ior"], "ior", 1.5, f"{what}: KHR_materials_ior")
    if tau > 0.0:
        opacity, fresnel = 1.0 - tau, True
    volume = ext.get("KHR_materials_volume")
    if isinstance(volume, Mapping) and _number(asset, volume, "thicknessFactor", 0.0,
                                               f"{what}: KHR_materials_volume") > 0.0:
        if "attenuationDistance" in volume:
            d = _number(asset, volume, "attenuationDistance", 1.0, f"{what}: KHR_materials_volume")
            a = _factor(asset, volume.get("attenuationColor"), 3, (1.0, 1.0, 1.0),
                        f"{what}: KHR_materials_volume.attenuationColor")
            if d > 0.0:
                fields["absorption"] = tuple(-math.log(max(min(c, 1.0), MIN_ATTENUATION)) / d for c in a)
    mode = mat.alphaMode or "OPAQUE"
    if mode == "BLEND":
        opacity, ior = alpha * (1.0 - tau), 1.0  # light through = (1 - alpha) + alpha tau
    elif mode == "MASK":
        notes.add("alphaMode MASK: not supported, treated as opaque")
    elif mode != "OPAQUE":
        raise asset.error(f"{what}: alphaMode must be OPAQUE, MASK or BLEND, got {mode!r}")
    r = min(max(roughness, MIN_ROUGHNESS), 1.0)
    if "KHR_materials_unlit" in ext:
        fields["shading"] = "unlit"
    elif r >= 1.0:
        fields["shading"] = "lambert"
    else:
        fields.update(shading="phong", shininess=min(2.0 / r ** 4 - 2.0, MAX_SHININESS), specular=0.5 * (1.0 - r))
    if metallic > 0.0:
        if roughness <= MIRROR_ROUGHNESS:
            fields["mirror"] = min(metallic, 1.0)
        elif r < 1.0:  # fully rough (glTF's default material): diffuse, nothing to blur
            notes.add("roughness blur: not supported, metallic surfaces rougher than 0.1 reflect nothing")
    _note_unmapped(mat, pbr, ext, notes)
    return Material(opacity=opacity, ior=ior, fresnel=fresnel, texture=texture, **fields)


def _note_unmapped(mat, pbr, ext: Mapping, notes: _Notes) -> None:
    emissive = mat.emissiveFactor or [0.0, 0.0, 0.0]
    if mat.emissiveTexture is not None or any(emissive):
        notes.add("emission: not supported, ignored")
    if mat.normalTexture is not None:
        notes.add("normal textures: not supported, ignored")
    if mat.occlusionTexture is not None:
        notes.add("occlusion textures: not supported, ignored")
    if pbr.metallicRoughnessTexture is not None:
        notes.add("metallic-roughness textures: not supported, the factors are used")
    if isinstance(ext.get("KHR_materials_transmission"), Mapping) and \
            "transmissionTexture" in ext["KHR_materials_transmission"]:
        notes.add("transmission textures: not supported, the factor is used")
    for name in ext:
        if name not in _MAPPED:
            feature = name.removeprefix("KHR_materials_") if name.startswith("KHR_materials_") else name
            notes.add(f"{feature} (material extension {name}): not supported, ignored")


def _texture(asset: Asset, info, factor, notes: _Notes) -> Texture:
    doc = asset.doc
    k = info.index
    if not isinstance(k, int) or not 0 <= k < len(doc.textures):
        raise asset.error(f"texture {k!r} does not exist ({len(doc.textures)} textures)")
    tex = doc.textures[k]
    if tex.source is None:
        raise asset.error(f"texture {k} has no source image")
    asset.image(tex.source)  # decoded now: a bad image is a bad file, before any rendering
    if info.texCoord not in (None, 0):
        notes.add(f"textures on TEXCOORD_{info.texCoord}: not supported, TEXCOORD_0 is used")
    if info.extensions and "KHR_texture_transform" in info.extensions:
        notes.add("KHR_texture_transform: not supported, ignored")
    if tex.sampler is not None and 0 <= tex.sampler < len(doc.samplers):
        s = doc.samplers[tex.sampler]
        if (s.wrapS or 10497) != 10497 or (s.wrapT or 10497) != 10497:
            notes.add("texture wrap modes other than REPEAT: not supported, textures repeat")
    return Texture(path=asset.path, image=int(tex.source), colorspace="srgb", factor=tuple(factor))


# ---------------------------------------------------------------- transforms and animation

def _positive(trs, node: int, notes: _Notes | None):
    """(T, Q, S) with S positive: two negative scale factors are a half turn
    about the third axis (folded into Q); one or three mirror, which no
    surface transform does (noted, and the mirror dropped)."""
    t, q, s = trs
    neg = [k for k in range(3) if s[k] < 0.0]
    if len(neg) >= 2:
        axis = [k for k in range(3) if k not in neg[:2]][0]
        half = [0.0, 0.0, 0.0, 0.0]
        half[axis] = 1.0
        q = quat_mul(q, tuple(half))
    if len(neg) % 2 and notes is not None:
        notes.add(f"node {node}: a mirroring transform (negative scale) is not supported, its meshes are not mirrored")
    s = tuple(max(abs(x), MIN_SCALE) for x in s)
    return t, q, s


class _Poses:
    """World transforms of a file's nodes at any time: the static ones once,
    the animated ones (a channel on the node or on a parent) per time, the
    last time's kept (every surface of a frame asks at the same time)."""

    def __init__(self, asset: Asset, parents: dict[int, int | None], channels: dict[int, list[Channel]],
                 notes: _Notes):
        self.parents = parents
        self.channels = channels
        self.notes = notes
        self.local = {n: asset.local(n) for n in parents}
        for n, (_, sheared) in self.local.items():
            if sheared:
                notes.add(f"node {n}: a matrix with shear is not supported, placed with its nearest rotation and scale")
        self.animated = {n for n in parents if self._animated(n)}
        self._static: dict[int, tuple] = {}
        self._time: float | None = None
        self._at: dict[int, tuple] = {}

    def _animated(self, n: int | None) -> bool:
        while n is not None:
            if n in self.channels:
                return True
            n = self.parents[n]
        return False

    def _local_at(self, n: int, t: float | None):
        t_, q, s = self.local[n][0]
        if t is not None:
            for ch in self.channels.get(n, ()):
                value = ch.at(t)
                if ch.path == "translation":
                    t_ = value
                elif ch.path == "rotation":
                    q = value
                else:
                    s = value
        return t_, q, s

    def world(self, n: int, t: float = 0.0) -> tuple:
        """Node ``n``'s world (T, Q, S) at time ``t`` (seconds)."""
        if n not in self.animated:
            if n not in self._static:
                parent = self.parents[n]
                up = IDENTITY if parent is None else self.world(parent, t)
                self._static[n] = self._compose(up, self._local_at(n, None), n)
            return self._static[n]
        if t != self._time:
            self._time, self._at = t, {}
        if n not in self._at:
            parent = self.parents[n]
            up = IDENTITY if parent is None else self.world(parent, t)
            self._at[n] = self._compose(up, self._local_at(n, t), n)
        return self._at[n]

    def _compose(self, up, local, n):
        out, sheared = compose(up, local)
        if sheared:
            self.notes.add(f"node {n}: a non-uniform scale above a rotated node (shear) is not supported, "
                           "placed with the nearest rotation and scale")
        return out


def _choose_animation(asset: Asset, animation) -> int | None:
    anims = asset.doc.animations
    if animation is None:
        return 0 if anims else None
    if isinstance(animation, str):
        names = [a.name for a in anims]
        if animation not in names:
            listed = ", ".join(f'"{n}"' if n else f"{k} (no name)" for k, n in enumerate(names)) or "none"
            raise asset.error(f'has no animation named "{animation}" (its animations: {listed})')
        return names.index(animation)
    if not 0 <= animation < len(anims):
        raise asset.error(f"has no animation {animation} (it has {len(anims)}, from 0)")
    return animation


def _lights_table(asset: Asset) -> list:
    ext = asset.doc.extensions or {}
    lights = ext.get("KHR_lights_punctual", {}).get("lights", []) if isinstance(ext.get("KHR_lights_punctual"),
                                                                             Mapping) else []
    return lights if isinstance(lights, list) else []


# ---------------------------------------------------------------- the import

def import_gltf(path: str | os.PathLike, *, prefix: str | None = None, camera: bool = True,
                lights: bool = True, animation: str | int | None = None,
                placement: Placement = Placement(), size: tuple[int, int] | None = None) -> Imported:
    """A glTF file's surfaces, camera, lights and animation, as model objects.

    Parameters
    ----------
    path : str or path-like
        The ``.gltf`` or ``.glb`` file.
    prefix : str, optional
        Surface ids are ``<prefix>/<node name or index>/<primitive index>``;
        default the file's stem.
    camera, lights : bool
        Take the file's first camera node, its KHR_lights_punctual lights.
    animation : str, int or None
        Which animation (name or index); None: the first, if any.
    placement : Placement
        The import's rigid transform, applied after the file's.
    size : (int, int), optional
        The image size the camera's aspect comes from; None: the camera's
        ``aspectRatio`` (else 4:3) at width 640.

    Returns
    -------
    Imported
        Not yet validated: :func:`engine.scene.schema.check_scene` does that.

    Raises
    ------
    GltfError
    """
    asset = read_gltf(path)
    notes = _Notes(asset.name)
    prefix = prefix if prefix is not None else os.path.splitext(asset.name)[0]
    order = asset.traverse()
    parents = dict(order)
    chosen = _choose_animation(asset, animation)
    channels: dict[int, list[Channel]] = {}
    duration = None
    if chosen is not None:
        found, ignored = asset.channels(chosen)
        for feature in ignored:
            notes.add(f"{feature} (animation channels): not supported, ignored")
        for ch in found:
            if ch.node in parents:
                channels.setdefault(ch.node, []).append(ch)
        duration = max((ch.times[-1] for ch in found), default=None)
    poses = _Poses(asset, parents, channels, notes)
    # every key time, to find what (shear) appears only while animated
    for n in poses.animated:
        for t in sorted({t for chs in channels.values() for ch in chs for t in ch.times}):
            poses.world(n, t)
    nodes = asset.doc.nodes
    names = Counter(nodes[n].name for n, _ in order if nodes[n].mesh is not None)
    surfaces, materials = [], {}
    for n, _ in order:
        node = nodes[n]
        if node.mesh is None:
            continue
        if node.skin is not None:
            notes.add("skins: not supported, meshes are placed by their node, unskinned")
        label = node.name if node.name and names[node.name] == 1 else str(n)
        surfaces += _node_surfaces(asset, n, f"{prefix}/{label}", poses, placement, materials, notes)
    aspect = size[0] / size[1] if size is not None else None
    cam = _camera(asset, order, poses, placement, aspect) if camera else None
    lit = _lights(asset, order, poses, placement, notes) if lights else ()
    scenes = asset.doc.scenes
    k = asset.doc.scene if isinstance(asset.doc.scene, int) else 0
    name = (scenes[k].name if scenes and 0 <= k < len(scenes) else None) or os.path.splitext(asset.name)[0]
    notes.warn()
    return Imported(tuple(surfaces), cam, tuple(lit), duration, name)


def _node_surfaces(asset: Asset, n: int, label: str, poses: _Poses, placement: Placement,
                   materials: dict, notes: _Notes) -> list[Surface]:
    node = asset.doc.nodes[n]
    m = node.mesh
    if not isinstance(m, int) or not 0 <= m < len(asset.doc.meshes):
        raise asset.error(f"node {n}: mesh {m!r} does not exist ({len(asset.doc.meshes)} meshes)")
    base = placement.surface_fields(_positive(poses.world(n), n, notes))
    animators = {}
    if n in poses.animated:
        memo: dict[str, Any] = {}

        def fields_at(t: float, n=n, memo=memo):
            if memo.get("t") != t:
                memo["t"], memo["f"] = t, placement.surface_fields(_positive(poses.world(n, t), n, None))
            return memo["f"]

        animators = {f: (lambda t, f=f: fields_at(t)[f]) for f in ("scale", "quaternion", "translate")}
    out = []
    for p, prim in enumerate(asset.doc.meshes[m].primitives or []):
        asset.primitive(m, p)  # decoded now: a bad primitive is a bad file, before any rendering
        attrs = prim.attributes
        if getattr(attrs, "COLOR_0", None) is not None:
            notes.add("vertex colours (COLOR_0): not supported, ignored")
        if prim.targets:
            notes.add("morph targets: not supported, the base geometry is used")
        key = prim.material
        if key not in materials:
            materials[key] = gltf_material(asset, key, notes)
        out.append(Surface(id=f"{label}/{p}", kind="mesh",
                           geometry={"path": asset.path, "primitive": (m, p), "smooth": True},
                           material=materials[key], animators=dict(animators), **base))
    return out


def _frame(trs, placement: Placement):
    """(eye, forward, up) of a node: its world position, -z and +y, placed."""
    t, q, _ = trs
    return (placement.point(t), placement.direction(quat_rotate(q, (0.0, 0.0, -1.0))),
            placement.direction(quat_rotate(q, (0.0, 1.0, 0.0))))


def _camera(asset: Asset, order, poses: _Poses, placement: Placement, aspect: float | None) -> Camera | None:
    nodes = asset.doc.nodes
    found = next((n for n, _ in order if nodes[n].camera is not None), None)
    if found is None:
        return None
    k = nodes[found].camera
    cams = asset.doc.cameras
    if not isinstance(k, int) or not 0 <= k < len(cams):
        raise asset.error(f"node {found}: camera {k!r} does not exist ({len(cams)} cameras)")
    cam = cams[k]
    if cam.type == "orthographic" or (cam.perspective is None and cam.orthographic is not None):
        raise asset.error(f"camera {k} is orthographic: only perspective cameras are supported")
    persp = cam.perspective
    yfov = getattr(persp, "yfov", None)
    if not isinstance(yfov, (int, float)) or isinstance(yfov, bool) or not 0.0 < yfov < math.pi:
        raise asset.error(f"camera {k}: perspective.yfov must be in (0, pi) radians, got {yfov!r}")
    width, height = DEFAULT_WIDTH, None
    if aspect is None:
        ratio = getattr(persp, "aspectRatio", None)
        aspect = float(ratio) if isinstance(ratio, (int, float)) and ratio > 0 else DEFAULT_ASPECT
        height = max(1, round(width / aspect))
    fov = math.degrees(2.0 * math.atan(aspect * math.tan(yfov / 2.0)))

    def view(t: float = 0.0):
        eye, forward, up = _frame(poses.world(found, t), placement)
        return {"eye": eye, "look_at": tuple(e + f for e, f in zip(eye, forward)), "up": up}

    fields = view()
    animators = {}
    if found in poses.animated:
        animators = {f: (lambda t, f=f: view(t)[f]) for f in ("eye", "look_at", "up")}
    size = {} if height is None else {"width": width, "height": height}
    return Camera(fov=fov, animators=animators, **fields, **size)


def _lights(asset: Asset, order, poses: _Poses, placement: Placement, notes: _Notes) -> list[Light]:
    table = _lights_table(asset)
    out = []
    for n, _ in order:
        ext = asset.doc.nodes[n].extensions or {}
        ref = ext.get("KHR_lights_punctual")
        if not isinstance(ref, Mapping) or "light" not in ref:
            continue
        k = ref["light"]
        if not isinstance(k, int) or not 0 <= k < len(table) or not isinstance(table[k], Mapping):
            raise asset.error(f"node {n}: KHR_lights_punctual light {k!r} does not exist ({len(table)} lights)")
        spec = table[k]
        what = f"light {k}"
        kind = spec.get("type")
        if kind not in ("directional", "point", "spot"):
            raise asset.error(f"{what}: type must be directional, point or spot, got {kind!r}")
        if kind == "spot":
            notes.add("spot lights: not supported, lit as point lights")
        if "range" in spec:
            notes.add("light range: not supported, lights reach everywhere")
        color = _factor(asset, spec.get("color"), 3, (1.0, 1.0, 1.0), f"{what}: color")
        energy = _number(asset, spec, "intensity", 1.0, what) / LUMENS_PER_WATT
        directional = kind == "directional"

        def state(t: float = 0.0, n=n, directional=directional):
            eye, forward, _ = _frame(poses.world(n, t), placement)
            return {"direction": forward} if directional else {"position": eye}

        animators = {}
        if n in poses.animated:
            animators = {f: (lambda t, f=f, state=state: state(t)[f]) for f in state()}
        extra = {} if directional else {"falloff": "inverse_square"}
        out.append(Light(kind="directional" if directional else "point", color=color, intensity=energy,
                         animators=animators, **state(), **extra))
    return out


# ---------------------------------------------------------------- scenes

def load_gltf_scene(path: str | os.PathLike) -> Scene:
    """The scene of a glTF file (``render model.glb``): its default scene (else
    scene 0), camera, lights and first animation, validated.  What glTF does
    not say takes the format's defaults (``ambient``, ``background``, fps 24),
    those of format 2 where the formats differ (``view = "srgb"``,
    ``aa = "adaptive"``: docs/scene-format.md "Format 2").

    Raises
    ------
    SceneError
        One line naming the file and the cause.
    """
    from engine.scene.schema import check_scene

    full = os.path.abspath(os.fspath(path))
    try:
        imported = import_gltf(full)
    except GltfError as exc:
        raise SceneError(str(exc)) from None
    if not imported.surfaces:
        raise SceneError(f"{os.path.basename(full)}: its scene has no meshes: nothing to render")
    scene = Scene(camera=imported.camera or Camera(), surfaces=imported.surfaces, lights=imported.lights,
                  name=imported.name, duration=imported.duration or 0.0, source=full, format=2)
    return check_scene(scene, os.path.dirname(full))


def apply_imports(top: Where, tables: list, base_dir: str | os.PathLike | None, *, camera: Camera,
                  camera_given: bool, lights: tuple, surfaces: tuple, settings: dict) -> tuple:
    """A TOML scene's ``[[import]]`` tables applied: ``(camera, lights,
    surfaces, settings)`` with the files' parts added (after the TOML's own
    surfaces and lights, in the order of the tables).

    The first import that takes a camera and whose file has one gives
    ``eye``, ``look_at``, ``up`` and ``fov`` (with its animation; the TOML's
    camera keys go); the TOML's ``[camera]`` keeps the size and samples.
    Without ``[scene] duration`` the scene lasts until the last key of the
    imports' animations.
    """
    from engine.scene.checks import no_unknown_keys, required
    from engine.scene.fields import FIELDS, children, required_keys

    folder = os.path.abspath(base_dir) if base_dir is not None else os.getcwd()
    durations = []
    took_camera = False
    for i, t in enumerate(tables):
        where = top.at(f"import {i + 1}")
        no_unknown_keys(where, t, children("import"))
        required(where, t, required_keys("import"))
        v = {k: FIELDS["import"][k].check(where, k, x) for k, x in t.items()}
        full = os.path.normpath(os.path.join(folder, v["path"]))
        if not is_gltf(full):
            raise where.error(f"path must name a glTF file (.gltf or .glb), got {show(t['path'])}")
        if not os.path.isfile(full):
            raise where.error(f"path must name an existing glTF file, got {show(t['path'])} (looked for {full})")
        scale = v.get("scale", (1.0, 1.0, 1.0))
        if not scale[0] == scale[1] == scale[2]:
            raise where.error(f"scale must be one number (an import's scale is uniform: a non-uniform one would "
                              f"shear its rotated nodes), got {show(t['scale'])}")
        placement = Placement(scale[0], v.get("rotate", (0.0, 0.0, 0.0)), v.get("translate", (0.0, 0.0, 0.0)),
                              v.get("pivot", (0.0, 0.0, 0.0)))
        take = v.get("camera", not camera_given) and not took_camera
        size = (camera.width, camera.height) if camera_given else None
        try:
            got = import_gltf(full, prefix=v.get("id"), camera=take, lights=v.get("lights", True),
                              animation=v.get("animation"), placement=placement, size=size)
        except GltfError as exc:
            raise where.error(str(exc)) from None
        if got.camera is not None:
            took_camera = True
            view = {f: getattr(got.camera, f) for f in ("eye", "look_at", "up", "fov")}
            camera = replace(camera, keys=(), animators=got.camera.animators, **view) if camera_given else got.camera
        lights = tuple(lights) + got.lights
        surfaces = tuple(surfaces) + got.surfaces
        if got.duration is not None:
            durations.append(got.duration)
    if durations and "duration" not in settings:
        settings = {**settings, "duration": max(durations)}
    return camera, lights, surfaces, settings
