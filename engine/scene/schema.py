"""The scene schema: every check of docs/scene-format.md on the model objects.

:func:`check_scene` applies the checks to a :class:`engine.scene.Scene`
(from a TOML file or a Python scene module alike) and returns a normalised
copy.  Which check each field gets and which fields can be keyed is the table
:data:`engine.scene.fields.FIELDS`; the checks of single values are
:mod:`engine.scene.checks`; keyed values are checked at every state the timeline
gives them (:func:`engine.scene.timeline.states`, the timeline's own evaluation).
What is left here is what no single value shows: relations between fields
(``eye != look_at``; a surface kind's own, ``major > minor``, are its
record's, :attr:`engine.kinds.surfaces.Kind.relations`), unique ids, keys
that clash, and values between keys (a direction that passes through zero).
"""

from __future__ import annotations

import math
import os
from dataclasses import replace
from typing import Any, Iterable, Mapping

from engine.kinds import KINDS
from engine.scene.checks import (MIN_POSITIVE, MIN_TEXT, FieldCheck, SceneError, Where, direction, enum,
                            is_seq, no_unknown_keys, number, parallel, plain, required, show, strands,
                            suggestion, table)
from engine.scene.fields import (EASES, FIELDS, GEOMETRY_CHECKS, KIND_DEFAULTS, KIND_FIELDS, attributes,
                           children, keyable)
from engine.scene.fields import not_keyable as unkeyable
from engine.scene.model import (FORMAT_DEFAULTS, Camera, Checker, Environment, Key, Light, Material, Scene, Surface,
                                Texture, default_colorspace)
from engine.scene.timeline import frame_label, states

__all__ = ["check_animated", "check_animators", "check_camera", "check_colorspace", "check_environment",
           "check_gltf_image", "check_image_path", "check_keys", "check_light", "check_material", "check_scene",
           "check_surface", "flatten_values",
           "surface_label"]


#: The sub-tables whose fields keys may set with a TOML dotted key or an
#: inline table (``material.opacity``, ``material.checker = { color = ... }``).
_SUB_TABLES = frozenset(p for p, f in FIELDS["surface"].items() if f.check is None and p != "keys")
_SURFACE = attributes("surface")
_MATERIAL = attributes("surface", "material.")
_CHECKER = attributes("surface", "material.checker.")
_TEXTURE = attributes("surface", "material.texture.")
_CAMERA = attributes("camera")
_LIGHT = attributes("light")
_ENVIRONMENT = attributes("scene", "environment.")
#: A surface table's keys besides its kind's geometry fields.
_SURFACE_KEYS = tuple(p for p, f in FIELDS["surface"].items() if "." not in p and not f.kinds)


# ---------------------------------------------------------------- keys

def _flat_items(path: str, value: Any):
    if path in _SUB_TABLES and isinstance(value, Mapping):
        for k, x in value.items():
            yield from _flat_items(f"{path}.{k}", x)
    else:
        yield path, value


def flatten_values(where: Where, name: str, values: Any) -> dict[str, Any]:
    """Key values with ``{"material": {"opacity": x}}`` flattened to
    ``"material.opacity"`` (a TOML dotted key inside ``[[surface.keys]]``), and
    ``{"material": {"checker": {"color": c}}}`` to ``"material.checker.color"``
    (TOML reads ``material.checker = { color = c }`` the same way)."""
    table(where, name, values)
    flat: dict[str, Any] = {}
    for k, v in values.items():
        for fk, x in _flat_items(str(k), v):
            if fk in flat:
                raise where.error(f"{name} sets {fk} twice")
            flat[fk] = x
    return flat


