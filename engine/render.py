"""A scene's point store and frames: the engine's public rendering API.

:class:`Renderer` owns the store of one camera and updates it one surface
at a time (the paper's free insertion and deletion of surfaces, 1.4); every
frame is then the first point of each sequence, or the refraction trace
where that point is transparent (``engine/_refract_kernels.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from engine import _refract_kernels as RK
from engine.camera import View, make_view
from engine.environment import environment_arrays
from engine.raster import backproject, emit, mesh_arrays, prepare
from engine.scene import Camera, Scene, Surface
from engine.shade import light_table, material_table
from engine.store import Store
from engine.tessellate import tessellate

HIT_TESTS = {"paper": RK.HIT_PAPER, "surfel": RK.HIT_SURFEL}
#: Candidates of a visited cell are read only if their depth lies within the
#: ray's depth over the cell, widened by this many pixel footprints (the
#: footprint at depth z is z * s): points a hit test could accept lie closer.
DEPTH_MARGIN = 3.0
DEFAULT_HIT_TEST = "surfel"  # the more accurate one on tools/accuracy (README)


def view_of(camera: Camera, guard_band: float = 0.0) -> View:
    return make_view(camera.eye, camera.look_at, camera.up, camera.fov,
                     camera.width, camera.height, guard_band)


def surface_points(view: View, surface: Surface, real=np.float32):
    """Back-projected points of one surface (an empty batch if invisible)."""
    return surface_points_and_mesh(view, surface, real)[0]


def surface_points_and_mesh(view: View, surface: Surface, real=np.float32):
    """(points, mesh) of one surface; the mesh is :func:`engine.raster.mesh_arrays`."""
    mesh = mesh_arrays(tessellate(surface) if surface.visible else [])
    return backproject(view, None, mesh, real), mesh


@dataclass(frozen=True)
class ChainPoint:
    """One point a pixel's refraction chain found (see :meth:`Renderer.trace_pixel`)."""

    position: tuple[float, float, float]
    surface: int  # index of the surface in the scene
    surface_id: str
    opacity: float
    normal: tuple[float, float, float]
    threshold: float  # the hit test's tolerance at this point (0 for the first)
    handle: int
    pixel: tuple[int, int]  # store pixel whose sequence held the point


