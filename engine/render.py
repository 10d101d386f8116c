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

Anti-aliasing (``[camera] samples = N``): the trace runs at the camera's
N width x N height *sample grid* (:func:`engine.camera.sample_view_of`), and
the renderer's ``view``, ``last_depth``, ``last_retraced_tiles`` and
:meth:`Renderer.trace_pixel` are in sample-grid pixels.  With
``aa = "full"`` the store, the mesh pool's back-projection and the light
stores' receivers run at that grid too (guard band included), exactly as
for a camera of that size with one sample; only :meth:`Renderer.render`
differs, returning the mean of each pixel's N x N samples
(:func:`engine.camera.block_mean`).  So incremental equals full at any N.

Adaptive anti-aliasing (``aa = "adaptive"``) traces the same sample grid,
but over a store of one point per *image* pixel, at the base samples
(``store_view``, :func:`engine.camera.base_view_of`; ``store_step`` = N
samples per store pixel side): most pixels take their base sample alone,
so the store, the back-projection and the light stores' receivers cost
what one sample costs; a refined pixel's other samples find their first
points among the stored ones around them
(:func:`engine.trace._refract_kernels.sample_hit`), and the render outputs'
``alpha`` is computed the same way when they are asked for
(:func:`engine.samples.update_cover`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from engine.camera import (View, ViewArrays, block_mean, sample_view_of, samples_of, store_step_of, store_view_of,
                           view_of)
from engine.samples import (adaptive_into, aovs_of, base_offset, display_base, empty_first_points, refine_into,
                            update_cover, update_first_points)
from engine.trace.environment import environment_arrays
from engine.store.meshpool import MeshPool, MeshTable
from engine.store.raster import (backproject, emit_balanced, mesh_arrays, prepare_rows, run_sizes, surface_mesh,
                                 rows_in_view, surface_meshes)
from engine.trace.refract import (DEFAULT_HIT_TEST, DEPTH_MARGIN, HIT_TESTS, ChainPoint, Shading, StoreArrays, Tracer,
                            check_hit_test)
from engine.trace._refract_kernels import IMAGE_TILE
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
    return (c.eye, c.look_at, c.up, c.fov, c.width, c.height, samples_of(c), store_step_of(c), scene.guard_band)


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
    store_view : View
        The view the store is built at: ``view``, or with adaptive
        anti-aliasing the base samples' (:func:`engine.camera.base_view_of`).
    store_step : int
        Samples per store pixel side: 1, or N with adaptive anti-aliasing
        (sample (x, y) lies in store pixel (x // step, y // step) + guard).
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
                                            else changed, infer=False)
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
            self.tex_atlas, self.tex_table = texture_arrays(materials, scene.format)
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

    def rebuild(self, scene: Scene, changed: list[int] | None = None, infer: bool = True) -> Update:
        """Full build: the store of every visible surface from scratch.

        The mesh pool keeps the mesh of a surface that is the very object
        it was made for (a surface object is immutable); every other visible
        surface is tessellated, all of them in one batch
        (:func:`engine.store.raster.surface_meshes`).  Then every triangle
        of the pool is back-projected in one pass, straight into the store.
        ``changed`` (the surfaces whose geometry changed, if known) lets the
        light stores keep what does not depend on the camera.  Without it
        (and unless ``infer`` is False, as for :meth:`update` told nothing),
        with as many surfaces as before, the surfaces that are the very
        objects pooled before (immutable, so of the same geometry) are taken
        as unchanged: a camera move rebuilt by a caller who does not say what
        changed keeps the light stores as the driver's does.  Where the
        others hold most of the points, the light stores are built anew.
        """
        removed = self.store.npoints if self.store is not None else 0
        if changed is None and infer and getattr(self, "scene", None) is not None \
                and len(self.scene.surfaces) == len(scene.surfaces):
            # a visible surface changed unless it is the object pooled; a hidden one if it was pooled
            changed = [k for k, s in enumerate(scene.surfaces) if self._pooled.get(k) is not (s if s.visible else None)]
            if self._holds_most(changed):
                changed = None
        self.scene = scene
        self.samples = samples_of(scene.camera)
        self.view = sample_view_of(scene.camera, scene.guard_band)
        self.store_step = store_step_of(scene.camera)
        self.store_view = store_view_of(scene.camera, scene.guard_band) if self.store_step > 1 else self.view
        sv = self.store_view
        size = (sv.store_width, sv.store_height)
        if self.store is None or (self.store.width, self.store.height) != size:
            self.store = Store(*size, precision=self.precision)
        tessellated = self._pool_meshes(scene)
        vtx, tris, faces, mid0 = self.meshes.rows()
        sids, t0, nt = self.meshes.runs()
        prep = prepare_rows(rows_in_view(sv, vtx), ViewArrays.of(sv), vtx, tris, faces, mid0, sv.eye)
        sizes = run_sizes(prep.counts, t0, nt)

        def fill(views):
            # points go straight from the rasteriser into the store's pool
            emit_balanced(prep, views)
            views.tri[...] -= np.repeat(t0.astype(np.int32), sizes)  # the surface's own triangle index

        self.store.build_runs(sids, sizes, fill)
        if self.tracer is None or not self.tracer.rebind(sv, self.hit_test, self.store_step):
            self.tracer = Tracer(sv, self.hit_test, self.store_step)
        self.first = empty_first_points(scene.camera.width, scene.camera.height)
        # pixels whose alpha is stale, where the store holds only base samples (read when asked for)
        self._uncovered = np.zeros((scene.camera.height, scene.camera.width), bool)
        self._pending = None  # the trace's tiles whose render outputs are stale (None: all)
        # adaptive: the samples traced since their tile's reads were last reset; the pixels
        # refined in the last frame survive a rebuild of the same size as the first trace's guess
        self._traced = None
        guess = getattr(self, "_first_select", None)
        self._guess = guess if guess is not None and guess.shape == (self.view.height, self.view.width) else None
        self._base_mask = None
        self.last_refined = None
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
            batch, mesh = surface_points_and_mesh(self.store_view, surface, self.precision)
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
        (:func:`engine.camera.block_mean`); with ``aa = "adaptive"`` only
        where it is refined, else its base sample (:meth:`_render_adaptive`;
        ``last_refined`` is the mask).  The render outputs (:meth:`aovs`)
        are brought up to date with the image.
        """
        store, meshes, lights = StoreArrays.of(self.store), self.mesh_tables(), self.light_arrays()
        n = self.samples
        if n == 1 or self.scene.camera.aa != "adaptive":
            samples = self.tracer.trace(store, meshes, self._shading, lights, full)
            self._mark_first()
            return samples if n == 1 else block_mean(samples, n)
        return self._render_adaptive(store, meshes, lights, full)

    def _mark_first(self) -> None:
        """The render outputs of the last trace's tiles are to be read off the store again."""
        traced = self.tracer.last_traced
        if self._pending is not None:
            if traced.size == self._pending.size:
                self._pending = None  # every tile: a full update
            else:
                self._pending[traced] = True

    def _update_first(self) -> None:
        """Bring the render outputs up to date: the pixels whose sample tiles
        a trace traced since the last update (all of them after a rebuild)."""
        v, t, n = self.view, IMAGE_TILE, self.samples
        sv, step = self.store_view, self.store_step
        store = StoreArrays.of(self.store)
        if self._pending is None or self._pending.any():
            h = v.height // n
            if self._pending is None:
                update_first_points(self.first, None, n // step, store, sv.guard_x, sv.guard_y)
                self._uncovered[:] = step > 1
            else:
                lo, hi, _, pixels = self._touched(np.flatnonzero(self._pending), 0, h)
                update_first_points(self.first, pixels, n // step, store, sv.guard_x, sv.guard_y, (lo, hi))
                if step > 1:
                    self._uncovered[lo:hi] |= pixels[lo:hi]
            self._pending = np.zeros(-(-v.width // t) * -(-v.height // t), bool)
        if self._uncovered.any():  # alpha of a store of the base samples: the other samples' first points
            rows = np.flatnonzero(self._uncovered.any(axis=1))
            update_cover(self.first, self._uncovered, n, store, self.mesh_tables(), ViewArrays.of(sv),
                         (int(rows[0]), int(rows[-1]) + 1))
            self._uncovered[:] = False

    def _touched(self, tiles: np.ndarray, lo: int | None = None, hi: int | None = None):
        """The pixel rows that the trace's image tiles ``tiles`` meet, and their samples.

        Returns ``(lo, hi, samples, pixels)``: pixel rows lo..hi-1 (those
        given, or the tiles' own span; (0, 0) for none), ``samples`` the
        sample rows n lo .. n hi - 1 of the sample grid that lie in the
        tiles ((n (hi - lo), N width) bool), ``pixels`` (height, width) bool:
        the pixels with a sample in them.
        """
        v, t, n = self.view, IMAGE_TILE, self.samples
        twi, thi = -(-v.width // t), -(-v.height // t)
        h, w = v.height // n, v.width // n
        grid = np.zeros(twi * thi, bool)
        grid[tiles] = True
        grid = grid.reshape(thi, twi)
        if lo is None:
            rows = np.flatnonzero(grid.any(axis=1))
            if not rows.size:
                return 0, 0, np.zeros((0, v.width), bool), np.zeros((h, w), bool)
            lo, hi = rows[0] * t // n, min(h, -(-((rows[-1] + 1) * t) // n))
        pixels = np.zeros((h, w), bool)
        if tiles.size == grid.size:  # every tile (a full frame): every sample of the rows
            pixels[lo:hi] = True
            return int(lo), int(hi), np.ones(((hi - lo) * n, v.width), bool), pixels
        samples = grid[np.arange(lo * n, hi * n) // t][:, np.arange(v.width) // t]
        # a pixel's n x n samples (n <= t) meet the tiles of at most two tile rows and columns:
        # those of its first and its last sample row and column
        first, last = np.arange(lo, hi) * n, np.arange(lo, hi) * n + n - 1
        c0, c1 = np.arange(w) * n // t, (np.arange(w) * n + n - 1) // t
        g0, g1 = grid[first // t], grid[last // t]
        pixels[lo:hi] = g0[:, c0] | g0[:, c1] | g1[:, c0] | g1[:, c1]
        return int(lo), int(hi), samples, pixels

    def _render_adaptive(self, store: StoreArrays, meshes, lights, full: bool) -> np.ndarray:
        """``aa = "adaptive"`` (docs/scene-format.md): trace the base samples
        of the tiles that changed, decide which pixels are refined, then
        trace the refined pixels' other samples that are not traced yet.

        A sample's colour depends only on the store groups its tile's read
        set records, so a sample traced in an earlier frame whose tile has
        not been traced again since is still right: ``_traced`` says which
        these are (a tile traced again starts over from its base samples).
        The refinement is a function of the base samples alone, so the frame
        equals a full one bit for bit.  The first trace also traces the
        samples of the pixels refined in the last frame (where its tiles are
        traced at all): a guess, which only decides when a sample is traced,
        never what it holds (it survives a rebuild at the same size: a moving
        camera's frames refine much the same pixels).  Everything after the trace is done
        on the pixel rows the traced tiles meet (and one more on each side,
        the neighbours the rule reads), so an incremental frame costs in
        proportion to what changed; a change of the rule (view, exposure,
        threshold) redoes every row.
        """
        n, v, scene = self.samples, self.view, self.scene
        h, w = v.height // n, v.width // n
        rule = (scene.view, float(scene.exposure), float(scene.camera.aa_threshold))
        if self._base_mask is None:
            self._base_mask = np.zeros((v.height, v.width), np.uint8)
            b = base_offset(n)
            self._base_mask[b::n, b::n] = 1
            self._traced = np.zeros((v.height, v.width), bool)
            self._e = np.zeros((h, w, 3))
            self._refine = np.zeros((h, w), bool)
            # what the first trace of a frame traces in the tiles it traces: the base samples and
            # every sample of the pixels refined last frame, most of which stay refined (one
            # pass over a tile's samples, as aa = "full" makes, instead of two)
            self._first_select = self._base_mask.copy() if self._guess is None else self._guess
            self._guess = None
            self._out = np.zeros((h, w, 3), np.float32)
            self._rule = None
        samples = self.tracer.trace(store, meshes, self._shading, lights, full, select=self._first_select, copy=False)
        tiles = self.tracer.last_traced
        if rule != self._rule:
            lo, hi, touched, pixels = self._touched(tiles, 0, h)
        else:
            lo, hi, touched, pixels = self._touched(tiles)
        self._rule = rule
        if hi > lo:
            sv = self.store_view  # one point per pixel: its base sample's
            update_first_points(self.first, pixels, 1, store, sv.guard_x, sv.guard_y, (lo, hi))
            self._uncovered[lo:hi] |= pixels[lo:hi]  # alpha: read when asked for (_update_first)
            slab = slice(lo * n, hi * n)
            traced = self._traced[slab]
            np.greater(self._first_select[slab], 0, out=traced, where=touched)
            display_base(samples, n, scene.view, float(scene.exposure), self._e, (lo, hi))
            lo, hi = max(0, lo - 1), min(h, hi + 1)  # the neighbours read the rows just outside
            refine_into(self._e, self.first.surface, rule[2], self._refine, (lo, hi))
            slab = slice(lo * n, hi * n)
            expanded = np.repeat(np.repeat(self._refine[lo:hi], n, axis=0), n, axis=1)
            need = expanded & ~self._traced[slab]
            if need.any():
                select = np.zeros((v.height, v.width), np.uint8)
                select[slab] = need
                self.tracer.trace_more(store, meshes, self._shading, lights, select)
                self._traced[slab] |= need
            adaptive_into(self.tracer.image, n, self._refine, self._out, (lo, hi))
            self._first_select[slab] = self._base_mask[slab] | expanded
        self.last_refined = self._refine.copy()
        return self._out.copy()

    def aovs(self) -> dict[str, np.ndarray]:
        """The render outputs of the last frame by name (docs/scene-format.md
        "Render outputs"; :func:`engine.samples.aovs_of`): ``depth``,
        ``normal``, ``surface``, ``alpha``, new arrays of the image's size.

        They are read off the store for the pixels the traces since the last
        call traced again (every pixel after a rebuild), not before."""
        self._update_first()
        return aovs_of(self.first, self.samples)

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
        mean of samples (N i + a, N j + b), 0 <= a, b < N (with
        ``aa = "adaptive"``, where it is refined; else its base sample).
        """
        return self.tracer.trace_pixel(StoreArrays.of(self.store), self.mesh_tables(), self._shading,
                                       self.light_arrays(), x, y,
                                       [s.id for s in self.scene.surfaces])


def render(scene: Scene, hit_test: str = DEFAULT_HIT_TEST) -> np.ndarray:
    """One static scene to a linear float32 image (height, width, 3)."""
    return Renderer(scene, hit_test).render()
