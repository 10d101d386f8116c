"""Checks of scene values, shared by TOML files and Python scene modules.

Every check takes a :class:`Where` (the file and the table, for messages), the
name of the field (its dotted path inside the table: ``"material.ior"``,
``"keys[1].time"``) and the value; it returns the value normalised (floats,
tuples) or raises :class:`SceneError` with a message such as::

    glass.toml: surface "ball": material.ior must be > 0, got -1.5

:func:`check_scene` applies every check to a :class:`engine.scene.Scene` and
returns a normalised copy.  ``engine.loader`` turns a TOML document into the
same model objects (checking only what the model cannot hold: unknown keys,
missing keys, tables) and then calls :func:`check_scene`, so that files and
Python scenes cannot drift apart.
"""

from __future__ import annotations

import datetime
import difflib
import heapq
import json
import math
import numbers
import os
from dataclasses import dataclass, replace
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from engine.scene import (EASES, KIND_DEFAULTS, KIND_FIELDS, SHADINGS, Camera, Checker, Environment,
                          Key, Light, Material, Scene, Surface, Track)

LIGHT_KINDS = ("directional", "point")
ENVIRONMENT_KINDS = ("gradient", "image")
#: Sine of the angle under which two directions count as parallel.
PARALLEL_SINE = 1e-6
#: Largest magnitude of any number of a scene, and smallest value of a
#: positive quantity (a length, a scale) and of a direction's length: within
#: these, products, squares and normalisations stay finite and non-zero in
#: float64 and the image in float32 (1e-200 as a scale overflowed the
#: normals, 1e308 as a coordinate the view transform, 1e308 as an intensity
#: the image).
MAX_MAGNITUDE = 1e9
MIN_POSITIVE = 1e-9
_MAX_TEXT, _MIN_TEXT = "1e9", "1e-9"
#: Largest integer of a pair (resolution, checks): kernels index with int32.
MAX_COUNT = 2**31 - 1
#: Largest image side (as ``--size`` on the command line) and refraction depth.
MAX_SIDE = 16384
MAX_DEPTH = 1000
_MAX_SHOWN = 80  # characters of a value shown in a message


class SceneError(ValueError):
    """A scene file or scene object breaks SCENE_FORMAT.md.

    The message names the file, the table, the key and the value.
    """


# ---------------------------------------------------------------- messages

def show(value: Any) -> str:
    """A value as a message shows it: TOML-like, cut when long."""
    text = _show(_plain(value))
    if len(text) > _MAX_SHOWN:
        text = text[:_MAX_SHOWN - 3] + "..."
    return text


def _show(v: Any) -> str:
    if v is None:
        return "nothing"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    if isinstance(v, (datetime.date, datetime.time)):  # TOML dates and times, as written
        return v.isoformat()
    if isinstance(v, Mapping):
        return "{" + ", ".join(f"{k} = {_show(x)}" for k, x in v.items()) + "}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_show(x) for x in v) + "]"
    return repr(v)


@dataclass(frozen=True)
class Where:
    """Where a value lives: the file (``source``, shown by its basename) and the
    table (``'camera'``, ``'surface "ball"'``, ``'light 2'``; ``''`` at the top)."""

    source: str
    table: str = ""

    def at(self, table: str) -> "Where":
        return Where(self.source, table)

    def error(self, message: str) -> SceneError:
        head = os.path.basename(str(self.source)) or str(self.source)
        if self.table:
            head += ": " + self.table
        return SceneError(one_line(f"{head}: {message}"))


