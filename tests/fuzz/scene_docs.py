"""Hypothesis strategies for scene documents (what ``tomllib`` returns for a
scene file), and a small TOML writer for them.

:func:`valid_docs` draws documents that follow docs/scene-format.md: every kind,
transforms, materials with checkers, lights, environments, keys.
:func:`scene_docs` perturbs some of them: a value replaced by junk (wrong
types, NaN, inf, huge numbers, random strings, nested tables and arrays,
dates), a key deleted, an unknown key added, a table replaced by an array.
Most perturbed documents are invalid, some stay valid (a junk value where any
value of its type would do, a key that has a default).

:func:`to_toml` writes a document as TOML with inline tables only, so that
``tomllib.loads(to_toml(doc)) == doc`` for every document these strategies
draw without ``None`` (which TOML cannot hold).
"""

from __future__ import annotations

import datetime as dt
import math
import re

from hypothesis import strategies as st

__all__ = ["EXTREMES", "extreme_docs", "junk", "scene_docs", "to_toml", "valid_docs"]

KINDS = ("sphere", "rectangle", "box", "disk", "cylinder", "torus", "bezier", "hair")

# -------------------------------------------------------------- valid values

coord = st.floats(-3.0, 3.0, allow_nan=False).map(float)
positive = st.floats(0.05, 2.0).map(float)
unit = st.floats(0.0, 1.0).map(float)


def vec3(elements=coord):
    return st.lists(elements, min_size=3, max_size=3)


direction = vec3().map(lambda v: v if math.hypot(*v) > 1e-3 else [0.0, 1.0, 0.0])
colour = vec3(unit)
resolution = st.lists(st.integers(1, 12), min_size=2, max_size=2)


@st.composite
def geometry(draw, kind):
    if kind == "sphere":
        return {"center": draw(vec3()), "radius": draw(positive)}
    if kind == "rectangle":
        return {"corner": draw(vec3()), "edge_u": draw(direction), "edge_v": draw(direction)}
    if kind == "box":
        return {"center": draw(vec3()), "size": draw(vec3(positive))}
    if kind == "disk":
        return {"center": draw(vec3()), "normal": draw(direction), "radius": draw(positive)}
    if kind == "cylinder":
        g = {"base": draw(vec3()), "axis": draw(direction), "radius": draw(positive)}
        if draw(st.booleans()):
            g["caps"] = draw(st.booleans())
        return g
    if kind == "torus":
        minor = draw(positive)
        return {"center": draw(vec3()), "axis": draw(direction), "minor": minor,
                "major": minor + draw(positive)}
    if kind == "bezier":
        row = st.lists(vec3(), min_size=4, max_size=4)
        return {"control": draw(st.lists(row, min_size=4, max_size=4))}
    strand = st.lists(vec3(), min_size=2, max_size=5)
    return {"strands": draw(st.lists(strand, min_size=1, max_size=4)),
            "radius": draw(st.floats(0.005, 0.1).map(float))}


@st.composite
def material(draw):
    m = {}
    for name, values in (("color", colour), ("opacity", unit), ("ior", st.floats(0.5, 2.5)),
                         ("shading", st.sampled_from(("unlit", "lambert", "phong"))),
                         ("specular", st.floats(0.0, 2.0)), ("shininess", st.floats(1.0, 128.0))):
        if draw(st.booleans()):
            m[name] = draw(values)
    if draw(st.integers(0, 3)) == 0:
        m["checker"] = {"checks": draw(st.lists(st.integers(1, 16), min_size=2, max_size=2)),
                        "color": draw(colour)}
    return m


@st.composite
def surface_keys(draw, kind, g):
    keys = []
    for _ in range(draw(st.integers(0, 2))):
        key = {"time": draw(st.floats(0.0, 1.0).map(float))}
        field = draw(st.sampled_from(("translate", "rotate", "visible", "material.opacity",
                                      "resolution", *g)))
        if field == "visible":
            key["visible"] = draw(st.booleans())
        elif field == "resolution":
            key["resolution"] = draw(resolution)
        elif field == "material.opacity":
            key["material"] = {"opacity": draw(unit)}
        elif field in ("translate", "rotate"):
            key[field] = draw(vec3())
        elif field == "strands":  # the same strands and points, moved
            d = draw(vec3(st.floats(-0.5, 0.5).map(float)))
            key[field] = [[[x + dx for x, dx in zip(p, d)] for p in strand] for strand in g[field]]
        else:
            key[field] = draw(geometry(kind))[field]
        if draw(st.booleans()):
            key["ease"] = draw(st.sampled_from(("linear", "smooth", "step")))
        keys.append(key)
    # two keys may not set one field at one time (a legitimate error, but a dull one)
    seen, out = set(), []
    for k in keys:
        sig = (k["time"], *k)
        if sig not in seen:
            seen.add(sig)
            out.append(k)
    return out


