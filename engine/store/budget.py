"""Memory estimates of a scene's store and meshes, before anything is built.

The command line refuses a render whose estimate exceeds its budget
(``--max-memory``) before it allocates anything, so that a too-large size or
resolution fails with one line instead of the machine's out-of-memory killer.

Model (docs/how-it-works.md "The store")
-----------------------------
Every visible surface is bounded by a parallelepiped (its kind's local
bounding box, :attr:`engine.kinds.surfaces.Kind.bounds`, through the
surface's transform); hair by one box per strand segment, the strand's
polyline widened by the tube's radius; a mesh by its file's bounding box.
Its mesh's bytes follow its vertex and triangle counts
(:attr:`engine.kinds.surfaces.Kind.mesh_size`).  Each face of
the box is clipped to the near plane (``engine.store.raster.NEAR``), projected
onto the image plane and clipped to the store's view (guard band included),
and its area is counted in store pixels.  A convex box's faces cover its
silhouette twice, so

    points ~= layers * (sum of the projected face areas) / 2

with ``layers`` = 2 for closed kinds (:attr:`engine.kinds.surfaces.Kind.closed`:
sphere, box, cylinder, torus, hair, mesh; a front and a back point per
covered pixel) and 1 for open ones (rectangle, disk, bezier).  A flat surface's box is flat: its two big faces
coincide and the estimate is the surface's own projected area.  The box's
silhouette is larger than a curved surface's (4/pi for a sphere seen
face-on, up to about 1.6 from a corner), so the estimate is an upper-ish
one; a torus seen edge-on (up to 4 layers) is the case it underestimates.

Bytes then follow :meth:`engine.store.pointstore.Store.build_direct` on a new store
(``Store()`` starts with 2^16 pool slots and 2^16 handles): a pool of
``total + total // 16 + 16`` slots of the ``POOL_FIELDS`` attributes once
``total`` points outgrow the first 2^16 (the 2^16 until then), the handle
array ``seq`` of ``need + need // 16 + 16`` handles once ``need`` = the
points plus ``SLACK`` spare slots per non-empty pixel outgrows its first
2^16, and 8 + 4 + 4 bytes per store pixel (``seq_start``, ``seq_len``,
``seq_cap``): what ``Store.stats()["bytes"]`` counts after a full build.
Incremental frames can grow both arrays to about twice that: the pool
doubles when an insert runs out of free slots (``Store._grow_pool``), and
``seq`` grows to twice its live entries when a compaction cannot make room
(``Store._make_room``).  tests/test_robustness.py compares the estimate with
real builds (between 0.5x and 3x of ``stats()["bytes"]``).

Light stores (``[scene] shadows``, :mod:`engine.trace.shadow`): R x R pixels per
face (R = ``shadow_resolution``; a directional light has one face, a point
light six).  A directional light's window is fitted to what the camera's
store holds, so its face is nearly covered; a point light's cube sees every
direction.  Both are counted as fully covered, each pixel holding the
camera store's mean layers (points per covered pixel, at least 1): the
same store model then gives their bytes.  The read sets grow by one bit
per 32 x 32 light pixels per image tile.

Anti-aliasing (``[camera] samples = N``): the trace's frame buffers and
its tiles are those of the camera's N width x N height sample grid
(:func:`engine.camera.sample_view_of`); so is the store with ``aa = "full"``,
whose pixels, and about its points, grow N^2-fold.  With ``aa = "adaptive"``
the store holds the base samples only (:func:`engine.camera.store_view_of`),
the image's own size.  The image the frame returns is the camera's size.
"""

from __future__ import annotations

import math
import re
from typing import NamedTuple

import numpy as np

from engine.camera import sample_view_of, store_view_of
from engine.kinds import kind_of
from engine.kinds.surfaces import affine
from engine.store.raster import NEAR
from engine.scene import Scene, Surface
from engine.store.pointstore import POOL_FIELDS, SLACK, Store

__all__ = ["MemoryEstimate", "estimate_points", "estimate_store_bytes", "estimate_mesh_bytes",
           "estimate_light_bytes", "estimate_memory", "light_faces", "parse_size", "format_size", "physical_memory"]

