"""The one table of scene fields (docs/scene-format.md, formats 1 and 2).

``FIELDS[table][path]`` is the :class:`Field` of one field of one kind of
object: ``table`` is ``"scene"``, ``"camera"``, ``"light"``, ``"surface"`` or ``"import"``
(the TOML tables ``[scene]``, ``[camera]``, ``[[light]]``, ``[[surface]]``, ``[[import]]``),
``path`` the field's name inside it as the format writes it, as messages name
it and as keys set it (``"fov"``, ``"material.opacity"``,
``"environment.kind"``).

The path is also where the field lives on the model (:mod:`engine.scene`):
``"a.b"`` is attribute ``b`` of attribute ``a`` (``Surface.material.opacity``,
``Scene.environment.kind``), a plain name an attribute of the object
(``Camera.fov``), except a kind's geometry field (one with ``kinds``, in the
surface table), which lives in the ``Surface.geometry`` mapping.

Everything that needs to know the fields reads this table:
:mod:`engine.scene.schema` (which check each value gets, what can be keyed),
:mod:`engine.scene.loader` (the keys a TOML table may and must have) and
:mod:`engine.scene.timeline` (what can be animated, what steps).  Defaults are the
model's (the dataclasses' defaults); the table holds those the model cannot:
geometry defaults (``caps``).  The guard band's default is a rule,
:func:`engine.scene.default_guard_band`.

A surface kind's geometry fields are declared by its module
(:attr:`engine.kinds.surfaces.Kind.fields`) and gathered here from the
registry :data:`engine.kinds.KINDS`: the table stays the one table.

This module imports nothing of the project but :mod:`engine.scene.checks`
and the kinds' registry (:mod:`engine.kinds`).
"""

from __future__ import annotations

import functools
from types import MappingProxyType
from typing import Any, Mapping, NamedTuple

import engine.scene.checks as c
from engine.kinds import KINDS as _KIND_RECORDS
from engine.scene.checks import FieldCheck

#: How a keyed field gets from one key to the next (docs/scene-format.md
#: "Animation"); the later key's ease decides.
EASES = ("linear", "smooth", "step")
SHADINGS = ("unlit", "lambert", "phong")
LIGHT_KINDS = ("directional", "point")
ENVIRONMENT_KINDS = ("gradient", "image")
#: docs/scene-format.md "Colour management" and "Adaptive anti-aliasing" (format 2).
VIEWS = ("raw", "srgb")
COLORSPACES = ("srgb", "linear")
AA_MODES = ("full", "adaptive")
FALLOFFS = ("none", "inverse_square")
#: Surface kinds, in the order messages list them.
KINDS = tuple(_KIND_RECORDS)  # the registry's order (engine.kinds.KINDS)

#: ``interpolation`` of a field that blends between keys (when both values
#: are numbers, or tuples of one shape of them; else it steps).
LERP = "lerp"
#: ``interpolation`` of a field that always steps (counts, flags, names).
STEP = "step"
#: ``interpolation`` of a rotation quaternion: spherical linear, along the
#: shorter arc (:func:`engine.kinds.surfaces.slerp`).
SLERP = "slerp"


class Field(NamedTuple):
    """One field of the table.

    Attributes
    ----------
    check : callable or None
        ``check(where, name, value) -> normalised value`` (:mod:`engine.scene.checks`),
        raising SceneError; None for a sub-table (``material``,
        ``environment``, ``keys``), which :mod:`engine.scene.schema` checks as a whole.
    interpolation : {"lerp", "step", "slerp"} or None
        How keys of the field blend; None: the field cannot be keyed.
    required : bool or tuple of str
        Whether a TOML table must give it: always, or for these kinds
        (``"directional"`` lights need a ``direction``).
    kinds : tuple of str
        The kinds (of surface, of environment) that have the field; empty:
        every object of the table has it.
    default : object
        The value when a surface leaves the field out, for fields the model
        has no default for (geometry); else None (the dataclass's default
        applies, or the field is required).
    not_keyable : str
        For a field that cannot be keyed: what the message says after
        "cannot be keyed".
    """

    check: FieldCheck | None
    interpolation: str | None = None
    required: bool | tuple[str, ...] = False
    kinds: tuple[str, ...] = ()
    default: Any = None
    not_keyable: str = ""


