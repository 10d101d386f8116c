"""Full builds batch their surfaces (issue 32): every batched step equals the
per-surface step it replaces, bit for bit, and a batched full build equals
the store, mesh pool, light stores and image built surface by surface."""

from dataclasses import replace
from pathlib import Path

import numba
import numpy as np
import pytest

from engine.kinds.tessellate import tessellate, tessellate_many
from engine.render import Renderer
from engine.scene import Camera, Light, Material, Scene, Surface
from engine.scene.loader import load_scene
from engine.scene.timeline import evaluate
from engine.store.meshpool import neighbours_many, triangle_neighbours
from engine.store.raster import batch_mesh, surface_mesh, surface_meshes

ROOT = Path(__file__).resolve().parents[3]
GLASS = Material(color=(0.8, 0.9, 1.0), opacity=0.25, ior=1.45)


def _bits(a: np.ndarray) -> np.ndarray:
    """An array's bytes as integers: equal only if every bit is (-0.0 is not 0.0)."""
    a = np.ascontiguousarray(a)
    return a.view(np.uint64) if a.dtype == np.float64 else a


def _assert_same(a: np.ndarray, b: np.ndarray, what: str) -> None:
    assert a.shape == b.shape and np.array_equal(_bits(a), _bits(b)), what


def _surfaces() -> list:
    """Surfaces of every kind: the scene files' and random spheres and boxes
    of several resolutions, with and without transforms."""
    out = []
    for name in ("paper_solids.toml", "editing.toml", "coloured_glass.toml", "meshes/gem.toml"):
        out += list(evaluate(load_scene(ROOT / "scenes" / name), 0.0).surfaces)
    rng = np.random.default_rng(7)
    for k in range(24):
        turn = tuple(float(x) for x in rng.normal(size=3) * 40.0) if k % 2 else (0.0, 0.0, 0.0)
        out.append(Surface(f"ball{k}", "sphere", {"center": tuple(rng.normal(size=3)),
                                                  "radius": float(rng.uniform(0.1, 2.0))},
                           (int(rng.integers(3, 30)), int(rng.integers(2, 16))), rotate=turn,
                           scale=(1.0, 2.0, 0.5) if k % 3 == 0 else (1.0, 1.0, 1.0)))
        out.append(Surface(f"box{k}", "box", {"center": tuple(rng.normal(size=3)),
                                              "size": tuple(float(x) for x in rng.uniform(0.1, 2.0, 3))},
                           (int(rng.integers(1, 5)), int(rng.integers(1, 5))), rotate=turn,
                           translate=(0.5, 0.0, -1.0) if k % 3 else (0.0, 0.0, 0.0)))
    return out


SURFACES = _surfaces()


def test_the_surfaces_cover_every_kind_with_a_grid_and_a_mesh():
    kinds = {s.kind for s in SURFACES}
    assert {"sphere", "box", "rectangle", "cylinder", "torus", "mesh"} <= kinds


def test_tessellate_many_gives_each_surfaces_own_patches():
    grid = [s for s in SURFACES if s.kind != "mesh"]
    for s, patches in zip(grid, tessellate_many(grid)):
        ref = tessellate(s)
        assert len(patches) == len(ref), s.id
        for p, q in zip(patches, ref):
            for a, b in zip(p, q):
                _assert_same(a, b, s.id)


def test_a_batch_of_meshes_is_each_surfaces_mesh():
    batch = surface_meshes(SURFACES)
    assert batch.nv.sum() == batch.mesh.pos.shape[0] and batch.nt.sum() == batch.mesh.tris.shape[0]
    for k, s in enumerate(SURFACES):
        got, ref = batch_mesh(batch, k), surface_mesh(s)
        for name in ("pos", "nrm", "uv", "tris", "bend", "mids"):
            _assert_same(getattr(got, name), getattr(ref, name), f"{s.id}: {name}")


def test_neighbours_of_a_batch_are_each_surfaces_own():
    batch = surface_meshes(SURFACES)
    adj = neighbours_many(batch.mesh.pos, batch.mesh.tris, batch.nv, batch.nt)
    t0 = np.cumsum(batch.nt) - batch.nt
    for k, s in enumerate(SURFACES):
        m = batch_mesh(batch, k)
        got = adj[t0[k]:t0[k] + batch.nt[k]]
        assert np.array_equal(np.where(got >= 0, got - t0[k], -1), triangle_neighbours(m.pos, m.tris)), s.id
    assert (adj >= 0).any()


