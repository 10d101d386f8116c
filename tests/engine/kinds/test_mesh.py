"""kind = "mesh" (engine/kinds/meshfile.py): files, placement, exactness against the
parametric kinds, incremental frames, the cache and the open-edge warning.

Exactness: a mesh file holding the parametric box's own tessellation at
resolution (1, 1) -- its 24 vertices (4 per face, each face's (i, j) grid
order), their normals and (u, v), and its 12 triangles in its order (per face
``(v00, v10, v11), (v00, v11, v01)``) -- is the same surface to the engine,
bit for bit: the same world vertices (the transform is the same elementwise
expression), the same triangle order (a point's index within its surface
and its triangle index are part of the store's digest), so the same points.
What that requires of the file: positions written so that they read back to
the same floats (``repr``), normals already unit (the loader normalises them;
axis vectors stay exact), texture coordinates in [0, 1] (kept as they are:
1 stays 1, as the box's last grid line), and the box's triangle order and
corner order.
"""

from __future__ import annotations

import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from conftest import to8
from engine.scene.loader import load_scene, validate_scene
from engine.kinds.meshfile import MeshWarning, count_open_edges, object_arrays, read_mesh, wrap_uv
from engine.store.raster import mesh_arrays, surface_mesh
from engine.reference import render_reference
from engine.render import Renderer
from engine.scene import Camera, Checker, Key, Light, Material, Scene, Surface
from engine.kinds.tessellate import tessellate
from engine.scene.timeline import evaluate
from scenes.meshes.make_meshes import write_ply

ROOT = Path(__file__).resolve().parents[3]
MESHES = ROOT / "scenes" / "meshes"
BOX = {"center": (0.1, -0.2, 0.05), "size": (1.2, 0.9, 0.7)}
TRANSFORM = dict(scale=(1.1, 0.9, 1.3), rotate=(12.0, -27.0, 8.0), translate=(0.2, 0.1, -0.3), pivot=(0.1, 0.0, 0.0))
MATERIAL = Material(color=(0.9, 0.8, 0.7), checker=Checker((4, 4), (0.1, 0.2, 0.3)))


def _box_file(tmp_path) -> Path:
    """The parametric box's tessellation at (1, 1), in object space, as a PLY file."""
    pos, nrm, uv, tris = mesh_arrays(tessellate(Surface("b", "box", BOX, (1, 1))))[:4]
    path = tmp_path / "box.ply"
    write_ply(path, pos, tris.tolist(), normals=nrm, uv=uv)
    return path


def _scene(surfaces, width=96, height=72) -> Scene:
    return validate_scene(Scene(
        camera=Camera(eye=(1.8, 1.4, 3.2), look_at=(0.0, 0.0, 0.0), width=width, height=height),
        lights=(Light(direction=(-0.5, -1.0, -0.6)),), surfaces=tuple(surfaces), background=(0.2, 0.3, 0.5)))


def _floor():
    return Surface("floor", "rectangle", {"corner": (-3.0, -0.8, 3.0), "edge_u": (6.0, 0.0, 0.0),
                                          "edge_v": (0.0, 0.0, -6.0)}, (2, 2),
                   material=Material(shading="lambert", checker=Checker((12, 12), (0.1, 0.1, 0.1))))


def _pair(tmp_path, material=MATERIAL, **transform):
    """(scene with the parametric box, scene with its mesh file), same transform and material."""
    box = Surface("b", "box", BOX, (1, 1), material=material, **transform)
    mesh = Surface("b", "mesh", {"path": str(_box_file(tmp_path))}, material=material, **transform)
    return _scene([_floor(), box]), _scene([_floor(), mesh])


# -- exactness ------------------------------------------------------------------


def test_box_file_places_the_box_arrays_exactly(tmp_path):
    box_scene, mesh_scene = _pair(tmp_path, **TRANSFORM)
    want = mesh_arrays(tessellate(box_scene.surfaces[1]))
    got = surface_mesh(mesh_scene.surfaces[1])
    for a, b in zip(want, got):
        assert a.dtype == b.dtype and np.array_equal(a, b)