def _fov(w, n, v):
    return c.number(w, n, v, gt=0, lt=180)


def _side(w, n, v):
    return c.integer(w, n, v, ge=1, le=c.MAX_SIDE)


def _samples(w, n, v):
    return c.integer(w, n, v, ge=1, le=c.MAX_SAMPLES)


def _exposure(w, n, v):
    # 2^exposure stays finite in float32 for any image colour within the scene's bounds
    return c.number(w, n, v, ge=-c.MAX_EXPOSURE, le=c.MAX_EXPOSURE)


def _light_colour(w, n, v):
    return c.colour(w, n, v, hdr=True)


def _absorption(w, n, v):
    return c.vec3(w, n, v, ge=0)


def _enum(choices):
    def check(w, n, v):
        return c.enum(w, n, v, choices)
    return check


def _nonempty(w, n, v):
    return c.string(w, n, v, nonempty=True)


def _quaternion(w, n, v):
    """Four finite numbers (x, y, z, w), not all zero: any length rotates alike."""
    v = c.plain(v)
    if not c.is_seq(v) or len(v) != 4 or not all(c.is_number(c.plain(x)) for x in v):
        raise w.error(f"{n} must be 4 numbers (x, y, z, w), got {c.show(v)}")
    q = tuple(c.number(w, n, x) for x in v)
    if sum(x * x for x in q) ** 0.5 < c.MIN_POSITIVE:
        raise w.error(f"{n} must have a length of at least {c.MIN_TEXT}, got {c.show(v)}")
    return q


def _image_index(w, n, v):
    return None if v is None else c.integer(w, n, v, ge=0)


def _animation_choice(w, n, v):
    """An animation of a glTF file: its name, or its index from 0."""
    v = c.plain(v)
    if isinstance(v, str):
        return v
    if not c.is_number(v) or isinstance(v, float):
        raise w.error(f"{n} must be an animation's name or its index, got {c.show(v)}")
    return c.integer(w, n, v, ge=0)


def _kind_fields() -> dict[str, Field]:
    """The surface kinds' geometry fields (engine.kinds), one entry per name
    with the kinds that have it.  A name two kinds share is one field: the
    same check, keys and default.  The entries are in an order that keeps
    every kind's own (so a kind's keys and messages come in its order)."""
    out: dict[str, Field] = {}
    before: dict[str, set[str]] = {}  # the names each name comes after, in some kind
    for kind in _KIND_RECORDS.values():
        for i, (name, spec) in enumerate(kind.fields.items()):
            before.setdefault(name, set()).update(list(kind.fields)[:i])
            check = getattr(c, spec.check)
            if spec.interpolation not in (LERP, STEP, None):
                raise ValueError(f"kind {kind.name!r}: field {name!r} has interpolation {spec.interpolation!r}")
            if name in out:
                f = out[name]
                if ((f.check, f.interpolation, f.default, f.not_keyable) != (check, spec.interpolation, spec.default,
                                                                               spec.not_keyable) or spec.bounds):
                    raise ValueError(f"kind {kind.name!r}: field {name!r} differs from that of {f.kinds[0]!r}")
                out[name] = f._replace(kinds=f.kinds + (kind.name,))
                continue
            if spec.bounds:
                check = functools.partial(check, **spec.bounds)
            out[name] = Field(check, spec.interpolation, required=spec.default is None, kinds=(kind.name,),
                              default=spec.default, not_keyable=spec.not_keyable)
    ordered: list[str] = []
    while len(ordered) < len(out):  # each time the first name whose predecessors are all placed
        name = next((n for n in out if n not in ordered and before[n] <= set(ordered)), None)
        if name is None:
            raise ValueError(f"the kinds list their shared fields in orders that contradict: {sorted(out)}")
        ordered.append(name)
    return {name: out[name] for name in ordered}


_SUB_TABLE = Field(None)