def check_keys(where: Where, keys: Any, checks: Mapping[str, FieldCheck], *,
               not_keyable: Iterable[str] | Mapping[str, str] = ()) -> tuple[Key, ...]:
    """Each key's time, ease and values; no two keys set a field at one time.

    ``not_keyable``: fields that are known but cannot be keyed, or a mapping
    from such a field to the reason the message gives after "cannot be keyed".
    Returns the keys normalised and sorted by time (stable).
    """
    keys = plain(keys)
    if not is_seq(keys):
        raise where.error(f"keys must be a list of keys, got {show(keys)}")
    if not isinstance(not_keyable, Mapping):
        not_keyable = dict.fromkeys(not_keyable, "")
    out: list[tuple[Key, int]] = []
    seen: dict[tuple[float, str], int] = {}
    for i, key in enumerate(keys):
        name = f"keys[{i}]"
        if not isinstance(key, Key):
            raise where.error(f"{name} must be a Key, got {show(key)}")
        time = number(where, f"{name}.time", key.time, ge=0)
        ease = enum(where, f"{name}.ease", key.ease, EASES)
        values = {}
        for field, value in flatten_values(where, name, key.values).items():
            if field not in checks:
                if field == "material":
                    raise where.error(f"{name}.material cannot be keyed as a whole, got "
                                      f"{show(value)}; key its fields (material.opacity, ...)")
                if field in not_keyable:
                    raise where.error(f"{name}.{field} cannot be keyed{not_keyable[field]}")
                hint = suggestion(field, checks)
                hint = hint.replace('"', f'"{name}.', 1) if hint else ""
                raise where.error(f'unknown key "{name}.{field}"{hint}')
            values[field] = checks[field](where, f"{name}.{field}", value)
            if (time, field) in seen:
                raise where.error(f"keys[{seen[time, field]}] and {name} both set {field} "
                                  f"at time {show(key.time)}")
            seen[time, field] = i
        out.append((Key(time=time, values=values, ease=ease), i))
    out.sort(key=lambda ki: ki[0].time)
    return tuple(k for k, _ in out)


def check_animators(where: Where, animators: Any, checks: Mapping[str, Any]) -> dict:
    table(where, "animators", animators)
    for field, fn in animators.items():
        if field not in checks:
            raise where.error(f'animators: unknown field "{field}"{suggestion(field, checks)}')
        if not callable(fn):
            raise where.error(f"animators[{field}] must be a function of time, got {show(fn)}")
    return dict(animators)


def check_animated(where: Where, animators: Mapping[str, Any], checks: Mapping[str, Any], *,
                   fps: float, count: int) -> None:
    """Every animator's value at every frame time ``k / fps`` (``k < count``,
    as ``Scene.frame_time``), checked as its field's value is: an animator
    that raises or returns a bad value is reported before rendering starts,
    with the time and frame."""
    for k in range(count if animators else 0):
        t = k / fps
        label = frame_label(t, k)
        for f, fn in animators.items():
            try:
                value = fn(t)
            except Exception as exc:  # the user's code: any failure is a scene mistake
                raise where.error(f"{label}the animator of {f} raised {type(exc).__name__}: {exc}") from None
            checks[f](where, f"{label}{f} (from its animator)", value)


def _check_between(where: Where, label: str, field: str, value: Any, check: FieldCheck) -> None:
    """Check an interpolated value where it can break the format: a direction
    that passes through zero, a hair strand that collapses to one point.  Other
    values stay within the bounds of the two valid keys they lie between."""
    if check is strands:
        for i, strand in enumerate(value):
            if all(p == strand[0] for p in strand):
                raise where.error(f"{label}{field}[{i}] must have at least 2 different points, "
                                  f"got {show(strand)}")
    elif check is direction and math.hypot(*value) < MIN_POSITIVE:
        check(where, label + field, value)  # raises, with the field's own message


def _check_states(where: Where, base: Mapping[str, Any], keys, animators, checks, frames,
                  table_name: str):
    """Yield ``(label, values)`` of each state :func:`states` visits, its
    interpolated values checked."""
    for label, values, between in states(base, keys, fixed=animators, table=table_name, **frames):
        for name in between:
            _check_between(where, label, name, values[name], checks[name])
        yield label, values


# ---------------------------------------------------------------- objects