class Renderer:
    """The store of a static scene state plus the tables that shade it.

    Parameters
    ----------
    scene : Scene
        A static scene (timeline already evaluated).
    hit_test : {"paper", "surfel"}
    precision : float32 or float64
        Of the stored points' depth, position, normal and uv (float32 is the
        default: the accuracy report measures no difference, see README).
    """

    def __init__(self, scene: Scene, hit_test: str = DEFAULT_HIT_TEST, precision=np.float32):
        if hit_test not in HIT_TESTS:
            raise ValueError(f"hit test must be one of {sorted(HIT_TESTS)}, got {hit_test!r}")
        self.hit_test = hit_test
        self.scene = scene
        self._dirty = None  # store tiles changed since the last render; None: everything
        self._image = None
        self._tile_z = None
        self._tables = None
        self.view = view_of(scene.camera, scene.guard_band)
        self.precision = np.dtype(precision)
        self.store = Store(self.view.store_width, self.view.store_height, precision=self.precision)
        self.set_tables(scene)
        self.rebuild(scene)

    # -- state --------------------------------------------------------------
    def set_tables(self, scene: Scene) -> None:
        """Materials, lights, environment: everything that touches no point."""
        self.scene = scene
        self.materials = material_table([s.material for s in scene.surfaces])
        self.mat_of = np.arange(max(len(scene.surfaces), 1), dtype=np.int32)
        self.lights = light_table(scene.lights)
        self.env_params, self.env_image = environment_arrays(scene)
        shading = (self.materials, self.lights, self.env_params, self.env_image,
                   np.array([scene.ambient, scene.ambient_ior, scene.max_depth], np.float64))
        if self._tables is None or len(shading) != len(self._tables) or not all(
                a.shape == b.shape and np.array_equal(a, b) for a, b in zip(shading, self._tables)):
            self._dirty = None  # every colour may change: trace everything again
        self._tables = shading

    def rebuild(self, scene: Scene) -> None:
        """Full build: every visible surface, the store from scratch."""
        self.scene = scene
        self.view = view_of(scene.camera, scene.guard_band)
        if (self.store.width, self.store.height) != (self.view.store_width, self.view.store_height):
            self.store = Store(self.view.store_width, self.view.store_height, precision=self.precision)
        self._meshes = {}
        prepared = {}
        for k, s in enumerate(scene.surfaces):
            if s.visible:
                self._meshes[k] = mesh_arrays(tessellate(s))
                prepared[k] = prepare(self.view, self._meshes[k])
        self._mesh_tables = None
        # points go straight from the rasteriser into the store's pool
        self.store.build_direct({k: p.n for k, p in prepared.items()},
                                lambda k, views: emit(prepared[k], views))
        self._dirty = None

    def update_surface(self, index: int, surface: Surface) -> tuple[int, int]:
        """Re-tessellate one surface and replace its points; (removed, inserted)."""
        removed = 0
        if index in self.store.surfaces:
            handles = self.store.surfaces[index]
            removed = int(handles.size)
            self._mark_pixels_dirty(self.store.pix[handles])
            self.store.remove(index)
            del self._meshes[index]
        inserted = 0
        if surface.visible:
            batch, self._meshes[index] = surface_points_and_mesh(self.view, surface, self.precision)
            self.store.insert(index, batch)
            self._mark_pixels_dirty(batch.pix)
            inserted = len(batch)
        self._mesh_tables = None
        return removed, inserted

    def mesh_tables(self):
        """Every surface's triangles for the trace's hit refinement.

        Returns ``mesh_v`` (NV, 8) float64 (position, normal, uv per vertex),
        ``mesh_t`` (NT, 3) int32 (global vertex indices), ``mesh_n`` (NT, 3)
        float64 (face normals) and ``tri_off`` (surfaces,) int64, where
        surface k's triangle t is ``tri_off[k] + t``.
        """
        if self._mesh_tables is None:
            n = max(len(self.scene.surfaces), 1)
            tri_off = np.zeros(n, np.int64)
            verts, tris = [], []
            nv = nt = 0
            for k in sorted(self._meshes):
                pos, nrm, uv, t = self._meshes[k]
                verts.append(np.concatenate([pos, nrm, uv], axis=1))
                tris.append(t + nv)
                tri_off[k] = nt
                nv += pos.shape[0]
                nt += t.shape[0]
            mesh_v = np.ascontiguousarray(np.concatenate(verts) if verts else np.zeros((1, 8)))
            mesh_t = np.ascontiguousarray(np.concatenate(tris) if tris else np.zeros((1, 3), np.int32),
                                          np.int32)
            self._mesh_tables = (mesh_v, mesh_t, RK.face_normals(mesh_v, mesh_t), tri_off)
        return self._mesh_tables

    # -- frames -------------------------------------------------------------
    def _tile_grid(self):
        st = self.store
        return -(-st.height // RK.TILE), -(-st.width // RK.TILE)

    def _read_grid(self):
        """Rows and columns of the groups of store tiles that reads are
        recorded in, and the 64-bit words of one image tile's read set."""
        th, tw = self._tile_grid()
        gh, gw = -(-th // RK.GROUP), -(-tw // RK.GROUP)
        return gh, gw, -(-(gh * gw) // 64)

    def _mark_pixels_dirty(self, pix: np.ndarray) -> None:
        """Store pixels whose sequences changed since the last render."""
        if self._dirty is not None and pix.size:
            RK.mark_tiles(pix, self.store.width, self._tile_grid()[1], self._dirty)

    def _tiles(self) -> tuple[np.ndarray, ...]:
        """The march's per-layer depth intervals of tiles and of groups of
        tiles, and their depth spreads, brought up to date."""
        st = self.store
        th, tw = self._tile_grid()
        gh, gw, _ = self._read_grid()
        if self._tile_z is None or self._tile_z.shape[:2] != (th, tw) or self._dirty is None:
            self._tile_z = np.empty((th, tw, RK.TILE_LAYERS, 2), np.float32)
            self._group_z = np.empty((gh, gw, RK.TILE_LAYERS, 2), np.float32)
            self._tile_m = np.empty((th, tw))
            self._group_m = np.empty((gh, gw))
            ids = np.arange(th * tw, dtype=np.int64)
            group_ids = np.arange(gh * gw, dtype=np.int64)
        else:
            ids = np.flatnonzero(self._dirty).astype(np.int64)
            group_ids = np.unique((ids // tw) // RK.GROUP * gw + (ids % tw) // RK.GROUP)
        if ids.size:
            RK.tile_intervals(ids, st.seq, st.seq_start, st.seq_len, st.z, st.flags, self.view.s,
                              st.width, st.height, self._tile_z, self._tile_m)
            RK.group_intervals(group_ids, self._tile_z, self._group_z, self._tile_m, self._group_m)
        return self._tile_z, self._group_z, self._tile_m, self._group_m

    def _kernel_args(self):
        st, v = self.store, self.view
        sc = self.scene
        mesh_v, mesh_t, mesh_n, tri_off = self.mesh_tables()
        return (st.seq, st.seq_start, st.seq_len, st.z, *self._tiles(), st.pos, st.nrm, st.uv, st.sid,
                st.tri, mesh_v, mesh_t, mesh_n, tri_off, self.mat_of,
                self.materials, self.lights, float(sc.ambient), float(sc.ambient_ior),
                int(sc.max_depth), self.env_params, self.env_image,
                np.ascontiguousarray(v.eye), np.ascontiguousarray(v.basis),
                v.a, v.b, v.guard_x, v.guard_y, v.s, v.store_width, v.store_height)

    def render(self, full: bool = False) -> np.ndarray:
        """The frame as linear colours, (height, width, 3) float32 (a new array).

        ``full`` traces every tile whatever changed (benchmarks, checks).

        Only the image tiles whose recorded reads meet store tiles changed
        since the last render are traced again (all of them after a rebuild
        or a change of materials, lights or environment); the result is
        bit-identical to a full trace.
        """
        v = self.view
        th, tw = self._tile_grid()
        twi, thi = -(-v.width // RK.IMAGE_TILE), -(-v.height // RK.IMAGE_TILE)
        g = RK.GROUP
        gh, gw, words = self._read_grid()
        full = (full or self._dirty is None or self._image is None or self._image.shape[:2] != (v.height, v.width)
                or self._reads.shape[1] != words)
        if full:
            self._image = np.zeros((v.height, v.width, 3), np.float32)
            self.last_depth = np.zeros((v.height, v.width), np.int32)
            self.last_cells = np.zeros((v.height, v.width), np.int32)
            self._reads = np.zeros((twi * thi, words), np.uint64)
            todo = _interleave(twi * thi)
        else:
            dirty = np.zeros((gh * g, gw * g), bool)
            dirty[:th, :tw] = self._dirty.reshape(th, tw)
            groups = dirty.reshape(gh, g, gw, g).any(axis=(1, 3)).ravel()
            # bit k of word k // 64, as the kernels set them (little-endian words)
            changed = np.packbits(np.pad(groups, (0, words * 64 - groups.size)),
                                  bitorder="little").view("<u8").astype(np.uint64)
            todo = np.flatnonzero((self._reads & changed).any(axis=1)).astype(np.int64)
            todo = todo[_interleave(todo.size)]
        args = self._kernel_args()
        self.last_retraced_tiles = int(todo.size)
        if todo.size:
            RK.trace_tiles(todo, *args, HIT_TESTS[self.hit_test], DEPTH_MARGIN * v.s, self._image,
                           self.last_depth, self.last_cells, self._reads)
        self._dirty = np.zeros(th * tw, bool)
        return self._image.copy()

    def trace_pixel(self, x: int, y: int) -> tuple[tuple[float, float, float], list[ChainPoint]]:
        """The colour of image pixel (x, y) and the chain of points its trace found."""
        v = self.view
        if not (0 <= x < v.width and 0 <= y < v.height):
            raise ValueError(f"pixel ({x}, {y}) is outside the {v.width}x{v.height} image")
        depth = int(self.scene.max_depth) + 1  # max_depth refractions, and what the last one finds
        chain = np.zeros((depth, RK.CHAIN_COLS))
        args = self._kernel_args()
        r, g, b, n = RK.trace_chain(x + v.guard_x, y + v.guard_y, *args,
                                    HIT_TESTS[self.hit_test], DEPTH_MARGIN * v.s, chain, True,
                                    np.zeros(2, np.int64), np.zeros(self._read_grid()[2], np.uint64))
        ids = [s.id for s in self.scene.surfaces]
        points = [ChainPoint(tuple(c[RK.C_X:RK.C_Z + 1]), int(c[RK.C_SID]), ids[int(c[RK.C_SID])],
                             float(c[RK.C_OPACITY]), tuple(c[RK.C_NX:RK.C_NZ + 1]),
                             float(c[RK.C_THRESHOLD]), int(c[RK.C_HANDLE]),
                             (int(c[RK.C_PI]), int(c[RK.C_PJ])))
                  for c in chain[:n]]
        return (r, g, b), points


def _interleave(n: int) -> np.ndarray:
    """0..n-1 dealt round-robin into two halves, so that the two contiguous
    halves a 2-thread ``prange`` gets hold alternate image tiles (balanced)."""
    k = np.arange(n, dtype=np.int64)
    return np.concatenate([k[0::2], k[1::2]])


def render(scene: Scene, hit_test: str = DEFAULT_HIT_TEST) -> np.ndarray:
    """One static scene to a linear float32 image (height, width, 3)."""
    return Renderer(scene, hit_test).render()
