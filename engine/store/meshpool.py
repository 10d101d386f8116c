"""The triangles of every surface in the store, for the trace's hit refinement.

:class:`MeshPool` keeps every stored surface's mesh the way
:class:`engine.store.pointstore.Store` keeps its points: pooled rows with free-space
reuse, a slice per surface, so that inserting or removing a surface costs
in proportion to that surface's vertices and triangles, never to the scene.
Face normals are computed once, when a surface is inserted.  :meth:`table`
hands the trace kernels the live arrays as a :class:`MeshTable`, without
copying.  A full build inserts all its new surfaces at once
(:meth:`insert_many`, one block of rows) and back-projects every stored
triangle in one pass over :meth:`rows`, each surface's run of rows given by
:meth:`runs`; rows no surface holds are zero, so they meet no pixel.

Usage (the renderer's side)::

    pool = MeshPool()
    pool.insert(k, mesh_arrays(tessellate(surface)))   # also replaces k
    pool.insert_many(ks, surface_meshes(surfaces))     # many at once
    pool.remove(k)
    mesh_v, mesh_t, mesh_n, tri_off, adj = pool.table()
"""

from __future__ import annotations

from bisect import bisect_right
from typing import NamedTuple

import numpy as np

from engine.jit import split_run
from engine.kinds.surfaces import Mesh
from engine.store import _store_kernels as SK
from engine.trace import _refract_kernels as RK
from engine.store._curved_kernels import V_BEND, V_COLS  # V_COLS: columns of a vertex row of MeshTable.v

__all__ = ["V_COLS", "MeshPool", "MeshTable", "neighbours_many", "triangle_neighbours"]


class MeshTable(NamedTuple):
    """Every stored surface's triangles, as the trace kernels read them.

    Attributes
    ----------
    v : ndarray of shape (NV, 9), float64
        Per vertex: position, normal, (u, v), bend
        (:class:`engine.kinds.tessellate.Mesh`).
    t : ndarray of shape (NT, 3), int32
        Per triangle: its vertices' rows of ``v``.
    n : ndarray of shape (NT, N_COLS), float64
        Per triangle: (b - a) x (c - a), unnormalised (the plane the surfel
        hit test crosses), and a curved triangle's edge-midpoint normals
        (:func:`engine.trace._refract_kernels.face_normals`).
    tri_off : ndarray of shape (S,), int64
        Surface ``k``'s triangle ``t`` (a point's ``tri``) is row
        ``tri_off[k] + t`` of ``t``, ``n`` and ``adj``.
    adj : ndarray of shape (NT, 3), int32
        Per triangle: the row of the triangle of the same surface across
        the edge opposite its vertex a, b, c (edges (b, c), (c, a),
        (a, b)), -1 where there is none (a border, or an edge of more than
        two triangles) (:func:`triangle_neighbours`).
    """

    v: np.ndarray
    t: np.ndarray
    n: np.ndarray
    tri_off: np.ndarray
    adj: np.ndarray


#: Vertices of one surface closer than this times its extent are one vertex
#: to :func:`triangle_neighbours` (a grid's seam and its patches' shared
#: borders repeat a vertex, evaluated apart by rounding).
WELD = 1e-7