@pytest.mark.parametrize("hit_test", ["paper", "surfel"])
@pytest.mark.parametrize("opacity", [1.0, 0.0])
def test_box_file_gives_the_box_points_exactly(tmp_path, opacity, hit_test):
    box_scene, mesh_scene = _pair(tmp_path, replace(MATERIAL, opacity=opacity), **TRANSFORM)
    a, b = Renderer(box_scene, hit_test), Renderer(mesh_scene, hit_test)
    assert a.store.npoints > 1000
    assert a.store.digest() == b.store.digest()
    ca, cb = a.store.canonical(), b.store.canonical()
    assert all(np.array_equal(ca[k], cb[k]) for k in ca)
    assert np.array_equal(a.render(), b.render())


def test_flat_box_from_eight_vertices_has_the_box_points_but_uv(tmp_path):
    """smooth = false: each triangle's own vertices carry its face normal, so
    an 8-vertex box of quads (fanned as the box's grid quads are split) has
    exactly the parametric box's positions and normals; (u, v) are 0 (the
    file has none)."""
    box = Surface("b", "box", BOX, (1, 1), material=MATERIAL, **TRANSFORM)
    pos = mesh_arrays(tessellate(Surface("b", "box", BOX, (1, 1))))[0]  # object space
    corners, weld = np.unique(pos, axis=0, return_inverse=True)
    assert len(corners) == 8
    quads = weld.reshape(-1)[np.arange(24).reshape(6, 2, 2)].reshape(6, 4)[:, [0, 2, 3, 1]]  # (v00, v10, v11, v01)
    path = tmp_path / "box8.off"
    path.write_text("OFF\n8 6 0\n" + "".join(" ".join(repr(float(x)) for x in p) + "\n" for p in corners)
                    + "".join("4 " + " ".join(str(int(i)) for i in q) + "\n" for q in quads))
    mesh = Surface("b", "mesh", {"path": str(path), "smooth": False}, material=MATERIAL, **TRANSFORM)
    want, got = mesh_arrays(tessellate(box)), surface_mesh(mesh)
    assert np.array_equal(want[0][want[3]], got[0][got[3]])
    assert np.array_equal(want[1][want[3]], got[1][got[3]])
    assert not got[2].any()
    a, b = Renderer(_scene([box])), Renderer(_scene([mesh]))
    ca, cb = a.store.canonical(), b.store.canonical()
    assert all(np.array_equal(ca[k], cb[k]) for k in ca if k != "uv")
    assert not cb["uv"].any()


def test_other_kinds_still_tessellate_as_before():
    s = Surface("s", "sphere", {"center": (0.0, 0.0, 0.0), "radius": 1.0}, (8, 4), **TRANSFORM)
    for a, b in zip(mesh_arrays(tessellate(s)), surface_mesh(s)):
        assert np.array_equal(a, b)
    with pytest.raises(ValueError, match="no \\(u, v\\) grid"):
        tessellate(Surface("m", "mesh", {"path": str(MESHES / "gem.ply")}))


# -- normals and uv ---------------------------------------------------------------


def test_smooth_normals_are_area_weighted_face_normals(tmp_path):
    # a vertex shared by a big and a small triangle of different planes
    pos = np.array([[0, 0, 0], [2, 0, 0], [0, 2, 0], [0, 0, 0.5]], np.float64)
    faces = [[0, 1, 2], [0, 3, 1]]
    path = tmp_path / "two.ply"
    write_ply(path, pos, faces)
    _, nrm, uv, tris = object_arrays(path, smooth=True)
    big = np.array([0.0, 0.0, 4.0])  # (p1 - p0) x (p2 - p0), twice the area
    small = np.cross(pos[3] - pos[0], pos[1] - pos[0])
    want = (big + small) / np.linalg.norm(big + small)
    np.testing.assert_allclose(nrm[0], want, atol=1e-15)
    np.testing.assert_allclose(nrm[2], [0.0, 0.0, 1.0], atol=1e-15)
    assert not uv.any() and tris.tolist() == faces
    fpos, fnrm, _, ftris = object_arrays(path, smooth=False)
    assert fpos.shape == (6, 3) and ftris.tolist() == [[0, 1, 2], [3, 4, 5]]
    np.testing.assert_allclose(fnrm[3:], np.broadcast_to(small / np.linalg.norm(small), (3, 3)), atol=1e-15)