def check_material(where: Where, m: Any, base_dir: str | None = None, fmt: int = 1) -> Material:
    """The material checked and normalised; a texture's image is resolved
    from ``base_dir`` (default: the working folder), decoded and cached
    (:func:`check_image_path`), its colorspace resolved for format ``fmt``
    (:func:`check_colorspace`)."""
    if not isinstance(m, Material):
        raise where.error(f"material must be a Material, got {show(m)}")
    fields = {k: c(where, f"material.{k}", getattr(m, k)) for k, c in _MATERIAL.items()}
    checker = m.checker
    if checker is not None:
        if not isinstance(checker, Checker):
            raise where.error(f"material.checker must be a Checker, got {show(checker)}")
        checker = Checker(**{k: c(where, f"material.checker.{k}", getattr(checker, k))
                             for k, c in _CHECKER.items()})
    texture = m.texture
    if texture is not None:
        if not isinstance(texture, Texture):
            raise where.error(f"material.texture must be a Texture, got {show(texture)}")
        if checker is not None:
            raise where.error("material.texture and material.checker cannot both be given: "
                              "the texture is the colour")
        tex = {k: c(where, f"material.texture.{k}", getattr(texture, k)) for k, c in _TEXTURE.items()
               if k != "colorspace"}
        folder = base_dir if base_dir is not None else os.getcwd()
        if tex.get("image") is None:
            tex["path"] = check_image_path(where, "material.texture.path", tex["path"], folder)
        else:
            tex["path"] = check_gltf_image(where, tex["path"], tex["image"], folder)
        tex["colorspace"] = check_colorspace(where, "material.texture", texture.colorspace, tex["path"], fmt,
                                             float_image=False if tex.get("image") is not None else None)
        texture = Texture(**tex)
    return Material(**fields, checker=checker, texture=texture)


def surface_label(s: Any, index: int) -> str:
    sid = getattr(s, "id", None)
    return f'surface "{sid}"' if isinstance(sid, str) and sid else f"surface {index + 1}"


def _geometry(where: Where, kind: str, given: Any) -> dict[str, Any]:
    """The kind's geometry fields checked, its defaults filled in."""
    table(where, "geometry", given)
    fields = KIND_FIELDS[kind]
    geometry = dict(KIND_DEFAULTS.get(kind, {})) | dict(given)
    for k in geometry:
        if k not in fields and k in GEOMETRY_CHECKS:  # a field of another kind
            raise where.error(f'unknown key "{k}" for kind "{kind}"'
                              f' (its fields: {", ".join(fields)})')
    no_unknown_keys(where, geometry, fields, suggest=(*fields, *_SURFACE_KEYS))
    required(where, geometry, fields)
    return {f: GEOMETRY_CHECKS[f](where, f, geometry[f]) for f in fields}


def _surface_keys(where: Where, s: Surface, kind: str, material: Material, checks) -> tuple[Key, ...]:
    """The surface's keys checked: what can be keyed depends on its kind and
    on whether its material has a checker (nothing to interpolate from)."""
    keyed = dict(checks)
    reasons = unkeyable("surface")
    for part, fields in (("checker", _CHECKER), ("texture", _TEXTURE)):
        if getattr(material, part) is None:
            for f in fields:
                keyed.pop(f"material.{part}.{f}", None)
                reasons[f"material.{part}.{f}"] = f": the surface has no material.{part} to animate"
    return check_keys(where, s.keys, keyed, not_keyable=reasons)


def check_surface(where: Where, s: Any, index: int, *, fps: float = 24.0,
                  count: int = 1, base_dir: str | None = None, fmt: int = 1) -> Surface:
    """The surface checked and normalised; its keyed states are checked at
    time 0, at its key times and at the frame times ``k / fps`` (``k < count``)
    in between (see :func:`engine.scene.timeline.states`).  A mesh's ``path`` is
    taken from ``base_dir`` (default: the working folder) and made absolute."""
    where = where.at(surface_label(s, index))
    if not isinstance(s, Surface):
        raise where.error(f"must be a Surface, got {show(s)}")
    sid = FIELDS["surface"]["id"].check(where, "id", s.id)
    kind = FIELDS["surface"]["kind"].check(where, "kind", s.kind)
    record = KINDS[kind]
    geometry = _geometry(where, kind, s.geometry)
    common = {f: c(where, f, getattr(s, f)) for f, c in _SURFACE.items()}
    material = check_material(where, s.material, base_dir, fmt)

    checks = keyable("surface", kind)
    keys = _surface_keys(where, s, kind, material, checks)
    if record.check_keys is not None:
        record.check_keys(where, geometry, [flatten_values(where, f"keys[{i}]", key.values)
                                            for i, key in enumerate(s.keys)])
    animators = check_animators(where, s.animators, checks)
    check_animated(where, animators, checks, fps=fps, count=count)
    frames = dict(fps=fps, count=count)
    for label, g in _check_states(where, geometry, keys, animators, checks, frames, "surface"):
        if record.relations is not None:
            record.relations(where, label, g)
    if record.load is not None:
        opacities = [material.opacity] + [k.values["material.opacity"] for k in keys
                                          if "material.opacity" in k.values]
        record.load(where, geometry, base_dir, min(opacities) < 1.0)
    return Surface(id=sid, kind=kind, geometry=geometry, material=material, keys=keys,
                   animators=animators, **common)