def _einsum_mid_normals(v, tris):
    """The midpoint normals as the numpy code before the kernel wrote them
    (engine.store._curved_kernels.mid_normals: the same bits)."""
    tris = np.asarray(tris, np.int64)
    out = np.zeros((tris.shape[0], 9))
    bend = v[tris, 8]
    curved = (bend > 0.0).any(axis=1)
    t = tris[curved]
    pos, nrm, bend = v[t, 0:3], v[t, 3:6], v[t, 8]
    for m, (i, j) in enumerate(((0, 1), (1, 2), (2, 0))):
        lam = np.zeros(3)
        lam[i] = lam[j] = 0.5
        p = 0.5 * (pos[:, i] + pos[:, j])
        s = bend * np.einsum("ckd,ckd->ck", p[:, None, :] - pos, nrm)
        tangents = []
        for e in ((-1.0, 1.0, 0.0), (-1.0, 0.0, 1.0)):
            e = np.asarray(e)
            d = np.einsum("k,ckd->cd", e, pos)
            w = e[None, :] * s + lam[None, :] * bend * np.einsum("cd,ckd->ck", d, nrm)
            tangents.append(d - np.einsum("ck,ckd->cd", w, nrm))
        g = np.cross(tangents[0], tangents[1])
        q = nrm[:, i] + nrm[:, j]
        gl = np.linalg.norm(g, axis=1)
        gl = np.where(np.einsum("cd,cd->c", g, q) < 0.0, -gl, gl)
        ok = gl != 0.0
        g = np.where(ok[:, None], g / np.where(ok, gl, 1.0)[:, None], q)
        out[np.flatnonzero(curved), 3 * m:3 * m + 3] = g
    return out


def test_midpoint_normals_keep_the_numbers_numpy_gave():
    from engine.store._curved_kernels import mid_normals
    from engine.store.raster import vertex_rows

    batch = surface_meshes(SURFACES)
    v = vertex_rows(batch.mesh)
    assert batch.mesh.bend.any()
    _assert_same(mid_normals(v, batch.mesh.tris), _einsum_mid_normals(v, batch.mesh.tris), "midpoint normals")


# -- the renderer's full build against the per-surface path --------------------------

def _scene(shadows=True, width=96, height=72, lights=None) -> Scene:
    floor = Surface("floor", "rectangle", {"corner": (-4.0, 0.0, 3.0), "edge_u": (8.0, 0.0, 0.0),
                                           "edge_v": (0.0, 0.0, -8.0)}, (2, 2),
                    material=Material(color=(0.9, 0.9, 0.8), shading="lambert"))
    surfaces = [floor]
    rng = np.random.default_rng(3)
    for k in range(14):
        x, z = rng.uniform(-2.5, 2.5), rng.uniform(-3.0, 1.0)
        material = GLASS if k % 4 == 1 else Material(color=tuple(float(c) for c in rng.uniform(0.2, 1.0, 3)))
        if k % 3 == 0:
            surfaces.append(Surface(f"box{k}", "box", {"center": (x, 0.3, z), "size": (0.5, 0.6, 0.4)}, (2, 2),
                                    rotate=(0.0, 25.0 * k, 0.0), material=material))
        elif k % 3 == 1:
            surfaces.append(Surface(f"ball{k}", "sphere", {"center": (x, 0.4, z), "radius": 0.35}, (16, 8),
                                    material=material))
        else:
            surfaces.append(Surface(f"ring{k}", "torus", {"center": (x, 0.3, z), "axis": (0.2, 1.0, 0.0),
                                                          "major": 0.3, "minor": 0.1}, (12, 6), material=material))
    if lights is None:
        lights = (Light(direction=(-1.0, -2.0, -0.5)), Light(kind="point", position=(1.5, 3.0, 2.0), intensity=0.6))
    return Scene(camera=Camera(eye=(0.0, 2.2, 5.0), look_at=(0.0, 0.3, -0.8), fov=50.0, width=width,
                               height=height), surfaces=tuple(surfaces), lights=lights, shadows=shadows,
                 shadow_resolution=128, background=(0.2, 0.3, 0.5), guard_band=0.1)


