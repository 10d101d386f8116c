"""The persistent point store (paper 1.3, 1.4; docs/how-it-works.md "The store").

Every store pixel owns a *sequence*: the handles of all surface points on
its view ray, sorted by the key (z, surface id, point index).  Point
attributes live in a pool (structure of arrays) with free-slot reuse; each
surface remembers its handles, so inserting or removing one surface costs in
proportion to that surface's points and the sequences they sit in, never to
the whole store.  The key is a total order, so the logical content (and the
:meth:`Store.digest`) does not depend on the order of insertions.
"""

from __future__ import annotations

import hashlib
from typing import NamedTuple

import numpy as np

from engine.store import _store_kernels as K
from engine.jit import split_run

POOL_FIELDS = ("z", "pos", "nrm", "uv", "sid", "idx", "pix", "flags", "tri")
SLACK = 2  # spare slots per pixel after a full build or a compaction
#: Fewest pixels per thread of the sequence kernels (``split_run``): below
#: that, waking a thread costs more than it saves.
GRAIN = 256


class PointBatch(NamedTuple):
    """One surface's back-projected points, in the surface's own point order.

    Attributes
    ----------
    pix : ndarray of shape (N,), int32
        Store pixel index j * store_width + i.
    z : ndarray of shape (N,), float32
        View-space depth.
    pos, nrm : ndarray of shape (N, 3), float32
        World position and unit normal (the surface's own orientation).
    uv : ndarray of shape (N, 2), float32
    flags : ndarray of shape (N,), uint8
        Bit 0: front face (the eye sees the side the normal points to).
        Bits 1-7: the spread class, how far the depth of the point's
        triangle plane runs over its pixel (``engine.store._raster_kernels.spread_class``).
    tri : ndarray of shape (N,), int32
        The surface's triangle the point lies on (the trace refines hits on it).
    """

    pix: np.ndarray
    z: np.ndarray
    pos: np.ndarray
    nrm: np.ndarray
    uv: np.ndarray
    flags: np.ndarray
    tri: np.ndarray

    def __len__(self):
        return self.pix.shape[0]


class PoolView(NamedTuple):
    """The store's point pool (structure of arrays), as kernels write it.

    Attributes
    ----------
    z : ndarray of shape (C,), float32 or float64
    pos, nrm : ndarray of shape (C, 3), float32 or float64
    uv : ndarray of shape (C, 2), float32 or float64
    sid : ndarray of shape (C,), int32
        The surface of each slot, -1 if free.
    idx : ndarray of shape (C,), int32
        The point's index within its surface (the key's last part).
    pix : ndarray of shape (C,), int32
    flags : ndarray of shape (C,), uint8
    tri : ndarray of shape (C,), int32
        As in :class:`PointBatch`.
    """

    z: np.ndarray
    pos: np.ndarray
    nrm: np.ndarray
    uv: np.ndarray
    sid: np.ndarray
    idx: np.ndarray
    pix: np.ndarray
    flags: np.ndarray
    tri: np.ndarray


def empty_batch(n: int = 0, real=np.float32) -> PointBatch:
    """An uninitialised batch of ``n`` points (``real``: float32 or float64)."""
    return PointBatch(np.empty(n, np.int32), np.empty(n, real), np.empty((n, 3), real),
                      np.empty((n, 3), real), np.empty((n, 2), real), np.empty(n, np.uint8),
                      np.empty(n, np.int32))