FIELDS: dict[str, dict[str, Field]] = {
    "scene": {
        "name": Field(c.string),
        "fps": Field(c.positive),
        "duration": Field(c.non_negative),
        "background": Field(c.colour),
        "ambient_ior": Field(c.positive),
        "ambient": Field(c.non_negative),
        "max_depth": Field(lambda w, n, v: c.integer(w, n, v, ge=1, le=c.MAX_DEPTH)),
        "guard_band": Field(c.unit_interval),
        "environment": _SUB_TABLE,
        "environment.kind": Field(_enum(ENVIRONMENT_KINDS), required=True),
        "environment.zenith": Field(c.colour, kinds=("gradient",)),
        "environment.horizon": Field(c.colour, kinds=("gradient",)),
        "environment.nadir": Field(c.colour, kinds=("gradient",)),
        "environment.rotate": Field(c.number, kinds=("image",)),
        "environment.path": Field(c.string, required=True, kinds=("image",)),
        "environment.colorspace": Field(_enum(COLORSPACES), kinds=("image",)),
        "shadows": Field(c.boolean),
        "shadow_resolution": Field(lambda w, n, v: c.integer(w, n, v, ge=c.MIN_SHADOW_RESOLUTION,
                                                             le=c.MAX_SHADOW_RESOLUTION)),
        # format 2: what an image file stores of the linear colours (engine.color)
        "view": Field(_enum(VIEWS)),
        "exposure": Field(_exposure),
    },
    "camera": {
        "eye": Field(c.point, LERP),
        "look_at": Field(c.point, LERP),
        "up": Field(c.direction, LERP),
        "fov": Field(_fov, LERP),
        "width": Field(_side),
        "height": Field(_side),
        # N x N samples per pixel: the store and the trace run at N width x N
        # height, so like the size it cannot be keyed (a change rebuilds the store)
        "samples": Field(_samples),
        # format 2: which pixels take the N x N mean (engine.render); like samples, not keyable
        "aa": Field(_enum(AA_MODES)),
        "aa_threshold": Field(c.non_negative),
        "keys": _SUB_TABLE,
    },
    "light": {
        "kind": Field(_enum(LIGHT_KINDS), required=True),
        "direction": Field(c.direction, LERP, required=("directional",)),
        "position": Field(c.point, LERP, required=("point",)),
        "color": Field(_light_colour, LERP),
        "intensity": Field(c.non_negative, LERP),
        "falloff": Field(_enum(FALLOFFS), STEP),
        "keys": _SUB_TABLE,
    },
    "surface": {
        "id": Field(_nonempty, required=True),
        "kind": Field(_enum(KINDS), required=True),
        # geometry: the kinds' own fields (engine.kinds)
        **_kind_fields(),
        # every kind
        "resolution": Field(c.int_pair, STEP),
        "visible": Field(c.boolean, STEP),
        "scale": Field(c.scale3, LERP),
        "rotate": Field(c.point, LERP),
        "translate": Field(c.point, LERP),
        "pivot": Field(c.point, LERP),
        "quaternion": Field(_quaternion, SLERP),
        "material": _SUB_TABLE,
        "material.color": Field(c.colour, LERP),
        "material.opacity": Field(c.unit_interval, LERP),
        "material.ior": Field(c.positive, LERP),
        "material.shading": Field(_enum(SHADINGS), STEP),
        "material.specular": Field(c.non_negative, LERP),
        "material.shininess": Field(c.positive, LERP),
        "material.checker": Field(None, not_keyable=(
            " as a whole; key its fields (material.checker.color, material.checker.checks)")),
        "material.checker.checks": Field(c.int_pair, STEP),
        "material.checker.color": Field(c.colour, LERP),
        "material.texture": Field(None, not_keyable=(
            " as a whole; key its repeat (material.texture.repeat)")),
        "material.texture.path": Field(_nonempty, required=True, not_keyable=(
            ": the image is read once, when the scene is loaded")),
        "material.texture.repeat": Field(c.positive_pair, LERP),
        "material.texture.colorspace": Field(_enum(COLORSPACES), not_keyable=(
            ": the image is decoded once, when the scene is loaded")),
        "material.texture.factor": Field(c.colour, not_keyable=(
            ": the image is decoded once, when the scene is loaded")),
        "material.texture.image": Field(_image_index, not_keyable=(
            ": the image is read once, when the scene is loaded")),
        "material.mirror": Field(c.unit_interval, LERP),
        "material.fresnel": Field(c.boolean, STEP),
        "material.absorption": Field(_absorption, LERP),
        "keys": _SUB_TABLE,
    },
    # [[import]]: a glTF file's surfaces, camera, lights and animation (engine.scene.gltf_scene)
    "import": {
        "path": Field(_nonempty, required=True),
        "id": Field(_nonempty),
        "camera": Field(c.boolean),
        "lights": Field(c.boolean),
        "animation": Field(_animation_choice),
        "scale": Field(c.scale3),
        "rotate": Field(c.point),
        "translate": Field(c.point),
        "pivot": Field(c.point),
    },
}