#: Bytes per tessellated vertex alive at once: the patch (position, normal,
#: uv, float64), ``mesh_arrays``' copy and the renderer's concatenated mesh
#: table (both with the bend too) and the view coordinates of the back-projection.
MESH_BYTES_PER_VERTEX = 64 + 2 * 72 + 24
#: Bytes per quad: two int32 triangles, twice (mesh and global table), the
#: table's face and edge-midpoint normals (12 float64) and edge neighbours
#: (int32, ``adj``), plus the back-projection's per-triangle counts and
#: offsets (int64).
MESH_BYTES_PER_QUAD = 2 * (2 * 12) + 2 * 96 + 2 * 12 + 2 * (2 * 8)
_INITIAL_CAPACITY = 1 << 16  # Store() default (engine.store.pointstore.Store.__init__)


def _pool_bytes_per_point() -> int:
    probe = Store(1, 1, capacity=16)
    return sum(getattr(probe, a).itemsize * (getattr(probe, a).size // probe.capacity)
               for a in POOL_FIELDS)


#: Bytes of one pool slot (every ``POOL_FIELDS`` attribute).
POOL_BYTES_PER_POINT = _pool_bytes_per_point()
#: ``seq_start`` (int64), ``seq_len`` and ``seq_cap`` (int32) per store pixel.
BYTES_PER_PIXEL = 8 + 4 + 4


class MemoryEstimate(NamedTuple):
    """Estimated bytes of one static scene state (see the module notes)."""

    points: int  # store points
    covered: int  # store pixels with at least one point (bounded by the store)
    store: int  # what Store.stats()["bytes"] would count after a full build
    meshes: int  # tessellation and mesh tables of the visible surfaces
    other: int  # the pool's free-slot stack, the frame and its depth buffer
    store_width: int
    store_height: int
    largest_mesh: tuple[str, int] = ("", 0)  # the visible surface with the largest mesh: (id, bytes)
    lights: int = 0  # the light stores (shadows) and their read sets

    @property
    def total(self) -> int:
        return self.store + self.meshes + self.other + self.lights


# ---------------------------------------------------------------- geometry

def _local_boxes(surface: Surface) -> np.ndarray:
    """Object-space parallelepipeds that hold the surface, (B, 4, 3) float64:
    an origin and three edges each (its kind's bounds)."""
    return kind_of(surface).bounds(surface.geometry)


def _box_faces(boxes: np.ndarray) -> np.ndarray:
    """The six faces of each parallelepiped, (B, 6, 4, 3)."""
    o, e = boxes[:, 0], boxes[:, 1:]
    faces = []
    for ia, ib, ic in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
        a, b, c = e[:, ia], e[:, ib], e[:, ic]
        for base in (o, o + c):
            faces.append(np.stack([base, base + a, base + a + b, base + b], axis=1))
    return np.stack(faces, axis=1)


def _clip(poly: np.ndarray, count: np.ndarray, k: int, bound: float, keep_above: bool):
    """Sutherland-Hodgman on many convex polygons at once: the part with
    coordinate k >= bound (``keep_above``) or <= bound.

    ``poly`` (F, K, D) holds ``count`` (F,) vertices per polygon; returns
    (F, K + 1, D) and the new counts.  Only polygons that straddle the line
    are cut; the others are kept whole or dropped.
    """
    f, kmax, dim = poly.shape
    d = poly[:, :, k] - bound if keep_above else bound - poly[:, :, k]
    valid = np.arange(kmax)[None, :] < count[:, None]
    inside = (d >= 0) | ~valid
    outside = (d < 0) | ~valid
    out = np.zeros((f, kmax + 1, dim))
    out[:, :kmax] = poly
    n = np.where(inside.all(axis=1), count, 0)
    cut = np.flatnonzero(~inside.all(axis=1) & ~outside.all(axis=1))
    if cut.size:
        sub, cnt, dsub = poly[cut], count[cut], d[cut]
        res = np.zeros((cut.size, kmax + 1, dim))
        m = np.zeros(cut.size, np.int64)
        rows = np.arange(cut.size)
        for i in range(kmax):
            ok = i < cnt
            j = (i + 1) % np.maximum(cnt, 1)
            p, q = sub[:, i], sub[rows, j]
            dp, dq = dsub[:, i], dsub[rows, j]
            keep = ok & (dp >= 0)
            res[rows[keep], m[keep]] = p[keep]
            m += keep
            cross = ok & ((dp >= 0) != (dq >= 0))
            w = dp[cross] / (dp[cross] - dq[cross])
            res[rows[cross], m[cross]] = p[cross] + w[:, None] * (q[cross] - p[cross])
            m += cross
        out[cut] = res
        n[cut] = m
    return out, n


def _shoelace(p: np.ndarray, count: np.ndarray) -> np.ndarray:
    rows = np.arange(len(p))
    area = np.zeros(len(p))
    for i in range(p.shape[1]):
        q0 = p[:, i]
        q1 = p[rows, (i + 1) % np.maximum(count, 1)]
        area += np.where(i < count, q0[:, 0] * q1[:, 1] - q1[:, 0] * q0[:, 1], 0.0)
    return np.abs(area) / 2.0


def _projected_areas(faces: np.ndarray, view) -> np.ndarray:
    """Areas on the image plane z = 1 of planar world quads (F, 4, 3), clipped
    to z >= NEAR and to the store's view |x| <= store_a, |y| <= store_b."""
    a, b = view.store_a, view.store_b
    p = (faces - view.eye) @ view.basis.T
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    # most faces lie wholly inside the view: no clipping for them
    inside = np.all((z >= NEAR) & (np.abs(x) <= a * z) & (np.abs(y) <= b * z), axis=1)
    area = np.zeros(len(p))
    if inside.any():
        q = p[inside]
        area[inside] = _shoelace(q[..., :2] / q[..., 2:], np.full(len(q), 4))
    rest = np.flatnonzero(~inside)
    if rest.size:
        q, count = _clip(p[rest], np.full(rest.size, 4, np.int64), 2, NEAR, True)
        zq = np.where(q[:, :, 2] > 0, q[:, :, 2], 1.0)
        q = q[:, :, :2] / zq[:, :, None]
        for k, bound, above in ((0, -a, True), (0, a, False), (1, -b, True), (1, b, False)):
            q, count = _clip(q, count, k, bound, above)
        area[rest] = _shoelace(q, count)
    # numbers that overflowed (coordinates near 1e308): assume the whole view
    return np.where(np.isfinite(area), np.minimum(area, 4.0 * a * b), 4.0 * a * b)


def _local_boxes_of(surface: Surface, cache: dict | None) -> np.ndarray:
    """:func:`_local_boxes`; ``cache`` (id -> (geometry, kind, boxes)) keeps
    them for the same geometry mapping in other states of the scene (a
    timeline keeps a surface's mapping while no geometry field is keyed)."""
    geometry = surface.geometry
    hit = cache.get(id(geometry)) if cache is not None else None
    if hit is not None and hit[0] is geometry and hit[1] == surface.kind:
        return hit[2]
    boxes = _local_boxes(surface)
    if cache is not None:
        cache[id(geometry)] = (geometry, surface.kind, boxes)
    return boxes


def _cos_sin(degrees: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """cos and sin of angles in degrees, exact at multiples of 90
    (:func:`engine.kinds.surfaces.rotation_matrix`'s rule, for many at once)."""
    q = degrees / 90.0
    exact = q == np.round(q)
    r = np.radians(degrees)
    quarter = np.where(exact, np.round(q), 0.0).astype(np.int64) % 4
    return (np.where(exact, np.array([1.0, 0.0, -1.0, 0.0])[quarter], np.cos(r)),
            np.where(exact, np.array([0.0, 1.0, 0.0, -1.0])[quarter], np.sin(r)))


def _affines(surfaces) -> tuple[np.ndarray, np.ndarray]:
    """(M (S, 3, 3), offset (S, 3)) of :func:`engine.kinds.surfaces.affine` for
    many surfaces at once (the same matrices, up to rounding)."""
    n = len(surfaces)
    rotate = np.array([s.rotate for s in surfaces], np.float64).reshape(n, 3)
    scale = np.array([s.scale if isinstance(s.scale, tuple) else np.broadcast_to(np.asarray(s.scale, np.float64), (3,))
                      for s in surfaces], np.float64).reshape(n, 3)
    pivot = np.array([s.pivot for s in surfaces], np.float64).reshape(n, 3)
    translate = np.array([s.translate for s in surfaces], np.float64).reshape(n, 3)
    c, si = _cos_sin(rotate)
    one, zero = np.ones(n), np.zeros(n)
    rx = np.stack([one, zero, zero, zero, c[:, 0], -si[:, 0], zero, si[:, 0], c[:, 0]], 1).reshape(n, 3, 3)
    ry = np.stack([c[:, 1], zero, si[:, 1], zero, one, zero, -si[:, 1], zero, c[:, 1]], 1).reshape(n, 3, 3)
    rz = np.stack([c[:, 2], -si[:, 2], zero, si[:, 2], c[:, 2], zero, zero, zero, one], 1).reshape(n, 3, 3)
    rot = rz @ ry @ rx
    offset = (pivot - np.einsum("sij,sj->si", rot, pivot)) + translate
    m = rot * scale[:, None, :]
    for k, s in enumerate(surfaces):  # a quaternion turns first: affine knows how
        if tuple(getattr(s, "quaternion", (0.0, 0.0, 0.0, 1.0))) != (0.0, 0.0, 0.0, 1.0):
            m[k], offset[k] = affine(s)
    return m, offset


def _coverage(view, surfaces, cache: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per surface: expected points and covered store pixels (float arrays)."""
    n = len(surfaces)
    if not n:
        return np.zeros(0), np.zeros(0)
    local = [_local_boxes_of(s, cache) for s in surfaces]
    owner = np.repeat(np.arange(n), [len(b) for b in local])
    m, offset = _affines(surfaces)
    boxes = np.einsum("bij,bkj->bki", m[owner], np.concatenate(local).reshape(-1, 4, 3))
    boxes[:, 0] += offset[owner]
    faces = _box_faces(boxes).reshape(-1, 4, 3)
    areas = _projected_areas(faces, view) / (view.s * view.s)
    faces_sum = np.bincount(np.repeat(owner, 6), weights=areas, minlength=n)
    layers = np.array([2.0 if kind_of(s).closed else 1.0 for s in surfaces])
    npix = view.store_width * view.store_height
    return layers * faces_sum / 2.0, np.minimum(faces_sum / 2.0, npix)


# ---------------------------------------------------------------- estimates

def estimate_points(scene: Scene, cache: dict | None = None) -> tuple[int, int]:
    """(store points, covered store pixels) of a full build of ``scene``.

    ``scene`` is a static, validated state (a timeline's ``at(t)``);
    ``cache``, a dict kept between the states of one scene, holds what a
    surface object that they share gives.
    """
    view = store_view_of(scene.camera, scene.guard_band)
    npix = view.store_width * view.store_height
    with np.errstate(all="ignore"):  # huge coordinates overflow; the areas say so
        points, covered = _coverage(view, [s for s in scene.surfaces if s.visible], cache)
    return int(math.ceil(points.sum())), int(min(math.ceil(covered.sum()), npix))


def _grown(n: int) -> int:
    """Slots of a store array that must hold ``n`` entries after a full build
    on a new store: the initial size, or ``n + n // 16 + 16`` once ``n``
    outgrows it (``Store.build_direct`` sizes the pool and ``seq`` alike)."""
    return n + n // 16 + 16 if n > _INITIAL_CAPACITY else _INITIAL_CAPACITY


def _store_bytes(points: int, covered: int, npix: int) -> int:
    seq = _grown(points + SLACK * covered)
    return _grown(points) * POOL_BYTES_PER_POINT + seq * np.dtype(np.int32).itemsize + npix * BYTES_PER_PIXEL


def estimate_store_bytes(scene: Scene) -> int:
    """Bytes of the store a full build of ``scene`` allocates (``Store.stats()["bytes"]``).

    Parameters
    ----------
    scene : Scene
        A static, validated scene state.

    Returns
    -------
    int
        See the module notes for the model and its accuracy.
    """
    view = store_view_of(scene.camera, scene.guard_band)
    points, covered = estimate_points(scene)
    return _store_bytes(points, covered, view.store_width * view.store_height)


def estimate_mesh_bytes(scene: Scene) -> int:
    """Bytes of the visible surfaces' tessellations and mesh tables."""
    return sum(_mesh_bytes(scene).values())


def _mesh_bytes(scene: Scene, cache: dict | None = None) -> dict[str, int]:
    """Each visible surface's tessellation and mesh tables, in bytes, by id
    (``cache``: as for :func:`estimate_points`, by surface object)."""
    out = {}
    for s in scene.surfaces:
        if s.visible:
            hit = cache.get(("mesh", id(s))) if cache is not None else None
            if hit is not None and hit[0] is s:
                out[s.id] = hit[1]
                continue
            verts, tris = kind_of(s).mesh_size(s.geometry, s.resolution)
            # a triangle is half a quad
            out[s.id] = verts * MESH_BYTES_PER_VERTEX + (tris * MESH_BYTES_PER_QUAD + 1) // 2
            if cache is not None:
                cache[("mesh", id(s))] = (s, out[s.id])
    return out


def light_faces(scene: Scene) -> int:
    """Faces of the light stores a scene builds (0 without shadows)."""
    if not (scene.shadows and scene.lights):
        return 0
    return sum(1 if light.kind == "directional" else 6 for light in scene.lights)


def estimate_light_bytes(scene: Scene, points: int | None = None, covered: int | None = None) -> int:
    """Bytes of the light stores (``ShadowStores.store.stats()["bytes"]``) and
    of the read-set bits their lookups add; ``points`` and ``covered`` are the
    camera store's (:func:`estimate_points`, computed if not given)."""
    faces = light_faces(scene)
    if not faces:
        return 0
    if points is None:
        points, covered = estimate_points(scene)
    R = int(scene.shadow_resolution)
    npix = R * R * faces
    layers = max(points / covered, 1.0) if covered else 1.0
    view = sample_view_of(scene.camera, scene.guard_band)
    tiles = -(-view.width // 8) * -(-view.height // 8)  # image tiles of the sample grid (engine.trace._refract_kernels)
    reads = tiles * (-(-(R * faces) // 32) * -(-R // 32)) // 8
    return _store_bytes(int(math.ceil(layers * npix)), npix, npix) + 4 * _grown(int(layers * npix)) + reads


def estimate_memory(scene: Scene, cache: dict | None = None) -> MemoryEstimate:
    """Store, meshes and frame buffers of one static scene state, in bytes
    (``cache``: as for :func:`estimate_points`)."""
    view = store_view_of(scene.camera, scene.guard_band)
    grid = sample_view_of(scene.camera, scene.guard_band)  # the trace's frame buffers
    npix = view.store_width * view.store_height
    points, covered = estimate_points(scene, cache)
    store = _store_bytes(points, covered, npix)
    # the free-slot stack (int32): the spare slots after a full build; frames
    # that replace surfaces push their handles back, up to about the pool's size
    cap = _grown(points)
    # the trace's float32 rgb, depth and copy of the samples, and the frame
    # (float32 rgb, uint8 conversion; with samples the float64 block mean)
    c = scene.camera
    frame = grid.width * grid.height * (3 * 4 + 4 + 3 * 4) + c.width * c.height * (3 * 4 + 3 * 8)
    meshes = _mesh_bytes(scene, cache)
    largest = max(meshes.items(), key=lambda item: item[1], default=("", 0))
    return MemoryEstimate(points, covered, store, sum(meshes.values()), 4 * cap + frame,
                          view.store_width, view.store_height, largest, estimate_light_bytes(scene, points, covered))


# ---------------------------------------------------------------- sizes

_UNITS = {"": 1, "k": 1 << 10, "m": 1 << 20, "g": 1 << 30, "t": 1 << 40}
_SIZE = re.compile(r"(\d+\.?\d*|\.\d+)\s*([a-z]*)")


def parse_size(text: str) -> int:
    """``"2G"``, ``"500M"``, ``"1.5GiB"``, ``"64k"``, ``"4096"`` -> bytes (binary units).

    Raises
    ------
    ValueError
        With a message that quotes ``text``.
    """
    m = _SIZE.fullmatch(str(text).strip().lower())
    if not m:
        raise ValueError(f"{text!r} is not a size")
    unit = m.group(2)
    for suffix in ("ib", "b"):  # "GiB", "GB", "B"
        if unit.endswith(suffix) and (len(unit) == len(suffix) + 1 or unit == "b"):
            unit = unit[: -len(suffix)]
            break
    if unit not in _UNITS:
        raise ValueError(f"unknown unit in {text!r} (use K, M, G or T)")
    x = float(m.group(1)) * _UNITS[unit]
    if not x >= 1:
        raise ValueError(f"{text!r} must be > 0")
    return int(x)


def format_size(n: float) -> str:
    """Bytes as ``"1.5 GiB"``, ``"820 MiB"``, ``"12 KiB"``."""
    for unit, k in (("TiB", 1 << 40), ("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= k:
            x = n / k
            return f"{x:.1f} {unit}" if x < 10 else f"{x:.0f} {unit}"
    return f"{int(n)} B"


def physical_memory() -> int | None:
    """The machine's physical memory in bytes (``os.sysconf``), or None if unknown."""
    import os

    try:
        pages, page = os.sysconf("SC_PHYS_PAGES"), os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None
    return pages * page if pages > 0 and page > 0 else None