def one_line(text: str) -> str:
    """``text`` with every unprintable character (newlines, tabs, controls,
    line separators) escaped as ``\\n``, ``\\x1b``, ``\\u2028``: a message
    stays one line whatever the keys and ids it quotes hold."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)


def _plain(v: Any) -> Any:
    """numpy scalars and arrays -> Python numbers and lists."""
    if hasattr(v, "tolist") and not isinstance(v, (list, tuple, str, bytes)):
        try:
            return v.tolist()
        except TypeError:  # a class, not an instance
            return v
    return v


def _is_number(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def _is_seq(v: Any) -> bool:
    return isinstance(v, (list, tuple))


def _bounds_text(gt=None, ge=None, lt=None, le=None) -> str:
    lo = hi = None
    if gt is not None:
        lo = f"({_show(gt)}"
    elif ge is not None:
        lo = f"[{_show(ge)}"
    if lt is not None:
        hi = f"{_show(lt)})"
    elif le is not None:
        hi = f"{_show(le)}]"
    if lo and hi:
        return f"in {lo}, {hi}"
    if gt is not None:
        return f"> {_show(gt)}"
    if ge is not None:
        return f">= {_show(ge)}"
    if lt is not None:
        return f"< {_show(lt)}"
    return f"<= {_show(le)}"


def _in_bounds(x: float, gt=None, ge=None, lt=None, le=None) -> bool:
    return ((gt is None or x > gt) and (ge is None or x >= ge)
            and (lt is None or x < lt) and (le is None or x <= le))


def suggestion(name: str, choices: Iterable[str], cutoff: float = 0.6) -> str:
    """``' (did you mean "x"?)'`` when a choice is close to ``name``, else ``''``."""
    close = difflib.get_close_matches(str(name), list(choices), n=1, cutoff=cutoff)
    return f' (did you mean "{close[0]}"?)' if close else ""


# ---------------------------------------------------------------- checkers

def number(where: Where, name: str, value: Any, *, gt=None, ge=None, lt=None, le=None) -> float:
    """A finite real number (not a bool) within the given bounds, as float."""
    value = _plain(value)
    if not _is_number(value):
        raise where.error(f"{name} must be a number, got {show(value)}")
    x = _float(value)
    if not math.isfinite(x) and not isinstance(value, numbers.Integral):
        raise where.error(f"{name} must be finite, got {show(value)}")
    if not _in_bounds(x, gt, ge, lt, le):
        raise where.error(f"{name} must be {_bounds_text(gt, ge, lt, le)}, got {show(value)}")
    _magnitude(where, name, x, value, positive=gt is not None and gt == 0)
    return x


def _float(value) -> float:
    try:
        return float(value)
    except OverflowError:  # an integer beyond float64 (10**400)
        return math.inf if value > 0 else -math.inf


def _magnitude(where: Where, name: str, x: float, value: Any, *, positive: bool,
               each: str = "") -> None:
    if abs(x) > MAX_MAGNITUDE:
        raise where.error(f"{name} must {each or 'be'} at most {_MAX_TEXT} in magnitude, "
                          f"got {show(value)}")
    if positive and x < MIN_POSITIVE:
        raise where.error(f"{name} must {each or 'be'} at least {_MIN_TEXT}, got {show(value)}")


def integer(where: Where, name: str, value: Any, *, ge=None, le=None) -> int:
    """An integer (not a bool, not a float) >= ``ge`` and <= ``le``."""
    value = _plain(value)
    if not isinstance(value, numbers.Integral) or isinstance(value, bool):
        raise where.error(f"{name} must be an integer, got {show(value)}")
    if ge is not None and value < ge:
        raise where.error(f"{name} must be >= {ge}, got {show(value)}")
    if le is not None and value > le:
        raise where.error(f"{name} must be <= {le}, got {show(value)}")
    return int(value)


def boolean(where: Where, name: str, value: Any) -> bool:
    value = _plain(value)
    if not isinstance(value, bool):
        raise where.error(f"{name} must be true or false, got {show(value)}")
    return value


def string(where: Where, name: str, value: Any, *, nonempty: bool = False) -> str:
    value = _plain(value)
    if not isinstance(value, str):
        raise where.error(f"{name} must be a string, got {show(value)}")
    if nonempty and not value:
        raise where.error(f"{name} must not be empty, got {show(value)}")
    return value


def enum(where: Where, name: str, value: Any, choices: Sequence[str]) -> str:
    """One of ``choices`` (strings)."""
    value = _plain(value)
    if isinstance(value, str) and value in choices:
        return value
    quoted = [f'"{c}"' for c in choices]
    allowed = " or ".join(quoted) if len(quoted) == 2 else "one of " + ", ".join(quoted)
    # the choices are listed, so suggest only near-certain typos ("lamber")
    hint = suggestion(value, choices, cutoff=0.75) if isinstance(value, str) else ""
    raise where.error(f"{name} must be {allowed}, got {show(value)}{hint}")


def vec3(where: Where, name: str, value: Any, *, nonzero: bool = False,
         gt=None, ge=None, le=None) -> tuple[float, float, float]:
    """Three finite numbers, optionally not all zero, each within bounds."""
    value = _plain(value)
    if not _is_seq(value) or len(value) != 3 or not all(_is_number(_plain(x)) for x in value):
        raise where.error(f"{name} must be 3 numbers, got {show(value)}")
    v = tuple(_float(_plain(x)) for x in value)
    if not all(math.isfinite(x) or isinstance(_plain(y), numbers.Integral) for x, y in zip(v, value)):
        raise where.error(f"{name} must be finite, got {show(value)}")
    if not all(_in_bounds(x, gt=gt, ge=ge, le=le) for x in v):
        raise where.error(
            f"{name} must have each component {_bounds_text(gt=gt, ge=ge, le=le)}, got {show(value)}")
    for x in v:
        _magnitude(where, name, x, value, positive=gt is not None and gt == 0,
                   each="have each component")
    if nonzero and math.hypot(*v) == 0.0:
        raise where.error(f"{name} must be non-zero, got {show(value)}")
    if nonzero and math.hypot(*v) < MIN_POSITIVE:
        raise where.error(f"{name} must have a length of at least {_MIN_TEXT}, got {show(value)}")
    return v


def colour(where: Where, name: str, value: Any, *, hdr: bool = False) -> tuple[float, float, float]:
    """An RGB colour: finite, each channel in [0, 1] (``hdr``: only >= 0)."""
    return vec3(where, name, value, ge=0, le=None if hdr else 1)


def int_pair(where: Where, name: str, value: Any, *, ge: int = 1) -> tuple[int, int]:
    """Two integers, each >= ``ge`` (``resolution``, ``checks``)."""
    value = _plain(value)
    if (not _is_seq(value) or len(value) != 2
            or not all(isinstance(_plain(x), numbers.Integral) and not isinstance(_plain(x), bool)
                       for x in value)):
        raise where.error(f"{name} must be 2 integers, got {show(value)}")
    pair = (int(_plain(value[0])), int(_plain(value[1])))
    if min(pair) < ge:
        raise where.error(f"{name} must have each component >= {ge}, got {show(value)}")
    if max(pair) > MAX_COUNT:
        raise where.error(f"{name} must have each component <= {MAX_COUNT}, got {show(value)}")
    return pair


def scale3(where: Where, name: str, value: Any) -> tuple[float, float, float]:
    """A number > 0 (uniform) or 3 numbers > 0, as a 3-tuple."""
    value = _plain(value)
    if _is_seq(value):
        return vec3(where, name, value, gt=0)
    if not _is_number(value):
        raise where.error(f"{name} must be a number or 3 numbers, got {show(value)}")
    s = number(where, name, value, gt=0)
    return (s, s, s)


def table(where: Where, name: str, value: Any) -> Mapping:
    """A table (mapping with string keys)."""
    if not isinstance(value, Mapping):
        raise where.error(f"{name} must be a table, got {show(value)}")
    return value


def array_of_tables(where: Where, name: str, value: Any, toml_header: str) -> list:
    if isinstance(value, Mapping):
        raise where.error(f"{name} must be an array of tables ({toml_header}), got a single table")
    if not _is_seq(value) or not all(isinstance(x, Mapping) for x in value):
        raise where.error(f"{name} must be an array of tables ({toml_header}), got {show(value)}")
    return list(value)


def no_unknown_keys(where: Where, mapping: Mapping, allowed: Iterable[str], *,
                    prefix: str = "", note: str = "", suggest: Iterable[str] | None = None) -> None:
    """Every key of ``mapping`` is in ``allowed``; else name it and suggest one
    of ``suggest`` (default ``allowed``)."""
    allowed = list(allowed)
    suggest = allowed if suggest is None else list(suggest)
    for k in mapping:
        if k not in allowed:
            hint = suggestion(k, suggest)
            hint = hint.replace('"', f'"{prefix}', 1) if hint else ""
            raise where.error(f'unknown key "{prefix}{k}"{note}{hint}')


def required(where: Where, mapping: Mapping, names: Iterable[str], *, prefix: str = "") -> None:
    for k in names:
        if k not in mapping:
            raise where.error(f'missing required key "{prefix}{k}"')


def parallel(a: Sequence[float], b: Sequence[float]) -> bool:
    """Whether two vectors are parallel (or one is zero)."""
    cx = a[1] * b[2] - a[2] * b[1]
    cy = a[2] * b[0] - a[0] * b[2]
    cz = a[0] * b[1] - a[1] * b[0]
    na, nb = math.hypot(*a), math.hypot(*b)
    if na == 0.0 or nb == 0.0:
        return True
    return math.hypot(cx, cy, cz) / na / nb < PARALLEL_SINE


# ---------------------------------------------------------------- fields

#: ``check(where, name, value) -> normalised value``, raising SceneError.
FieldCheck = Callable[[Where, str, Any], Any]


def _pos(w, n, v):
    return number(w, n, v, gt=0)


def _nonneg(w, n, v):
    return number(w, n, v, ge=0)


def _point(w, n, v):
    return vec3(w, n, v)


def _direction(w, n, v):
    return vec3(w, n, v, nonzero=True)


def _control(w: Where, n: str, v: Any):
    v = _plain(v)
    if not _is_seq(v) or len(v) != 4:
        got = f"{len(v)} rows" if _is_seq(v) else show(v)
        raise w.error(f"{n} must be 4 x 4 points (4 rows of 4), got {got}")
    rows = []
    for i, row in enumerate(v):
        row = _plain(row)
        if not _is_seq(row) or len(row) != 4:
            got = f"{len(row)} points" if _is_seq(row) else show(row)
            raise w.error(f"{n}[{i}] must be 4 points, got {got}")
        rows.append(tuple(vec3(w, f"{n}[{i}][{j}]", p) for j, p in enumerate(row)))
    return tuple(rows)


def _plain_array(v: Any, ndim: int):
    """``v`` as a float64 array of ``ndim`` dimensions, the last of 3 and the
    one before of at least 2, if it plainly is one (real numbers, finite, at
    most MAX_MAGNITUDE in magnitude), else None: the fast path of
    :func:`_strands`, which checks anything else point by point (and words
    the errors)."""
    try:
        a = np.asarray(v)
    except (ValueError, TypeError):
        return None
    if a.ndim != ndim or a.shape[-1] != 3 or a.shape[-2] < 2 or a.dtype.kind not in "fi":
        return None
    a = a.astype(np.float64)
    if not np.isfinite(a).all() or np.abs(a).max() > MAX_MAGNITUDE:
        return None
    return a


def _strands(w: Where, n: str, v: Any):
    whole = _plain_array(v, 3)  # strands of one length: all at once
    if whole is not None and whole.shape[0] and not (whole == whole[:, :1]).all(axis=(1, 2)).any():
        return tuple(tuple(map(tuple, strand)) for strand in whole.tolist())
    v = _plain(v)
    if not _is_seq(v):
        raise w.error(f"{n} must be a list of polylines, got {show(v)}")
    if not v:
        raise w.error(f"{n} must hold at least one strand, got []")
    out = []
    for i, strand in enumerate(v):
        a = _plain_array(strand, 2)
        if a is not None:
            points = tuple(map(tuple, a.tolist()))
        else:
            strand = _plain(strand)
            if not _is_seq(strand):
                raise w.error(f"{n}[{i}] must be a list of points, got {show(strand)}")
            if len(strand) < 2:
                raise w.error(f"{n}[{i}] must have at least 2 points, got {len(strand)}")
            points = tuple(vec3(w, f"{n}[{i}][{j}]", p) for j, p in enumerate(strand))
        if all(p == points[0] for p in points):  # the tube would have no direction
            raise w.error(f"{n}[{i}] must have at least 2 different points, got {show(_plain(strand))}")
        out.append(points)
    return tuple(out)


#: Check of each geometry field, by name (the same for every kind that has it).
GEOMETRY_CHECKS: dict[str, FieldCheck] = {
    "center": _point,
    "corner": _point,
    "base": _point,
    "edge_u": _direction,
    "edge_v": _direction,
    "normal": _direction,
    "axis": _direction,
    "radius": _pos,
    "size": lambda w, n, v: vec3(w, n, v, gt=0),
    "caps": boolean,
    "major": _pos,
    "minor": _pos,
    "control": _control,
    "strands": _strands,
}

SURFACE_CHECKS: dict[str, FieldCheck] = {
    "resolution": int_pair,
    "visible": boolean,
    "scale": scale3,
    "rotate": _point,
    "translate": _point,
    "pivot": _point,
}
MATERIAL_CHECKS: dict[str, FieldCheck] = {
    "color": colour,
    "opacity": lambda w, n, v: number(w, n, v, ge=0, le=1),
    "ior": _pos,
    "shading": lambda w, n, v: enum(w, n, v, SHADINGS),
    "specular": _nonneg,
    "shininess": _pos,
}
CHECKER_CHECKS: dict[str, FieldCheck] = {
    "checks": int_pair,
    "color": colour,
}
CAMERA_CHECKS: dict[str, FieldCheck] = {
    "eye": _point,
    "look_at": _point,
    "up": _direction,
    "fov": lambda w, n, v: number(w, n, v, gt=0, lt=180),
}
LIGHT_CHECKS: dict[str, FieldCheck] = {
    "direction": _direction,
    "position": _point,
    "color": lambda w, n, v: colour(w, n, v, hdr=True),
    "intensity": _nonneg,
}
#: A surface table's keys besides its kind's geometry fields.
SURFACE_FIELDS = ("id", "kind", *SURFACE_CHECKS, "material", "keys")


def surface_keyable(kind: str) -> dict[str, FieldCheck]:
    checks = {f: GEOMETRY_CHECKS[f] for f in KIND_FIELDS.get(kind, ())}
    checks.update(SURFACE_CHECKS)
    checks.update({f"material.{m}": c for m, c in MATERIAL_CHECKS.items()})
    checks.update({f"material.checker.{m}": c for m, c in CHECKER_CHECKS.items()})
    return checks


# ---------------------------------------------------------------- keys

def flatten_values(where: Where, name: str, values: Any) -> dict[str, Any]:
    """Key values with ``{"material": {"opacity": x}}`` flattened to
    ``"material.opacity"`` (a TOML dotted key inside ``[[surface.keys]]``), and
    ``{"material": {"checker": {"color": c}}}`` to ``"material.checker.color"``
    (TOML reads ``material.checker = { color = c }`` the same way)."""
    table(where, name, values)
    flat: dict[str, Any] = {}
    for k, v in values.items():
        if k == "material" and isinstance(v, Mapping):
            items = [(f"material.{m}", x) for m, x in v.items()]
        else:
            items = [(str(k), v)]
        items = [item for fk, x in items for item in
                 ([(f"{fk}.{c}", y) for c, y in x.items()]
                  if fk == "material.checker" and isinstance(x, Mapping) else [(fk, x)])]
        for fk, x in items:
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
    keys = _plain(keys)
    if not _is_seq(keys):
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
        label = _frame_label(t, k)
        for f, fn in animators.items():
            try:
                value = fn(t)
            except Exception as exc:  # the user's code: any failure is a scene mistake
                raise where.error(f"{label}the animator of {f} raised {type(exc).__name__}: {exc}") from None
            checks[f](where, f"{label}{f} (from its animator)", value)


def _seconds(t: float) -> str:
    text = repr(t)
    return text[:-2] if text.endswith(".0") else text


def _frame_label(t: float, k: int) -> str:
    """Message prefix for frame ``k`` at time ``t``."""
    return f"at time {_seconds(float(f'{t:.6g}'))} (frame {k}): "


def states(base: Mapping[str, Any], keys: Sequence[Key], *, fps: float = 24.0, count: int = 1,
           fixed: Iterable[str] = ()):
    """``(label, values, between)`` of an object's fields, in time order: at
    time 0, at each key time, and at each frame time ``k / fps`` (``k < count``)
    where a field lies between two keys it interpolates between.

    The values are those the timeline gives (SCENE_FORMAT.md "Animation");
    only fields in ``base`` are followed, and those in ``fixed`` (set by an
    animator, which overrides their keys) keep their base value.  ``label``
    prefixes messages (``""``, ``"at time 2: "``, ``"at time 0.5 (frame 12): "``);
    ``between`` lists the fields whose value there is interpolated, not a key's
    own value.  At the other frame times every field holds the value it has
    at the latest key time before, a state already yielded.
    """
    fixed = set(fixed)
    per_field: dict[str, list[tuple[float, Any, str]]] = {}
    for key in keys:
        for f, v in key.values.items():
            if f in base and f not in fixed:
                per_field.setdefault(f, []).append((key.time, v, key.ease))
    tracks = [(f, Track.build(f, base[f], ks)) for f, ks in per_field.items()]
    # frames around each interpolated segment, as disjoint ranges of k in order
    spans = sorted((max(0, math.floor(t0 * fps)), min(count, math.ceil(t1 * fps) + 1))
                   for _, track in tracks for t0, t1 in track.segments())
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
        for f, track in tracks:
            values[f] = track.at(t)
            if track.between(t):
                between.append(f)
        if k < 0:
            label = f"at time {_seconds(t)}: " if t else ""
        elif between:
            label = _frame_label(t, k)
        else:
            continue
        yield label, values, between


#: Direction fields: keyed between two valid directions, one can pass through zero.
DIRECTION_FIELDS = frozenset({"axis", "normal", "edge_u", "edge_v", "up", "direction"})


def _check_between(where: Where, label: str, field: str, value: Any, check: FieldCheck) -> None:
    """Check an interpolated value where it can break the format: a direction
    that passes through zero, a hair strand that collapses to one point.  Other
    values stay within the bounds of the two valid keys they lie between."""
    if field == "strands":
        for i, strand in enumerate(value):
            if all(p == strand[0] for p in strand):
                raise where.error(f"{label}strands[{i}] must have at least 2 different points, "
                                  f"got {show(strand)}")
    elif field in DIRECTION_FIELDS and math.hypot(*value) < MIN_POSITIVE:
        check(where, label + field, value)  # raises, with the field's own message


# ---------------------------------------------------------------- objects

def check_material(where: Where, m: Any) -> Material:
    if not isinstance(m, Material):
        raise where.error(f"material must be a Material, got {show(m)}")
    fields = {k: c(where, f"material.{k}", getattr(m, k)) for k, c in MATERIAL_CHECKS.items()}
    checker = m.checker
    if checker is not None:
        if not isinstance(checker, Checker):
            raise where.error(f"material.checker must be a Checker, got {show(checker)}")
        checker = Checker(checks=int_pair(where, "material.checker.checks", checker.checks),
                          color=colour(where, "material.checker.color", checker.color))
    return Material(**fields, checker=checker)


def surface_label(s: Any, index: int) -> str:
    sid = getattr(s, "id", None)
    return f'surface "{sid}"' if isinstance(sid, str) and sid else f"surface {index + 1}"


def _surface_relations(where: Where, kind: str, g: Mapping[str, Any], label: str) -> None:
    if kind == "rectangle" and parallel(g["edge_u"], g["edge_v"]):
        raise where.error(f"{label}edge_u and edge_v must not be parallel, got "
                          f"edge_u = {show(g['edge_u'])}, edge_v = {show(g['edge_v'])}")
    if kind == "torus" and not g["major"] > g["minor"]:
        raise where.error(f"{label}major must be > minor, got "
                          f"major = {show(g['major'])}, minor = {show(g['minor'])}")


def _strand_shape(strands) -> list[int]:
    return [len(s) for s in strands]


def check_surface(where: Where, s: Any, index: int, *, fps: float = 24.0,
                  count: int = 1) -> Surface:
    """The surface checked and normalised; its keyed states are checked at
    time 0, at its key times and at the frame times ``k / fps`` (``k < count``)
    in between (see :func:`states`)."""
    where = where.at(surface_label(s, index))
    if not isinstance(s, Surface):
        raise where.error(f"must be a Surface, got {show(s)}")
    sid = string(where, "id", s.id, nonempty=True)
    kind = enum(where, "kind", s.kind, tuple(KIND_FIELDS))
    table(where, "geometry", s.geometry)
    fields = KIND_FIELDS[kind]
    geometry = dict(KIND_DEFAULTS.get(kind, {})) | dict(s.geometry)
    for k in geometry:
        if k not in fields and k in GEOMETRY_CHECKS:  # a field of another kind
            raise where.error(f'unknown key "{k}" for kind "{kind}"'
                              f' (its fields: {", ".join(fields)})')
    no_unknown_keys(where, geometry, fields, suggest=(*fields, *SURFACE_FIELDS))
    required(where, geometry, fields)
    geometry = {f: GEOMETRY_CHECKS[f](where, f, geometry[f]) for f in fields}
    common = {f: c(where, f, getattr(s, f)) for f, c in SURFACE_CHECKS.items()}
    material = check_material(where, s.material)

    checks = surface_keyable(kind)
    keyable = dict(checks)
    not_keyable = dict.fromkeys(("id", "kind", "keys", "material"), "")
    not_keyable["material.checker"] = (" as a whole; key its fields (material.checker.color, "
                                       "material.checker.checks)")
    if material.checker is None:  # nothing to interpolate from
        for f in CHECKER_CHECKS:
            del keyable[f"material.checker.{f}"]
            not_keyable[f"material.checker.{f}"] = ": the surface has no material.checker to animate"
    keys = check_keys(where, s.keys, keyable, not_keyable=not_keyable)
    if kind == "hair":
        shape = _strand_shape(geometry["strands"])
        for i, key in enumerate(s.keys):
            flat = flatten_values(where, f"keys[{i}]", key.values)
            if "strands" in flat and _strand_shape(flat["strands"]) != shape:
                raise where.error(
                    f"keys[{i}].strands must have as many strands and points as strands "
                    f"(points per strand {shape}), got {_strand_shape(flat['strands'])}")
    animators = check_animators(where, s.animators, checks)
    check_animated(where, animators, checks, fps=fps, count=count)
    for label, g, between in states(geometry, keys, fps=fps, count=count, fixed=animators):
        for f in between:
            _check_between(where, label, f, g[f], GEOMETRY_CHECKS[f])
        _surface_relations(where, kind, g, label)
    return Surface(id=sid, kind=kind, geometry=geometry, material=material, keys=keys,
                   animators=animators, **common)


def check_camera(where: Where, c: Any, *, fps: float = 24.0, count: int = 1) -> Camera:
    """The camera checked and normalised, its keyed states as in :func:`check_surface`."""
    where = where.at("camera")
    if not isinstance(c, Camera):
        raise where.error(f"must be a Camera, got {show(c)}")
    fields = {f: chk(where, f, getattr(c, f)) for f, chk in CAMERA_CHECKS.items()}
    width = integer(where, "width", c.width, ge=1, le=MAX_SIDE)
    height = integer(where, "height", c.height, ge=1, le=MAX_SIDE)
    keys = check_keys(where, c.keys, CAMERA_CHECKS, not_keyable=("width", "height", "keys"))
    animators = check_animators(where, c.animators, CAMERA_CHECKS)
    check_animated(where, animators, CAMERA_CHECKS, fps=fps, count=count)
    for label, f, between in states(fields, keys, fps=fps, count=count, fixed=animators):
        for name in between:
            _check_between(where, label, name, f[name], CAMERA_CHECKS[name])
        if f["eye"] == f["look_at"]:
            raise where.error(f"{label}eye and look_at must differ, got {show(f['eye'])} for both")
        view = tuple(b - a for a, b in zip(f["eye"], f["look_at"]))
        if math.hypot(*view) < MIN_POSITIVE:
            raise where.error(f"{label}look_at must be at least {_MIN_TEXT} from eye, got "
                              f"look_at - eye = {show(view)}")
        if parallel(view, f["up"]):
            raise where.error(f"{label}up must not be parallel to the view direction "
                              f"look_at - eye = {show(view)}, got {show(f['up'])}")
    return Camera(**fields, width=width, height=height, keys=keys, animators=animators)


def check_light(where: Where, light: Any, index: int, *, fps: float = 24.0,
                count: int = 1) -> Light:
    """The light checked and normalised, its keyed states as in :func:`check_surface`."""
    where = where.at(f"light {index + 1}")
    if not isinstance(light, Light):
        raise where.error(f"must be a Light, got {show(light)}")
    kind = enum(where, "kind", light.kind, LIGHT_KINDS)
    fields = {f: chk(where, f, getattr(light, f)) for f, chk in LIGHT_CHECKS.items()}
    keys = check_keys(where, light.keys, LIGHT_CHECKS, not_keyable=("kind", "keys"))
    animators = check_animators(where, light.animators, LIGHT_CHECKS)
    check_animated(where, animators, LIGHT_CHECKS, fps=fps, count=count)
    for label, f, between in states(fields, keys, fps=fps, count=count, fixed=animators):
        for name in between:
            _check_between(where, label, name, f[name], LIGHT_CHECKS[name])
    return Light(kind=kind, **fields, keys=keys, animators=animators)


def _base_dir(source: str) -> str:
    """The folder of the scene file (the working folder for ``<python>`` etc.)."""
    if source.startswith("<"):
        return os.getcwd()
    return os.path.dirname(os.path.abspath(source))


def check_environment(where: Where, env: Any, base_dir: str) -> Environment | None:
    if env is None:
        return None
    if not isinstance(env, Environment):
        raise where.error(f"environment must be an Environment, got {show(env)}")
    kind = enum(where, "environment.kind", env.kind, ENVIRONMENT_KINDS)
    zenith = colour(where, "environment.zenith", env.zenith)
    horizon = colour(where, "environment.horizon", env.horizon)
    nadir = colour(where, "environment.nadir", env.nadir)
    rotate = number(where, "environment.rotate", env.rotate)
    path = string(where, "environment.path", env.path)
    if kind == "image":
        if not path:
            raise where.error('environment.path must name an image file, got ""')
        full = os.path.normpath(os.path.join(base_dir, path))
        if not os.path.isfile(full):
            raise where.error(f"environment.path must name an existing file, got {show(path)} "
                              f"(looked for {full})")
        from engine.environment import load_environment_image
        try:
            load_environment_image(full)  # decoded once here, cached for the frames
        except Exception:  # any decoder failure: the file is not an image we can read
            raise where.error(f"environment.path must name an image file (PNG, JPEG, ...), got "
                              f"{show(path)}, which cannot be decoded as one") from None
        path = full
    return Environment(kind=kind, zenith=zenith, horizon=horizon, nadir=nadir, path=path,
                       rotate=rotate)


def check_scene(scene: Any, base_dir: str | None = None) -> Scene:
    """Every check of SCENE_FORMAT.md on a model scene; a normalised copy.

    ``base_dir`` is the folder relative image paths start from (default: the
    folder of ``scene.source``).
    """
    if not isinstance(scene, Scene):
        raise SceneError(f"<python>: must be a Scene, got {show(scene)}")
    source = scene.source if isinstance(scene.source, str) else str(scene.source)
    top = Where(source)
    where = top.at("scene")
    settings = dict(
        name=string(where, "name", scene.name),
        fps=number(where, "fps", scene.fps, gt=0),
        duration=number(where, "duration", scene.duration, ge=0),
        background=colour(where, "background", scene.background),
        ambient_ior=number(where, "ambient_ior", scene.ambient_ior, gt=0),
        ambient=number(where, "ambient", scene.ambient, ge=0),
        max_depth=integer(where, "max_depth", scene.max_depth, ge=1, le=MAX_DEPTH),
        guard_band=number(where, "guard_band", scene.guard_band, ge=0, le=1),
        environment=check_environment(where, scene.environment,
                                      base_dir if base_dir is not None else _base_dir(source)),
        shadows=boolean(where, "shadows", scene.shadows),
    )
    # keyed states are checked at every frame time (frame k at k / fps), as rendered
    count = replace(scene, fps=settings["fps"], duration=settings["duration"]).frame_count
    frames = dict(fps=settings["fps"], count=count)
    camera = check_camera(top, scene.camera, **frames)
    lights = _plain(scene.lights)
    if not _is_seq(lights):
        raise top.error(f"lights must be a list of lights, got {show(lights)}")
    lights = tuple(check_light(top, light, i, **frames) for i, light in enumerate(lights))
    surfaces = _plain(scene.surfaces)
    if not _is_seq(surfaces):
        raise top.error(f"surfaces must be a list of surfaces, got {show(surfaces)}")
    if not surfaces:
        raise top.error("a scene needs at least one surface ([[surface]]), got none")
    surfaces = tuple(check_surface(top, s, i, **frames) for i, s in enumerate(surfaces))
    ids: set[str] = set()
    for s in surfaces:
        if s.id in ids:
            raise top.error(f'duplicate surface id "{s.id}"')
        ids.add(s.id)
    return replace(scene, camera=camera, lights=lights, surfaces=surfaces, source=source,
                   **settings)
