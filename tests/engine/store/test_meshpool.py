"""The mesh pool: what the trace reads equals a fresh concatenation, exactly."""

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from engine.trace import _refract_kernels as RK
from engine.store._curved_kernels import mid_normals
from engine.store.meshpool import V_COLS, MeshPool, MeshTable, triangle_neighbours
from engine.store.raster import mesh_arrays
from engine.scene import Surface
from engine.kinds.tessellate import tessellate

SURFACES = [
    Surface("a", "sphere", {"center": (0.0, 0.0, -4.0), "radius": 1.0}, (8, 4)),
    Surface("b", "sphere", {"center": (0.5, 0.2, -5.0), "radius": 1.2}, (12, 6)),
    Surface("c", "box", {"center": (-0.6, -0.3, -3.5), "size": (1.0, 0.7, 0.9)}, (2, 2), rotate=(10, 20, 0)),
    Surface("d", "rectangle", {"corner": (-3.0, -2.0, -6.0), "edge_u": (6.0, 0.0, 0.0),
                               "edge_v": (0.0, 4.0, 0.0)}, (3, 2)),
    Surface("f", "torus", {"center": (0.0, 0.0, -4.5), "axis": (0.3, 1.0, 0.0), "major": 1.0,
                           "minor": 0.3}, (10, 5)),
]
# every surface twice: as it is and moved (the same size, other values), plus an empty mesh
MESHES = ([mesh_arrays(tessellate(s)) for s in SURFACES]
          + [mesh_arrays(tessellate(replace(s, translate=(0.2, -0.1, 0.3)))) for s in SURFACES]
          + [mesh_arrays([])])


def _reference(meshes: dict, surfaces: int) -> MeshTable:
    """The concatenation that Renderer.mesh_tables() built, written again."""
    tri_off = np.zeros(max(surfaces, 1), np.int64)
    verts, tris, adj = [], [], []
    nv = nt = 0
    for k in sorted(meshes):
        pos, nrm, uv, t, bend = meshes[k][:5]
        verts.append(np.concatenate([pos, nrm, uv, bend[:, None]], axis=1))
        tris.append(t + nv)
        a = triangle_neighbours(pos, t)
        adj.append(np.where(a >= 0, a + nt, -1))
        tri_off[k] = nt
        nv += pos.shape[0]
        nt += t.shape[0]
    v = np.ascontiguousarray(np.concatenate(verts) if verts else np.zeros((1, V_COLS)))
    t = np.ascontiguousarray(np.concatenate(tris) if tris else np.zeros((1, 3), np.int32), np.int32)
    a = np.ascontiguousarray(np.concatenate(adj) if adj else np.full((1, 3), -1), np.int32)
    n = np.concatenate([RK.face_normals(v, t), mid_normals(v, t)], axis=1)  # the rows written again
    return MeshTable(v, t, n, tri_off, a)


def _assert_same_triangles(pool: MeshPool, meshes: dict) -> None:
    got = pool.table()
    ref = _reference(meshes, max(meshes, default=0) + 1)
    assert got.v.dtype == np.float64 and got.v.shape[1] == V_COLS and got.v.flags.c_contiguous
    assert got.t.dtype == np.int32 and got.t.shape[1] == 3 and got.t.flags.c_contiguous
    assert got.n.dtype == np.float64 and got.n.shape == (got.t.shape[0], RK.N_COLS) and got.n.flags.c_contiguous
    assert got.tri_off.dtype == np.int64 and got.tri_off.size >= max(meshes, default=0) + 1
    assert len(pool) == len(meshes)
    for k, mesh in meshes.items():
        assert k in pool
        nt = mesh.tris.shape[0]
        rows = got.tri_off[k] + np.arange(nt)
        ref_rows = ref.tri_off[k] + np.arange(nt)
        # vertices through the triangles, and face normals: bit for bit
        assert np.array_equal(got.v[got.t[rows]], ref.v[ref.t[ref_rows]])
        assert np.array_equal(got.n[rows], ref.n[ref_rows])
        # edge neighbours: the same triangles (by their offset in the surface)
        assert np.array_equal(got.adj[rows] - np.where(got.adj[rows] >= 0, got.tri_off[k], 0),
                              ref.adj[ref_rows] - np.where(ref.adj[ref_rows] >= 0, ref.tri_off[k], 0))
        assert np.all(got.t[rows] < got.v.shape[0])


OPS = st.lists(st.tuples(st.integers(0, 7), st.integers(-1, len(MESHES) - 1)), max_size=40)


@settings(max_examples=60, deadline=None)
@given(ops=OPS, small=st.booleans())
def test_random_insert_remove_replace_reads_as_a_fresh_concatenation(ops, small):
    # small capacities make the pool grow and compact along the way
    pool = MeshPool(1, 1) if small else MeshPool()
    meshes = {}
    for sid, m in ops:
        if m < 0:  # remove
            if sid in meshes:
                pool.remove(sid)
                del meshes[sid]
            else:
                assert sid not in pool
                with pytest.raises(KeyError):
                    pool.remove(sid)
        else:  # insert, or replace if present
            pool.insert(sid, MESHES[m])
            meshes[sid] = MESHES[m]
        _assert_same_triangles(pool, meshes)
    pool.clear()
    assert len(pool) == 0 and not any(k in pool for k in range(8))
    refill = {sid: MESHES[m] for sid, m in enumerate(range(len(MESHES))[::-3])}
    for sid, mesh in refill.items():
        pool.insert(sid, mesh)
    _assert_same_triangles(pool, refill)


