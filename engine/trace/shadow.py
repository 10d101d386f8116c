"""Shadows from light stores: each light sees the scene as the camera does
(docs/scene-format.md "Shadows"; the paper's conclusion: discrete points make
shadows simple).

A light's view is a point store built by the camera's back-projection
(:mod:`engine.store.raster`), one surface at a time, so a changed surface is
replaced in it at a cost in proportion to that surface:

- a directional light gets one orthographic face along its direction.  Its
  window is fitted to the *receivers*: the points of the camera's store,
  which are all a trace ever shades, so its pixels are spent where they are
  seen (a floor far larger than the view costs no resolution).  Occluders
  need no fitting: along the light, an occluder's shadow has its lateral
  coordinates, so only occluders inside the window can shadow a receiver.
  The window is a function of the receivers' bounds, snapped outward to a
  grid (:func:`fit_window`), so that a small object moving inside it leaves
  it unchanged and the light store is updated, not rebuilt;
- a point light gets six perspective faces of 90 degrees (a cube), which
  depend on nothing but its position: a camera move rebuilds none of them.

All faces of all lights are stacked in one :class:`engine.store.pointstore.Store` of
R x (R * faces) pixels (R = ``[scene] shadow_resolution``); the lookup and
its depth bias are in :mod:`engine.trace._shadow_kernels`.
"""

from __future__ import annotations

import math

import numpy as np

from engine.trace import _shadow_kernels as SK
from engine.trace._shadow_kernels import FACE_COLS, LightStoreArrays
from engine.camera import View, ViewArrays, make_view
from engine.store.meshpool import MeshPool, MeshTable
from engine.store.raster import (emit, emit_balanced, prepare_in, prepare_rows, rows_in_view, rows_on_plane, run_sizes,
                                 to_view_elementwise)
from engine.scene import Scene
from engine.store.pointstore import PointBatch, Store, empty_batch

__all__ = ["ShadowStores", "empty_arrays", "fit_window", "light_basis"]

#: A directional light's window is the receivers' bounds widened by this
#: share before snapping (:func:`fit_window`).
WINDOW_MARGIN = 0.07
#: Window sides are snapped to 2^(k / WINDOW_STEPS) and its corner to
#: multiples of a sixteenth of the side.
WINDOW_STEPS = 4
WINDOW_GRID = 16
#: The cube faces of a point light: forward axis and up.
CUBE = (((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)), ((-1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
        ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)), ((0.0, -1.0, 0.0), (0.0, 0.0, 1.0)),
        ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)), ((0.0, 0.0, -1.0), (0.0, 1.0, 0.0)))


def light_basis(direction) -> np.ndarray:
    """Rows right, up, forward of a directional light's face; forward is
    the unit direction the light travels (the camera's convention)."""
    f = np.asarray(direction, dtype=np.float64)
    f = f / np.linalg.norm(f)
    up = np.array([0.0, 1.0, 0.0]) if abs(f[1]) < 0.9 else np.array([1.0, 0.0, 0.0])
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    return np.stack([r, np.cross(r, f), f])


def fit_window(lo_x: float, hi_x: float, lo_y: float, hi_y: float) -> tuple[float, float, float]:
    """(centre x, centre y, half side) of a square window holding the box.

    The side is the box's larger extent widened by :data:`WINDOW_MARGIN`,
    rounded up to a power of 2^(1/WINDOW_STEPS); the corner is rounded down
    to a multiple of side / WINDOW_GRID, which the margin leaves room for.
    So the window depends on the bounds only, and moves in steps.
    """
    extent = max(hi_x - lo_x, hi_y - lo_y, 1e-9 * max(abs(lo_x), abs(hi_x), abs(lo_y), abs(hi_y), 1e-30))
    side = 2.0 ** (math.ceil(WINDOW_STEPS * math.log2(extent * (1.0 + WINDOW_MARGIN))) / WINDOW_STEPS)
    grid = side / WINDOW_GRID
    x0 = math.floor(lo_x / grid) * grid
    y0 = math.floor(lo_y / grid) * grid
    return x0 + 0.5 * side, y0 + 0.5 * side, 0.5 * side


def empty_arrays(nlights: int, nsurfaces: int, real=np.float32) -> LightStoreArrays:
    """Light stores with no face: every light fully visible (shadows off)."""
    return LightStoreArrays(np.zeros(1, np.int32), np.zeros(1, np.int64), np.zeros(1, np.int32),
                            np.zeros(1, real), np.zeros((1, 3), real), np.zeros(1, np.int32),
                            np.zeros(1, np.int32), np.zeros(max(nsurfaces, 1)), np.zeros((1, FACE_COLS)),
                            np.zeros((max(nlights, 1), 2), np.int64), 1, 0, MeshPool().table())


