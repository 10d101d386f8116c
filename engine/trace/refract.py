"""The paper's transparency-refraction trace over a point store (Wang & Pang
2003, section 2): its inputs, its incremental state and its chain record.

Where each step of the paper is done (kernels in ``engine/trace/_refract_kernels.py``):

2.1 Dynamic array
    Per pixel, the points its trace finds, in order: the chain, recorded
    by :func:`~engine.trace._refract_kernels.trace_tiles` and read back as
    :class:`ChainPoint` (:meth:`Tracer.trace_pixel`).
2.2 Refraction direction
    At a transparent point, the refracted direction T by Snell's law, with
    the square of eta (the paper prints eta: a typo); a total internal
    reflection, which the paper leaves out, mirrors:
    :func:`~engine.trace._refract_kernels.refract`.
2.3 Checking line segment
    L1 = P + lam T projects to a segment of the screen from P's pixel to the
    vanishing point of T, or, when T points towards the eye's plane, through
    the projection of a point of L1 out to the border; clipped to the
    screen: :func:`~engine.trace._refract_kernels.checking_segment`.
    The march visits every pixel it crosses, in order (a grid traversal
    that misses none), over a depth pyramid of tiles and groups of tiles
    that lets it skip what cannot lie near the ray, and the layers that
    hold only the ray's own surface facing away from it (:class:`Pyramid`):
    :func:`~engine.trace._refract_kernels.march` (groups of tiles, tiles,
    pixels, each pixel's candidates), the pyramid
    :func:`~engine.trace._refract_kernels.tile_intervals` and
    :func:`~engine.trace._refract_kernels.group_intervals`.
2.4 Dynamic threshold and hit test
    The paper's test, a point's distance to L1 below half the distance to
    its pixel's neighbours' view rays:
    :func:`~engine.trace._refract_kernels.hit_paper` with
    :func:`~engine.trace._refract_kernels.threshold`; ours, L1 crossing the
    point's triangle plane inside its pixel:
    :func:`~engine.trace._refract_kernels.hit_surfel`.
2.5 Chain and compositing
    Refract again at the nearest hit until an opaque point, nothing found
    (the environment) or ``max_depth``, composited front to back (a point
    of opacity t adds w t I and leaves w (1 - t) for what lies behind, which
    unrolls I = t I_near + (1 - t) I_far):
    :func:`~engine.trace._refract_kernels.trace_tiles`.

:class:`Tracer` traces the image tiles whose reads (the groups of store
tiles their marches walked) meet what changed, so that an incremental frame
equals a full trace bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from engine.trace import _refract_kernels as RK
from engine.trace import _shadow_kernels as SK
from engine.jit import split_run
from engine.camera import View, ViewArrays
from engine.trace._shadow_kernels import LightStoreArrays
from engine.trace.shade import Shading
from engine.store.meshpool import MeshTable

HIT_TESTS = {"paper": RK.HIT_PAPER, "surfel": RK.HIT_SURFEL}
HIT_KINDS = {"paper": RK.PaperTest(), "surfel": RK.SurfelTest()}
#: Candidates of a visited cell are read only if their depth lies within the
#: ray's depth over the cell, widened by this many pixel footprints (the
#: footprint at depth z is z * s): points a hit test could accept lie closer.
DEPTH_MARGIN = 3.0
DEFAULT_HIT_TEST = "surfel"  # the more accurate one on tools/accuracy (README)
#: Fewest store tiles (or groups) per thread of the depth pyramid's kernels:
#: below that, waking a thread costs more than it saves.
INTERVAL_GRAIN = 64
#: :meth:`Tracer.trace_pixel` records at most this many points per event a
#: chain can have (a ray tree with mirrors or Fresnel branches has more).
RECORD_POINTS = 4

__all__ = ["ChainPoint", "DEFAULT_HIT_TEST", "DEPTH_MARGIN", "HIT_TESTS", "LightStoreArrays", "MeshTable", "Pyramid",
           "Shading", "StoreArrays", "TraceOptions", "Tracer", "check_hit_test"]


def check_hit_test(hit_test: str) -> None:
    """Raise ValueError unless ``hit_test`` names one of :data:`HIT_TESTS`."""
    if hit_test not in HIT_TESTS:
        raise ValueError(f"hit test must be one of {sorted(HIT_TESTS)}, got {hit_test!r}")


class StoreArrays(NamedTuple):
    """The point store as the kernels read it (:class:`engine.store.pointstore.Store`).

    Attributes
    ----------
    seq : ndarray of shape (capacity,), int32
        Handles of every pixel's sequence, sorted by depth.
    seq_start : ndarray of shape (W * H,), int64
    seq_len : ndarray of shape (W * H,), int32
        Pixel p's sequence is ``seq[seq_start[p]:seq_start[p] + seq_len[p]]``.
    z : ndarray of shape (N,), float32 or float64
        Per point (handle): view depth.
    pos, nrm : ndarray of shape (N, 3), float32 or float64
        World position and unit normal.
    uv : ndarray of shape (N, 2), float32 or float64
    sid : ndarray of shape (N,), int32
        Surface index.
    tri : ndarray of shape (N,), int32
        The point's triangle in its surface's mesh.
    flags : ndarray of shape (N,), uint8
        Bits 1-7: the depth spread class (:func:`engine.trace._refract_kernels.spread`).
    """

    seq: np.ndarray
    seq_start: np.ndarray
    seq_len: np.ndarray
    z: np.ndarray
    pos: np.ndarray
    nrm: np.ndarray
    uv: np.ndarray
    sid: np.ndarray
    tri: np.ndarray
    flags: np.ndarray

    @classmethod
    def of(cls, store) -> StoreArrays:
        """The arrays of an :class:`engine.store.pointstore.Store` (no copy)."""
        return cls(store.seq, store.seq_start, store.seq_len, store.z, store.pos, store.nrm, store.uv,
                   store.sid, store.tri, store.flags)


class Pyramid(NamedTuple):
    """The march's depth pyramid over the store's screen.

    Attributes
    ----------
    tiles : ndarray of shape (TH, TW, TILE_LAYERS, 2), float32
        Per TILE x TILE store tile and layer, the (min, max) depth of its
        sequences' entries (:func:`engine.trace._refract_kernels.tile_intervals`).
    groups : ndarray of shape (GH, GW, TILE_LAYERS, 2), float32
        The same over groups of GROUP x GROUP tiles.
    tile_m, group_m : ndarray of shape (TH, TW) and (GH, GW), float64
        Their points' largest relative depth spread.
    tile_own, group_own : ndarray of shape (TH, TW, TILE_LAYERS, OWN_COLS) and (GH, GW, ...), float32
        Per tile (and group) layer, the box of its points' normals and their
        surface id (columns ``O_*``): the march leaves out a layer of its
        ray's own surface that faces away from it
        (:func:`engine.trace._refract_kernels._near_not_own`).
    cells : ndarray of shape (TH * TW * TILE * TILE, CELL_COLS), int32
        Per store pixel, in tile order (the TILE x TILE pixels of a tile
        together, row by row: :func:`engine.trace._refract_kernels.cell_index`),
        what the march reads of it, in one 32-byte record: its sequence's
        length, the handles of its first CELL_ENTRIES entries, and (as
        float32, in ``cell_z``, a view of the same memory) their depths and
        the last entry's depth.
    cell_z : ndarray of shape (TH * TW * TILE * TILE, CELL_COLS), float32
        ``cells`` viewed as float32.  The depths are the store's own for a
        float32 store; for a float64 store they are rounded outwards (down,
        the last up), so they only tell the march what it may skip.
    exact : bool
        Whether ``cell_z`` holds the store's depths exactly (a float32 store).
    """

    tiles: np.ndarray
    groups: np.ndarray
    tile_m: np.ndarray
    group_m: np.ndarray
    tile_own: np.ndarray
    group_own: np.ndarray
    cells: np.ndarray
    cell_z: np.ndarray
    exact: bool

    @classmethod
    def empty(cls, th: int, tw: int, gh: int, gw: int, precision=np.float32) -> Pyramid:
        """An uninitialised pyramid of TH x TW tiles and GH x GW groups over
        a store of ``precision`` (the records of every pixel empty)."""
        cells = np.zeros((th * tw * RK.TILE * RK.TILE, RK.CELL_COLS), np.int32)
        return cls(np.empty((th, tw, RK.TILE_LAYERS, 2), np.float32),
                   np.empty((gh, gw, RK.TILE_LAYERS, 2), np.float32), np.empty((th, tw)), np.empty((gh, gw)),
                   np.empty((th, tw, RK.TILE_LAYERS, RK.OWN_COLS), np.float32),
                   np.empty((gh, gw, RK.TILE_LAYERS, RK.OWN_COLS), np.float32),
                   cells, cells.view(np.float32), np.dtype(precision) == np.float32)


#: ``TraceOptions.select`` that selects every pixel of the listed tiles.
EVERY_PIXEL = np.zeros((0, 0), np.uint8)


class TraceOptions(NamedTuple):
    """hit_test: ``HIT_TESTS`` code; margin: relative depth margin of a
    candidate (:data:`DEPTH_MARGIN` pixel footprints); kind: the hit test as
    a type (``HIT_KINDS``), so that the kernels compile only the test a
    scene uses; record: the image pixel (flat index j w + i, w the image's
    width) whose chain the trace records (:meth:`Tracer.trace_pixel`), -1
    for none; select: the pixels of
    the listed tiles to trace, (h, w) uint8 non-zero (empty: all of them;
    adaptive anti-aliasing traces a subset); accumulate: 1 to add the reads
    to the tiles' read sets instead of starting them anew; sub: samples per
    store pixel side (1; N: the image is an N x N sample grid over a store
    of one point per pixel, :func:`~engine.trace._refract_kernels.trace_tiles`)."""

    hit_test: int
    margin: float
    kind: tuple
    record: int = -1
    select: np.ndarray = EVERY_PIXEL
    accumulate: int = 0
    sub: int = 1


@dataclass(frozen=True)
class ChainPoint:
    """One point a pixel's refraction chain found (see :meth:`Tracer.trace_pixel`)."""

    position: tuple[float, float, float]
    surface: int  # index of the surface in the scene
    surface_id: str
    opacity: float
    normal: tuple[float, float, float]
    threshold: float  # the hit test's tolerance at this point (0 for the first)
    handle: int
    pixel: tuple[int, int]  # store pixel whose sequence held the point