def test_a_same_size_replacement_stays_in_its_own_rows():
    pool = MeshPool()
    for k, mesh in enumerate(MESHES[:5]):
        pool.insert(k, mesh)
    before = pool.table()
    off = int(before.tri_off[2])
    others = {k: (int(before.tri_off[k]), before.n[before.tri_off[k]].copy()) for k in (0, 1, 3, 4)}
    pool.insert(2, MESHES[5 + 2])  # moved: the same size
    assert int(pool.table().tri_off[2]) == off
    pool.remove(2)
    pool.insert(2, MESHES[2])  # removed, then back: into the slots it left
    after = pool.table()
    assert int(after.tri_off[2]) == off
    assert after.v is not None and after.v.base is before.v.base  # no reallocation
    for k, (o, n0) in others.items():  # the other surfaces were not moved or rewritten
        assert int(after.tri_off[k]) == o and np.array_equal(after.n[o], n0)
    _assert_same_triangles(pool, {0: MESHES[0], 1: MESHES[1], 2: MESHES[2], 3: MESHES[3], 4: MESHES[4]})


def test_growth_is_amortised():
    pool = MeshPool(1, 1)
    rng = np.random.default_rng(3)
    for step in range(400):
        pool.insert(int(rng.integers(0, 12)), MESHES[int(rng.integers(0, len(MESHES)))])
        if step % 3 == 0:
            k = int(rng.integers(0, 12))
            if k in pool:
                pool.remove(k)
    # doubling: compactions grow with the log of the rows, not with the steps
    assert pool.compactions < 30
    assert pool.nbytes < 8 * 4 * sum(m[0].nbytes + m[3].nbytes * 3 for m in MESHES[:5]) + (1 << 12)


def test_table_of_an_empty_pool_has_a_row_and_a_surface():
    t = MeshPool().table()
    assert t.v.shape == (1, V_COLS) and t.t.shape == (1, 3) and t.n.shape == (1, RK.N_COLS) and t.tri_off.shape == (1,)


def test_negative_surface_index_is_refused():
    with pytest.raises(ValueError, match="surface index must be >= 0, got -1"):
        MeshPool().insert(-1, MESHES[0])


def test_triangle_neighbours_join_a_closed_surface_across_its_seam_and_patches():
    # a sphere's grid repeats its seam's and poles' vertices; a box is six patches
    for s in (SURFACES[0], SURFACES[2], SURFACES[4]):
        pos, _, _, t = mesh_arrays(tessellate(s))[:4]
        adj = triangle_neighbours(pos, t)
        area = np.linalg.norm(np.cross(pos[t[:, 1]] - pos[t[:, 0]], pos[t[:, 2]] - pos[t[:, 0]]), axis=1)
        real = area > 1e-12 * area.max()
        assert (adj[real] >= 0).all()  # closed: every edge of a real triangle has its neighbour
        for e in range(3):  # symmetric: my neighbour across e has me as a neighbour
            n = adj[:, e]
            ok = n >= 0
            assert (adj[n[ok]] == np.nonzero(ok)[0][:, None]).any(axis=1).all()
    # an open rectangle: its border edges have none
    pos, _, _, t = mesh_arrays(tessellate(SURFACES[3]))[:4]
    assert (triangle_neighbours(pos, t) < 0).sum() == 2 * (3 + 2)


@settings(max_examples=40, deadline=None)
@given(ops=st.lists(st.tuples(st.lists(st.tuples(st.integers(0, 7), st.integers(0, len(MESHES) - 1)), max_size=5),
                              st.lists(st.integers(0, 7), max_size=2)), max_size=8),
       small=st.booleans())
def test_batches_inserted_at_once_read_as_a_fresh_concatenation(ops, small):
    """insert_many (a full build's one block of rows, surfaces replaced in
    it) between removals: the same triangles as a fresh concatenation, and
    the free rows meet no pixel (they are zero)."""
    from engine.store.raster import MeshBatch

    pool = MeshPool(1, 1) if small else MeshPool()
    meshes = {}
    for inserts, removals in ops:
        chosen = dict(inserts)  # one mesh per surface in a batch
        sids = sorted(chosen)
        parts = [MESHES[chosen[k]] for k in sids]
        nv = np.array([m.pos.shape[0] for m in parts], np.int64)
        base = np.cumsum(nv) - nv
        cat = [np.concatenate([getattr(m, f) for m in parts]) if parts else getattr(MESHES[-1], f)
               for f in ("pos", "nrm", "uv")]
        tris = np.concatenate([m.tris + b for m, b in zip(parts, base)]) if parts else MESHES[-1].tris
        bend = np.concatenate([m.bend for m in parts]) if parts else MESHES[-1].bend
        mids = np.concatenate([m.mids for m in parts]) if parts else MESHES[-1].mids
        pool.insert_many(sids, MeshBatch(type(MESHES[0])(*cat, tris.astype(np.int32), bend, mids), nv,
                                         np.array([m.tris.shape[0] for m in parts], np.int64)))
        meshes.update({k: MESHES[chosen[k]] for k in sids})
        for k in removals:
            if k in meshes:
                pool.remove(k)
                del meshes[k]
        _assert_same_triangles(pool, meshes)
        _, t, _, _ = pool.rows()
        held = np.zeros(t.shape[0], bool)
        for k, slot in pool._slots.items():
            held[slot.t0:slot.t0 + slot.nt] = True
        assert not t[~held].any()
        sids_, t0, nt = pool.runs()
        assert sorted(sids_.tolist()) == sorted(meshes) and np.all(np.diff(t0) >= 0)