def _state(r: Renderer):
    """What a renderer holds, as numbers that do not depend on where rows sit."""
    table = r.mesh_tables()
    meshes = {}
    for k in r.meshes._slots:
        rows = table.tri_off[k] + np.arange(r.meshes._slots[k].nt)
        adj = table.adj[rows]
        meshes[k] = (_bits(table.v[table.t[rows]]), _bits(table.n[rows]),
                     np.where(adj >= 0, adj - table.tri_off[k], -1))
    return r.store.digest(), None if r.shadows is None else r.shadows.store.digest(), meshes


def _assert_same_renderers(a: Renderer, b: Renderer) -> None:
    sa, sb = _state(a), _state(b)
    assert sa[0] == sb[0], "the camera's stores differ"
    assert sa[1] == sb[1], "the light stores differ"
    assert sa[2].keys() == sb[2].keys()
    for k in sa[2]:
        for x, y in zip(sa[2][k], sb[2][k]):
            assert np.array_equal(x, y), f"surface {k}'s mesh rows differ"
    _assert_same(a.render(full=True), b.render(full=True), "the images differ")


@pytest.mark.parametrize("shadows", [True, False])
def test_a_full_build_equals_inserting_each_surface_in_any_order(shadows):
    # a point light's faces do not depend on the surfaces: each insert is one surface's
    scene = _scene(shadows, lights=(Light(kind="point", position=(1.5, 3.0, 2.0)),))
    full = Renderer(scene)
    assert full.last_update.tessellated == tuple(range(len(scene.surfaces)))
    hidden = replace(scene, surfaces=tuple(replace(s, visible=False) for s in scene.surfaces))
    one_by_one = Renderer(hidden)
    builds = one_by_one.shadows.rebuilds if shadows else 0
    for k in np.random.default_rng(1).permutation(len(scene.surfaces)):
        one_by_one.update_surface(int(k), scene.surfaces[k])
    one_by_one.set_tables(scene)
    assert (one_by_one.shadows.rebuilds if shadows else 0) == builds  # the light store's own inserts
    _assert_same_renderers(full, one_by_one)


def test_replacing_every_surface_equals_a_full_build():
    """Directional and point lights: each surface taken out and put back
    alone (the per-surface path of the store, the mesh pool and every light
    face) gives what the batched build gave."""
    scene = _scene()
    full = Renderer(scene)
    again = Renderer(scene)
    builds = again.shadows.rebuilds
    for k in np.random.default_rng(2).permutation(len(scene.surfaces)):
        again.update_surface(int(k), scene.surfaces[k])
    assert again.shadows.rebuilds == builds and again.shadows.faces.shape[0] == 7
    _assert_same_renderers(full, again)


def test_a_full_build_is_the_same_on_one_thread():
    scene = _scene()
    threads = numba.get_num_threads()
    two = Renderer(scene)
    numba.set_num_threads(1)
    try:
        one = Renderer(scene)
        _assert_same_renderers(two, one)
    finally:
        numba.set_num_threads(threads)


def test_a_camera_move_keeps_the_meshes_and_equals_a_fresh_build():
    scene = _scene()
    r = Renderer(scene)
    # the pool gets holes and a new order: two surfaces replaced by other sizes
    for k in (3, 8):
        r.update_surface(k, replace(scene.surfaces[k], resolution=(5, 3)))
    moved = replace(scene, camera=replace(scene.camera, eye=(1.0, 2.6, 4.6)),
                    surfaces=tuple(replace(s, resolution=(5, 3)) if k in (3, 8) else s
                                   for k, s in enumerate(scene.surfaces)))
    update = r.update(moved, [])
    assert update.rebuilt and update.surfaces == tuple(range(len(scene.surfaces)))
    assert update.tessellated == (3, 8)  # new surface objects; the others kept their meshes
    _assert_same_renderers(r, Renderer(moved))


def test_a_rebuild_drops_the_meshes_of_hidden_and_removed_surfaces():
    scene = _scene(shadows=False)
    r = Renderer(scene)
    fewer = replace(scene, surfaces=tuple(replace(s, visible=False) if k == 2 else s
                                          for k, s in enumerate(scene.surfaces[:-3])))
    r.update(fewer)
    assert set(r.meshes._slots) == set(range(len(fewer.surfaces))) - {2}
    _assert_same_renderers(r, Renderer(fewer))