def check_camera(where: Where, c: Any, *, fps: float = 24.0, count: int = 1) -> Camera:
    """The camera checked and normalised, its keyed states as in :func:`check_surface`."""
    where = where.at("camera")
    if not isinstance(c, Camera):
        raise where.error(f"must be a Camera, got {show(c)}")
    fields = {f: chk(where, f, getattr(c, f)) for f, chk in _CAMERA.items()}
    checks = keyable("camera")
    keys = check_keys(where, c.keys, checks, not_keyable=unkeyable("camera"))
    animators = check_animators(where, c.animators, checks)
    check_animated(where, animators, checks, fps=fps, count=count)
    base = {f: fields[f] for f in checks}
    frames = dict(fps=fps, count=count)
    for label, f in _check_states(where, base, keys, animators, checks, frames, "camera"):
        if f["eye"] == f["look_at"]:
            raise where.error(f"{label}eye and look_at must differ, got {show(f['eye'])} for both")
        view = tuple(b - a for a, b in zip(f["eye"], f["look_at"]))
        if math.hypot(*view) < MIN_POSITIVE:
            raise where.error(f"{label}look_at must be at least {MIN_TEXT} from eye, got "
                              f"look_at - eye = {show(view)}")
        if parallel(view, f["up"]):
            raise where.error(f"{label}up must not be parallel to the view direction "
                              f"look_at - eye = {show(view)}, got {show(f['up'])}")
    return Camera(**fields, keys=keys, animators=animators)


def check_light(where: Where, light: Any, index: int, *, fps: float = 24.0,
                count: int = 1) -> Light:
    """The light checked and normalised, its keyed states as in :func:`check_surface`."""
    where = where.at(f"light {index + 1}")
    if not isinstance(light, Light):
        raise where.error(f"must be a Light, got {show(light)}")
    kind = FIELDS["light"]["kind"].check(where, "kind", light.kind)
    fields = {f: chk(where, f, getattr(light, f)) for f, chk in _LIGHT.items()}
    checks = keyable("light")
    keys = check_keys(where, light.keys, checks, not_keyable=unkeyable("light"))
    animators = check_animators(where, light.animators, checks)
    check_animated(where, animators, checks, fps=fps, count=count)
    for _ in _check_states(where, fields, keys, animators, checks, dict(fps=fps, count=count),
                           "light"):
        pass  # a light has no relations between its fields: only the values between keys
    return Light(kind=kind, **fields, keys=keys, animators=animators)


def _base_dir(source: str) -> str:
    """The folder of the scene file (the working folder for ``<python>`` etc.)."""
    if source.startswith("<"):
        return os.getcwd()
    return os.path.dirname(os.path.abspath(source))


def check_image_path(where: Where, name: str, path: str, base_dir: str) -> str:
    """The absolute path of an image file that exists and decodes: decoded
    once here and cached for the frames (:func:`engine.trace.environment.load_image`)."""
    if not path:
        raise where.error(f'{name} must name an image file, got ""')
    full = os.path.normpath(os.path.join(base_dir, path))
    if not os.path.isfile(full):
        raise where.error(f"{name} must name an existing file, got {show(path)} (looked for {full})")
    from engine.trace.environment import load_image
    try:
        load_image(full)
    except Exception:  # any decoder failure: the file is not an image we can read
        raise where.error(f"{name} must name an image file (PNG, JPEG, ...), got "
                          f"{show(path)}, which cannot be decoded as one") from None
    return full


def check_gltf_image(where: Where, path: str, image: int, base_dir: str) -> str:
    """The absolute path of a glTF file whose image ``image`` decodes (decoded
    once here and cached in the file's asset, :mod:`engine.scene.gltf`)."""
    from engine.scene.gltf import GltfError, is_gltf, read_gltf

    full = os.path.normpath(os.path.join(base_dir, path))
    if not is_gltf(full):
        raise where.error(f"material.texture.image is an image of a glTF file (.gltf, .glb), "
                          f"but material.texture.path is {show(path)}")
    if not os.path.isfile(full):
        raise where.error(f"material.texture.path must name an existing file, got {show(path)} "
                          f"(looked for {full})")
    try:
        read_gltf(full).image(image)
    except GltfError as exc:
        raise where.error(f"material.texture.image {image} of {show(path)}: {exc.cause}") from None
    return full


