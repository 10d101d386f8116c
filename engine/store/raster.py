"""Back-projection of tessellated surfaces into store points (paper 1.2).

Each quad (i, j), (i+1, j), (i+1, j+1), (i, j+1) of a patch grid is split
along its (i, j)-(i+1, j+1) diagonal into two triangles; every store pixel
whose centre ray meets a triangle gets one point, the exact intersection of
that ray with the triangle, with normal and (u, v) interpolated from the
vertices (see ``engine/store/_raster_kernels.py`` for the watertight rule).
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np

from engine.store import _raster_kernels as K
from engine.jit import split_run
from engine.store._curved_kernels import V_COLS, mid_normals
from engine.store._raster_kernels import Triangles
from engine.camera import NEAR, View, ViewArrays
from engine.kinds import kind_of
from engine.store.pointstore import PointBatch, empty_batch
from engine.kinds.tessellate import CURVED, Mesh, tessellate, tessellate_many

#: Fewest triangles per thread of the back-projection kernels (``split_run``):
#: one, as one triangle of a floor may cover half the image (8 ms to emit).
GRAIN = 1


def _grid_triangles(nu: int, nv: int, base: int) -> np.ndarray:
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    v00 = base + i * (nv + 1) + j
    v10 = v00 + (nv + 1)
    v11 = v10 + 1
    v01 = v00 + 1
    t1 = np.stack([v00, v10, v11], axis=-1)
    t2 = np.stack([v00, v11, v01], axis=-1)
    return np.stack([t1, t2], axis=2).reshape(-1, 3)


def mesh_arrays(patches) -> Mesh:
    """Flatten patch grids into one :class:`engine.kinds.tessellate.Mesh`.

    A patch whose normals all agree is flat: its vertices get ``bend`` 0,
    so its points stay on its triangles bit for bit; a curved patch's get
    :data:`engine.kinds.tessellate.CURVED`.
    """
    if not patches:
        return Mesh(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros((0, 2)), np.zeros((0, 3), np.int32),
                    np.zeros(0), np.zeros((0, 9)))
    pos, nrm, uv, tris, bend = [], [], [], [], []
    base = 0
    template = {}  # one triangle grid per patch shape, offset per patch
    for p in patches:
        nu, nv = p.positions.shape[0] - 1, p.positions.shape[1] - 1
        pos.append(p.positions.reshape(-1, 3))
        normals = p.normals.reshape(-1, 3)
        nrm.append(normals)
        uv.append(p.uv.reshape(-1, 2))
        flat = bool(np.all(normals == normals[0]))
        bend.append(np.full(normals.shape[0], 0.0 if flat else CURVED))
        if (nu, nv) not in template:
            template[nu, nv] = _grid_triangles(nu, nv, 0)
        tris.append(template[nu, nv] + base)
        base += (nu + 1) * (nv + 1)
    pos, nrm = np.ascontiguousarray(np.concatenate(pos), np.float64), np.ascontiguousarray(np.concatenate(nrm), np.float64)
    uv, bend = np.ascontiguousarray(np.concatenate(uv), np.float64), np.ascontiguousarray(np.concatenate(bend), np.float64)
    tris = np.ascontiguousarray(np.concatenate(tris), np.int32)
    return with_mids(Mesh(pos, nrm, uv, tris, bend, np.zeros((tris.shape[0], 9))))


def vertex_rows(mesh: Mesh) -> np.ndarray:
    """(V, V_COLS) float64: the mesh's vertices as rows of position, normal,
    (u, v) and bend (``engine.store.meshpool.MeshTable.v``'s layout)."""
    out = np.empty((mesh.pos.shape[0], V_COLS))
    out[:, 0:3], out[:, 3:6], out[:, 6:8], out[:, 8] = mesh.pos, mesh.nrm, mesh.uv, mesh.bend
    return out


def with_mids(mesh: Mesh) -> Mesh:
    """``mesh`` with its curved triangles' edge-midpoint normals filled in."""
    if not mesh.bend.any():
        return mesh
    return mesh._replace(mids=mid_normals(vertex_rows(mesh), mesh.tris))


def surface_mesh(surface):
    """One surface's :class:`engine.kinds.tessellate.Mesh` in world space.

    A parametric kind's are :func:`mesh_arrays` of its tessellation
    (:func:`engine.kinds.tessellate.tessellate`); a kind whose triangles are
    given (a mesh) places its own (:attr:`engine.kinds.surfaces.Kind.triangles`:
    the cached file through its transform).  Either goes through
    back-projection alike.
    """
    given = kind_of(surface).triangles
    if given is not None:
        return given(surface)
    return mesh_arrays(tessellate(surface))


class MeshBatch(NamedTuple):
    """Many surfaces' meshes as one: what :func:`surface_meshes` makes and
    :meth:`engine.store.meshpool.MeshPool.insert_many` stores.

    Attributes
    ----------
    mesh : engine.kinds.tessellate.Mesh
        The surfaces' meshes one after the other; ``tris`` index the batch's
        vertex rows.
    nv, nt : ndarray of shape (S,), int64
        Each surface's vertices and triangles.
    """

    mesh: Mesh
    nv: np.ndarray
    nt: np.ndarray


def surface_meshes(surfaces) -> MeshBatch:
    """The meshes of many surfaces in one pass: :func:`surface_mesh` of
    each, bit for bit, tessellated one pass per kind and resolution
    (:func:`engine.kinds.tessellate.tessellate_many`) and with the
    per-triangle and per-vertex work of :func:`mesh_arrays` (flat patches,
    triangle grids, midpoint normals) done once for the batch, not once per
    surface."""
    pieces = []  # (positions, normals, uv, grid shape or None, bend or None, tris or None) in order
    nv, nt = np.zeros(len(surfaces), np.int64), np.zeros(len(surfaces), np.int64)
    gridded = [s for s in surfaces if kind_of(s).triangles is None]
    patches = iter(tessellate_many(gridded))
    for k, surface in enumerate(surfaces):
        given = kind_of(surface).triangles
        if given is not None:
            m = given(surface)
            pieces.append((m.pos, m.nrm, m.uv, None, m.bend, m.tris))
            nv[k], nt[k] = m.pos.shape[0], m.tris.shape[0]
            continue
        for p in next(patches):
            shape = (p.positions.shape[0] - 1, p.positions.shape[1] - 1)
            pieces.append((p.positions.reshape(-1, 3), p.normals.reshape(-1, 3), p.uv.reshape(-1, 2), shape,
                           None, None))
            nv[k] += (shape[0] + 1) * (shape[1] + 1)
            nt[k] += 2 * shape[0] * shape[1]
    if not pieces:
        return MeshBatch(mesh_arrays([]), nv, nt)
    pos = np.ascontiguousarray(np.concatenate([q[0] for q in pieces]), np.float64)
    nrm = np.ascontiguousarray(np.concatenate([q[1] for q in pieces]), np.float64)
    uv = np.ascontiguousarray(np.concatenate([q[2] for q in pieces]), np.float64)
    pv = np.array([q[0].shape[0] for q in pieces], np.int64)
    pt = np.array([q[5].shape[0] if q[3] is None else 2 * q[3][0] * q[3][1] for q in pieces], np.int64)
    vstart, tstart = np.cumsum(pv) - pv, np.cumsum(pt) - pt
    # a patch is flat when all its normals equal its first (mesh_arrays' test, per vertex at once)
    first = np.repeat(np.minimum(vstart, max(pos.shape[0] - 1, 0)), pv)
    differ = np.zeros(pos.shape[0] + 1, np.int64)
    np.cumsum(~(nrm == nrm[first]).all(axis=1), out=differ[1:])
    flat = differ[vstart + pv] == differ[vstart]
    bend = np.repeat(np.where(flat, 0.0, CURVED), pv)
    tris = np.empty((int(pt.sum()), 3), np.int32)
    grids = {}
    for q, piece in enumerate(pieces):
        if piece[3] is None:  # given triangles and bends
            bend[vstart[q]:vstart[q] + pv[q]] = piece[4]
            tris[tstart[q]:tstart[q] + pt[q]] = piece[5] + np.int32(vstart[q])
        else:
            grids.setdefault(piece[3], []).append(q)
    for (gu, gv), qs in grids.items():  # every patch of one grid shape at once
        template = _grid_triangles(gu, gv, 0).astype(np.int32)
        qs = np.array(qs)
        rows = (tstart[qs][:, None] + np.arange(template.shape[0])[None, :]).reshape(-1)
        tris[rows] = (template[None, :, :] + vstart[qs].astype(np.int32)[:, None, None]).reshape(-1, 3)
    mesh = with_mids(Mesh(pos, nrm, uv, tris, bend, np.zeros((tris.shape[0], 9))))
    return MeshBatch(mesh, nv, nt)


def batch_mesh(batch: MeshBatch, k: int) -> Mesh:
    """Surface ``k`` of a :class:`MeshBatch` as its own mesh (copies)."""
    v0, t0 = int(batch.nv[:k].sum()), int(batch.nt[:k].sum())
    v1, t1 = v0 + int(batch.nv[k]), t0 + int(batch.nt[k])
    m = batch.mesh
    return Mesh(m.pos[v0:v1].copy(), m.nrm[v0:v1].copy(), m.uv[v0:v1].copy(),
                np.ascontiguousarray(m.tris[t0:t1] - np.int32(v0)), m.bend[v0:v1].copy(), m.mids[t0:t1].copy())


def to_view_elementwise(view: View, pos: np.ndarray) -> np.ndarray:
    """View coordinates with elementwise arithmetic (no BLAS), so equal input
    vertices give bit-identical output wherever they sit in the array."""
    d = pos - view.eye
    out = np.empty_like(d)
    for r in range(3):
        out[:, r] = d[:, 0] * view.basis[r, 0] + d[:, 1] * view.basis[r, 1] + d[:, 2] * view.basis[r, 2]
    return out


#: Fewest vertices per thread of :func:`rows_in_view` and :func:`rows_on_plane`.
VERTEX_GRAIN = 4096


def rows_in_view(view: View, vtx: np.ndarray) -> np.ndarray:
    """:func:`to_view_elementwise` of vertex rows ``vtx`` (V, V_COLS) (the
    same bits), in a kernel on the numba threads."""
    out = np.empty((vtx.shape[0], 3))
    eye, basis = np.ascontiguousarray(view.eye, np.float64), np.ascontiguousarray(view.basis, np.float64)
    split_run(vtx.shape[0], lambda lo, hi: K.view_coords(vtx, eye, basis, out, lo, hi), VERTEX_GRAIN)
    return out


def rows_on_plane(vtx: np.ndarray, right, up, centre, half: float) -> np.ndarray:
    """Vertex rows ``vtx`` (V, V_COLS) on an orthographic face's plane
    (:func:`engine.store._raster_kernels.plane_coords`), on the numba threads."""
    out = np.empty((vtx.shape[0], 3))
    right, up, centre = (np.ascontiguousarray(a, np.float64) for a in (right, up, centre))
    split_run(vtx.shape[0], lambda lo, hi: K.plane_coords(vtx, right, up, centre, float(half), out, lo, hi),
              VERTEX_GRAIN)
    return out


class Prepared(NamedTuple):
    """A surface ready to emit its points: how many, and where each triangle's go.

    Attributes
    ----------
    triangles : Triangles
        The surface's triangles in view and world coordinates.
    view : engine.camera.ViewArrays
        The store's pixel grid.
    counts, offsets : ndarray of shape (T,), int64
        Points of each triangle, and the first row of its points (the
        prefix sum of ``counts``).
    n : int
        Points of the surface.
    """

    triangles: Triangles
    view: ViewArrays
    counts: np.ndarray
    offsets: np.ndarray
    n: int


#: The output batch :func:`engine.store._raster_kernels.raster_points` is given to count, and never writes to.
_COUNT_ONLY = empty_batch(1, np.float32)


def prepare(view: View, mesh: Mesh) -> Prepared:
    """Count the points of a surface's mesh (:func:`mesh_arrays`) as seen by ``view``."""
    return prepare_in(to_view_elementwise(view, mesh.pos), ViewArrays.of(view), mesh, view.eye)


def prepare_in(coords: np.ndarray, view: ViewArrays, mesh: Mesh, eye) -> Prepared:
    """:func:`prepare` with the mesh's vertices already in ``view``'s
    coordinates (V, 3) (a light's orthographic face maps them to z = 1:
    :mod:`engine.trace.shadow`); ``eye`` decides front and back faces, and points
    of curved triangles (``mesh.bend``) move along the line from ``eye``
    onto the curved surface (a far eye for the orthographic face)."""
    return prepare_rows(coords, view, vertex_rows(mesh), mesh.tris, mesh.mids, 0, eye)


def prepare_rows(coords: np.ndarray, view: ViewArrays, vtx: np.ndarray, tris: np.ndarray, mids: np.ndarray,
                 mid0: int, eye) -> Prepared:
    """:func:`prepare_in` of triangles given as rows: ``vtx`` (V, V_COLS)
    vertex rows (:func:`vertex_rows`), ``tris`` (T, 3) int32 rows of ``vtx``,
    their midpoint normals in columns ``mid0 : mid0 + 9`` of ``mids`` (T, M):
    one mesh's, or every surface's of a mesh pool at once
    (:meth:`engine.store.meshpool.MeshPool.rows`, whose free triangle rows
    (0, 0, 0) get no point)."""
    coords = np.ascontiguousarray(coords, np.float64)
    proj = np.empty((coords.shape[0], 2))
    split_run(coords.shape[0], lambda lo, hi: K.project(coords, proj, lo, hi), VERTEX_GRAIN)
    src = Triangles(coords, proj, tris, vtx, mids, int(mid0), np.ascontiguousarray(eye, np.float64))
    counts = np.zeros(tris.shape[0], np.int64)
    if tris.shape[0]:
        split_run(tris.shape[0], lambda t0, t1: K.raster_points(src, view, counts, counts, _COUNT_ONLY, t0, t1,
                                                                False), GRAIN)
    offsets = np.zeros(tris.shape[0], np.int64)
    np.cumsum(counts[:-1], out=offsets[1:])
    return Prepared(src, view, counts, offsets, int(counts.sum()))


def run_sizes(counts: np.ndarray, t0: np.ndarray, nt: np.ndarray) -> np.ndarray:
    """Points of each run ``t0[k] : t0[k] + nt[k]`` of triangle rows, (S,)
    int64, from the per-triangle ``counts`` of :func:`prepare_rows`."""
    c = np.zeros(counts.shape[0] + 1, np.int64)
    np.cumsum(counts, out=c[1:])
    return c[t0 + nt] - c[t0]


def emit(prep: Prepared, out: PointBatch) -> None:
    """Write the prepared surface's points into ``out`` (arrays of length ``prep.n``,
    for example slices of the store's pool)."""
    if prep.n:
        _emit_chunks(prep, out, lambda run: split_run(prep.counts.shape[0], run, GRAIN))


#: :func:`emit_balanced`: what one triangle costs beside its points, in points.
TRIANGLE_COST = 4


def emit_balanced(prep: Prepared, out: PointBatch) -> None:
    """:func:`emit` with the triangles split among the threads by their
    points (and :data:`TRIANGLE_COST` each), not by their number: a table of
    many surfaces holds a floor's two large triangles beside many small ones.
    The points are the same whatever the split."""
    if not prep.n:
        return
    threads = max(1, min(numba.get_num_threads(), prep.counts.shape[0]))
    if threads == 1:
        _emit_chunks(prep, out, lambda run: [run(0, prep.counts.shape[0])])
        return
    work = np.cumsum(prep.counts + TRIANGLE_COST)
    bounds = np.zeros(threads + 1, np.int64)
    bounds[1:-1] = np.searchsorted(work, work[-1] * np.arange(1, threads) / threads)
    bounds[-1] = prep.counts.shape[0]
    _emit_chunks(prep, out, lambda run: split_run(threads, lambda a, b: run(bounds[a], bounds[b])))


def _emit_chunks(prep: Prepared, out: PointBatch, runner) -> None:
    bad = sum(runner(lambda t0, t1: K.raster_points(prep.triangles, prep.view, prep.counts, prep.offsets, out,
                                                    t0, t1, True)))
    if bad:  # the counting and the emitting pass must agree exactly
        raise RuntimeError(f"back-projection: {bad} triangle(s) emitted other than counted")


def backproject(view: View, patches, mesh=None, real=np.float32) -> PointBatch:
    """All store points of one surface (its patches) as seen by ``view``.

    ``mesh`` may pass :func:`mesh_arrays` of the patches when the caller has
    it; ``real`` is the precision of the points' z, position, normal and uv.
    """
    prep = prepare(view, mesh if mesh is not None else mesh_arrays(patches))
    out = empty_batch(prep.n, real)
    emit(prep, out)
    return out
