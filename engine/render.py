"""A scene's point store and frames: the engine's public rendering API.

:class:`Renderer` composes the parts of one camera's frame:

- the point store (:class:`engine.store.pointstore.Store`): every surface's
  back-projected points, per pixel sorted by depth (paper 1.3, 1.4);
- the mesh pool (:class:`engine.store.meshpool.MeshPool`): every stored surface's
  triangles, which the trace refines its hits on;
- the shading tables (:class:`engine.trace.shade.Shading`): materials, lights,
  environment;
- the tracer (:class:`engine.trace.refract.Tracer`): the march's depth pyramid,
  the read sets and the image;
- with ``[scene] shadows``, the light stores (:class:`engine.trace.shadow.ShadowStores`):
  every light's view of the surfaces, which shading looks shadows up in.

A frame is ``update(state, changed)`` then ``render()``.  ``update`` replaces
only the surfaces listed as changed, in the store and in the mesh pool, and
tells the tracer which store pixels (and light-store pixels) changed; it rebuilds everything when the
view changes, when surfaces come or go, or when the changed surfaces hold
most of the store's points.  Nothing in an incremental frame costs in
proportion to the surfaces that did not change, and a rebuild batches its
surfaces (:meth:`Renderer.rebuild`): its cost follows the points and
triangles, not the number of surfaces.

Anti-aliasing (``[camera] samples = N``): the store, the mesh pool's
back-projection, the light stores' receivers and the trace all run at the
camera's N width x N height *sample grid* (:func:`engine.camera.sample_view_of`,
guard band included), exactly as for a camera of that size with one sample;
only :meth:`Renderer.render` differs, returning the mean of each pixel's
N x N samples (:func:`engine.camera.block_mean`).  So incremental equals
full at any N, and whatever holds of the grid holds of the samples: the
renderer's ``view``, ``last_depth``, ``last_retraced_tiles`` and
:meth:`Renderer.trace_pixel` are in sample-grid pixels.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from engine.camera import View, ViewArrays, block_mean, sample_view_of, samples_of, view_of
from engine.trace.environment import environment_arrays
from engine.store.meshpool import MeshPool, MeshTable
from engine.store.raster import (backproject, emit_balanced, mesh_arrays, prepare_rows, run_sizes, surface_mesh,
                                 rows_in_view, surface_meshes)
from engine.trace.refract import (DEFAULT_HIT_TEST, DEPTH_MARGIN, HIT_TESTS, ChainPoint, Shading, StoreArrays, Tracer,
                            check_hit_test)
from engine.scene import Scene, Surface
from engine.trace.shade import M_OPACITY, light_table, material_table
from engine.trace.texture import texture_arrays
from engine.trace.shadow import ShadowStores, empty_arrays
from engine.store.pointstore import Store

__all__ = ["ChainPoint", "DEFAULT_HIT_TEST", "DEPTH_MARGIN", "HIT_TESTS", "REBUILD_SHARE", "Renderer", "Update",
           "render", "surface_points", "surface_points_and_mesh", "view_of"]

#: Changed surfaces that hold more than this share of the store's points are
#: cheaper to rebuild with everything than to replace (hair_sway, where the
#: hair is two thirds of the store: 268 ms a frame replaced, 206 ms rebuilt).
REBUILD_SHARE = 0.5


def surface_points(view: View, surface: Surface, real=np.float32):
    """Back-projected points of one surface (an empty batch if invisible)."""
    return surface_points_and_mesh(view, surface, real)[0]


def surface_points_and_mesh(view: View, surface: Surface, real=np.float32):
    """(points, mesh) of one surface; the mesh is :func:`engine.store.raster.surface_mesh`
    (empty if invisible)."""
    mesh = surface_mesh(surface) if surface.visible else mesh_arrays([])
    return backproject(view, None, mesh, real), mesh


def _view_state(scene: Scene):
    """What decides the store's view: a change rebuilds the store."""
    c = scene.camera
    return (c.eye, c.look_at, c.up, c.fov, c.width, c.height, samples_of(c), scene.guard_band)