def check_colorspace(where: Where, table_name: str, colorspace: Any, path: str, fmt: int, *,
                     float_image: bool | None = None) -> str:
    """The ``colorspace`` of the image at ``path`` (checked, decodable): as
    given, or the format's default for it (:func:`engine.scene.default_colorspace`);
    ``"srgb"`` on a float image (``.exr``) is an error (it is linear).
    ``float_image``: whether the image holds floats, when ``path`` is not the
    image itself (a glTF file's images are integers); None: read from ``path``."""
    from engine.trace.environment import is_float_image

    if float_image is None:
        float_image = is_float_image(path)
    if colorspace is None:
        return default_colorspace(fmt, float_image)
    colorspace = FIELDS["surface"]["material.texture.colorspace"].check(
        where, f"{table_name}.colorspace", colorspace)
    if colorspace == "srgb" and float_image:
        raise where.error(f'{table_name}.colorspace must be "linear" for a float image '
                          f'({os.path.basename(path)} holds linear values), got "srgb"')
    return colorspace


def check_environment(where: Where, env: Any, base_dir: str, fmt: int = 1) -> Environment | None:
    if env is None:
        return None
    if not isinstance(env, Environment):
        raise where.error(f"environment must be an Environment, got {show(env)}")
    fields = {f: c(where, f"environment.{f}", getattr(env, f)) for f, c in _ENVIRONMENT.items()
              if f != "colorspace"}
    if fields["kind"] == "image":
        fields["path"] = check_image_path(where, "environment.path", fields["path"], base_dir)
        fields["colorspace"] = check_colorspace(where, "environment", env.colorspace, fields["path"], fmt)
    elif env.colorspace is not None:
        fields["colorspace"] = FIELDS["scene"]["environment.colorspace"].check(
            where, "environment.colorspace", env.colorspace)
    return Environment(**fields)


def check_scene(scene: Any, base_dir: str | None = None) -> Scene:
    """Every check of docs/scene-format.md on a model scene; a normalised copy.

    ``base_dir`` is the folder relative image paths start from (default: the
    folder of ``scene.source``).
    """
    if not isinstance(scene, Scene):
        raise SceneError(f"<python>: must be a Scene, got {show(scene)}")
    source = scene.source if isinstance(scene.source, str) else str(scene.source)
    top = Where(source)
    fmt = plain(scene.format)
    if fmt not in FORMAT_DEFAULTS or isinstance(fmt, bool):
        raise top.error(f"format must be {' or '.join(map(str, FORMAT_DEFAULTS))}, got {show(fmt)}")
    where = top.at("scene")
    settings = {}
    base_dir = base_dir if base_dir is not None else _base_dir(source)
    for f, field in children("scene").items():  # in the table's order, as messages come
        if f == "environment":
            settings[f] = check_environment(where, scene.environment, base_dir, fmt)
        else:
            settings[f] = field.check(where, f, getattr(scene, f))
    # keyed states are checked at every frame time (frame k at k / fps), as rendered
    count = replace(scene, fps=settings["fps"], duration=settings["duration"]).frame_count
    frames = dict(fps=settings["fps"], count=count)
    camera = check_camera(top, scene.camera, **frames)
    lights = plain(scene.lights)
    if not is_seq(lights):
        raise top.error(f"lights must be a list of lights, got {show(lights)}")
    lights = tuple(check_light(top, light, i, **frames) for i, light in enumerate(lights))
    surfaces = plain(scene.surfaces)
    if not is_seq(surfaces):
        raise top.error(f"surfaces must be a list of surfaces, got {show(surfaces)}")
    if not surfaces:
        raise top.error("a scene needs at least one surface ([[surface]]), got none")
    folder = base_dir if base_dir is not None else _base_dir(source)
    surfaces = tuple(check_surface(top, s, i, **frames, base_dir=folder, fmt=fmt)
                     for i, s in enumerate(surfaces))
    ids: set[str] = set()
    for s in surfaces:
        if s.id in ids:
            raise top.error(f'duplicate surface id "{s.id}"')
        ids.add(s.id)
    return replace(scene, camera=camera, lights=lights, surfaces=surfaces, source=source,
                   **settings)