def _light_state(scene: Scene):
    """What decides the faces of the lights (their geometry)."""
    return tuple((l.kind, l.direction if l.kind == "directional" else l.position) for l in scene.lights)


class ShadowStores:
    """The light stores of one scene: every light's faces in one store.

    Parameters
    ----------
    resolution : int
        Pixels per side of a face.
    precision : float32 or float64
        Of the stored points (as the camera's store).

    Attributes
    ----------
    store : Store or None
        The stacked faces (None before :meth:`sync`).
    faces : ndarray of shape (F, FACE_COLS), float64
    light_face : ndarray of shape (L, 2), int64
    rebuilds : int
        Full builds so far (a test and benchmark counter).
    """

    def __init__(self, resolution: int, precision=np.float32):
        self.R = int(resolution)
        self.precision = np.dtype(precision)
        self.store = None
        self.faces = np.zeros((0, FACE_COLS))
        self.light_face = np.zeros((0, 2), np.int64)
        self._views = []  # per face: the engine.camera.View of a perspective face, None for orthographic
        self.rebuilds = 0
        self._lights = None
        self._bounds = {}  # surface index -> (L, 4) receivers' bounds per light (lo x, hi x, lo y, hi y)

    # -- faces --------------------------------------------------------------
    def _directional_bases(self, scene: Scene):
        return {k: light_basis(l.direction) for k, l in enumerate(scene.lights) if l.kind == "directional"}

    def _make_faces(self, scene: Scene, bases) -> tuple[np.ndarray, np.ndarray]:
        rows, light_face, views = [], np.zeros((len(scene.lights), 2), np.int64), []
        for k, light in enumerate(scene.lights):
            light_face[k] = len(rows), 1 if light.kind == "directional" else 6
            if light.kind == "directional":
                row = np.zeros(FACE_COLS)
                row[SK.F_KIND] = SK.ORTHO
                row[SK.F_RX:SK.F_FZ + 1] = bases[k].ravel()
                row[SK.F_CX], row[SK.F_CY], row[SK.F_HALF] = self._window(k)
                row[SK.F_A], row[SK.F_S] = 1.0, 2.0 / self.R
                rows.append(row)
                views.append(None)
            else:
                for view in self._cube(light.position):
                    row = np.zeros(FACE_COLS)
                    row[SK.F_KIND] = SK.PERSPECTIVE
                    row[SK.F_OX:SK.F_OZ + 1] = view.eye
                    row[SK.F_RX:SK.F_FZ + 1] = view.basis.ravel()
                    row[SK.F_A], row[SK.F_S] = view.a, view.s
                    rows.append(row)
                    views.append(view)
        return np.array(rows).reshape(-1, FACE_COLS), light_face, views

    def _cube(self, position):
        p = np.asarray(position, dtype=np.float64)
        return [make_view(p, p + np.asarray(f), up, 90.0, self.R, self.R) for f, up in CUBE]

    def _window(self, k: int) -> tuple[float, float, float]:
        b = [self._bounds[s][k] for s in sorted(self._bounds) if np.isfinite(self._bounds[s][k, 0])]
        if not b:
            return 0.0, 0.0, 1.0
        b = np.array(b)
        return fit_window(b[:, 0].min(), b[:, 1].max(), b[:, 2].min(), b[:, 3].max())

    def _receiver_bounds(self, bases, nlights: int, pos: np.ndarray) -> np.ndarray:
        """Per light, the bounds of these receivers (camera store points) in
        its window's coordinates (+inf rows for point lights or no points)."""
        out = np.full((nlights, 4), np.inf)
        if pos.shape[0] == 0:
            return out
        p = pos.astype(np.float64)
        for k, basis in bases.items():
            x = p[:, 0] * basis[0, 0] + p[:, 1] * basis[0, 1] + p[:, 2] * basis[0, 2]
            y = p[:, 0] * basis[1, 0] + p[:, 1] * basis[1, 1] + p[:, 2] * basis[1, 2]
            out[k] = x.min(), x.max(), y.min(), y.max()
        return out

    def receivers_of_store(self, scene: Scene, store) -> None:
        """Every surface's receiver bounds from a camera store's points (one
        pass over its pool): what :meth:`sync` needs after the camera's
        store is built anew."""
        bases = self._directional_bases(scene)
        bounds = np.full((len(scene.surfaces), len(scene.lights), 4), np.inf)
        for k, basis in bases.items():
            per = np.tile(np.array([np.inf, -np.inf, np.inf, -np.inf]), (len(scene.surfaces), 1))
            SK.surface_bounds(store.pos, store.sid, np.ascontiguousarray(basis), per)
            bounds[:, k] = per
        bounds[~np.isfinite(bounds[..., 0])] = np.inf  # surfaces with no point, as _receiver_bounds says
        self._bounds = {s: bounds[s] for s in range(len(scene.surfaces))}

    # -- points -------------------------------------------------------------
    def _face_view(self, f: int):
        """(view arrays, eye) of face f: its grid and the eye that decides its
        points' front faces and the line curved points move along."""
        face = self.faces[f]
        if face[SK.F_KIND] != SK.ORTHO:
            return ViewArrays.of(self._views[f]), self._views[f].eye
        R = self.R
        # the orthographic face's grid: its coordinates map the window to [-1, 1]^2 on z = 1;
        # the eye (no lookup reads the front-face flag) far back along the light, so that
        # "front" means facing the light
        ortho = ViewArrays.of(View(np.zeros(3), np.eye(3), 1.0, 1.0, 2.0 / R, R, R))
        centre = face[SK.F_CX] * face[SK.F_RX:SK.F_RZ + 1] + face[SK.F_CY] * face[SK.F_UX:SK.F_UZ + 1]
        return ortho, centre - 1e6 * max(face[SK.F_HALF], 1.0) * face[SK.F_FX:SK.F_FZ + 1]

    def _face_coords(self, f: int, pos: np.ndarray) -> np.ndarray:
        """Vertices ``pos`` (V, 3) in face f's coordinates."""
        face = self.faces[f]
        if face[SK.F_KIND] == SK.ORTHO:
            return self._ortho_coords(face, pos)
        return to_view_elementwise(self._views[f], pos)

    def _face_rows(self, f: int, vtx: np.ndarray) -> np.ndarray:
        """:meth:`_face_coords` of vertex rows (V, V_COLS), in a kernel (the same bits)."""
        face = self.faces[f]
        if face[SK.F_KIND] == SK.ORTHO:
            return rows_on_plane(vtx, face[SK.F_RX:SK.F_RZ + 1], face[SK.F_UX:SK.F_UZ + 1],
                                 face[[SK.F_CX, SK.F_CY]], face[SK.F_HALF])
        return rows_in_view(self._views[f], vtx)

    def _prepare_surface(self, mesh) -> list:
        """(face, :class:`engine.store.raster.Prepared`) of one surface's mesh in
        every face it has points in."""
        preps = []
        if mesh.tris.shape[0]:
            for f in range(self.faces.shape[0]):
                view, eye = self._face_view(f)
                prep = prepare_in(self._face_coords(f, mesh.pos), view, mesh, eye)
                if prep.n:
                    preps.append((f, prep))
        return preps

    def _emit_surface(self, preps: list, out: PointBatch) -> None:
        """Write the prepared faces' points into ``out`` (one after the
        other; face f's pixels offset by f R R)."""
        start = 0
        for f, prep in preps:
            part = PointBatch(*(a[start:start + prep.n] for a in out))
            emit(prep, part)
            if f:
                part.pix[:] += np.int32(f * self.R * self.R)
            face = self.faces[f]
            if face[SK.F_KIND] == SK.ORTHO:  # depth along the light, from the exact position
                SK.light_depths(part.pos, face[SK.F_FX], face[SK.F_FY], face[SK.F_FZ], part.z)
            start += prep.n

    def _surface_batch(self, mesh) -> PointBatch:
        """One surface's points in every face, stacked."""
        preps = self._prepare_surface(mesh)
        out = empty_batch(sum(p.n for _, p in preps), self.precision)
        self._emit_surface(preps, out)
        return out

    @staticmethod
    def _ortho_coords(face, pos):
        """Vertices on the face's plane z = 1: the window maps to [-1, 1]^2
        (elementwise, so equal vertices map to equal bits)."""
        out = np.empty_like(pos)
        half = face[SK.F_HALF]
        for r, (c0, cen) in enumerate(((SK.F_RX, SK.F_CX), (SK.F_UX, SK.F_CY))):
            out[:, r] = (pos[:, 0] * face[c0] + pos[:, 1] * face[c0 + 1] + pos[:, 2] * face[c0 + 2] - face[cen]) / half
        out[:, 2] = 1.0
        return out

    # -- state --------------------------------------------------------------
    def sync(self, scene: Scene, pool: MeshPool, receivers: dict, changed=None,
             meshes: dict | None = None) -> tuple[bool, np.ndarray]:
        """Bring the light stores to ``scene``.

        Parameters
        ----------
        scene : Scene
        pool : MeshPool
            The meshes of every visible surface of ``scene`` (the renderer's).
        receivers : dict of int to ndarray of shape (N, 3)
            The camera store points of the surfaces whose points changed
            (all of them after a camera store rebuild); a surface missing
            from ``pool`` is invisible.
        changed : list of int, optional
            Surfaces whose geometry changed; None: anything may have.
        meshes : dict of int to mesh, optional
            Meshes of changed surfaces at hand (else they are read from ``pool``).

        Returns
        -------
        (rebuilt, pixels) : bool and ndarray of int32
            Whether everything was built again (then every light-store read
            is stale), else the light-store pixels whose sequences changed.
        """
        lights = (_light_state(scene), len(scene.surfaces))
        rebuild = changed is None or lights != self._lights or self.store is None
        bases = self._directional_bases(scene)
        for k, pos in receivers.items():
            self._bounds[k] = self._receiver_bounds(bases, len(scene.lights), pos)
        faces, light_face, views = self._make_faces(scene, bases)
        if rebuild or not np.array_equal(faces, self.faces):
            self._lights = lights
            self.faces, self.light_face, self._views = faces, light_face, views
            self._build(pool)
            return True, np.zeros(0, np.int32)
        dirty = []
        for k in changed:
            if k in self.store.surfaces:
                dirty.append(self.store.pix[self.store.surfaces[k]])
                self.store.remove(k)
            if k in pool:
                mesh = meshes[k] if meshes is not None and k in meshes else pool.mesh(k)
                batch = self._surface_batch(mesh)
                self.store.insert(k, batch)
                dirty.append(batch.pix)
        return False, (np.concatenate(dirty) if dirty else np.zeros(0, np.int32))

    def _build(self, pool: MeshPool):
        """Every face of every light from scratch: each face back-projects
        every surface of ``pool`` in one pass, straight into the store, where
        each surface's points are its faces' one after the other (as
        :meth:`_surface_batch` stacks them)."""
        R, F = self.R, self.faces.shape[0]
        if self.store is None or (self.store.width, self.store.height) != (R, R * max(F, 1)):
            self.store = Store(R, R * max(F, 1), precision=self.precision)
        vtx, tris, rows, mid0 = pool.rows()
        sids, t0, nt = pool.runs()
        preps, n = [], np.zeros((sids.size, F), np.int64)
        for f in range(F):
            view, eye = self._face_view(f)
            prep = prepare_rows(self._face_rows(f, vtx), view, vtx, tris, rows, mid0, eye)
            n[:, f] = run_sizes(prep.counts, t0, nt)
            preps.append(prep)
        sizes = n.sum(axis=1)
        # where surface k's points of face f start: after its points of the faces before
        start = (np.cumsum(sizes) - sizes)[:, None] + (np.cumsum(n, axis=1) - n)
        live = np.repeat(t0 - (np.cumsum(nt) - nt), nt) + np.arange(int(nt.sum()))  # rows of the runs
        face_of = np.repeat(np.tile(np.arange(F, dtype=np.int32), sids.size), n.reshape(-1))

        def fill(views):
            for f, prep in enumerate(preps):
                if not prep.n:
                    continue
                first = np.zeros(prep.counts.size + 1, np.int64)  # points before each row
                np.cumsum(prep.counts, out=first[1:])
                offsets = prep.offsets.copy()  # moved to each run's start in the store
                offsets[live] += np.repeat(start[:, f] - first[t0], nt)
                emit_balanced(prep._replace(offsets=offsets), views)
            views.tri[...] -= np.repeat(np.repeat(t0.astype(np.int32), F), n.reshape(-1))
            views.pix[...] += face_of * np.int32(R * R)
            for f in range(F):
                face = self.faces[f]
                if face[SK.F_KIND] == SK.ORTHO:  # depth along the light, from the exact position
                    sel = np.flatnonzero(face_of == f)
                    z = np.empty(sel.size, views.z.dtype)
                    SK.light_depths(views.pos[sel], face[SK.F_FX], face[SK.F_FY], face[SK.F_FZ], z)
                    views.z[sel] = z

        self.store.build_runs(sids, sizes, fill)
        self.rebuilds += 1

    def arrays(self, opacity: np.ndarray, bit0: int, mesh: MeshTable) -> LightStoreArrays:
        """The kernels' view (:class:`engine.trace._shadow_kernels.LightStoreArrays`);
        ``mesh`` holds every surface of the light stores (the renderer's
        :meth:`engine.store.meshpool.MeshPool.table`: the same meshes)."""
        s = self.store
        return LightStoreArrays(s.seq, s.seq_start, s.seq_len, s.z, s.nrm, s.sid, s.tri, opacity, self.faces,
                                self.light_face, self.R, bit0, mesh)

    def read_bits(self) -> int:
        """Bits of the read sets that light-store lookups mark."""
        g = SK.READ_GROUP
        return -(-(self.R * max(self.faces.shape[0], 1)) // g) * -(-self.R // g)

    def stats(self) -> dict:
        s = self.store
        return {"faces": int(self.faces.shape[0]), "resolution": self.R,
                "points": 0 if s is None else s.npoints, "rebuilds": self.rebuilds}
