"""A scene's point store and frames: the engine's public rendering API.

:class:`Renderer` owns the store of one camera and updates it one surface
at a time (the paper's free insertion and deletion of surfaces, 1.4); every
frame is then the first point of each sequence, or the refraction trace
where that point is transparent (:class:`engine.refract.Tracer`).
"""

from __future__ import annotations

import numpy as np

from engine import _refract_kernels as RK
from engine.camera import View, make_view
from engine.environment import environment_arrays
from engine.meshpool import MeshTable
from engine.raster import backproject, emit, mesh_arrays, prepare
from engine.refract import (DEFAULT_HIT_TEST, DEPTH_MARGIN, HIT_TESTS, ChainPoint, Shading, StoreArrays, Tracer,
                            check_hit_test)
from engine.scene import Camera, Scene, Surface
from engine.shade import light_table, material_table
from engine.store import Store
from engine.tessellate import tessellate

__all__ = ["ChainPoint", "DEFAULT_HIT_TEST", "DEPTH_MARGIN", "HIT_TESTS", "Renderer", "render", "surface_points",
           "surface_points_and_mesh", "view_of"]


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
        check_hit_test(hit_test)  # before the build, which is the slow part
        self.hit_test = hit_test
        self.scene = scene
        self.tracer = None
        self._shading = None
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
        shading = Shading(self.materials, self.mat_of, self.lights, float(scene.ambient),
                          float(scene.ambient_ior), int(scene.max_depth), self.env_params, self.env_image)
        if self.tracer is not None and not shading.same_as(self._shading):
            self.tracer.invalidate()  # every colour may change: trace everything again
        self._shading = shading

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
        self.tracer = Tracer(self.view, self.hit_test)

    def update_surface(self, index: int, surface: Surface) -> tuple[int, int]:
        """Re-tessellate one surface and replace its points; (removed, inserted)."""
        removed = 0
        if index in self.store.surfaces:
            handles = self.store.surfaces[index]
            removed = int(handles.size)
            self.tracer.mark_pixels(self.store.pix[handles])
            self.store.remove(index)
            del self._meshes[index]
        inserted = 0
        if surface.visible:
            batch, self._meshes[index] = surface_points_and_mesh(self.view, surface, self.precision)
            self.store.insert(index, batch)
            self.tracer.mark_pixels(batch.pix)
            inserted = len(batch)
        self._mesh_tables = None
        return removed, inserted

    def mesh_tables(self) -> MeshTable:
        """Every surface's triangles for the trace's hit refinement
        (:class:`engine.meshpool.MeshTable`; surface k's triangle t is row
        ``tri_off[k] + t``)."""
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
            self._mesh_tables = MeshTable(mesh_v, mesh_t, RK.face_normals(mesh_v, mesh_t), tri_off)
        return self._mesh_tables

    # -- frames -------------------------------------------------------------
    @property
    def last_depth(self) -> np.ndarray:
        """Chain length per image pixel in the last frame, (height, width) int32."""
        return self.tracer.last_depth

    @property
    def last_retraced_tiles(self) -> int:
        """Image tiles the last frame traced."""
        return self.tracer.last_retraced_tiles

    def render(self, full: bool = False) -> np.ndarray:
        """The frame as linear colours, (height, width, 3) float32 (a new array).

        ``full`` traces every tile whatever changed (benchmarks, checks).

        Only the image tiles whose recorded reads meet store tiles changed
        since the last render are traced again (all of them after a rebuild
        or a change of materials, lights or environment); the result is
        bit-identical to a full trace.
        """
        return self.tracer.trace(StoreArrays.of(self.store), self.mesh_tables(), self._shading, full)

    def trace_pixel(self, x: int, y: int) -> tuple[tuple[float, float, float], list[ChainPoint]]:
        """The colour of image pixel (x, y) and the chain of points its trace found."""
        return self.tracer.trace_pixel(StoreArrays.of(self.store), self.mesh_tables(), self._shading, x, y,
                                       [s.id for s in self.scene.surfaces])


def render(scene: Scene, hit_test: str = DEFAULT_HIT_TEST) -> np.ndarray:
    """One static scene to a linear float32 image (height, width, 3)."""
    return Renderer(scene, hit_test).render()
