"""The primitives of scene checking: where a value lives, the error, and one
check per kind of value.

Every check takes a :class:`Where` (the file and the table, for messages), the
name of the field (its dotted path inside the table: ``"material.ior"``,
``"keys[1].time"``) and the value; it returns the value normalised (floats,
tuples) or raises :class:`SceneError` with a message such as::

    glass.toml: surface "ball": material.ior must be > 0, got -1.5

The table of which field gets which check is :mod:`engine.scene.schema`; the checks
of whole objects (a surface, a camera, a scene) are :mod:`engine.validate`.
This module imports nothing of the project.
"""

from __future__ import annotations

import datetime
import difflib
import json
import math
import numbers
import os
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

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
MAX_TEXT, MIN_TEXT = "1e9", "1e-9"
#: Largest integer of a pair (resolution, checks): kernels index with int32.
MAX_COUNT = 2**31 - 1
#: Largest image side (as ``--size`` on the command line) and refraction depth.
MAX_SIDE = 16384
MAX_DEPTH = 1000
#: ``[camera] samples``: N x N samples per pixel, N at most this (docs/scene-format.md).
MAX_SAMPLES = 8
#: ``[scene] exposure`` (EV) at most this in magnitude: 2^64 times a colour
#: of at most MAX_MAGNITUDE stays finite in float32.
MAX_EXPOSURE = 64
#: ``[scene] shadow_resolution``: pixels per side of a light's store face
#: (a point light has six faces, so 8192 is already 1.6 G pixels of sequences).
MIN_SHADOW_RESOLUTION = 16
MAX_SHADOW_RESOLUTION = 8192
_MAX_SHOWN = 80  # characters of a value shown in a message


class SceneError(ValueError):
    """A scene file or scene object breaks docs/scene-format.md.

    The message names the file, the table, the key and the value.
    """


# ---------------------------------------------------------------- messages

def show(value: Any) -> str:
    """A value as a message shows it: TOML-like, cut when long."""
    text = _show(plain(value))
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


def plain(v: Any) -> Any:
    """numpy scalars and arrays -> Python numbers and lists."""
    if hasattr(v, "tolist") and not isinstance(v, (list, tuple, str, bytes)):
        try:
            return v.tolist()
        except TypeError:  # a class, not an instance
            return v
    return v


def is_number(v: Any) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


def is_seq(v: Any) -> bool:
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

def _fine(x: float, positive: bool, gt=None, ge=None, lt=None, le=None) -> bool:
    """Whether float ``x`` passes every check of :func:`number` (the fast paths
    of the checkers: a scene of a thousand surfaces makes some 30,000 calls)."""
    return (math.isfinite(x) and _in_bounds(x, gt, ge, lt, le) and abs(x) <= MAX_MAGNITUDE
            and not (positive and x < MIN_POSITIVE))


def number(where: Where, name: str, value: Any, *, gt=None, ge=None, lt=None, le=None) -> float:
    """A finite real number (not a bool) within the given bounds, as float."""
    if type(value) is float and _fine(value, gt is not None and gt == 0, gt, ge, lt, le):
        return value  # what the checks below return for it
    value = plain(value)
    if not is_number(value):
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
        raise where.error(f"{name} must {each or 'be'} at most {MAX_TEXT} in magnitude, "
                          f"got {show(value)}")
    if positive and x < MIN_POSITIVE:
        raise where.error(f"{name} must {each or 'be'} at least {MIN_TEXT}, got {show(value)}")


def integer(where: Where, name: str, value: Any, *, ge=None, le=None) -> int:
    """An integer (not a bool, not a float) >= ``ge`` and <= ``le``."""
    value = plain(value)
    if not isinstance(value, numbers.Integral) or isinstance(value, bool):
        raise where.error(f"{name} must be an integer, got {show(value)}")
    if ge is not None and value < ge:
        raise where.error(f"{name} must be >= {ge}, got {show(value)}")
    if le is not None and value > le:
        raise where.error(f"{name} must be <= {le}, got {show(value)}")
    return int(value)


def boolean(where: Where, name: str, value: Any) -> bool:
    value = plain(value)
    if not isinstance(value, bool):
        raise where.error(f"{name} must be true or false, got {show(value)}")
    return value


def string(where: Where, name: str, value: Any, *, nonempty: bool = False) -> str:
    value = plain(value)
    if not isinstance(value, str):
        raise where.error(f"{name} must be a string, got {show(value)}")
    if nonempty and not value:
        raise where.error(f"{name} must not be empty, got {show(value)}")
    return value


def enum(where: Where, name: str, value: Any, choices: Sequence[str]) -> str:
    """One of ``choices`` (strings)."""
    value = plain(value)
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
    if (type(value) is tuple or type(value) is list) and len(value) == 3:
        x, y, z = value
        if type(x) is float and type(y) is float and type(z) is float:
            positive = gt is not None and gt == 0
            if (_fine(x, positive, gt=gt, ge=ge, le=le) and _fine(y, positive, gt=gt, ge=ge, le=le)
                    and _fine(z, positive, gt=gt, ge=ge, le=le) and not (nonzero and math.hypot(x, y, z) < MIN_POSITIVE)):
                return x, y, z  # what the checks below return for them
    value = plain(value)
    if not is_seq(value) or len(value) != 3 or not all(is_number(plain(x)) for x in value):
        raise where.error(f"{name} must be 3 numbers, got {show(value)}")
    v = tuple(_float(plain(x)) for x in value)
    if not all(math.isfinite(x) or isinstance(plain(y), numbers.Integral) for x, y in zip(v, value)):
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
        raise where.error(f"{name} must have a length of at least {MIN_TEXT}, got {show(value)}")
    return v