def test_polygons_are_fanned_in_file_order(tmp_path):
    path = tmp_path / "poly.off"
    path.write_text("OFF\n# a pentagon and a triangle\n6 2 0\n0 0 0\n1 0 0\n1.5 1 0\n0.5 1.5 0\n-0.5 1 0\n"
                    "0 0 -1\n5 0 1 2 3 4\n3 0 5 1\n")
    assert read_mesh(path).faces.tolist() == [[0, 1, 2], [0, 2, 3], [0, 3, 4], [0, 5, 1]]


def test_texture_coordinates_modulo_one():
    uv = np.array([[0.0, 1.0], [0.25, 1.5], [-0.25, 2.0], [3.0, 0.5]])
    assert wrap_uv(uv).tolist() == [[0.0, 1.0], [0.25, 0.5], [0.75, 0.0], [0.0, 0.5]]


def test_obj_with_normals_and_uv(tmp_path):
    path = tmp_path / "quad.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\n"
                    "vn 0 0 2\nvn 0 0 1\nvn 0 0 1\nvn 0 0 1\nf 1/1/1 2/2/2 3/3/3 4/4/4\n")
    m = read_mesh(path)
    assert m.faces.tolist() == [[0, 1, 2], [0, 2, 3]]
    assert m.uv.tolist() == [[0, 0], [1, 0], [1, 1], [0, 1]] and m.has_uv
    assert m.normals.tolist() == [[0, 0, 1]] * 4
    assert m.open_edges == 4


def test_stl_is_read(tmp_path):
    import meshio

    pos, faces = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], np.float64), \
        np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    meshio.write_points_cells(tmp_path / "tet.stl", pos, [("triangle", faces)], binary=True)
    m = read_mesh(tmp_path / "tet.stl")
    assert m.faces.shape == (4, 3) and m.open_edges == 0


def test_open_edges_count_borders_and_inconsistent_winding():
    pos = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], np.float64)
    assert count_open_edges(pos, np.array([[0, 1, 2], [0, 2, 3]])) == 4  # a square: its border
    assert count_open_edges(pos, np.array([[0, 1, 2], [0, 3, 2]])) == 5  # the diagonal wound alike
    gem = read_mesh(MESHES / "gem.ply")
    assert gem.open_edges == 0 and gem.faces.shape == (30, 3)


# -- files that cannot be used, and the warning -----------------------------------------


def _mesh_scene(path, opacity=1.0, keys=()):
    return Scene(surfaces=(Surface("m", "mesh", {"path": str(path)}, material=Material(opacity=opacity),
                                   keys=keys),))


def test_transparent_open_mesh_warns_with_its_open_edges(tmp_path):
    path = tmp_path / "open.off"
    path.write_text("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n")
    with pytest.warns(MeshWarning, match='surface "m": path ".*open.off" is transparent but not closed '
                                         'and consistently wound: 3 open edges'):
        validate_scene(_mesh_scene(path, opacity=0.5))
    with pytest.warns(MeshWarning, match="3 open edges"):  # transparent at a key only
        validate_scene(_mesh_scene(path, keys=(Key(1.0, {"material.opacity": 0.2}),)))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        validate_scene(_mesh_scene(path))  # opaque: an open mesh is fine
        validate_scene(_mesh_scene(MESHES / "gem.ply", opacity=0.0))  # closed