class Update(NamedTuple):
    """What :meth:`Renderer.update` did.

    Attributes
    ----------
    rebuilt : bool
        The store was built from scratch.
    surfaces : tuple of int
        The surfaces (indices) whose points were made anew: every visible
        one after a rebuild.
    removed, inserted : int
        Points taken out of and put into the store.
    tessellated : tuple of int
        Of ``surfaces``, those tessellated anew; a rebuild keeps the mesh of
        a surface that is the very object the mesh pool holds it for.
    """

    rebuilt: bool
    surfaces: tuple[int, ...]
    removed: int
    inserted: int
    tessellated: tuple[int, ...] = ()


class Renderer:
    """The store, mesh pool, shading tables and tracer of one camera.

    Parameters
    ----------
    scene : Scene
        A static scene (timeline already evaluated).
    hit_test : {"paper", "surfel"}
    precision : float32 or float64
        Of the stored points' depth, position, normal and uv (float32 is the
        default: the accuracy report measures no difference, docs/accuracy.md).

    Attributes
    ----------
    scene : Scene
        The state the renderer holds.
    samples : int
        N of the camera's N x N samples per pixel.
    view : View
        The view of the sample grid (:func:`engine.camera.sample_view_of`):
        ``view.width`` is N times the image's.
    store : Store
    meshes : MeshPool
    tracer : Tracer
    shadows : ShadowStores or None
        The light stores, if the scene has shadows and lights.
    last_update : Update
        What the construction or the last :meth:`update` did.
    """

    def __init__(self, scene: Scene, hit_test: str = DEFAULT_HIT_TEST, precision=np.float32):
        check_hit_test(hit_test)  # before the build, which is the slow part
        self.hit_test = hit_test
        self.precision = np.dtype(precision)
        self.store = None
        self.meshes = MeshPool()
        self._pooled: dict[int, Surface] = {}  # surface index -> the surface object whose mesh the pool holds
        self.tracer = None
        self.shadows = None
        self._shading = None
        self._materials = None
        self.last_update = self.rebuild(scene)

    # -- state --------------------------------------------------------------
    def update(self, state: Scene, changed: list[int] | None = None) -> Update:
        """Bring the renderer to ``state``, the next static scene.

        Parameters
        ----------
        state : Scene
            A static scene with the same surfaces (by index) as the current one.
        changed : list of int, optional
            Indices of the surfaces whose geometry differs from the current
            state (:meth:`engine.scene.Surface.geometry_state`); None:
            anything may have changed, rebuild.

        Returns
        -------
        Update
        """
        if (changed is None or _view_state(state) != _view_state(self.scene)
                or len(state.surfaces) != len(self.scene.surfaces) or self._holds_most(changed)):
            self.last_update = self.rebuild(state, None if len(state.surfaces) != len(self.scene.surfaces)
                                            else changed)
            return self.last_update
        self.set_tables(state)
        removed = inserted = 0
        for index in changed:
            out, put = self.update_surface(index, state.surfaces[index])
            removed += out
            inserted += put
        self._sync_shadows({}, {}, [])  # the lights may have moved
        self.last_update = Update(False, tuple(changed), removed, inserted)
        return self.last_update

    def _holds_most(self, changed: list[int]) -> bool:
        """Whether these surfaces hold more than :data:`REBUILD_SHARE` of the
        store's points: replacing them would cost more than a rebuild."""
        held = sum(self.store.surfaces[i].size for i in changed if i in self.store.surfaces)
        return held > REBUILD_SHARE * self.store.npoints

    def set_tables(self, scene: Scene) -> None:
        """Materials, lights, environment: everything that touches no point.

        A change of any of them makes the next render trace every tile.
        """
        self.scene = scene
        materials = tuple(s.material for s in scene.surfaces)
        if materials != self._materials:  # identical objects compare at once
            self._materials = materials
            self.materials = material_table(list(materials))
            self.tex_atlas, self.tex_table = texture_arrays(materials)
            self.mat_of = np.arange(max(len(materials), 1), dtype=np.int32)
            self._opacity = np.ascontiguousarray(self.materials[self.mat_of, M_OPACITY]) if materials else np.ones(1)
        self.lights = light_table(scene.lights)
        self._no_shadows = empty_arrays(len(scene.lights), len(materials), self.precision)
        self.env_params, self.env_image = environment_arrays(scene)
        shading = Shading(self.materials, self.mat_of, self.lights, float(scene.ambient),
                          float(scene.ambient_ior), int(scene.max_depth), self.env_params, self.env_image,
                          self.tex_atlas, self.tex_table)
        if self.tracer is not None and not shading.same_as(self._shading):
            self.tracer.invalidate()  # every colour may change: trace everything again
        self._shading = shading

    def rebuild(self, scene: Scene, changed: list[int] | None = None) -> Update:
        """Full build: the store of every visible surface from scratch.

        The mesh pool keeps the mesh of a surface that is the very object
        it was made for (a surface object is immutable); every other visible
        surface is tessellated, all of them in one batch
        (:func:`engine.store.raster.surface_meshes`).  Then every triangle
        of the pool is back-projected in one pass, straight into the store.
        ``changed`` (the surfaces whose geometry changed, if known) lets the
        light stores keep what does not depend on the camera.
        """
        removed = self.store.npoints if self.store is not None else 0
        self.scene = scene
        self.samples = samples_of(scene.camera)
        self.view = sample_view_of(scene.camera, scene.guard_band)
        size = (self.view.store_width, self.view.store_height)
        if self.store is None or (self.store.width, self.store.height) != size:
            self.store = Store(*size, precision=self.precision)
        tessellated = self._pool_meshes(scene)
        vtx, tris, faces, mid0 = self.meshes.rows()
        sids, t0, nt = self.meshes.runs()
        prep = prepare_rows(rows_in_view(self.view, vtx), ViewArrays.of(self.view), vtx, tris, faces, mid0,
                            self.view.eye)
        sizes = run_sizes(prep.counts, t0, nt)

        def fill(views):
            # points go straight from the rasteriser into the store's pool
            emit_balanced(prep, views)
            views.tri[...] -= np.repeat(t0.astype(np.int32), sizes)  # the surface's own triangle index

        self.store.build_runs(sids, sizes, fill)
        self.tracer = Tracer(self.view, self.hit_test)
        self.set_tables(scene)
        self._sync_shadows(None, None, changed)
        return Update(True, tuple(sorted(self._pooled)), removed, self.store.npoints, tessellated)

    def _pool_meshes(self, scene: Scene) -> tuple[int, ...]:
        """Bring the mesh pool to the visible surfaces of ``scene``; the
        surfaces tessellated (in one batch)."""
        surfaces = scene.surfaces
        keep = {k for k, s in self._pooled.items() if k < len(surfaces) and surfaces[k] is s and s.visible}
        if not keep:
            self.meshes.clear()
        else:
            for k in [k for k in self._pooled if k not in keep]:
                self.meshes.remove(k)
        self._pooled = {k: self._pooled[k] for k in sorted(keep)}
        new = [k for k, s in enumerate(surfaces) if s.visible and k not in keep]
        if new:
            self.meshes.insert_many(new, surface_meshes([surfaces[k] for k in new]))
            self._pooled.update((k, surfaces[k]) for k in new)
        return tuple(new)

    def _sync_shadows(self, meshes: dict | None, receivers: dict | None, changed: list[int] | None) -> None:
        """Bring the light stores to ``self.scene`` (see
        :meth:`engine.trace.shadow.ShadowStores.sync`) and tell the tracer what they changed.

        ``meshes``: those of the changed surfaces if at hand (else the mesh
        pool's); ``receivers`` None: every surface's points changed (a new store).
        """
        scene = self.scene
        if not (scene.shadows and scene.lights):
            self.shadows = None
            self.tracer.set_light_grid(1, 0)
            return
        if self.shadows is None or self.shadows.R != scene.shadow_resolution:
            self.shadows = ShadowStores(scene.shadow_resolution, self.precision)
            changed = None  # a new light store needs every surface
            receivers = None
        if receivers is None:  # every surface's points are new: their bounds in one pass over the store
            self.shadows.receivers_of_store(scene, self.store)
            receivers = {}
        rebuilt, pixels = self.shadows.sync(scene, self.meshes, receivers, changed, meshes)
        self.tracer.set_light_grid(self.shadows.R, self.shadows.read_bits())
        if rebuilt:
            self.tracer.invalidate()
        else:
            self.tracer.mark_light_pixels(pixels)

    def update_surface(self, index: int, surface: Surface) -> tuple[int, int]:
        """Re-tessellate one surface and replace its points and triangles;
        (points removed, points inserted)."""
        removed = 0
        if index in self.store.surfaces:
            handles = self.store.surfaces[index]
            removed = int(handles.size)
            self.tracer.mark_pixels(self.store.pix[handles])
            self.store.remove(index)
        if index in self.meshes:
            self.meshes.remove(index)
        self._pooled.pop(index, None)
        inserted = 0
        meshes, receivers = {}, {index: np.zeros((0, 3))}
        if surface.visible:
            batch, mesh = surface_points_and_mesh(self.view, surface, self.precision)
            self.store.insert(index, batch)
            self.meshes.insert(index, mesh)
            self._pooled[index] = surface
            self.tracer.mark_pixels(batch.pix)
            inserted = len(batch)
            meshes[index], receivers[index] = mesh, batch.pos
        if self.shadows is not None:
            self._sync_shadows(meshes, receivers, [index])
        return removed, inserted

    def mesh_tables(self) -> MeshTable:
        """Every stored surface's triangles (:class:`engine.store.meshpool.MeshTable`;
        surface k's triangle t is row ``tri_off[k] + t``)."""
        return self.meshes.table()

    # -- frames -------------------------------------------------------------
    @property
    def last_depth(self) -> np.ndarray:
        """Chain length per sample in the last frame, (N height, N width) int32
        (per image pixel with one sample)."""
        return self.tracer.last_depth

    @property
    def last_retraced_tiles(self) -> int:
        """Tiles of the sample grid (8 x 8 samples) the last frame traced."""
        return self.tracer.last_retraced_tiles

    def render(self, full: bool = False) -> np.ndarray:
        """The frame as linear colours, (height, width, 3) float32 (a new array).

        ``full`` traces every tile whatever changed (benchmarks, checks).

        Only the image tiles whose recorded reads meet store tiles changed
        since the last render are traced again (all of them after a rebuild
        or a change of materials, lights or environment); the result is
        bit-identical to a full trace.  With N x N samples the trace makes
        the (N height, N width) samples and each pixel is the mean of its
        N x N block, taken in float64 and rounded once to float32
        (:func:`engine.camera.block_mean`).
        """
        samples = self.tracer.trace(StoreArrays.of(self.store), self.mesh_tables(), self._shading,
                                    self.light_arrays(), full)
        return samples if self.samples == 1 else block_mean(samples, self.samples)

    def light_arrays(self):
        """The light stores as the kernels read them (no face per light
        without shadows: every light fully visible)."""
        if self.shadows is None:
            return self._no_shadows
        return self.shadows.arrays(self._opacity, 0, self.mesh_tables())

    def trace_pixel(self, x: int, y: int) -> tuple[tuple[float, float, float], list[ChainPoint]]:
        """The colour of sample (x, y) and the chain of points its trace found.

        (x, y) is a pixel of the sample grid (``view``), the image pixel
        itself with one sample; with N x N samples, image pixel (i, j) is the
        mean of samples (N i + a, N j + b), 0 <= a, b < N.
        """
        return self.tracer.trace_pixel(StoreArrays.of(self.store), self.mesh_tables(), self._shading,
                                       self.light_arrays(), x, y,
                                       [s.id for s in self.scene.surfaces])


def render(scene: Scene, hit_test: str = DEFAULT_HIT_TEST) -> np.ndarray:
    """One static scene to a linear float32 image (height, width, 3)."""
    return Renderer(scene, hit_test).render()
