"""Back-projection of tessellated surfaces into store points (paper 1.2).

Each quad (i, j), (i+1, j), (i+1, j+1), (i, j+1) of a patch grid is split
along its (i, j)-(i+1, j+1) diagonal into two triangles; every store pixel
whose centre ray meets a triangle gets one point, the exact intersection of
that ray with the triangle, with normal and (u, v) interpolated from the
vertices (see ``engine/store/_raster_kernels.py`` for the watertight rule).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from engine.store import _raster_kernels as K
from engine.jit import split_run
from engine.store._curved_kernels import V_COLS, mid_normals
from engine.store._raster_kernels import Triangles
from engine.camera import NEAR, View, ViewArrays
from engine.kinds import kind_of
from engine.store.pointstore import PointBatch, empty_batch
from engine.kinds.tessellate import CURVED, Mesh, tessellate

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


def to_view_elementwise(view: View, pos: np.ndarray) -> np.ndarray:
    """View coordinates with elementwise arithmetic (no BLAS), so equal input
    vertices give bit-identical output wherever they sit in the array."""
    d = pos - view.eye
    out = np.empty_like(d)
    for r in range(3):
        out[:, r] = d[:, 0] * view.basis[r, 0] + d[:, 1] * view.basis[r, 1] + d[:, 2] * view.basis[r, 2]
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
    pos, nrm, uv, tris = mesh.pos, mesh.nrm, mesh.uv, mesh.tris
    vtx = vertex_rows(mesh)
    src = Triangles(np.ascontiguousarray(coords, np.float64), tris, pos, nrm, uv, vtx, mesh.mids,
                    np.ascontiguousarray(eye, np.float64))
    counts = np.zeros(tris.shape[0], np.int64)
    if tris.shape[0]:
        split_run(tris.shape[0], lambda t0, t1: K.raster_points(src, view, counts, counts, _COUNT_ONLY, t0, t1,
                                                                False), GRAIN)
    offsets = np.zeros(tris.shape[0], np.int64)
    np.cumsum(counts[:-1], out=offsets[1:])
    return Prepared(src, view, counts, offsets, int(counts.sum()))


def emit(prep: Prepared, out: PointBatch) -> None:
    """Write the prepared surface's points into ``out`` (arrays of length ``prep.n``,
    for example slices of the store's pool)."""
    if prep.n:
        bad = sum(split_run(prep.counts.shape[0], lambda t0, t1: K.raster_points(
            prep.triangles, prep.view, prep.counts, prep.offsets, out, t0, t1, True), GRAIN))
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