def test_second_load_does_not_read_the_file(tmp_path, monkeypatch):
    import meshio.ply

    path = _box_file(tmp_path)
    calls = []
    real = meshio.ply.read
    monkeypatch.setattr(meshio.ply, "read", lambda p: calls.append(p) or real(p))
    scene = _scene([Surface("b", "mesh", {"path": str(path)}, keys=(Key(1.0, {"translate": (0.5, 0.0, 0.0)}),))])
    renderer = Renderer(evaluate(scene, 0.0))
    for t in (0.25, 0.5):
        renderer.update(evaluate(scene, t), [0])
    validate_scene(scene)
    assert len(calls) == 1
    path.write_text(path.read_text() + "\n")  # a changed file (size, time) is read again
    read_mesh(path)
    assert len(calls) == 2


def test_mesh_kind_in_a_scene_file(tmp_path):
    scene = load_scene(ROOT / "scenes" / "meshes" / "gem.toml")
    gem = scene.surfaces[1]
    assert gem.kind == "mesh" and Path(gem.geometry["path"]) == MESHES / "gem.ply"
    assert gem.geometry["smooth"] is False and scene.surfaces[2].geometry["smooth"] is True


# -- incremental frames and the reference ------------------------------------------------


def test_moving_mesh_incremental_equals_full(tmp_path):
    """Renderer.update with a keyed translate and rotate (the driver's path):
    store digest and image equal a fresh renderer's at every frame."""
    gem = Surface("gem", "mesh", {"path": str(MESHES / "gem.ply"), "smooth": False}, scale=(0.6, 0.6, 0.6),
                  material=Material(opacity=0.0, ior=1.6),
                  keys=(Key(1.0, {"translate": (0.4, 0.1, -0.2), "rotate": (0.0, 40.0, 10.0)}),))
    ball = Surface("ball", "mesh", {"path": str(MESHES / "icosphere.ply")}, scale=(0.3, 0.3, 0.3),
                   translate=(-0.7, 0.0, 0.2), material=Material(color=(0.3, 0.5, 0.9)))
    scene = _scene([_floor(), gem, ball])
    renderer = Renderer(evaluate(scene, 0.0))
    renderer.render()
    for t in (0.2, 0.45, 1.0):
        state = evaluate(scene, t)
        update = renderer.update(state, [1])
        assert not update.rebuilt and update.surfaces == (1,)
        image = renderer.render()
        fresh = Renderer(state)
        assert renderer.store.digest() == fresh.store.digest()
        assert np.array_equal(image, fresh.render())


def test_reference_traces_the_engine_triangles(tmp_path):
    """The exact tracer on the box file (its 12 triangles, through the BVH)
    agrees with the analytic box (six rectangles) to rounding."""
    box_scene, mesh_scene = _pair(tmp_path, replace(MATERIAL, opacity=0.3))
    ref_mesh = render_reference(mesh_scene)
    ref_box = render_reference(box_scene)
    assert (ref_mesh.hit_surface == ref_box.hit_surface).mean() > 0.99
    assert (np.abs(to8(ref_mesh.image) - to8(ref_box.image)).max(axis=-1) <= 1).mean() > 0.99


def test_reference_bvh_matches_a_linear_scan():
    """Nearest hits through the BVH equal a scan of every triangle, on the icosphere."""
    from engine.reference import _kernels as K
    from engine.reference import build_tables

    scene = _scene([Surface("ball", "mesh", {"path": str(MESHES / "icosphere.ply")}, translate=(0.1, 0.0, 0.0))])
    tables = build_tables(scene)
    geometry = tables.geometry
    assert geometry.node_i.shape[0] > 100
    rng = np.random.default_rng(7)
    for _ in range(200):
        o = rng.normal(size=3) * 3.0
        d = rng.normal(size=3) * 0.2 - o
        d /= np.linalg.norm(d)
        t = K.nearest(geometry, tuple(o), tuple(d), 1e-9)[0]
        best = np.inf
        for k in range(geometry.tri.shape[0]):
            best = min(best, K._hit_triangle(geometry.tri, k, *o, *d, 1e-9, np.inf)[0])
        assert t == best