class Store:
    """Per-pixel depth-sorted sequences of surface points.

    Parameters
    ----------
    width, height : int
        Store size in pixels (the image plus any guard band).
    """

    def __init__(self, width: int, height: int, capacity: int = 1 << 16, precision=np.float32):
        self.real = np.dtype(precision)  # of z, positions, normals, uv
        if self.real not in (np.float32, np.float64):
            raise ValueError(f"precision must be float32 or float64, got {self.real}")
        self.width = int(width)
        self.height = int(height)
        npix = self.width * self.height
        self.seq_start = np.zeros(npix, np.int64)
        self.seq_len = np.zeros(npix, np.int32)
        self.seq_cap = np.zeros(npix, np.int32)
        self.seq = np.zeros(max(capacity, 16), np.int32)
        self.tail = 0
        self._alloc_pool(max(capacity, 16))
        self.surfaces: dict[int, np.ndarray] = {}  # sid -> its pool handles
        self._pixels: dict[int, np.ndarray] = {}  # sid -> the pixels it sits in, if known

    # -- pool ---------------------------------------------------------------
    def _alloc_pool(self, cap, free_stack: bool = True):
        self.z = np.zeros(cap, self.real)
        self.pos = np.zeros((cap, 3), self.real)
        self.nrm = np.zeros((cap, 3), self.real)
        self.uv = np.zeros((cap, 2), self.real)
        self.sid = np.full(cap, -1, np.int32)
        self.idx = np.zeros(cap, np.int32)
        self.pix = np.zeros(cap, np.int32)
        self.flags = np.zeros(cap, np.uint8)
        self.tri = np.zeros(cap, np.int32)
        if free_stack:
            self.free = np.arange(cap - 1, -1, -1, dtype=np.int32)  # a stack: pop from the end
            self.nfree = cap

    def _grow_pool(self, need):
        old = self.z.shape[0]
        cap = max(2 * old, old + need)
        for name in POOL_FIELDS:
            a = getattr(self, name)
            b = np.zeros((cap,) + a.shape[1:], a.dtype)
            if name == "sid":
                b[:] = -1
            b[:old] = a
            setattr(self, name, b)
        free = np.empty(cap, np.int32)
        free[: self.nfree] = self.free[: self.nfree]
        extra = np.arange(cap - 1, old - 1, -1, dtype=np.int32)
        free[self.nfree: self.nfree + extra.size] = extra
        self.free = free
        self.nfree += extra.size

    def _take(self, n) -> np.ndarray:
        if n > self.nfree:
            self._grow_pool(n - self.nfree)
        handles = self.free[self.nfree - n: self.nfree][::-1].copy()
        self.nfree -= n
        return handles

    def pool_view(self) -> PoolView:
        """The pool's arrays (valid until the pool grows or is rebuilt)."""
        return PoolView(*(getattr(self, name) for name in POOL_FIELDS))

    @property
    def capacity(self) -> int:
        return self.z.shape[0]

    @property
    def npoints(self) -> int:
        return self.capacity - self.nfree

    # -- surfaces -----------------------------------------------------------
    def _write(self, handles, sid, batch):
        K.write_points(handles, np.int32(sid), batch, self.pool_view())

    def insert(self, sid: int, batch: PointBatch) -> int:
        """Insert one surface's points; returns the sequence entries touched."""
        sid = int(sid)
        if sid in self.surfaces:
            raise ValueError(f"surface {sid} is already in the store")
        n = len(batch)
        handles = self._take(n)
        self._write(handles, sid, batch)
        # group by pixel, key order inside a group: (z, idx) since sid is constant
        order = np.argsort(batch.pix, kind="stable")
        grouped, gpix, starts = K.group_batch(handles, batch.pix, batch.z, order)
        need = K.relocation_need(gpix, starts, self.seq_len, self.seq_cap)
        if self.tail + need > self.seq.shape[0]:
            self._make_room(need)
            # compaction changes capacities, and so what must move
            need = K.relocation_need(gpix, starts, self.seq_len, self.seq_cap)
            if self.tail + need > self.seq.shape[0]:
                self._make_room(need)
        reloc, self.tail = K.relocations(gpix, starts, self.seq_len, self.seq_cap, self.tail)
        seq, seq_start, seq_len, seq_cap, z, sids, idx = (self.seq, self.seq_start, self.seq_len, self.seq_cap,
                                                          self.z, self.sid, self.idx)
        work = sum(split_run(starts.size - 1, lambda a, b: K.insert_groups(
            grouped, gpix, starts, reloc, seq, seq_start, seq_len, seq_cap, z, sids, idx, (a, b)), GRAIN))
        self.surfaces[sid] = handles
        self._pixels[sid] = gpix[starts[:-1]]
        return int(work)

    def remove(self, sid: int) -> int:
        """Remove one surface's points; returns the sequence entries touched."""
        handles = self.surfaces.pop(int(sid))
        pixels = self._pixels.pop(int(sid), None)
        if pixels is None:  # after a full build, found when first needed
            pixels = np.unique(self.pix[handles])
        target, seq, seq_start, seq_len, sids = np.int32(sid), self.seq, self.seq_start, self.seq_len, self.sid
        work = sum(split_run(pixels.size, lambda a, b: K.remove_surface(
            pixels[a:b], target, seq, seq_start, seq_len, sids), GRAIN))
        self.sid[handles] = -1
        if self.nfree + handles.size > self.free.size:
            grown = np.empty(max(2 * self.free.size, self.nfree + handles.size), np.int32)
            grown[: self.nfree] = self.free[: self.nfree]
            self.free = grown
        self.free[self.nfree: self.nfree + handles.size] = handles[::-1]
        self.nfree += handles.size
        return int(work)

    def replace(self, sid: int, batch: PointBatch) -> int:
        work = self.remove(sid) if int(sid) in self.surfaces else 0
        return work + self.insert(sid, batch)

    def build(self, batches: dict[int, PointBatch]) -> None:
        """Replace the whole content by these surfaces (a full rebuild)."""
        def copy(sid, views):
            for field, value in zip(views, batches[sid]):
                field[...] = value
        self.build_direct({sid: len(b) for sid, b in batches.items()}, copy)

    def build_direct(self, sizes: dict[int, int], fill) -> None:
        """Full rebuild where ``fill(sid, views)`` writes each surface's points
        straight into the pool (``views`` is a :class:`PointBatch` of pool
        slices of length ``sizes[sid]``; ``sid`` and ``idx`` are set here), so
        no second copy of the points is ever held."""
        total = sum(sizes.values())
        self._start_build(total)
        start = 0
        for sid in sorted(sizes):
            n = sizes[sid]
            sl = slice(start, start + n)
            fill(sid, PointBatch(self.pix[sl], self.z[sl], self.pos[sl], self.nrm[sl], self.uv[sl],
                                 self.flags[sl], self.tri[sl]))
            self.sid[sl] = sid
            handles = np.arange(start, start + n, dtype=np.int32)
            np.subtract(handles, start, out=self.idx[sl])  # point index, no temporary
            self.surfaces[int(sid)] = handles
            start += n
        self._finish_build(total)

    def build_runs(self, sids: np.ndarray, sizes: np.ndarray, fill) -> None:
        """Full rebuild where ``fill(views)`` writes every surface's points at
        once: ``views`` is a :class:`PointBatch` of the pool's first
        ``sizes.sum()`` slots, surface ``sids[k]``'s ``sizes[k]`` points the
        k-th run of them, in its own point order (``sid`` and ``idx`` are
        set here).  The same content as :meth:`build_direct`, for a table
        of surfaces back-projected in one pass."""
        sizes = np.asarray(sizes, np.int64)
        total = int(sizes.sum())
        self._start_build(total)
        fill(PointBatch(self.pix[:total], self.z[:total], self.pos[:total], self.nrm[:total], self.uv[:total],
                        self.flags[:total], self.tri[:total]))
        starts = np.cumsum(sizes) - sizes
        self.sid[:total] = np.repeat(np.asarray(sids, np.int32), sizes)
        np.subtract(np.arange(total, dtype=np.int32), np.repeat(starts.astype(np.int32), sizes),
                    out=self.idx[:total])
        handles = np.arange(total, dtype=np.int32)
        handles.flags.writeable = False  # each surface's handles are a view of it
        for sid, a, n in zip(np.asarray(sids).tolist(), starts.tolist(), sizes.tolist()):
            self.surfaces[sid] = handles[a:a + n]
        self._finish_build(total)

    def _start_build(self, total: int) -> None:
        """An empty pool of at least ``total`` slots, every slot free."""
        if total > self.capacity:
            self._alloc_pool(total + total // 16 + 16, free_stack=False)
        else:
            self.sid[:] = -1
        self.surfaces = {}
        self._pixels = {}

    def _finish_build(self, total: int) -> None:
        """The free stack and the sequences of a pool whose first ``total`` slots are set."""
        # the free stack holds only the spare slots; removals grow it
        self.free = np.arange(self.capacity - 1, total - 1, -1, dtype=np.int32)
        self.nfree = self.capacity - total
        counts = np.bincount(self.pix[:total], minlength=self.seq_len.size).astype(np.int32)
        need = int(counts.sum()) + SLACK * int(np.count_nonzero(counts))
        if need > self.seq.shape[0]:
            self.seq = np.zeros(need + need // 16 + 16, np.int32)
        self.tail = K.layout(counts, SLACK, self.seq_start, self.seq_cap)
        self.seq_len[:] = 0
        K.fill_runs(total, self.pix, self.seq, self.seq_start, self.seq_len)
        seq, seq_start, seq_len, z, sids, idx = self.seq, self.seq_start, self.seq_len, self.z, self.sid, self.idx
        split_run(seq_len.size, lambda a, b: K.sort_runs(seq, seq_start, seq_len, z, sids, idx, a, b), GRAIN)

    def clear(self) -> None:
        self.build({})

    def _make_room(self, need):
        """Compact the sequences, growing ``seq`` so that ``need`` more slots
        fit after the tail (also after the compaction's new capacities)."""
        live = int(self.seq_len.sum()) + SLACK * int(np.count_nonzero(self.seq_len))
        size = max(self.seq.shape[0], 2 * (live + need) + 16)
        out = np.zeros(size, np.int32)
        self.tail = K.compact(self.seq, self.seq_start, self.seq_len, self.seq_cap, SLACK, out)
        self.seq = out

    # -- reading ------------------------------------------------------------
    def sequence(self, i: int, j: int) -> np.ndarray:
        """Handles of store pixel (i, j), nearest first."""
        p = j * self.width + i
        s = self.seq_start[p]
        return self.seq[s: s + self.seq_len[p]].copy()

    def canonical(self) -> dict[str, np.ndarray]:
        """Dense copy of the logical content in canonical order (pixel, then key)."""
        h = K.canonical_order(self.seq, self.seq_start, self.seq_len)
        return {
            "pix": self.pix[h], "z": self.z[h], "sid": self.sid[h], "idx": self.idx[h],
            "pos": self.pos[h], "nrm": self.nrm[h], "uv": self.uv[h], "flags": self.flags[h],
            "tri": self.tri[h],
            "layer": _layers(self.seq_len),
        }

    def digest(self) -> str:
        """SHA-256 of the logical content (independent of insertion order and layout)."""
        c = self.canonical()
        sha = hashlib.sha256()
        sha.update(np.int64([self.width, self.height]).tobytes())
        for name in ("pix", "z", "sid", "idx", "pos", "nrm", "uv", "flags", "tri"):
            sha.update(np.ascontiguousarray(c[name]).tobytes())
        return sha.hexdigest()

    def stats(self) -> dict:
        n = self.npoints
        bytes_pool = sum(getattr(self, a).nbytes for a in POOL_FIELDS)
        bytes_total = bytes_pool + self.seq.nbytes + self.seq_start.nbytes + self.seq_len.nbytes + self.seq_cap.nbytes
        per_point = sum(getattr(self, a).itemsize * (getattr(self, a).size // max(self.capacity, 1))
                        for a in POOL_FIELDS) + self.seq.itemsize  # pool attributes + one handle
        hist = np.bincount(self.seq_len)
        return {
            "points": int(n),
            "surfaces": len(self.surfaces),
            "bytes": int(bytes_total),
            "bytes_per_point": per_point,
            "bytes_allocated_per_point": bytes_total / max(n, 1),
            "mean_sequence": float(self.seq_len[self.seq_len > 0].mean()) if n else 0.0,
            "max_sequence": int(self.seq_len.max()) if self.seq_len.size else 0,
            "sequence_histogram": hist.tolist(),
        }


def _layers(seq_len):
    """Position of every canonical entry inside its sequence."""
    total = int(seq_len.sum())
    if total == 0:
        return np.zeros(0, np.int32)
    lens = seq_len[seq_len > 0]
    starts = np.repeat(np.cumsum(lens) - lens, lens)
    return (np.arange(total) - starts).astype(np.int32)
