"""The kinds' registry (engine/kinds/__init__.py): one module per kind, one
table, and the rest of the project asks a kind's record, never its name.

Each kind's record is checked against something else that knows the kind:
its bounds against its own tessellation's points, its mesh size against the
arrays back-projection gets, the registry against the field table and the
two documents that list the kinds.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import numpy as np
import pytest

from engine.kinds import KINDS, kind_of
from engine.kinds.surfaces import Kind
from engine.kinds.tessellate import tessellate
from engine.scene import Surface
from engine.scene import fields
from engine.store.raster import surface_mesh

ROOT = Path(__file__).resolve().parents[3]
PACKAGE = ROOT / "engine" / "kinds"
#: Where kind names may be compared: the kinds' package and the field table.
ALLOWED = (PACKAGE, ROOT / "engine" / "scene" / "fields.py")
MAX_MODULES = 12

#: One surface of every kind with a (u, v) grid, in object space.
GRID_SURFACES = {
    "sphere": dict(center=(0.3, -0.2, 1.0), radius=0.7),
    "rectangle": dict(corner=(-1.0, 0.2, 0.5), edge_u=(2.0, 0.3, -0.5), edge_v=(-0.2, 1.6, 0.4)),
    "box": dict(center=(0.1, 0.2, -0.3), size=(1.0, 0.4, 2.2)),
    "disk": dict(center=(0.0, 1.0, 0.0), normal=(0.2, 0.9, -0.4), radius=0.8),
    "cylinder": dict(base=(0.0, -0.5, 0.2), axis=(0.3, 1.5, 0.4), radius=0.45, caps=True),
    "torus": dict(center=(0.2, 0.0, -0.1), axis=(0.0, 1.0, 1.0), major=1.0, minor=0.35),
    "bezier": dict(control=[[(i, j, 0.6 * np.sin(i + 2 * j)) for j in range(4)] for i in range(4)]),
    "hair": dict(strands=[[(0.0, 0.0, 0.0), (0.1, 0.5, 0.0), (0.3, 0.9, 0.2)],
                          [(1.0, 0.0, 0.0), (1.0, 0.0, 0.0), (1.2, 0.6, -0.3), (1.1, 1.4, -0.1)]],
                 radius=0.05),
}
OFF_CUBE = """OFF
8 6 0
-1 -1 -1
1 -1 -1
1 1 -1
-1 1 -1
-1 -1 1
1 -1 1
1 1 1
-1 1 1
4 0 3 2 1
4 4 5 6 7
4 0 1 5 4
4 2 3 7 6
4 1 2 6 5
4 0 4 7 3
"""


def grid_surface(name, resolution=(7, 5), **extra):
    return Surface("s", name, dict(GRID_SURFACES[name], **extra), resolution=resolution)


def mesh_surface(tmp_path, smooth):
    path = tmp_path / "cube.off"
    path.write_text(OFF_CUBE)
    return Surface("m", "mesh", {"path": str(path), "smooth": smooth}, scale=(0.5, 2.0, 1.0))


# ---------------------------------------------------------------- the registry


def test_every_kind_is_one_module_of_the_package_named_after_it():
    modules = sorted(p.stem for p in PACKAGE.glob("*.py") if p.name != "__init__.py")
    assert len(modules) <= MAX_MODULES
    assert set(KINDS) <= set(modules)
    for name, kind in KINDS.items():
        assert isinstance(kind, Kind) and kind.name == name
        module = __import__(f"engine.kinds.{name}", fromlist=["KIND"])
        assert module.KIND is kind


def test_the_registry_the_field_table_and_the_docs_list_the_same_kinds():
    names = list(KINDS)
    assert list(fields.KINDS) == names
    assert {k: tuple(v) for k, v in fields.KIND_FIELDS.items()} == {k: tuple(r.fields) for k, r in KINDS.items()}
    table = fields.FIELDS["surface"]
    assert {k for f in table.values() for k in f.kinds} == set(names)

    # docs/scene-format.md: the values of `kind`, and the table of kind fields
    text = (ROOT / "docs" / "scene-format.md").read_text(encoding="utf-8")
    surface = text.split("## `[[surface]]`", 1)[1]
    row = next(line for line in surface.splitlines() if line.startswith("| `kind` |"))
    assert re.findall(r"`(\w+)`", row.split("|")[3]) == names
    lines = surface.splitlines()
    start = lines.index("| kind | field | accepted values |") + 2
    documented: dict[str, list[str]] = {}
    kind = None
    for line in lines[start:]:
        if not line.startswith("|"):
            break
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        kind = cells[0].strip("`") or kind
        documented.setdefault(kind, []).extend(re.findall(r"`(\w+)`", cells[1]))
    assert documented == {k: list(r.fields) for k, r in KINDS.items()}

    # docs/surfaces.md: the table of kinds, with whether each is closed and exact
    rows = [[c.strip() for c in line.strip().strip("|").split("|")]
            for line in (ROOT / "docs" / "surfaces.md").read_text(encoding="utf-8").splitlines()
            if re.match(r"\| `\w+` \|", line)]
    assert [r[0].strip("`") for r in rows] == names
    assert {r[0].strip("`"): (r[-2], r[-1]) for r in rows} == {
        k: ("yes" if r.closed else "no", "triangles" if r.primitives is None else "exact") for k, r in KINDS.items()}


def test_exact_primitives_have_distinct_codes():
    codes = {}
    for name in KINDS:
        module = __import__(f"engine.kinds.{name}", fromlist=["KIND"])
        if hasattr(module, "PRIMITIVE"):
            codes[name] = module.PRIMITIVE
    assert len(set(codes.values())) == len(codes) == 4
    assert all(kind.primitives is not None for name, kind in KINDS.items() if name in codes)


def test_a_kind_has_grids_or_triangles():
    for kind in KINDS.values():
        assert (kind.grids is None) != (kind.triangles is None), kind.name
        # the reference traces the given triangles, or its fine tessellation
        assert kind.primitives is None or kind.grids is not None, kind.name


def test_an_unknown_kind_is_named():
    with pytest.raises(ValueError, match="unknown kind 'cone'"):
        kind_of(Surface("c", "cone", {}))
    with pytest.raises(ValueError, match="unknown kind 'cone'"):
        tessellate(Surface("c", "cone", {}))


# ---------------------------------------------------------------- the records against the tessellation


def _inside(points, boxes, tol):
    """Whether each point lies in some parallelepiped (origin, three edges) of
    ``boxes``; a flat one (a zero edge) holds the points of its own plane."""
    inside = np.zeros(len(points), dtype=bool)
    for o, *edges in boxes:
        edges = np.array(edges)
        flat = ~np.any(edges, axis=1)
        for k in np.flatnonzero(flat):  # a unit edge along the normal, to solve with
            n = np.cross(edges[(k + 1) % 3], edges[(k + 2) % 3])
            edges[k] = n / np.linalg.norm(n)
        coords = np.linalg.solve(edges.T, (points - o).T).T
        hi = np.where(flat, tol, 1.0 + tol)
        inside |= np.all((coords >= -tol) & (coords <= hi), axis=1)
    return inside


@pytest.mark.parametrize("name", sorted(set(GRID_SURFACES) - {"hair"}))
def test_bounds_hold_the_tessellation(name):
    s = grid_surface(name, resolution=(24, 16))
    points = np.concatenate([p.positions.reshape(-1, 3) for p in tessellate(s)])
    boxes = KINDS[name].bounds(s.geometry)
    assert boxes.shape[1:] == (4, 3) and len(boxes) >= 1
    assert _inside(points, boxes, 1e-9).all()


def test_hair_bounds_are_its_segments_widened():
    # the curve leaves the polyline between its points, so these boxes are
    # an estimate: one per segment of distinct points, radius wide
    g = GRID_SURFACES["hair"]
    boxes = KINDS["hair"].bounds(g)
    strands = [np.asarray(p, dtype=np.float64) for p in g["strands"]]
    segments = [(a, b) for p in strands for a, b in zip(p[:-1], p[1:]) if np.any(a != b)]
    assert len(boxes) == len(segments) == 4
    for (o, e0, e1, t), (a, b) in zip(boxes, segments):
        np.testing.assert_allclose(t, b - a, rtol=0, atol=0)
        np.testing.assert_allclose([np.linalg.norm(e0), np.linalg.norm(e1)], 2 * g["radius"], rtol=1e-14)
        np.testing.assert_allclose([e0 @ t, e1 @ t, e0 @ e1], 0.0, atol=1e-15)
        np.testing.assert_allclose(o + (e0 + e1) / 2, a, atol=1e-15)


def test_bounds_of_a_mesh_file_are_its_box(tmp_path):
    s = mesh_surface(tmp_path, smooth=True)
    np.testing.assert_array_equal(KINDS["mesh"].bounds(s.geometry),
                                  [[(-1.0, -1.0, -1.0), (2.0, 0.0, 0.0), (0.0, 2.0, 0.0), (0.0, 0.0, 2.0)]])


@pytest.mark.parametrize("name", sorted(GRID_SURFACES))
@pytest.mark.parametrize("resolution", [(1, 1), (7, 5)])
def test_mesh_size_is_what_back_projection_gets(name, resolution):
    s = grid_surface(name, resolution)
    m = surface_mesh(s)
    assert KINDS[name].mesh_size(s.geometry, s.resolution) == (m.pos.shape[0], m.tris.shape[0])


def test_mesh_size_without_caps():
    s = grid_surface("cylinder", caps=False)
    m = surface_mesh(s)
    assert KINDS["cylinder"].mesh_size(s.geometry, s.resolution) == (m.pos.shape[0], m.tris.shape[0])


@pytest.mark.parametrize("smooth", [True, False])
def test_mesh_size_of_a_mesh_file(tmp_path, smooth):
    s = mesh_surface(tmp_path, smooth)
    m = surface_mesh(s)
    assert KINDS["mesh"].mesh_size(s.geometry, s.resolution) == (m.pos.shape[0], m.tris.shape[0])
    assert m.tris.shape[0] == 12 and m.pos.shape[0] == (8 if smooth else 36)


# ---------------------------------------------------------------- no kind names outside the kinds


def kind_name_comparisons(source: str, names=frozenset(KINDS)) -> list[int]:
    """Lines of ``source`` that compare with a kind's name (``kind == "mesh"``,
    ``kind in ("torus", "hair")``, ``match kind: case "box"``), key a dict
    literal by one (``{"box": 6}``) or list kinds by name to compare with
    later (``CLOSED = ("sphere", "box")``)."""
    def named(node):
        if isinstance(node, ast.Constant):
            return node.value in names if isinstance(node.value, str) else False
        if isinstance(node, (ast.Tuple, ast.List, ast.Set)):
            return any(named(e) for e in node.elts)
        return False

    lines = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Compare) and any(named(n) for n in (node.left, *node.comparators)):
            lines.append(node.lineno)
        elif isinstance(node, ast.Dict) and any(k is not None and named(k) for k in node.keys):
            lines.append(node.lineno)
        elif isinstance(node, ast.MatchValue) and named(node.value):
            lines.append(node.lineno)
        elif (isinstance(node, (ast.Tuple, ast.List, ast.Set)) and len(node.elts) >= 2
              and all(isinstance(e, ast.Constant) and named(e) for e in node.elts)):
            lines.append(node.lineno)
    return sorted(set(lines))


def test_kind_name_comparisons_are_found():
    source = """
if s.kind == "mesh": pass
if kind in ("torus", "bezier"): pass
if "hair" != kind: pass
PATCHES = {"box": 6}
match kind:
    case "sphere": pass
Surface("ball", "sphere", {"center": (0, 0, 0), "radius": 1.0})
if kind == "png" or name in ("a", "b"): pass
CLOSED = ("sphere", "box")
NEIGHBOURS = (("sphere", 0.5), ("box", 0.2))
"""
    assert kind_name_comparisons(source) == [2, 3, 4, 5, 7, 10]


def test_kind_names_are_compared_only_in_the_kinds_and_the_field_table():
    found = []
    for package in ("engine", "anim", "tools"):
        for path in sorted((ROOT / package).rglob("*.py")):
            if any(path == a or a in path.parents for a in ALLOWED):
                continue
            for line in kind_name_comparisons(path.read_text(encoding="utf-8")):
                found.append(f"{path.relative_to(ROOT)}:{line}")
    assert found == []