@st.composite
def surface(draw, index):
    kind = draw(st.sampled_from(KINDS))
    s = {"id": f"s{index}", "kind": kind, **draw(geometry(kind))}
    if draw(st.booleans()):
        s["resolution"] = draw(resolution)
    for name, values in (("visible", st.booleans()), ("scale", st.one_of(positive, vec3(positive))),
                         ("rotate", vec3(st.floats(-180, 180).map(float))), ("translate", vec3()),
                         ("pivot", vec3())):
        if draw(st.integers(0, 4)) == 0:
            s[name] = draw(values)
    if draw(st.booleans()):
        s["material"] = draw(material())
    keys = draw(surface_keys(kind, {k: v for k, v in s.items() if k in
                                    ("center", "radius", "size", "corner", "edge_u", "edge_v",
                                     "base", "axis", "normal", "major", "minor", "control",
                                     "strands")}))
    if keys:
        s["keys"] = keys
    return s


@st.composite
def valid_docs(draw):
    """A document that follows docs/scene-format.md (it may still break a relation
    the format states, such as two parallel edges, now and then)."""
    doc = {"format": 1}
    sc = {}
    for name, values in (("name", st.text(max_size=8)), ("fps", st.sampled_from((4, 8.0, 24))),
                         ("duration", st.sampled_from((0.0, 0.25, 0.5, 1))),
                         ("background", colour), ("ambient_ior", st.floats(0.5, 2.0)),
                         ("ambient", st.floats(0.0, 1.0)), ("max_depth", st.integers(1, 6)),
                         ("guard_band", st.floats(0.0, 0.5)), ("shadows", st.booleans())):
        if draw(st.booleans()):
            sc[name] = draw(values)
    if draw(st.integers(0, 3)) == 0:
        sc["environment"] = {"kind": "gradient", "zenith": draw(colour), "horizon": draw(colour)}
    if sc or draw(st.booleans()):
        doc["scene"] = sc
    look = draw(vec3(st.floats(-1.0, 1.0).map(float)))
    offset = draw(vec3(st.floats(-6.0, 6.0).map(float)))
    if math.hypot(*offset) < 0.5:
        offset[2] += 3.0
    eye = [a + b for a, b in zip(look, offset)]
    cam = {"eye": eye, "look_at": look, "fov": draw(st.floats(10.0, 120.0)),
           "width": draw(st.integers(8, 48)), "height": draw(st.integers(6, 36))}
    if draw(st.integers(0, 4)) == 0:
        cam["samples"] = draw(st.integers(1, 3))
    if draw(st.integers(0, 4)) == 0:
        cam["keys"] = [{"time": 0.5, "fov": draw(st.floats(10.0, 120.0))}]
    doc["camera"] = cam
    lights = []
    for _ in range(draw(st.integers(0, 2))):
        if draw(st.booleans()):
            light = {"kind": "directional", "direction": draw(direction)}
        else:
            light = {"kind": "point", "position": draw(vec3())}
        if draw(st.booleans()):
            light["intensity"] = draw(st.floats(0.0, 2.0))
        lights.append(light)
    if lights:
        doc["light"] = lights
    doc["surface"] = [draw(surface(i)) for i in range(draw(st.integers(1, 3)))]
    return doc


# -------------------------------------------------------------- junk

_text = st.text(st.characters(exclude_categories=("Cs",)), max_size=12)
_numbers = st.one_of(
    st.integers(-3, 3), st.integers(), st.integers(2**63 - 2, 2**70), st.integers(-(2**70), -(2**63)),
    st.floats(), st.sampled_from((math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -0.0, 0.0)),
)
# fold=1 (a repeated wall-clock hour) has no TOML spelling
_dates = st.one_of(st.dates(), st.times().map(lambda t: t.replace(fold=0)),
                   st.datetimes().map(lambda t: t.replace(fold=0)),
                   st.datetimes(timezones=st.just(dt.timezone.utc)).map(lambda t: t.replace(fold=0)))