# ---------------------------------------------------------------- views of the table


@functools.lru_cache(maxsize=None)
def children(table: str, prefix: str = "", kind: str | None = None) -> Mapping[str, Field]:
    """The keys of one (sub-)table and their fields, in table order (read-only:
    computed once, every surface of a scene asks).

    Parameters
    ----------
    table : str
        ``"scene"``, ``"camera"``, ``"light"`` or ``"surface"``.
    prefix : str
        ``""`` for the table itself, ``"material."``, ``"environment."``, ...
        for a sub-table.
    kind : str or None
        Only the fields of this kind (and those of every kind); None: the
        fields of every kind.

    Returns
    -------
    mapping
        Key (without the prefix) -> Field.
    """
    out = {}
    for path, f in FIELDS[table].items():
        if not path.startswith(prefix) or "." in path[len(prefix):]:
            continue
        if kind is not None and f.kinds and kind not in f.kinds:
            continue
        out[path[len(prefix):]] = f
    return MappingProxyType(out)


@functools.lru_cache(maxsize=None)
def required_keys(table: str, prefix: str = "", kind: str | None = None) -> tuple[str, ...]:
    """The keys a (sub-)table must give, in table order: those every object
    needs and, for ``kind``, those of the kind (None: no kind's)."""
    return tuple(k for k, f in children(table, prefix, kind).items()
                 if (f.required is True and (not f.kinds or kind in f.kinds))
                 or (isinstance(f.required, tuple) and kind in f.required))


def attributes(table: str, prefix: str = "") -> dict[str, FieldCheck]:
    """Attribute -> check of the fields an object of the table (or of the
    sub-table at ``prefix``) holds as attributes, each checked on its own: not
    a surface's geometry (in ``Surface.geometry``), not the ``id`` and
    ``kind`` a surface or light is known by (checked first), not sub-tables."""
    out = {}
    for name, f in children(table, prefix).items():
        if f.check is None or (table == "surface" and not prefix and f.kinds):
            continue
        if not prefix and name in ("id", "kind"):
            continue
        out[name] = f.check
    return out


@functools.lru_cache(maxsize=None)
def keyable(table: str, kind: str | None = None) -> Mapping[str, FieldCheck]:
    """Path -> check of every field keys and animators may set, for ``kind``
    (read-only: computed once)."""
    return MappingProxyType({p: f.check for p, f in FIELDS[table].items()
                             if f.interpolation is not None and (kind is None or not f.kinds or kind in f.kinds)})


def not_keyable(table: str) -> dict[str, str]:
    """Path -> message ending of the fields that cannot be keyed (a new dict)."""
    return dict(_not_keyable(table))


@functools.lru_cache(maxsize=None)
def _not_keyable(table: str) -> Mapping[str, str]:
    return MappingProxyType({p: f.not_keyable for p, f in FIELDS[table].items() if f.interpolation is None})


#: Each kind's geometry fields, in the kind's order (all required unless KIND_DEFAULTS gives one).
KIND_FIELDS: dict[str, tuple[str, ...]] = {name: tuple(k.fields) for name, k in _KIND_RECORDS.items()}
#: Geometry fields that have a default.
KIND_DEFAULTS: dict[str, dict[str, Any]] = {
    kind: {p: FIELDS["surface"][p].default for p in fields if FIELDS["surface"][p].default is not None}
    for kind, fields in KIND_FIELDS.items()
    if any(FIELDS["surface"][p].default is not None for p in fields)}
#: Each geometry field's check, by name (one for every kind that has it).
GEOMETRY_CHECKS: dict[str, FieldCheck] = {
    p: f.check for p, f in FIELDS["surface"].items() if f.kinds}
#: Paths that always step, whatever their values are (counts, flags, names).
STEP_FIELDS = frozenset(p for t in FIELDS.values() for p, f in t.items() if f.interpolation == STEP)