def triangle_neighbours(pos: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """Edge neighbours of one surface's triangles.

    Parameters
    ----------
    pos : ndarray of shape (V, 3), float64
    tris : ndarray of shape (T, 3), int32

    Returns
    -------
    ndarray of shape (T, 3), int32
        Column e: the triangle (an index into ``tris``) sharing the edge
        opposite vertex e, or -1.  Vertices within :data:`WELD` of the
        surface's extent of each other count as one, so that a seam or
        the border between two patches of a surface (a cylinder's side and
        cap) joins its triangles; an edge with other than two triangles has
        none, and a triangle with a repeated vertex (a sphere's pole row)
        neither has nor is a neighbour.
    """
    nt = int(tris.shape[0])
    out = np.full((nt, 3), -1, np.int32)
    if nt == 0:
        return out
    pos = np.asarray(pos, np.float64)
    extent = float(np.ptp(pos, axis=0).max()) if pos.shape[0] else 0.0
    q = np.rint(pos / (WELD * extent)).astype(np.int64) if extent > 0.0 else np.zeros(pos.shape, np.int64)
    by = np.lexsort((q[:, 2], q[:, 1], q[:, 0]))
    qs = q[by]
    new = np.ones(by.size, np.int64)
    new[1:] = (qs[1:] != qs[:-1]).any(axis=1)
    weld = np.empty(by.size, np.int64)
    weld[by] = np.cumsum(new) - 1
    w = weld[np.asarray(tris, np.int64)]  # (T, 3) welded vertex ids
    # edge e of a triangle is opposite vertex e: (b, c), (c, a), (a, b)
    a = w[:, [1, 2, 0]].reshape(-1)
    b = w[:, [2, 0, 1]].reshape(-1)
    key = np.minimum(a, b) * (int(weld.max()) + 1) + np.maximum(a, b)
    # a triangle with a repeated vertex (a sphere's pole row) joins nothing
    flat_tri = (w[:, 0] == w[:, 1]) | (w[:, 1] == w[:, 2]) | (w[:, 2] == w[:, 0])
    key = np.where(np.repeat(flat_tri, 3), -1 - np.arange(3 * nt), key)
    order = np.argsort(key, kind="stable")
    key = key[order]
    same = key[1:] == key[:-1]
    # a pair k, k + 1 of equal keys with no third: both ends differ from their outer neighbours
    pair = same.copy()
    pair[1:] &= ~same[:-1]
    pair[:-1] &= ~same[1:]
    k = np.nonzero(pair)[0]
    e0, e1 = order[k], order[k + 1]
    flat = out.reshape(-1)
    flat[e0] = e1 // 3
    flat[e1] = e0 // 3
    return out


def neighbours_many(pos: np.ndarray, tris: np.ndarray, nv: np.ndarray, nt: np.ndarray) -> np.ndarray:
    """:func:`triangle_neighbours` of many surfaces at once, the same neighbours.

    Parameters
    ----------
    pos : ndarray of shape (V, 3), float64
        The surfaces' vertices one after the other (``nv`` each).
    tris : ndarray of shape (T, 3), int32
        Their triangles one after the other (``nt`` each), indexing ``pos``;
        each surface's use only its own vertices.
    nv, nt : ndarray of shape (S,), int64

    Returns
    -------
    ndarray of shape (T, 3), int32
        As :func:`triangle_neighbours`, with rows of ``tris``: each surface
        welds its vertices by its own extent, and no edge joins two surfaces.
    """
    T = int(tris.shape[0])
    out = np.full((T, 3), -1, np.int32)
    if T == 0:
        return out
    pos = np.asarray(pos, np.float64)
    S = nv.shape[0]
    vsurf = np.repeat(np.arange(S), nv)
    # each surface's extent: the largest side of its vertices' box (as triangle_neighbours)
    extent = np.zeros(S)
    held = nv > 0
    if pos.shape[0]:
        starts = (np.cumsum(nv) - nv)[held]  # runs of the surfaces with vertices, back to back
        extent[held] = (np.maximum.reduceat(pos, starts) - np.minimum.reduceat(pos, starts)).max(axis=1)
    scale = WELD * extent
    q = np.zeros(pos.shape, np.int64)
    big = np.repeat(extent > 0.0, nv)
    q[big] = np.rint(pos[big] / np.repeat(scale, nv)[big][:, None]).astype(np.int64)
    by = np.lexsort((q[:, 2], q[:, 1], q[:, 0], vsurf))
    qs, ss = q[by], vsurf[by]
    new = np.ones(by.size, np.int64)
    new[1:] = (qs[1:] != qs[:-1]).any(axis=1) | (ss[1:] != ss[:-1])
    weld = np.empty(by.size, np.int64)
    weld[by] = np.cumsum(new) - 1
    w = weld[np.asarray(tris, np.int64)]
    tstart = np.cumsum(nt) - nt
    big = np.int64(weld.max() + 1)
    split_run(S, lambda lo, hi: SK.pair_edges(w, big, tstart, nt, out, lo, hi), PAIR_GRAIN)
    return out


#: Fewest surfaces per thread of :func:`neighbours_many`.
PAIR_GRAIN = 16


class _Slot(NamedTuple):
    """Where one surface's rows sit: vertices ``v0 : v0 + nv``, triangles ``t0 : t0 + nt``."""

    v0: int
    nv: int
    t0: int
    nt: int


class _Extents:
    """Free space of one pooled array: a high-water mark ``tail`` and the
    free runs below it (sorted by start, never adjacent: freed neighbours
    merge), so that first fit and "this exact run, if free" are cheap."""

    def __init__(self, capacity: int):
        self.capacity = int(capacity)
        self.reset()

    def reset(self) -> None:
        self.tail = 0
        self.starts: list[int] = []
        self.lengths: list[int] = []
        self.free_rows = 0  # rows in free runs below the tail

    @property
    def live(self) -> int:
        return self.tail - self.free_rows

    def take(self, n: int, at: int | None = None) -> int | None:
        """Start of ``n`` rows now taken (at ``at`` if that run is free), or
        None if no free run and no room after the tail holds them."""
        if at is not None:
            if at >= self.tail and at + n <= self.capacity:
                if at > self.tail:
                    self.give(self.tail, at - self.tail, tail=False)
                self.tail = at + n
                return at
            i = bisect_right(self.starts, at) - 1
            if i >= 0 and self.starts[i] + self.lengths[i] >= at + n:
                self._split(i, at, n)
                return at
        for i, length in enumerate(self.lengths):  # first fit
            if length >= n:
                start = self.starts[i]
                self._split(i, start, n)
                return start
        if self.tail + n <= self.capacity:
            start = self.tail
            self.tail += n
            return start
        return None

    def _split(self, i: int, at: int, n: int) -> None:
        """Take rows ``at : at + n`` out of free run ``i`` (which holds them)."""
        start, end = self.starts[i], self.starts[i] + self.lengths[i]
        del self.starts[i], self.lengths[i]
        if end > at + n:
            self.starts.insert(i, at + n)
            self.lengths.insert(i, end - at - n)
        if at > start:
            self.starts.insert(i, start)
            self.lengths.insert(i, at - start)
        self.free_rows -= n

    def give(self, start: int, n: int, tail: bool = True) -> None:
        """Rows ``start : start + n`` are free again."""
        if n == 0:
            return
        if tail and start + n == self.tail:  # the last run: lower the tail instead
            self.tail = start
            if self.starts and self.starts[-1] + self.lengths[-1] == self.tail:
                self.tail = self.starts.pop()
                self.free_rows -= self.lengths.pop()
            return
        i = bisect_right(self.starts, start)
        self.free_rows += n
        if i > 0 and self.starts[i - 1] + self.lengths[i - 1] == start:  # merge left
            i -= 1
            self.lengths[i] += n
        else:
            self.starts.insert(i, start)
            self.lengths.insert(i, n)
        if i + 1 < len(self.starts) and self.starts[i] + self.lengths[i] == self.starts[i + 1]:
            self.lengths[i] += self.lengths.pop(i + 1)  # merge right
            self.starts.pop(i + 1)


def _capacity(capacity: int, need: int) -> int:
    """``capacity``, doubled until it holds ``need`` rows and a quarter more.

    After a compaction at least ``need / 4`` rows can then be appended
    before the next one, which copies at most the rows held then: at most
    five row copies per row appended, amortised.
    """
    while capacity < need + need // 4:
        capacity *= 2
    return capacity


class MeshPool:
    """Pooled vertex and triangle rows of every stored surface's mesh.

    A surface's rows are one slice of the vertex rows and one of the
    triangle rows.  A surface replaced by one of the same size goes back
    into its own slots; otherwise a slot comes from the first free run that
    holds it, or after the last used row.  Only when neither has room does
    the pool compact its rows to the front, into arrays of twice the size
    if they would be more than four fifths full (:func:`_capacity`), so
    insertion costs amortised O(rows inserted).

    Parameters
    ----------
    vertex_capacity, triangle_capacity : int
        Initial rows of the vertex and of the triangle arrays.
    """

    def __init__(self, vertex_capacity: int = 1 << 12, triangle_capacity: int = 1 << 13):
        self._vx = _Extents(max(int(vertex_capacity), 1))
        self._tx = _Extents(max(int(triangle_capacity), 1))
        self._v = np.zeros((self._vx.capacity, V_COLS))
        self._t = np.zeros((self._tx.capacity, 3), np.int32)
        self._n = np.zeros((self._tx.capacity, RK.N_COLS))
        self._adj = np.full((self._tx.capacity, 3), -1, np.int32)
        self._tri_off = np.zeros(16, np.int64)
        self._surfaces = 1  # length of the table's tri_off: max surface index + 1, at least 1
        self._slots: dict[int, _Slot] = {}
        self._runs = None  # runs(), until the slots change
        self._freed: dict[int, _Slot] = {}  # where removed surfaces were: their slots, if still free
        self.compactions = 0

    # -- surfaces -------------------------------------------------------------
    def __contains__(self, sid) -> bool:
        return int(sid) in self._slots

    def __len__(self) -> int:
        return len(self._slots)

    def insert(self, sid: int, mesh) -> None:
        """Store (or replace) surface ``sid``'s mesh.

        Parameters
        ----------
        sid : int
            The surface's index in the scene (>= 0): a point's ``sid``.
        mesh : engine.kinds.tessellate.Mesh
            As :func:`engine.store.raster.mesh_arrays` returns it; ``tris`` are
            indices of the surface's own vertices.
        """
        sid = int(sid)
        if sid < 0:
            raise ValueError(f"surface index must be >= 0, got {sid}")
        nv, nt = int(mesh.pos.shape[0]), int(mesh.tris.shape[0])
        old = self._slots.get(sid)
        if old is not None and (old.nv, old.nt) == (nv, nt):
            slot = old  # the same size: overwrite its own rows
        else:
            if old is not None:
                self.remove(sid)
            slot = self._place(sid, nv, nt)
        self._slots[sid] = slot
        self._runs = None
        self._freed.pop(sid, None)
        self._write(sid, slot, mesh)

    def insert_many(self, sids, batch) -> None:
        """Store many surfaces' meshes in one block of rows.

        The same rows, bit for bit, as :meth:`insert` of each surface's own
        mesh (face normals, midpoint normals and neighbours are per
        triangle, each surface welded on its own), placed one after the
        other; a surface already stored is replaced.

        Parameters
        ----------
        sids : sequence of int
            The surfaces, in the batch's order.
        batch : engine.store.raster.MeshBatch
            Their meshes (:func:`engine.store.raster.surface_meshes`).
        """
        sids = [int(k) for k in sids]
        if any(k < 0 for k in sids):
            raise ValueError(f"surface index must be >= 0, got {min(sids)}")
        for k in sids:
            if k in self._slots:
                self.remove(k)
        mesh = batch.mesh
        nv, nt = int(mesh.pos.shape[0]), int(mesh.tris.shape[0])
        v0, t0 = self._take_block(nv, nt)
        tris = np.ascontiguousarray(mesh.tris, np.int32)
        self._write_rows(v0, t0, mesh, tris, neighbours_many(mesh.pos, tris, batch.nv, batch.nt))
        vs, ts = np.cumsum(batch.nv) - batch.nv, np.cumsum(batch.nt) - batch.nt
        self._runs = None
        starts = []
        for k, sid in enumerate(sids):
            sv, st = int(batch.nv[k]), int(batch.nt[k])
            # an empty part starts at 0, as insert places it
            slot = self._slots[sid] = _Slot(v0 + int(vs[k]) if sv else 0, sv, t0 + int(ts[k]) if st else 0, st)
            starts.append(slot.t0)
            self._freed.pop(sid, None)
        if sids:
            self._grow_offsets(max(sids))
            self._tri_off[np.array(sids)] = starts
            self._surfaces = max(self._surfaces, max(sids) + 1)

    def _take_block(self, nv: int, nt: int, at_v: int | None = None, at_t: int | None = None) -> tuple[int, int]:
        """Starts of ``nv`` vertex and ``nt`` triangle rows now taken (at
        ``at_v`` and ``at_t`` where those runs are free; compacting if need be)."""
        v0 = self._vx.take(nv, at_v) if nv else 0
        t0 = self._tx.take(nt, at_t) if nt else 0
        if v0 is None or t0 is None:
            if v0 is not None and nv:
                self._vx.give(v0, nv)
            if t0 is not None and nt:
                self._tx.give(t0, nt)
            self._compact(nv, nt)
            v0 = self._vx.take(nv) if nv else 0
            t0 = self._tx.take(nt) if nt else 0
        return v0, t0

    def rows(self):
        """(vertex rows (V, V_COLS), triangle rows (T, 3), face rows (T, N_COLS),
        the face rows' first midpoint-normal column): the live arrays up to
        the last used row, for back-projecting every stored surface at once
        (:func:`engine.store.raster.prepare_rows`).

        Triangle rows that no surface holds are (0, 0, 0), which meet no
        pixel (:meth:`remove` clears them).
        """
        return self._v[:self._vx.tail], self._t[:self._tx.tail], self._n[:self._tx.tail], RK.N_MIDS

    def runs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(surfaces, first triangle rows, triangles), each (S,) int64, of
        the stored surfaces in the order of their triangle rows (kept until
        the pool changes: read-only)."""
        if self._runs is None:
            order = sorted(self._slots.items(), key=lambda item: item[1].t0)
            runs = (np.array([k for k, _ in order], np.int64), np.array([slot.t0 for _, slot in order], np.int64),
                    np.array([slot.nt for _, slot in order], np.int64))
            for a in runs:
                a.flags.writeable = False
            self._runs = runs
        return self._runs

    def mesh(self, sid: int):
        """Surface ``sid``'s mesh as :meth:`insert` was given it (copies of its rows)."""
        v0, nv, t0, nt = self._slots[int(sid)]
        v = self._v[v0:v0 + nv]
        return Mesh(v[:, 0:3].copy(), v[:, 3:6].copy(), v[:, 6:8].copy(),
                    self._t[t0:t0 + nt] - np.int32(v0), v[:, V_BEND].copy(), self._n[t0:t0 + nt, RK.N_MIDS:].copy())

    def remove(self, sid: int) -> None:
        """Drop surface ``sid``'s mesh (KeyError if it is not stored)."""
        sid = int(sid)
        slot = self._slots.pop(sid)
        self._runs = None
        self._t[slot.t0:slot.t0 + slot.nt] = 0  # a free triangle row meets no pixel (rows())
        self._vx.give(slot.v0, slot.nv)
        self._tx.give(slot.t0, slot.nt)
        self._tri_off[sid] = 0
        self._freed[sid] = slot

    def clear(self) -> None:
        """Drop every mesh (the capacity stays)."""
        self._t[:self._tx.tail] = 0  # free triangle rows meet no pixel (rows())
        self._slots.clear()
        self._runs = None
        self._freed.clear()
        self._vx.reset()
        self._tx.reset()
        self._tri_off[:] = 0
        self._surfaces = 1

    def table(self) -> MeshTable:
        """The live arrays, as the trace reads them (no copy; valid until the
        next :meth:`insert`, :meth:`remove` or :meth:`clear`).

        Rows no surface holds are left over from earlier meshes or zero; no
        point refers to them.  Every array has at least one row.
        """
        return MeshTable(self._v[:max(self._vx.tail, 1)], self._t[:max(self._tx.tail, 1)],
                         self._n[:max(self._tx.tail, 1)], self._tri_off[:self._surfaces],
                         self._adj[:max(self._tx.tail, 1)])

    @property
    def nbytes(self) -> int:
        """Bytes of the pooled arrays (their capacity, not only the rows in use)."""
        return self._v.nbytes + self._t.nbytes + self._n.nbytes + self._adj.nbytes + self._tri_off.nbytes

    # -- rows -----------------------------------------------------------------
    def _place(self, sid: int, nv: int, nt: int) -> _Slot:
        """Take rows for a surface of ``nv`` vertices and ``nt`` triangles."""
        hint = self._freed.get(sid)
        at_v, at_t = (hint.v0, hint.t0) if hint is not None and (hint.nv, hint.nt) == (nv, nt) \
            else (None, None)
        v0, t0 = self._take_block(nv, nt, at_v, at_t)
        return _Slot(v0, nv, t0, nt)

    def _write(self, sid: int, slot: _Slot, mesh) -> None:
        tris = np.ascontiguousarray(mesh.tris, np.int32)
        self._write_rows(slot.v0, slot.t0, mesh, tris, triangle_neighbours(mesh.pos, tris) if slot.nt else None)
        self._grow_offsets(sid)
        self._tri_off[sid] = slot.t0
        self._surfaces = max(self._surfaces, sid + 1)

    def _write_rows(self, v0: int, t0: int, mesh, tris: np.ndarray, adj) -> None:
        """Rows ``v0 :`` and ``t0 :`` from ``mesh`` (``tris`` its triangles as
        int32, ``adj`` their neighbours, both indexing the mesh's own rows)."""
        nv, nt = mesh.pos.shape[0], tris.shape[0]
        v = self._v[v0:v0 + nv]
        # the columns: position, normal, uv, bend
        v[:, 0:3] = mesh.pos
        v[:, 3:6] = mesh.nrm
        v[:, 6:8] = mesh.uv
        v[:, V_BEND] = mesh.bend
        np.add(tris, np.int32(v0), out=self._t[t0:t0 + nt])
        if nt:
            # on the surface's own rows: per triangle the same arithmetic as
            # on a concatenation of every mesh, so the same bits
            self._n[t0:t0 + nt, :RK.N_MIDS] = RK.face_normals(v, tris)
            self._n[t0:t0 + nt, RK.N_MIDS:] = mesh.mids
            self._adj[t0:t0 + nt] = np.where(adj >= 0, adj + np.int32(t0), np.int32(-1))

    def _grow_offsets(self, sid: int) -> None:
        if sid >= self._tri_off.size:
            grown = np.zeros(max(2 * self._tri_off.size, sid + 1), np.int64)
            grown[:self._tri_off.size] = self._tri_off
            self._tri_off = grown

    def _compact(self, nv: int, nt: int) -> None:
        """Move every surface's rows to the front of new arrays with room for
        ``nv`` more vertices and ``nt`` more triangles (and then some: see
        :func:`_capacity`)."""
        vcap = _capacity(self._vx.capacity, self._vx.live + nv)
        tcap = _capacity(self._tx.capacity, self._tx.live + nt)
        v = np.zeros((vcap, V_COLS))
        t = np.zeros((tcap, 3), np.int32)
        n = np.zeros((tcap, RK.N_COLS))
        adj = np.full((tcap, 3), -1, np.int32)
        self._vx = _Extents(vcap)
        self._tx = _Extents(tcap)
        # in the order the rows sat, so neighbours stay neighbours
        for sid, (v0, sv, t0, st) in sorted(self._slots.items(), key=lambda item: item[1].t0):
            w0 = self._vx.take(sv) if sv else 0
            u0 = self._tx.take(st) if st else 0
            v[w0:w0 + sv] = self._v[v0:v0 + sv]
            np.add(self._t[t0:t0 + st], np.int32(w0 - v0), out=t[u0:u0 + st])
            n[u0:u0 + st] = self._n[t0:t0 + st]
            old = self._adj[t0:t0 + st]
            adj[u0:u0 + st] = np.where(old >= 0, old + np.int32(u0 - t0), np.int32(-1))
            self._tri_off[sid] = u0
            self._slots[sid] = _Slot(w0, sv, u0, st)
        self._v, self._t, self._n, self._adj = v, t, n, adj
        self._runs = None
        self._freed.clear()
        self.compactions += 1