class Tracer:
    """The refraction trace of one view, kept up to date incrementally.

    Holds the march's depth pyramid, the read sets of the image tiles, the
    store tiles changed since the last trace, and the image.

    Parameters
    ----------
    view : engine.camera.View
        The store's.
    hit_test : {"paper", "surfel"}
    sub : int
        Samples per store pixel side: the image is ``sub`` times the view's
        width and height (:attr:`TraceOptions.sub`; 1: the view's own pixels).

    Attributes
    ----------
    width, height : int
        The image's size.
    last_depth : ndarray of shape (height, width), int32
        Chain length of every pixel in the last trace (0: nothing stored).
    last_retraced_tiles : int
        Image tiles (IMAGE_TILE x IMAGE_TILE pixels) the last trace traced.
    """

    def __init__(self, view: View, hit_test: str = DEFAULT_HIT_TEST, sub: int = 1):
        check_hit_test(hit_test)
        self.view = view
        self.hit_test = hit_test
        self.width, self.height = view.width * int(sub), view.height * int(sub)
        self._params = ViewArrays.of(view)
        self._opts = TraceOptions(HIT_TESTS[hit_test], DEPTH_MARGIN * view.s, HIT_KINDS[hit_test], sub=int(sub))
        th, tw = -(-view.store_height // RK.TILE), -(-view.store_width // RK.TILE)
        self._tile_grid = th, tw
        gh, gw = -(-th // RK.GROUP), -(-tw // RK.GROUP)
        #: rows and columns of the groups reads are recorded in, and the
        #: 64-bit words of one image tile's read set (after the store's
        #: groups, the light stores' groups: :meth:`set_light_grid`)
        self._read_grid = gh, gw, -(-(gh * gw) // 64)
        self._light_grid = (1, 0)  # light-store face side R, and read groups of the light stores
        self._light_dirty = np.zeros(0, bool)
        self._dirty = None  # store tiles changed since the last trace; None: everything
        # the trace's outputs and the pyramid, so that the kernel's arguments exist before a trace
        # (engine.jit.warmup compiles it for their types); the first trace makes them anew
        self._new_frame()
        self._pyramid = self._new_pyramid()

    def rebind(self, view: View, hit_test: str, sub: int = 1) -> bool:
        """Take ``view`` (a rebuilt store's) if it has this tracer's sizes,
        keeping the arrays (the next trace traces everything); False, and
        nothing changed, if not (make a new tracer)."""
        v = self.view
        same = (hit_test == self.hit_test and int(sub) == self._opts.sub
                and (view.width, view.height, view.guard_x, view.guard_y) == (v.width, v.height, v.guard_x, v.guard_y))
        if not same:
            return False
        self.view = view
        self._params = ViewArrays.of(view)
        self._opts = self._opts._replace(margin=DEPTH_MARGIN * view.s)
        self._dirty = None
        return True

    def mark_pixels(self, pix: np.ndarray) -> None:
        """Store pixels (flat indices, int32) whose sequences changed."""
        if self._dirty is not None and pix.size:
            RK.mark_tiles(pix, self.view.store_width, self._tile_grid[1], self._dirty)

    def set_light_grid(self, R: int, groups: int) -> None:
        """The light stores' face side and read groups
        (:meth:`engine.trace.shadow.ShadowStores.read_bits`); a change makes the
        next trace trace everything."""
        if (R, groups) != self._light_grid:
            gh, gw, _ = self._read_grid
            self._light_grid = (R, groups)
            self._read_grid = gh, gw, -(-(gh * gw + groups) // 64)
            self._light_dirty = np.zeros(groups, bool)
            self._dirty = None

    def mark_light_pixels(self, pix: np.ndarray) -> None:
        """Light-store pixels (flat indices) whose sequences changed."""
        if self._dirty is not None and pix.size:
            R = self._light_grid[0]
            g = SK.READ_GROUP
            pix = pix.astype(np.int64)
            self._light_dirty[(pix // R // g) * -(-R // g) + (pix % R) // g] = True

    def invalidate(self) -> None:
        """Everything must be traced again (new shading tables, a new store)."""
        self._dirty = None

    def _new_frame(self) -> None:
        """Zeroed outputs of a full trace: the image, the chain lengths and the read sets."""
        w, h = self.width, self.height
        twi, thi = -(-w // RK.IMAGE_TILE), -(-h // RK.IMAGE_TILE)
        reads = (twi * thi, self._read_grid[2])
        if getattr(self, "_reads", None) is not None and self._reads.shape == reads:
            # the same arrays zeroed in place: a new 33 MB image (3 x 3 samples) costs its page faults again
            self._image.fill(0.0)
            self.last_depth.fill(0)
            self._reads.fill(0)
            return
        self._image = np.zeros((h, w, 3), np.float32)
        self.last_depth = np.zeros((h, w), np.int32)
        self._reads = np.zeros(reads, np.uint64)

    def _new_pyramid(self, precision=np.float32) -> Pyramid:
        """A depth pyramid of the store's tiles over a store of ``precision``, not yet computed."""
        th, tw = self._tile_grid
        gh, gw, _ = self._read_grid
        return Pyramid.empty(th, tw, gh, gw, precision)

    def _update_pyramid(self, store: StoreArrays) -> Pyramid:
        """The depth pyramid, brought up to date for the changed store tiles."""
        th, tw = self._tile_grid
        gh, gw, _ = self._read_grid
        if self._dirty is None:
            if self._pyramid.exact != (np.dtype(store.z.dtype) == np.float32):
                self._pyramid = self._new_pyramid(store.z.dtype)
            # else the same arrays: every tile and group is written again (a record's entries past
            # its length are never read), without a new 12 MB's page faults at 640 x 480
            ids = np.arange(th * tw, dtype=np.int64)
            group_ids = np.arange(gh * gw, dtype=np.int64)
        else:
            ids = np.flatnonzero(self._dirty).astype(np.int64)
            group_ids = np.unique((ids // tw) // RK.GROUP * gw + (ids % tw) // RK.GROUP)
        if ids.size:
            pyr, params = self._pyramid, self._params
            # serial kernels over chunks of the lists, on the numba threads
            split_run(ids.size, lambda a, b: RK.tile_intervals(ids[a:b], store, params, pyr), INTERVAL_GRAIN)
            split_run(group_ids.size, lambda a, b: RK.group_intervals(group_ids[a:b], pyr), INTERVAL_GRAIN)
        return self._pyramid

    def trace(self, store: StoreArrays, meshes: MeshTable, shading: Shading, lights: LightStoreArrays,
              full: bool = False, select: np.ndarray | None = None, copy: bool = True) -> np.ndarray:
        """The frame as linear colours, (height, width, 3) float32 (a new array).

        Only the image tiles whose recorded reads meet store tiles changed
        since the last trace (:meth:`mark_pixels`, :meth:`mark_light_pixels`)
        are traced again, all of them after :meth:`invalidate` or with
        ``full``; the result is bit-identical to a full trace.  ``lights``
        are the light stores the shading looks shadows up in (any ``bit0``:
        the tracer sets it).

        ``select`` ((height, width) uint8, non-zero where a pixel is traced):
        only those pixels of the tiles to trace are traced (adaptive
        anti-aliasing's base samples); the tiles' read sets start anew all
        the same, so their other pixels are no longer kept up to date (trace
        them with :meth:`trace_more`).  The tiles traced are
        :attr:`last_traced`.  ``copy`` False returns the tracer's own image
        (read it before the next trace; do not write it).
        """
        th, tw = self._tile_grid
        gh, gw, words = self._read_grid
        twi, thi = -(-self.width // RK.IMAGE_TILE), -(-self.height // RK.IMAGE_TILE)
        g = RK.GROUP
        if full or self._dirty is None:
            self._new_frame()
            todo = _interleave(twi * thi)
        else:
            dirty = np.zeros((gh * g, gw * g), bool)
            dirty[:th, :tw] = self._dirty.reshape(th, tw)
            groups = np.concatenate([dirty.reshape(gh, g, gw, g).any(axis=(1, 3)).ravel(), self._light_dirty])
            # bit k of word k // 64, as the kernels set them (little-endian words)
            changed = np.packbits(np.pad(groups, (0, words * 64 - groups.size)),
                                  bitorder="little").view("<u8").astype(np.uint64)
            todo = np.flatnonzero((self._reads & changed).any(axis=1)).astype(np.int64)
            todo = todo[_interleave(todo.size)]
        self._update_pyramid(store)
        self.last_retraced_tiles = int(todo.size)
        self.last_traced = todo
        opts = self._opts if select is None else self._opts._replace(select=np.ascontiguousarray(select, np.uint8))
        self._run(todo, store, meshes, shading, lights, opts)
        self._dirty = np.zeros(th * tw, bool)
        self._light_dirty[:] = False
        return self._image.copy() if copy else self._image

    def _run(self, todo, store, meshes, shading, lights, opts) -> None:
        if todo.size:
            split_run(todo.size, lambda a, b: RK.trace_tiles(*self.kernel_arguments(todo[a:b], store, meshes, shading,
                                                                                    lights, opts)))

    def trace_more(self, store: StoreArrays, meshes: MeshTable, shading: Shading, lights: LightStoreArrays,
                   select: np.ndarray) -> None:
        """Trace the pixels ``select`` names ((height, width), non-zero) as well,
        after :meth:`trace` of the same frame: the image tiles that hold any,
        their reads added to the tiles' read sets (so a later change that
        meets what these pixels read traces their tiles again).

        The image is :attr:`image`; the tiles traced are :attr:`last_traced`.
        """
        twi, thi = -(-self.width // RK.IMAGE_TILE), -(-self.height // RK.IMAGE_TILE)
        t = RK.IMAGE_TILE
        mask = np.zeros((thi * t, twi * t), bool)
        mask[:self.height, :self.width] = select
        # a tile's t pixels of a row are one 64-bit word (t = 8): which tiles hold any
        assert t == 8 and mask.dtype.itemsize == 1
        words = mask.view(np.uint64).reshape(thi, t, twi)
        todo = np.flatnonzero((words != 0).any(axis=1)).astype(np.int64)
        todo = todo[_interleave(todo.size)]
        self.last_traced = todo
        opts = self._opts._replace(select=np.ascontiguousarray(select, np.uint8), accumulate=1)
        self._run(todo, store, meshes, shading, lights, opts)

    @property
    def image(self) -> np.ndarray:
        """The tracer's image as the last trace left it (its own array: do not write it)."""
        return self._image

    def kernel_arguments(self, tiles: np.ndarray, store: StoreArrays, meshes: MeshTable, shading: Shading,
                         lights: LightStoreArrays, opts: TraceOptions | None = None) -> tuple:
        """The arguments of :func:`~engine.trace._refract_kernels.trace_tiles`
        that trace the image tiles ``tiles`` (int64) of the current frame
        into this tracer's image, chain lengths and read sets, over its depth
        pyramid as it stands, with a ray stack of their own; ``opts``: the
        tracer's options, or these (adaptive anti-aliasing's pixel selection).

        The one place they are put together: :meth:`trace` calls the kernel
        with them, and the compile helper compiles it for their types
        (:func:`engine.jit.warmup.trace_example`, on a fresh tracer).
        """
        gh, gw, _ = self._read_grid
        rows = RK.stack_rows.py_func(int(shading.max_depth))  # the chain's ray stack
        opts = self._opts if opts is None else opts
        return (tiles, store, self._pyramid, meshes, self._params, shading, opts, lights._replace(bit0=gh * gw),
                self._image, self.last_depth, self._reads, np.zeros((rows, RK.SCRATCH_COLS)))

    def trace_pixel(self, store: StoreArrays, meshes: MeshTable, shading: Shading, lights: LightStoreArrays,
                    x: int, y: int, surface_ids) -> tuple[tuple[float, float, float], list[ChainPoint]]:
        """The colour of image pixel (x, y) and the chain of points its trace found
        (with mirrors or Fresnel interfaces, the tree's points in the order
        traced: refracted rays first; at most RECORD_POINTS per event).

        ``surface_ids`` names the surfaces (by index) in the chain's points.
        The pyramid is brought up to date; the image and read sets are not
        touched.
        """
        w, h = self.width, self.height
        if not (0 <= x < w and 0 <= y < h):
            raise ValueError(f"pixel ({x}, {y}) is outside the {w}x{h} image")
        # the ray stack, then the points found: a chain of max_depth events and what the last finds,
        # and as many again for the branches of mirrors and Fresnel interfaces
        base = RK.stack_rows(int(shading.max_depth))
        chain = np.zeros((base + RECORD_POINTS * (int(shading.max_depth) + 1), RK.SCRATCH_COLS))
        pyramid = self._update_pyramid(store)
        gh, gw, words = self._read_grid
        # the trace of the pixel's image tile, recording the pixel's chain (pixels traced after it use
        # the stack rows only), into images of its own
        twi = -(-w // RK.IMAGE_TILE)
        tile = (y // RK.IMAGE_TILE) * twi + x // RK.IMAGE_TILE
        image = np.zeros((h, w, 3), np.float32)
        depth = np.zeros((h, w), np.int32)
        opts = self._opts._replace(record=y * w + x)
        RK.trace_tiles(np.array([tile], np.int64), store, pyramid, meshes, self._params, shading, opts,
                       lights._replace(bit0=gh * gw), image, depth, np.zeros((tile + 1, words), np.uint64), chain)
        (r, g, b), n = image[y, x].tolist(), int(depth[y, x])
        points = [ChainPoint(tuple(c[RK.C_X:RK.C_Z + 1]), int(c[RK.C_SID]), surface_ids[int(c[RK.C_SID])],
                             float(c[RK.C_OPACITY]), tuple(c[RK.C_NX:RK.C_NZ + 1]),
                             float(c[RK.C_THRESHOLD]), int(c[RK.C_HANDLE]),
                             (int(c[RK.C_PI]), int(c[RK.C_PJ])))
                  for c in chain[base:base + n]]
        return (r, g, b), points


def _interleave(n: int) -> np.ndarray:
    """0..n-1 dealt round-robin into two halves, so that the two contiguous
    halves two threads get (``split_run``) hold alternate image tiles (balanced)."""
    k = np.arange(n, dtype=np.int64)
    return np.concatenate([k[0::2], k[1::2]])