def colour(where: Where, name: str, value: Any, *, hdr: bool = False) -> tuple[float, float, float]:
    """An RGB colour: finite, each channel in [0, 1] (``hdr``: only >= 0)."""
    return vec3(where, name, value, ge=0, le=None if hdr else 1)


def int_pair(where: Where, name: str, value: Any, *, ge: int = 1) -> tuple[int, int]:
    """Two integers, each >= ``ge`` (``resolution``, ``checks``)."""
    value = plain(value)
    if (not is_seq(value) or len(value) != 2
            or not all(isinstance(plain(x), numbers.Integral) and not isinstance(plain(x), bool)
                       for x in value)):
        raise where.error(f"{name} must be 2 integers, got {show(value)}")
    pair = (int(plain(value[0])), int(plain(value[1])))
    if min(pair) < ge:
        raise where.error(f"{name} must have each component >= {ge}, got {show(value)}")
    if max(pair) > MAX_COUNT:
        raise where.error(f"{name} must have each component <= {MAX_COUNT}, got {show(value)}")
    return pair


def positive_pair(where: Where, name: str, value: Any) -> tuple[float, float]:
    """Two finite numbers, each > 0 (a texture's ``repeat``)."""
    value = plain(value)
    if not is_seq(value) or len(value) != 2 or not all(is_number(plain(x)) for x in value):
        raise where.error(f"{name} must be 2 numbers, got {show(value)}")
    pair = tuple(_float(plain(x)) for x in value)
    if not all(math.isfinite(x) for x in pair):
        raise where.error(f"{name} must be finite, got {show(value)}")
    if not all(x > 0 for x in pair):
        raise where.error(f"{name} must have each component > 0, got {show(value)}")
    for x in pair:
        _magnitude(where, name, x, value, positive=True, each="have each component")
    return pair


def scale3(where: Where, name: str, value: Any) -> tuple[float, float, float]:
    """A number > 0 (uniform) or 3 numbers > 0, as a 3-tuple."""
    value = plain(value)
    if is_seq(value):
        return vec3(where, name, value, gt=0)
    if not is_number(value):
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
    if not is_seq(value) or not all(isinstance(x, Mapping) for x in value):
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


# ---------------------------------------------------------------- field values

#: ``check(where, name, value) -> normalised value``, raising SceneError.
FieldCheck = Callable[[Where, str, Any], Any]


def positive(w: Where, n: str, v: Any) -> float:
    """A number > 0 (a length, a radius, an index of refraction)."""
    return number(w, n, v, gt=0)


def non_negative(w: Where, n: str, v: Any) -> float:
    """A number >= 0."""
    return number(w, n, v, ge=0)


def unit_interval(w: Where, n: str, v: Any) -> float:
    """A number in [0, 1] (an opacity, a guard band)."""
    return number(w, n, v, ge=0, le=1)


def point(w: Where, n: str, v: Any) -> tuple[float, float, float]:
    """Three finite numbers: a position (or an offset, or angles)."""
    return vec3(w, n, v)


def direction(w: Where, n: str, v: Any) -> tuple[float, float, float]:
    """Three numbers, not all zero.  Keyed between two directions, one can
    pass through zero (engine.validate checks the frames in between)."""
    return vec3(w, n, v, nonzero=True)


def control_points(w: Where, n: str, v: Any):
    """4 x 4 points (a bicubic patch), as nested tuples."""
    v = plain(v)
    if not is_seq(v) or len(v) != 4:
        got = f"{len(v)} rows" if is_seq(v) else show(v)
        raise w.error(f"{n} must be 4 x 4 points (4 rows of 4), got {got}")
    rows = []
    for i, row in enumerate(v):
        row = plain(row)
        if not is_seq(row) or len(row) != 4:
            got = f"{len(row)} points" if is_seq(row) else show(row)
            raise w.error(f"{n}[{i}] must be 4 points, got {got}")
        rows.append(tuple(vec3(w, f"{n}[{i}][{j}]", p) for j, p in enumerate(row)))
    return tuple(rows)


def _plain_array(v: Any, ndim: int):
    """``v`` as a float64 array of ``ndim`` dimensions, the last of 3 and the
    one before of at least 2, if it plainly is one (real numbers, finite, at
    most MAX_MAGNITUDE in magnitude), else None: the fast path of
    :func:`strands`, which checks anything else point by point (and words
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


def strands(w: Where, n: str, v: Any):
    """Polylines of at least 2 different points each (hair), as nested tuples."""
    whole = _plain_array(v, 3)  # strands of one length: all at once
    if whole is not None and whole.shape[0] and not (whole == whole[:, :1]).all(axis=(1, 2)).any():
        return tuple(tuple(map(tuple, strand)) for strand in whole.tolist())
    v = plain(v)
    if not is_seq(v):
        raise w.error(f"{n} must be a list of polylines, got {show(v)}")
    if not v:
        raise w.error(f"{n} must hold at least one strand, got []")
    out = []
    for i, strand in enumerate(v):
        a = _plain_array(strand, 2)
        if a is not None:
            points = tuple(map(tuple, a.tolist()))
        else:
            strand = plain(strand)
            if not is_seq(strand):
                raise w.error(f"{n}[{i}] must be a list of points, got {show(strand)}")
            if len(strand) < 2:
                raise w.error(f"{n}[{i}] must have at least 2 points, got {len(strand)}")
            points = tuple(vec3(w, f"{n}[{i}][{j}]", p) for j, p in enumerate(strand))
        if all(p == points[0] for p in points):  # the tube would have no direction
            raise w.error(f"{n}[{i}] must have at least 2 different points, got {show(plain(strand))}")
        out.append(points)
    return tuple(out)