def junk(allow_none: bool = False):
    """Any TOML value (and ``None`` if asked), nested a few levels."""
    leaf = st.one_of(_numbers, st.booleans(), _text, _dates,
                     st.sampled_from(KINDS + ("linear", "smooth", "phong", "point", "gradient")))
    if allow_none:
        leaf = st.one_of(leaf, st.none())
    return st.recursive(leaf, lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(_text, inner, max_size=3)), max_leaves=8)


def _paths(doc, prefix=()):
    """Every path into the document: tuples of keys and indices."""
    yield prefix
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from _paths(v, prefix + (i,))


def _get(doc, path):
    for p in path:
        doc = doc[p]
    return doc


#: Valid numbers at the edges of float64: overflow, underflow, subnormals.
EXTREMES = (1e308, -1e308, 1e300, -1e300, 1e154, 1e30, 1e6, -1e6, 1e-6, 1e-30, 1e-154, 1e-200,
            1e-308, 5e-324, -5e-324)


def _is_number(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool)


@st.composite
def _extreme(draw, doc):
    """A number of the document replaced by an extreme one: the document often stays valid."""
    paths = [p for p in _paths(doc) if p and _is_number(_get(doc, p))]
    if not paths:
        return doc
    path = draw(st.sampled_from(paths))
    x = draw(st.sampled_from(EXTREMES))
    _get(doc, path[:-1])[path[-1]] = x if isinstance(_get(doc, path), float) or draw(st.booleans()) \
        else int(x) if abs(x) >= 1 else x
    return doc


@st.composite
def _mutate(draw, doc, allow_none):
    if draw(st.integers(0, 3)) == 0:
        return draw(_extreme(doc))
    paths = list(_paths(doc))
    path = draw(st.sampled_from(paths))
    op = draw(st.sampled_from(("replace", "replace", "replace", "delete", "add", "wrap", "empty")))
    if not path:  # the document itself
        if op == "add":
            doc[draw(_text)] = draw(junk(allow_none))
        return doc
    parent, last = _get(doc, path[:-1]), path[-1]
    if op == "replace":
        parent[last] = draw(junk(allow_none))
    elif op == "delete":
        del parent[last]
    elif op == "add":
        target = parent[last]
        if isinstance(target, dict):
            target[draw(st.sampled_from(("kind", "id", "radius", "fps", "")) | _text)] = \
                draw(junk(allow_none))
        elif isinstance(target, list):
            target.append(draw(junk(allow_none)))
        else:
            parent[last] = [target, draw(junk(allow_none))]
    elif op == "wrap":
        parent[last] = [parent[last]]
    else:
        parent[last] = draw(st.sampled_from((dict, list, str, int)).map(lambda make: make()))
    return doc


@st.composite
def scene_docs(draw, allow_none: bool = False, max_mutations: int = 3):
    """A valid document with 0..max_mutations random perturbations."""
    doc = draw(valid_docs())
    for _ in range(draw(st.integers(0, max_mutations))):
        doc = draw(_mutate(doc, allow_none))
    return doc


@st.composite
def extreme_docs(draw, max_changes: int = 3):
    """A valid document with 1..max_changes numbers made extreme (1e308, 5e-324, ...)."""
    doc = draw(valid_docs())
    for _ in range(draw(st.integers(1, max_changes))):
        doc = draw(_extreme(doc))
    return doc


# -------------------------------------------------------------- TOML

_BARE = re.compile(r"[A-Za-z0-9_-]+\Z")
_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f", "\r": "\\r"}


def _string(s: str) -> str:
    out = []
    for ch in s:
        if ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def _key(k: str) -> str:
    return k if _BARE.match(k) else _string(k)


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return _string(v)
    if isinstance(v, (dt.datetime, dt.date, dt.time)):
        return v.isoformat()
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{_key(k)} = {_value(x)}" for k, x in v.items()) + "}"
    raise TypeError(f"TOML has no value for {v!r}")


def to_toml(doc: dict) -> str:
    """The document as TOML: one ``key = value`` line per top-level key."""
    return "".join(f"{_key(k)} = {_value(v)}\n" for k, v in doc.items())
