"""numba kernels of the paper's transparency-refraction trace (section 2).

The public side, with the map from the paper's steps to these functions, is
:mod:`engine.trace.refract`; the kernels take its NamedTuples (``store``,
``pyramid``, ``mesh``, ``view``, ``shading``, ``opts``) and unpack their
fields where they use them.

For a pixel whose first point is transparent: refract (Snell, with the
square of eta; total internal reflection as a mirror), project the refracted
ray L1 to its *checking line segment* on the store's screen (2.3), visit the
pixels it crosses in order (a grid traversal that misses none), test their
sequences' points against L1 (2.4), and repeat from the nearest hit; the
chain is composited front to back, which equals the paper's back-to-front
I = t I_near + (1 - t) I_far (2.5).

Two hit tests:

``HIT_PAPER``
    the point's distance to L1 is below its dynamic threshold: half the
    smallest distance from the point to the view rays of the neighbours of
    its pixel that the segment heads towards (2.4, :func:`hit_paper`).
``HIT_SURFEL``
    L1 crosses the point's tangent plane inside the point's pixel footprint
    (the pixel's view cone); the crossing itself becomes the next point
    (:func:`hit_surfel`).

All 3-vector arithmetic is scalar: small array temporaries in these loops
cost an order of magnitude.  The helpers of the march are inlined at the
numba IR level (``njit_inline``): an ordinary call per visited pixel or
candidate would cost its arguments' reference counting.  :func:`hit_surfel`
is inlined by LLVM instead (``njit_force``): the hit test's ``overload``
(:func:`test_candidate`) runs its implementation through numba's front end
and type inference three or four times, and with the surfel test inlined
into it that was 2-3 s of a cold start; compiled once on its own, the trace
is as fast (warm A/B 1.00-1.01) and bit-identical.
"""

import math
from typing import NamedTuple

import numpy as np
from numba.extending import overload

from engine.jit import OVERLOAD_FORCE_OPTIONS, njit, njit_force, njit_inline, njit_nonrt, njit_sub
from engine.store._curved_kernels import (EXTEND, V_BEND, CurvedTriangle, barycentrics, curved_crossing, curved_gap,
                                     smooth_normal)
from engine.store._curved_kernels import sub_area as _sub_area
from engine.store._raster_kernels import SPREAD_EDGE_ON, SPREAD_FREE
from engine.trace._shadow_kernels import mark_bit as _mark
from engine.trace.environment import environment_color
from engine.trace.shade import (BRANCH_CUTOFF, M_ABS_B, M_ABS_G, M_ABS_R, M_FRESNEL, M_IOR, M_MIRROR, M_OPACITY, S_AB, S_AG,
                          S_AR, S_CUR, S_DX, S_DY, S_DZ, S_EVENTS, S_PX, S_PY, S_PZ, S_SIDE, S_WB, S_WG, S_WR, STACK_COLS,
                          absorbed, fresnel_reflectance, push_ray, shade, stack_rows, surface_color)

HIT_PAPER = 0
HIT_SURFEL = 1
NEAR = 1e-3
TILE = 8  # pixels per side of the march's tiles
TILE_LAYERS = 4
IMAGE_TILE = 8  # pixels per side of the image tiles traced (and re-traced) as units
#: Tiles per side of the march's coarsest cells, its groups (32 x 32 pixels).
#: Reads are recorded per group too: a coarser, still conservative dependency
#: set than per tile, 16x smaller (1920 x 1080: 8 MB).
GROUP = 4
#: Largest relative depth spread a point is given (see :func:`tile_intervals`):
#: one seen edge-on spans every depth over its pixel, and is given this much
#: (a crossing further off is taken as missed).
SPREAD_CAP = 1.0
#: How far (in triangle sizes, as a barycentric below zero) a surfel hit's
#: normal and (u, v) are extended beyond the point's triangle (:func:`_interpolate`).
EXTRAPOLATE = 4.0
#: Columns of a triangle's row of ``MeshTable.n``: the face normal
#: (:func:`face_normals`), then from N_MIDS on its edge-midpoint normals
#: (:func:`engine.store._curved_kernels.mid_normals`).
N_MIDS = 3
N_COLS = 12
#: Edge neighbours a surfel crossing in a neighbouring pixel may walk to
#: from the point's own triangle (:func:`hit_surfel`).
WALK = 4
#: Edge neighbours :func:`sample_hit` may walk to from a candidate's triangle
#: towards the sample (a store pixel holds points of triangles up to a pixel
#: away, several where they are small or seen obliquely).
SAMPLE_WALK = 12
#: Crossings of two surfaces this close along a ray (in units of the self-hit
#: distance, a twentieth of a pixel footprint at the ray's start) coincide:
#: the surface first in the scene wins (:func:`_bound`).
COINCIDENT = 0.1
#: :func:`hit_surfel`: a plane crossing more than this many pixels off the
#: candidate's pixel is not followed onto its curved surface (the accepted
#: crossings lie within a pixel of it, and the curved one within a small
#: fraction of a pixel of the plane's except at grazing angles).
NEAR_CELLS = 2.0
#: :func:`hit_surfel`: a crossing of a curved triangle (or of its plane, far
#: off it) is a hit only if it lies within this many pixel footprints (at its
#: depth) of the curved surface (:func:`engine.store._curved_kernels.curved_gap`).
#: A ray that passes a convex surface just outside its silhouette crosses the
#: planes of the triangles there, which lie outside the surface, and the
#: Newton step from such a crossing has no root to go to: it stopped up to a
#: pixel off the surface, and that was taken as a hit (the speckle clusters of
#: scenes/paper_solids.toml).  A crossing that converged lies far closer.
#: Measured (paper_solids and ten curved accuracy scenes, on-path agreement):
#: 0.5, 0.25, 0.1, 0.05, 0.02, 0.01 and 0.003 each a little better than the
#: one before, from 0.02 on by at most 0.006 points a step.
ON_SURFACE = 0.01
#: Newton steps a curved crossing is given, beyond the first, while it lies
#: further off its surface than ON_SURFACE: a ray that meets the surface at a
#: grazing angle converges more slowly.  Measured as ON_SURFACE: 0 lost up to
#: 0.007 points, 3 was within 0.002 points of 1.
MORE_STEPS = 1
#: Entries of a pixel's sequence held in its record of ``Pyramid.cells``
#: (handles, then depths): the march reads a pixel of up to this many points
#: from that one record, without the sequence or the pool's depths.
CELL_ENTRIES = 3
#: Columns (R_*) of a record: the length, CELL_ENTRIES handles, CELL_ENTRIES depths
#: and the last entry's depth (the depths as float32, in ``Pyramid.cell_z``).
R_LEN = 0
R_H = 1
R_Z = 1 + CELL_ENTRIES
R_LAST = 1 + 2 * CELL_ENTRIES
CELL_COLS = 2 + 2 * CELL_ENTRIES
#: Columns (O_*) of a tile layer's row of ``Pyramid.tile_own``: the box of its
#: points' normals (lowest and highest x, y, z), and their surface id (as a
#: float32; O_MIXED for several surfaces, O_NONE for an empty layer).
O_NX = 0
O_NY = 2
O_NZ = 4
O_SID = 6
OWN_COLS = 8
O_MIXED = -1.0
O_NONE = -2.0
#: ``own_sid`` of :func:`_near_not_own` that no layer holds (the layers of a
#: float64 store are never left out: their depths are the store's rounded).
O_OFF = -3.0
# chain record columns (trace_pixel)
C_X, C_Y, C_Z, C_SID, C_OPACITY, C_NX, C_NY, C_NZ, C_THRESHOLD, C_HANDLE, C_PI, C_PJ = range(12)
CHAIN_COLS = 12


class Ray(NamedTuple):
    """A refracted ray L1 = P + lam T of a chain, as :func:`march` follows it."""

    px: float  # P, world
    py: float
    pz: float
    tx: float  # T, unit, world
    ty: float
    tz: float
    cur: int  # P's handle: never a hit of its own ray
    side: float  # +1 inside P's surface after the event at P, else -1


class Segment(NamedTuple):
    """A ray's checking line segment (2.3) and how the march walks it.

    The segment runs from (sx, sy) to (sx + dx, sy + dy) in continuous store
    pixels, parameter t in [0, 1]; the ray's inverse depth at t is
    ``inv0 - t * length * s * inv1`` (see :func:`march`).
    """

    sx: float
    sy: float
    dx: float
    dy: float
    length: float  # in pixels
    inv0: float
    inv1: float
    slack: float  # pixels of path each visited stretch is widened by
    s: float  # pixel size on the image plane
    margin: float  # relative depth margin of a candidate
    eps: float  # hits nearer P along the ray than this are P's own surface
    pix_t: float  # one pixel of path, in t
    hit_test: int
    kind: tuple  # the hit test as a type: PaperTest or SurfelTest (see test_candidate)


class Hit(NamedTuple):
    """The point a march found (``h`` -1: none)."""

    h: int  # handle of the stored point
    lam: float  # distance along the ray
    x: float  # the hit (the stored point, or the surfel crossing), world
    y: float
    z: float
    thr: float  # the hit test's tolerance there
    i: int  # store pixel whose sequence held the point
    j: int
    nx: float  # normal at the hit
    ny: float
    nz: float
    u: float  # (u, v) at the hit
    v: float


@njit_inline
def _no_hit():
    return Hit(np.int64(-1), 1e300, 0.0, 0.0, 0.0, 0.0, np.int64(-1), np.int64(-1), 0.0, 0.0, 0.0, 0.0, 0.0)


@njit_inline
def _to_view(view, px, py, pz):
    basis = view.basis
    eye = view.eye
    dx = px - eye[0]
    dy = py - eye[1]
    dz = pz - eye[2]
    return (basis[0, 0] * dx + basis[0, 1] * dy + basis[0, 2] * dz,
            basis[1, 0] * dx + basis[1, 1] * dy + basis[1, 2] * dz,
            basis[2, 0] * dx + basis[2, 1] * dy + basis[2, 2] * dz)


@njit_inline
def _dir_to_view(view, dx, dy, dz):
    basis = view.basis
    return (basis[0, 0] * dx + basis[0, 1] * dy + basis[0, 2] * dz,
            basis[1, 0] * dx + basis[1, 1] * dy + basis[1, 2] * dz,
            basis[2, 0] * dx + basis[2, 1] * dy + basis[2, 2] * dz)


@njit_inline
def _to_screen(view, x, y, z):
    """Continuous store-pixel coordinates of view point (x, y, z), z > 0."""
    return (x / z + view.a) / view.s + view.guard_x, (view.b - y / z) / view.s + view.guard_y


@njit_inline
def pixel_ray(view, i, j):
    """Unit world direction of store pixel (i, j)'s centre ray.

    ``view.a``, ``view.b`` are the *image's* half-width and half-height and
    (GX, GY) the guard band in pixels: store pixel i is image pixel i - GX,
    and its centre is computed from that integer, so a guard band leaves the
    image's own rays bit-identical.
    """
    basis = view.basis
    x = -view.a + (i - view.guard_x + 0.5) * view.s
    y = view.b - (j - view.guard_y + 0.5) * view.s
    dx = basis[0, 0] * x + basis[1, 0] * y + basis[2, 0]
    dy = basis[0, 1] * x + basis[1, 1] * y + basis[2, 1]
    dz = basis[0, 2] * x + basis[1, 2] * y + basis[2, 2]
    n = math.sqrt(dx * dx + dy * dy + dz * dz)
    return dx / n, dy / n, dz / n


@njit_sub
def refract(dx, dy, dz, nx, ny, nz, ior, ambient_ior):
    """Direction after the surface with outward normal N, for arriving D (unit).

    Entering (D.N < 0): eta = ambient_ior / ior; leaving: ior / ambient_ior.
    Returns T (unit) and whether it was a total internal reflection.
    """
    vx, vy, vz = -dx, -dy, -dz
    c = nx * vx + ny * vy + nz * vz
    if c < 0.0:  # turn N to face V
        nx, ny, nz, c = -nx, -ny, -nz, -c
        eta = ior / ambient_ior  # D.N_outward > 0: leaving
    else:
        eta = ambient_ior / ior
    k = 1.0 - eta * eta * (1.0 - c * c)
    if k < 0.0:
        tx = 2.0 * c * nx - vx
        ty = 2.0 * c * ny - vy
        tz = 2.0 * c * nz - vz
        tir = True
    else:
        f = eta * c - math.sqrt(k)
        tx = -eta * vx + f * nx
        ty = -eta * vy + f * ny
        tz = -eta * vz + f * nz
        tir = False
    n = math.sqrt(tx * tx + ty * ty + tz * tz)
    return tx / n, ty / n, tz / n, tir


@njit_inline
def _ray_line_dist(view, qi, qj, ex, ey, ez):
    """Distance from point (ex, ey, ez) (relative to the eye, world) to pixel
    (qi, qj)'s view ray."""
    dx, dy, dz = pixel_ray(view, qi, qj)
    cx = ey * dz - ez * dy
    cy = ez * dx - ex * dz
    cz = ex * dy - ey * dx
    return math.sqrt(cx * cx + cy * cy + cz * cz)


@njit_inline
def threshold(view, qi, qj, px, py, pz, gx, gy):
    """The paper's dynamic threshold (2.4) of a point P in pixel (qi, qj).

    Half the smallest distance from P to the view rays of those neighbours
    of (qi, qj) that the checking segment (direction gx, gy on the screen)
    heads towards; all eight if the direction is zero.
    """
    eye = view.eye
    ex = px - eye[0]
    ey = py - eye[1]
    ez = pz - eye[2]
    best = 1e300
    for dj in range(-1, 2):
        for di in range(-1, 2):
            if di == 0 and dj == 0:
                continue
            if gx * di + gy * dj <= 0.0 and (gx != 0.0 or gy != 0.0):
                continue
            d = _ray_line_dist(view, qi + di, qj + dj, ex, ey, ez)
            if d < best:
                best = d
    return 0.5 * best


@njit_sub
def _clip(sx, sy, ex, ey, W, H):
    """Liang-Barsky: parameter range [0, t1] of s + t (e - s) inside [0,W]x[0,H]."""
    t0 = 0.0
    t1 = 1.0
    dx = ex - sx
    dy = ey - sy
    for k in range(4):
        if k == 0:
            p, q = -dx, sx
        elif k == 1:
            p, q = dx, W - sx
        elif k == 2:
            p, q = -dy, sy
        else:
            p, q = dy, H - sy
        if p == 0.0:
            if q < 0.0:
                return -1.0
        else:
            r = q / p
            if p < 0.0:
                t0 = max(t0, r)
            else:
                t1 = min(t1, r)
    if t0 > t1:
        return -1.0
    return t1


@njit_inline
def _interpolate(mesh_v, ia, ib, ic, cx, cy, cz, nx, ny, nz):
    """Unit normal and (u, v) at point C of the plane of triangle (a, b, c)
    with face normal n, from its vertices' values.

    A crossing of the triangle's plane may lie outside the triangle (within
    the point's pixel, when triangles are smaller than pixels): the
    barycentrics are then extended linearly, up to :data:`EXTRAPOLATE`
    triangle sizes, which follows a smooth surface's normal and (u, v) to
    first order; further off, or where the extended normals cancel, they are
    clamped to the triangle.  (u, v) stays in [0, 1].
    """
    nn = nx * nx + ny * ny + nz * nz
    la = _sub_area(mesh_v, ib, ic, cx, cy, cz, nx, ny, nz) / nn
    lb = _sub_area(mesh_v, ic, ia, cx, cy, cz, nx, ny, nz) / nn
    lc = 1.0 - la - lb
    qx, qy, qz, ql = _blend_normal(mesh_v, ia, ib, ic, la, lb, lc)
    if min(la, lb, lc) < 0.0 and (min(la, lb, lc) < -EXTRAPOLATE or ql < 0.5):
        la = max(la, 0.0)
        lb = max(lb, 0.0)
        lc = max(1.0 - la - lb, 0.0)
        tot = la + lb + lc
        la /= tot
        lb /= tot
        lc /= tot
        qx, qy, qz, ql = _blend_normal(mesh_v, ia, ib, ic, la, lb, lc)
    if ql > 0.0:
        qx /= ql
        qy /= ql
        qz /= ql
    u = la * mesh_v[ia, 6] + lb * mesh_v[ib, 6] + lc * mesh_v[ic, 6]
    v = la * mesh_v[ia, 7] + lb * mesh_v[ib, 7] + lc * mesh_v[ic, 7]
    return qx, qy, qz, min(max(u, 0.0), 1.0), min(max(v, 0.0), 1.0)


@njit_inline
def _blend_normal(mesh_v, ia, ib, ic, la, lb, lc):
    """la n_a + lb n_b + lc n_c of the vertex normals, and its length."""
    qx = la * mesh_v[ia, 3] + lb * mesh_v[ib, 3] + lc * mesh_v[ic, 3]
    qy = la * mesh_v[ia, 4] + lb * mesh_v[ib, 4] + lc * mesh_v[ic, 4]
    qz = la * mesh_v[ia, 5] + lb * mesh_v[ib, 5] + lc * mesh_v[ic, 5]
    return qx, qy, qz, math.sqrt(qx * qx + qy * qy + qz * qz)


@njit
def face_normals(mesh_v, mesh_t):
    """(NT, 3) float64: (b - a) x (c - a) of every triangle (unnormalised), the
    plane the surfel hit test crosses (computed once per mesh, not per test)."""
    out = np.empty((mesh_t.shape[0], 3))
    for T in range(mesh_t.shape[0]):
        ia, ib, ic = mesh_t[T, 0], mesh_t[T, 1], mesh_t[T, 2]
        e1x = mesh_v[ib, 0] - mesh_v[ia, 0]
        e1y = mesh_v[ib, 1] - mesh_v[ia, 1]
        e1z = mesh_v[ib, 2] - mesh_v[ia, 2]
        e2x = mesh_v[ic, 0] - mesh_v[ia, 0]
        e2y = mesh_v[ic, 1] - mesh_v[ia, 1]
        e2z = mesh_v[ic, 2] - mesh_v[ia, 2]
        out[T, 0] = e1y * e2z - e1z * e2y
        out[T, 1] = e1z * e2x - e1x * e2z
        out[T, 2] = e1x * e2y - e1y * e2x
    return out


@njit_inline
def _near(iv, r, c, ia, ib, c_lo, c_hi):
    """Whether cell (r, c) of the depth intervals ``iv`` (rows, cols, layers,
    2) may hold a point near the ray over a stretch of the path where the
    ray's inverse depth (with slack) runs from ia to ib (see :func:`march`)."""
    inv_hi = max(ia, ib)
    inv_lo = min(ia, ib)
    if inv_hi <= 0.0:
        return False
    for L in range(iv.shape[2]):
        if iv[r, c, L, 1] * inv_hi >= c_lo and (inv_lo <= 0.0 or iv[r, c, L, 0] * inv_lo <= c_hi):
            return True
    return False


@njit_inline
def _near_not_own(tiles, own, r, c, ia, ib, c_lo, c_hi, own_sid, f):
    """:func:`_near` for a tile (or group), leaving out its layers that hold only points
    of the ray's own surface (``own_sid``) whose normals all face away from
    the side the ray leaves on (``f``: the ray's direction times its side),
    which the march would skip one by one (see :func:`march`).

    The layer's normals lie in the box of ``own`` (see :func:`tile_intervals`),
    so f.n over the box is at most the sum of each axis' larger product; in
    floating point too, as each product and the sum round monotonically: a
    sum below zero means every point's f.n is below zero, as the march
    computes it.  Every point the march would look at in the tile lies in a
    layer that is near, so the tile is skipped only where all of them would
    have been skipped.
    """
    inv_hi = max(ia, ib)
    inv_lo = min(ia, ib)
    if inv_hi <= 0.0:
        return False
    for L in range(tiles.shape[2]):
        if tiles[r, c, L, 1] * inv_hi >= c_lo and (inv_lo <= 0.0 or tiles[r, c, L, 0] * inv_lo <= c_hi):
            if own[r, c, L, O_SID] != own_sid:
                return True
            facing = (max(f[0] * own[r, c, L, O_NX], f[0] * own[r, c, L, O_NX + 1])
                      + max(f[1] * own[r, c, L, O_NY], f[1] * own[r, c, L, O_NY + 1])
                      + max(f[2] * own[r, c, L, O_NZ], f[2] * own[r, c, L, O_NZ + 1]))
            if not facing < 0.0:
                return True
    return False


@njit_sub
def _dda_setup(c, start, d):
    """Grid traversal state along one axis: (step, t of the next boundary, t per cell)."""
    if d > 0.0:
        return 1, (c + 1.0 - start) / d, 1.0 / d
    if d < 0.0:
        return -1, (c - start) / d, -1.0 / d
    return 0, 1e300, 1e300


@njit_inline
def _dda_step(i, j, tmax_i, tmax_j, step_i, step_j, tdel_i, tdel_j):
    """One step of the grid traversal into the next cell: (i, j, t where the
    segment enters it, tmax_i, tmax_j)."""
    if tmax_i < tmax_j:
        return i + step_i, j, tmax_i, tmax_i + tdel_i, tmax_j
    return i, j + step_j, tmax_j, tmax_i, tmax_j + tdel_j


@njit_inline
def checking_segment(view, vx, vy, vz, wx, wy, wz):
    """The checking line segment (2.3) of the ray from view point
    (vx, vy, vz), vz > 0, along view direction (wx, wy, wz).

    It starts at the point's projection.  If the ray through the eye parallel
    to L1 meets the image plane (wz > 0), the segment ends at that vanishing
    point; otherwise it runs through the projection of a point Q of L1 in
    front of the eye out to the screen's border.  It is clipped to the store's
    screen [0, W] x [0, H].

    Returns
    -------
    (sx, sy, ex, ey) : floats
        Start and end, continuous store pixels.
    """
    W, H = view.store_width, view.store_height
    sx, sy = _to_screen(view, vx, vy, vz)
    if wz > 1e-12:
        ex, ey = _to_screen(view, wx, wy, wz)  # the vanishing point
    else:
        lq = 1.0 if wz == 0.0 else 0.5 * (vz - NEAR) / (-wz)
        qx = vx + lq * wx
        qy = vy + lq * wy
        qz = vz + lq * wz
        bx, by = _to_screen(view, qx, qy, qz)
        gx = bx - sx
        gy = by - sy
        gl = math.sqrt(gx * gx + gy * gy)
        if gl > 0.0:
            ex = sx + gx / gl * 4.0 * (W + H)
            ey = sy + gy / gl * 4.0 * (W + H)
        else:
            ex = sx
            ey = sy
    t1 = _clip(sx, sy, ex, ey, W, H)
    if t1 < 0.0:
        t1 = 0.0
    return sx, sy, sx + t1 * (ex - sx), sy + t1 * (ey - sy)


@njit_inline
def _inverse_depths(seg, t_in, t_out):
    """The ray's inverse depth at the ends of the stretch [t_in, t_out] of
    its segment, each widened by ``seg.slack`` pixels of path."""
    return (seg.inv0 - (t_in * seg.length - seg.slack) * seg.s * seg.inv1,
            seg.inv0 - (t_out * seg.length + seg.slack) * seg.s * seg.inv1)


@njit_inline
def hit_paper(view, ray, seg, q, r, zq, cell, blam):
    """The paper's test (2.4): is stored point Q of pixel ``cell`` on the ray?

    Q (``q``, world; ``r`` = Q - P; ``zq`` its view depth) is on L1 if its
    distance to L1 is below its dynamic threshold (:func:`threshold`), and
    it lies ahead of P and nearer than the best hit so far (``blam``).

    Returns (accepted, lam, threshold).
    """
    rx, ry, rz = r
    lam = rx * ray.tx + ry * ray.ty + rz * ray.tz
    if lam <= seg.eps or lam >= blam:
        return False, lam, 0.0
    d2 = rx * rx + ry * ry + rz * rz - lam * lam
    # cheap reject: the threshold never exceeds a pixel footprint
    foot = 1.5 * seg.s * zq
    if d2 >= foot * foot:
        return False, lam, 0.0
    thr = threshold(view, cell[0], cell[1], q[0], q[1], q[2], seg.dx, seg.dy)
    return d2 < thr * thr, lam, thr


@njit_inline
def _curved_of(mesh, T, ia, ib, ic):
    """Triangle ``T`` of ``mesh`` (vertices ia, ib, ic) as a :class:`CurvedTriangle`:
    its face normal and edge-midpoint normals (``mesh.n``, N_MIDS on)."""
    mn = mesh.n
    mids = (mn[T, N_MIDS], mn[T, N_MIDS + 1], mn[T, N_MIDS + 2], mn[T, N_MIDS + 3], mn[T, N_MIDS + 4],
            mn[T, N_MIDS + 5], mn[T, N_MIDS + 6], mn[T, N_MIDS + 7], mn[T, N_MIDS + 8])
    return CurvedTriangle(mesh.v, ia, ib, ic, (mn[T, 0], mn[T, 1], mn[T, 2]), mids)


@njit_force
def _onto_curved(mesh, T, ray, lam, c, tol):
    """A plane's crossing ``lam`` (point ``c``) of triangle ``T``'s ray moved
    onto the triangle's curved surface (:func:`engine.store._curved_kernels.curved_crossing`,
    with up to MORE_STEPS more steps while it lies more than ``tol`` off it):
    (followed, on, lam, normal x, y, z, u, v).  Not followed when ``T`` is
    flat (on: True) or the crossing lies more than EXTEND triangle sizes off
    it (on: whether the plane's crossing lies within ``tol`` of the curved
    surface's extension); followed, ``on`` says whether the crossing found
    lies within ``tol`` of the surface."""
    mv = mesh.v
    ia, ib, ic = mesh.t[T, 0], mesh.t[T, 1], mesh.t[T, 2]
    if not (mv[ia, V_BEND] > 0.0 or mv[ib, V_BEND] > 0.0 or mv[ic, V_BEND] > 0.0):
        return False, True, lam, 0.0, 0.0, 0.0, 0.0, 0.0
    ct = _curved_of(mesh, T, ia, ib, ic)
    o = (ray.px, ray.py, ray.pz)
    d = (ray.tx, ray.ty, ray.tz)
    lam3 = barycentrics(ct, c)
    followed = min(lam3[0], lam3[1], lam3[2]) >= -EXTEND
    g = smooth_normal(ct, lam3) if followed else (0.0, 0.0, 0.0)
    # one call site each (both are inlined): steps, then the gap after each
    steps = 1 + MORE_STEPS if followed else 0
    k = 0
    while True:
        if k < steps:
            lam, lam3, g = curved_crossing(ct, o, d, lam, lam3, g)
            k += 1
        gap = curved_gap(ct, o, d, lam)
        if k >= steps or abs(gap) <= tol:
            break
    if not followed:
        return False, abs(gap) <= tol, lam, 0.0, 0.0, 0.0, 0.0, 0.0
    la, lb, lc = lam3
    hx, hy, hz = g
    hu = min(max(la * mv[ia, 6] + lb * mv[ib, 6] + lc * mv[ic, 6], 0.0), 1.0)
    hv = min(max(la * mv[ia, 7] + lb * mv[ib, 7] + lc * mv[ic, 7], 0.0), 1.0)
    return True, abs(gap) <= tol, lam, hx, hy, hz, hu, hv


@njit_inline
def _on_triangle(mesh, T, cx, cy, cz):
    """Barycentric areas (times |n|^2) of C's foot on triangle ``T``, and
    whether it lies on it."""
    ia, ib, ic = mesh.t[T, 0], mesh.t[T, 1], mesh.t[T, 2]
    nx, ny, nz = mesh.n[T, 0], mesh.n[T, 1], mesh.n[T, 2]
    la = _sub_area(mesh.v, ib, ic, cx, cy, cz, nx, ny, nz)
    lb = _sub_area(mesh.v, ic, ia, cx, cy, cz, nx, ny, nz)
    lc = nx * nx + ny * ny + nz * nz - la - lb
    return la, lb, lc, la >= 0.0 and lb >= 0.0 and lc >= 0.0


@njit_inline
def _ray_point(view, ray, seg, lam, blam):
    """Ray L1's point at ``lam``: (ahead, x, y, z, view depth, screen X, Y);
    not ahead (False) if lam is not in (seg.eps, blam) or the point is not
    in front of the eye."""
    cx = ray.px + lam * ray.tx
    cy = ray.py + lam * ray.ty
    cz = ray.pz + lam * ray.tz
    uvx, uvy, uvz = _to_view(view, cx, cy, cz)
    if lam <= seg.eps or lam >= blam or uvz <= NEAR:
        return False, cx, cy, cz, uvz, 0.0, 0.0
    X, Y = _to_screen(view, uvx, uvy, uvz)
    return True, cx, cy, cz, uvz, X, Y


@njit_force
def hit_surfel(view, mesh, ray, seg, T, r, cell, blam):
    """Our tangent-plane test: does L1 cross the plane of triangle ``T`` of
    ``mesh`` (the stored point's own) inside pixel ``cell``'s footprint,
    ahead of P and nearer than the best hit so far (``blam``)?

    ``r`` is Q - P for the stored point Q.  The crossing X is located on the
    triangle: the hit is X, with the normal and (u, v) there
    (:func:`_interpolate`).  On a curved triangle (a bend, as back-projection
    places its points) X is the crossing of its curved surface found from the
    plane's (:func:`_onto_curved`), with its normal, and the pixel test applies
    to it.  A crossing in a neighbouring pixel counts where it lies on the
    triangle, or on a triangle up to :data:`WALK` edge neighbours away
    (``mesh.adj``, each across the edge the last crossing lies beyond),
    whose plane (or curved surface) it then is.  On a curved triangle the
    crossing counts only where it lies within :data:`ON_SURFACE` pixel
    footprints of the curved surface: a ray passing just outside a
    silhouette crosses the planes there but not the surface.

    Returns (accepted, lam, X x, y, z, threshold, normal x, y, z, u, v).
    """
    rx, ry, rz = r
    tx, ty, tz = ray.tx, ray.ty, ray.tz
    nx = mesh.n[T, 0]
    ny = mesh.n[T, 1]
    nz = mesh.n[T, 2]
    den = tx * nx + ty * ny + tz * nz
    if den == 0.0:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    lam = (rx * nx + ry * ny + rz * nz) / den
    ahead, cx, cy, cz, uvz, X, Y = _ray_point(view, ray, seg, lam, blam)
    if not ahead:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    ci, cj = cell
    if not (X >= ci - NEAR_CELLS and X < ci + 1.0 + NEAR_CELLS and Y >= cj - NEAR_CELLS
            and Y < cj + 1.0 + NEAR_CELLS):
        # far from the pixel: neither the crossing nor the curved one beside it is in reach
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    curved, on, lam, hnx, hny, hnz, hu, hv = _onto_curved(mesh, T, ray, lam, (cx, cy, cz), ON_SURFACE * seg.s * uvz)
    if curved:
        ahead, cx, cy, cz, uvz, X, Y = _ray_point(view, ray, seg, lam, blam)
        if not ahead:
            return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    ok = on and X >= ci and X < ci + 1.0 and Y >= cj and Y < cj + 1.0
    if not ok and X >= ci - 1.0 and X < ci + 2.0 and Y >= cj - 1.0 and Y < cj + 2.0:
        # In a neighbouring pixel: accepted if on the point's own triangle.
        # Along a surface's silhouette or border, the strip between the last
        # pixel centre it covers and its edge holds no point of it.
        la, lb, lc, ok = _on_triangle(mesh, T, cx, cy, cz)
        ok = ok and on
        # Or a few edge neighbours further (``mesh.adj``), across the edge
        # the crossing lies beyond each time: a facet seen edge-on (a
        # silhouette) covers no pixel centre, and a ray that leaves by it
        # crosses its neighbours' planes outside their pixels.
        hops = 0
        while not ok and hops < WALK:
            hops += 1
            N = np.int64(mesh.adj[T, 0 if la <= lb and la <= lc else (1 if lb <= lc else 2)])
            if N < 0:
                break
            mx = mesh.n[N, 0]
            my = mesh.n[N, 1]
            mz = mesh.n[N, 2]
            dn = tx * mx + ty * my + tz * mz
            if dn == 0.0:
                break
            va = mesh.t[N, 0]
            s = ((mesh.v[va, 0] - ray.px) * mx + (mesh.v[va, 1] - ray.py) * my + (mesh.v[va, 2] - ray.pz) * mz) / dn
            if s <= seg.eps or s >= blam:
                break
            qx = ray.px + s * tx
            qy = ray.py + s * ty
            qz = ray.pz + s * tz
            qvx, qvy, qvz = _to_view(view, qx, qy, qz)
            if qvz <= NEAR:
                break
            QX, QY = _to_screen(view, qvx, qvy, qvz)
            if not (QX >= ci - 1.0 and QX < ci + 2.0 and QY >= cj - 1.0 and QY < cj + 2.0):
                break
            T, lam, cx, cy, cz, uvz = N, s, qx, qy, qz, qvz
            la, lb, lc, ok = _on_triangle(mesh, T, cx, cy, cz)
            if ok:
                curved, on, lam, hnx, hny, hnz, hu, hv = _onto_curved(mesh, T, ray, lam, (cx, cy, cz),
                                                                      ON_SURFACE * seg.s * uvz)
                if not on:
                    return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
                if curved:
                    if lam <= seg.eps or lam >= blam:
                        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
                    cx = ray.px + lam * tx
                    cy = ray.py + lam * ty
                    cz = ray.pz + lam * tz
    if not ok:
        return False, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    if not curved:
        hnx, hny, hnz, hu, hv = _interpolate(mesh.v, mesh.t[T, 0], mesh.t[T, 1], mesh.t[T, 2], cx, cy, cz,
                                             mesh.n[T, 0], mesh.n[T, 1], mesh.n[T, 2])
    return True, lam, cx, cy, cz, 0.5 * seg.s * uvz, hnx, hny, hnz, hu, hv


class PaperTest(NamedTuple):
    """The paper's hit test as a type (``TraceOptions.kind``): kernels given
    it compile :func:`hit_paper` only."""

    code: int = HIT_PAPER


class SurfelTest(NamedTuple):
    """The surfel hit test as a type (``TraceOptions.kind``): kernels given
    it compile :func:`hit_surfel` only."""

    code: int = HIT_SURFEL


def test_candidate(kind, store, mesh, view, ray, seg, g, cell, best):
    """Stored point ``g`` of pixel ``cell`` tested against the ray by the
    hit test ``kind`` (a :class:`PaperTest` or :class:`SurfelTest`): the hit
    it makes if nearer than ``best``, else ``best``.

    Chosen by the type of ``kind`` when a kernel compiles (``overload``,
    inlined), so a scene compiles the one hit test it uses; chosen at run
    time, both were compiled into every march.
    """
    raise NotImplementedError("numba only")


@njit_inline
def _bound(store, seg, g, best):
    """How far along the ray a hit on stored point ``g`` must lie to beat
    ``best``: nearer, except where the two crossings coincide (within
    :data:`COINCIDENT` of a pixel footprint at P, touching or coplanar
    surfaces: a glass cylinder's base on the floor), where the surface first
    in the scene wins, as in the exact tracer (ties of
    :func:`engine.reference._kernels.nearest`), whatever the march's order."""
    if best.h < 0:
        return best.lam
    a = store.sid[g]
    b = store.sid[best.h]
    if a == b:
        return best.lam
    tol = COINCIDENT * seg.eps
    return best.lam + tol if a < b else best.lam - tol


def _paper_candidate(kind, store, mesh, view, ray, seg, g, cell, best):
    pos, nrm = store.pos, store.nrm
    qx = pos[g, 0]
    qy = pos[g, 1]
    qz = pos[g, 2]
    r = (qx - ray.px, qy - ray.py, qz - ray.pz)
    ok, lam, thr = hit_paper(view, ray, seg, (qx, qy, qz), r, store.z[g], cell, _bound(store, seg, g, best))
    if ok:
        f64 = np.float64
        return Hit(np.int64(g), lam, f64(qx), f64(qy), f64(qz), thr, cell[0], cell[1], f64(nrm[g, 0]),
                   f64(nrm[g, 1]), f64(nrm[g, 2]), f64(store.uv[g, 0]), f64(store.uv[g, 1]))
    return best


def _surfel_candidate(kind, store, mesh, view, ray, seg, g, cell, best):
    pos = store.pos
    r = (pos[g, 0] - ray.px, pos[g, 1] - ray.py, pos[g, 2] - ray.pz)
    T = mesh.tri_off[store.sid[g]] + store.tri[g]
    ok, lam, cx, cy, cz, thr, hnx, hny, hnz, hu, hv = hit_surfel(view, mesh, ray, seg, T, r, cell,
                                                                 _bound(store, seg, g, best))
    if ok:
        return Hit(np.int64(g), lam, cx, cy, cz, thr, cell[0], cell[1], hnx, hny, hnz, hu, hv)
    return best


@overload(test_candidate, jit_options=OVERLOAD_FORCE_OPTIONS)
def _test_candidate_impl(kind, store, mesh, view, ray, seg, g, cell, best):
    # the hit tests are the overload's own implementations, compiled as njit_force kernels are (once
    # each, inlined by LLVM), not behind a one-call lambda that compiled as a level of its own
    if getattr(kind, "instance_class", None) is PaperTest:
        return _paper_candidate
    if getattr(kind, "instance_class", None) is SurfelTest:
        return _surfel_candidate
    return None


@njit_inline
def _off_cell(view, hit, ci, cj):
    """Whether ``hit`` (a surfel crossing) lies outside pixel (ci, cj): one
    accepted on its own triangle in a neighbouring pixel (:func:`hit_surfel`),
    which the march may not have reached yet."""
    vx, vy, vz = _to_view(view, hit.x, hit.y, hit.z)
    X, Y = _to_screen(view, vx, vy, vz)
    return not (X >= ci and X < ci + 1.0 and Y >= cj and Y < cj + 1.0)


@njit_inline
def _segment(view, opts, ray):
    """The ray's checking segment (:func:`checking_segment`) and the ray's
    depth along it, as a :class:`Segment`."""
    s = view.s
    vx, vy, vz = _to_view(view, ray.px, ray.py, ray.pz)
    wx, wy, wz = _dir_to_view(view, ray.tx, ray.ty, ray.tz)
    sx, sy, ex, ey = checking_segment(view, vx, vy, vz, wx, wy, wz)
    dx = ex - sx
    dy = ey - sy
    length = math.sqrt(dx * dx + dy * dy)
    # image-plane speed of the projection, for the depth along the segment
    gxx = wx * vz - vx * wz
    gyy = wy * vz - vy * wz
    gz = math.sqrt(gxx * gxx + gyy * gyy)
    # Inverse depth is linear along the projected path: at image-plane
    # distance w from the start, 1 / z = 1 / pz - w tz / g.  A candidate of
    # depth z is near the ray over a stretch [wa, wb] if z lies within the
    # ray's depths there widened by a relative margin m: with inv_hi / inv_lo
    # the larger / smaller 1 / z of the stretch, z * inv_hi >= 1 - m and
    # (inv_lo <= 0, i.e. beyond the vanishing point, or z * inv_lo <= 1 + m).
    # m is ``margin``, or a group's or tile's depth spread where that is
    # larger (its points' planes reach further in depth over their pixels,
    # see :func:`tile_intervals`).  No division per visited pixel.
    # Each visited stretch is widened by ``slack`` pixels of path on both
    # sides.  The paper's test takes points whose nearest point on the ray
    # may lie up to about a pixel outside the pixel: one pixel.  The surfel
    # test accepts only crossings inside the pixel, where the ray's depth is
    # that of the pixel's own stretch: half a pixel covers the rest (the
    # accuracy report is the same as with one, to 0.01 %, and 3 % faster).
    slack = 1.0 if opts.hit_test == HIT_PAPER else 0.5
    if gz > 0.0:
        inv0 = 1.0 / vz
        inv1 = wz / gz
    else:  # the path is P's pixel: the ray runs along its view ray
        inv0 = 1.0 / vz
        # away from the eye: depths from about pz to infinity (1 / z down to
        # 0 at the slack's end); towards it: leave the range open
        inv1 = inv0 / (slack * s) if wz >= 0.0 else 1e300
    eps = 0.05 * s * vz  # a twentieth of a pixel footprint at P
    pix_t = 1.0 / length if length > 0.0 else 1.0  # one pixel of path, in t
    return Segment(sx, sy, dx, dy, length, inv0, inv1, slack, s, opts.margin, eps, pix_t, opts.hit_test,
                   opts.kind)


@njit_force
def march(store, pyramid, mesh, view, opts, ray, reads_row):
    """First point along ``ray`` (a :class:`Ray`), found on its checking segment.

    The segment (:func:`_segment`) is walked at three levels, each a grid
    traversal (Amanatides & Woo: no cell the segment crosses is missed):
    over groups of GROUP x GROUP tiles, over the tiles of TILE x TILE pixels
    inside the groups it may meet, and over the pixels of the tiles it may
    meet.  A group or tile is skipped when its per-layer depth intervals
    (``pyramid``, see :func:`tile_intervals`, :func:`group_intervals`)
    cannot hold a point near the ray's depth there (:func:`_near`); in a
    pixel, the points of its sequence near the ray's depth are tested
    (:func:`test_candidate`).  The walk ends with the pixel of the first hit
    (surfel test; one pixel of path later if the crossing lies in a
    neighbouring pixel, which the walk may not have reached yet) or one
    pixel of path later (paper's test: its hits are stored points off the
    ray), and the hit nearest along the ray wins.  Every group walked is
    marked in ``reads_row`` (a bitset, uint64 words).

    The three levels are written out here, not as IR-inlined helpers: numba
    copies an inlined function's IR twice at each level it is inlined
    through, which was 2.3 s of a cold start's compiling (of about 33 s,
    one process), all of it on the compile helper's critical path.  The
    march compiles once on its own and LLVM inlines it into the trace
    (``njit_force``): called, each march copied its arguments (the tuples'
    arrays, some 370 instructions) onto the stack, 5 % of the trace.

    A pixel is read from its record (``pyramid.cells``, one 32-byte load):
    its length and first entries, so that a pixel of up to CELL_ENTRIES
    points reads neither the sequence nor the pool's depths.

    Returns a :class:`Hit`.
    """
    groups, group_m, group_own = pyramid.groups, pyramid.group_m, pyramid.group_own
    tiles, tile_m, tile_own = pyramid.tiles, pyramid.tile_m, pyramid.tile_own
    seq, zs, sid, nrm = store.seq, store.z, store.sid, store.nrm
    cells, cell_z, exact = pyramid.cells, pyramid.cell_z, pyramid.exact
    seg = _segment(view, opts, ray)
    best = _no_hit()
    # the ray's own surface, and its direction times its side: the points of that surface it skips
    # (below), and the tile layers that hold nothing else (_near_not_own)
    own_sid = np.float64(sid[ray.cur]) if exact else O_OFF
    away = (ray.side * ray.tx, ray.side * ray.ty, ray.side * ray.tz)
    t_stop = 2.0
    GW = groups.shape[1]
    GH = groups.shape[0]
    gxf = seg.sx / TILE / GROUP
    gyf = seg.sy / TILE / GROUP
    gi = min(max(int(math.floor(gxf)), 0), GW - 1)
    gj = min(max(int(math.floor(gyf)), 0), GH - 1)
    gstep_i, gmax_i, gdel_i = _dda_setup(gi, gxf, seg.dx / (TILE * GROUP))
    gstep_j, gmax_j, gdel_j = _dda_setup(gj, gyf, seg.dy / (TILE * GROUP))
    tg_in = 0.0
    guard = 0
    while True:  # -- groups
        tg_out = min(gmax_i, gmax_j, 1.0)
        _mark(reads_row, gj * GW + gi)
        mg = max(seg.margin, group_m[gj, gi])
        gia, gib = _inverse_depths(seg, tg_in, tg_out)
        if _near_not_own(groups, group_own, gj, gi, gia, gib, 1.0 - mg, 1.0 + mg, own_sid, away):
            # the tiles of group (gi, gj) that the segment crosses over [tg_in, tg_out]
            fx = seg.sx / TILE
            fy = seg.sy / TILE
            ti_lo = gi * GROUP
            tj_lo = gj * GROUP
            ti_hi = min(ti_lo + GROUP, tiles.shape[1]) - 1
            tj_hi = min(tj_lo + GROUP, tiles.shape[0]) - 1
            ti = min(max(int(math.floor(fx + tg_in * seg.dx / TILE)), ti_lo), ti_hi)
            tj = min(max(int(math.floor(fy + tg_in * seg.dy / TILE)), tj_lo), tj_hi)
            tstep_i, tmax_i, tdel_i = _dda_setup(ti, fx, seg.dx / TILE)
            tstep_j, tmax_j, tdel_j = _dda_setup(tj, fy, seg.dy / TILE)
            tc_in = tg_in
            while True:  # -- tiles
                tc_out = min(tmax_i, tmax_j, tg_out)
                mt = max(seg.margin, tile_m[tj, ti])
                c_lo = 1.0 - mt
                c_hi = 1.0 + mt
                tia, tib = _inverse_depths(seg, tc_in, tc_out)
                if _near_not_own(tiles, tile_own, tj, ti, tia, tib, c_lo, c_hi, own_sid, away):
                    # the pixels of tile (ti, tj) that the segment crosses over [tc_in, tc_out], in order
                    xs = seg.sx + tc_in * seg.dx
                    ys = seg.sy + tc_in * seg.dy
                    i_lo = ti * TILE
                    j_lo = tj * TILE
                    i_hi = min(i_lo + TILE, view.store_width) - 1
                    j_hi = min(j_lo + TILE, view.store_height) - 1
                    ci = min(max(int(math.floor(xs)), i_lo), i_hi)
                    cj = min(max(int(math.floor(ys)), j_lo), j_hi)
                    step_i, tmaxi, tdi = _dda_setup(ci, seg.sx, seg.dx)
                    step_j, tmaxj, tdj = _dda_setup(cj, seg.sy, seg.dy)
                    c_base = (tj * tiles.shape[1] + ti) * (TILE * TILE)
                    t_in = tc_in
                    while True:  # -- pixels
                        t_out = min(tmaxi, tmaxj, tc_out)
                        ia, ib = _inverse_depths(seg, t_in, t_out)
                        had = best.h
                        # the points of pixel (ci, cj)'s sequence near the ray's depth over its
                        # stretch (inverse depths inv_lo..inv_hi, relative depths c_lo..c_hi)
                        inv_lo = min(ia, ib)
                        inv_hi = max(ia, ib)
                        # the pixel's record (one 32-byte load): length, first entries, last depth
                        c = c_base + (cj - j_lo) * TILE + (ci - i_lo)
                        n = cells[c, R_LEN]
                        # sequences are sorted by z: none near if the last lies in front or the first behind
                        if n > 0 and not (cell_z[c, R_LAST] * inv_hi < c_lo
                                          or (inv_lo > 0.0 and cell_z[c, R_Z] * inv_lo > c_hi)):
                            cur = ray.cur
                            # entries past the record's (or all of a float64 store's) from the sequence
                            k_seq = CELL_ENTRIES if exact else 0
                            s0 = store.seq_start[cj * view.store_width + ci] if n > k_seq else 0
                            k0 = 0
                            # skip what lies in front, stop behind
                            while k0 < n and (cell_z[c, R_Z + k0] if k0 < k_seq else zs[seq[s0 + k0]]) * inv_hi < c_lo:
                                k0 += 1
                            for k in range(k0, n):
                                if k < k_seq:
                                    g = np.int64(cells[c, R_H + k])
                                    zg = cell_z[c, R_Z + k]
                                else:
                                    g = np.int64(seq[s0 + k])
                                    zg = zs[g]
                                if inv_lo > 0.0 and zg * inv_lo > c_hi:
                                    break
                                if g == cur:
                                    continue
                                if sid[g] == sid[cur] and ray.side * (ray.tx * nrm[g, 0] + ray.ty * nrm[g, 1]
                                                                      + ray.tz * nrm[g, 2]) < 0.0:
                                    continue
                                best = test_candidate(seg.kind, store, mesh, view, ray, seg, g, (ci, cj), best)
                        if had < 0 and best.h >= 0:
                            t_stop = t_out + (seg.pix_t if seg.hit_test == HIT_PAPER or _off_cell(view, best, ci, cj)
                                              else 0.0)
                        if t_out >= tc_out or t_out >= t_stop:
                            break
                        ci, cj, t_in, tmaxi, tmaxj = _dda_step(ci, cj, tmaxi, tmaxj, step_i, step_j, tdi, tdj)
                        if ci < i_lo or ci > i_hi or cj < j_lo or cj > j_hi:
                            break
                if tc_out >= tg_out or tc_out >= t_stop:
                    break
                ti, tj, tc_in, tmax_i, tmax_j = _dda_step(ti, tj, tmax_i, tmax_j, tstep_i, tstep_j, tdel_i, tdel_j)
                if ti < ti_lo or ti > ti_hi or tj < tj_lo or tj > tj_hi:
                    break
        if tg_out >= 1.0 or tg_out >= t_stop:
            break
        guard += 1
        if guard > 4 * (GW + GH):
            break
        gi, gj, tg_in, gmax_i, gmax_j = _dda_step(gi, gj, gmax_i, gmax_j, gstep_i, gstep_j, gdel_i, gdel_j)
        if gi < 0 or gi >= GW or gj < 0 or gj >= GH:
            break
    return best


@njit_inline
def sample_ray(view, n, i, j):
    """Unit world direction of sample (i, j) of an n x n sample grid laid
    over a store of one point per pixel at the base samples (``view`` from
    :func:`engine.camera.base_view_of`): its centre lies (i - n // 2) / n
    store pixels from store pixel i // n's centre (and rows alike)."""
    basis = view.basis
    b = n // 2
    x = -view.a + ((i - b) / n + 0.5) * view.s
    y = view.b - ((j - b) / n + 0.5) * view.s
    dx = basis[0, 0] * x + basis[1, 0] * y + basis[2, 0]
    dy = basis[0, 1] * x + basis[1, 1] * y + basis[2, 1]
    dz = basis[0, 2] * x + basis[1, 2] * y + basis[2, 2]
    r = math.sqrt(dx * dx + dy * dy + dz * dz)
    return dx / r, dy / r, dz / r


@njit_inline
def _eye_crossing(view, mesh, dx, dy, dz, T):
    """Where the eye ray of direction (dx, dy, dz) crosses triangle ``T``'s
    plane: (lam, x, y, z, view depth); lam <= 0 where it does not cross it
    ahead (or parallel)."""
    nx, ny, nz = mesh.n[T, 0], mesh.n[T, 1], mesh.n[T, 2]
    den = dx * nx + dy * ny + dz * nz
    if den == 0.0:
        return -1.0, 0.0, 0.0, 0.0, 0.0
    va = mesh.t[T, 0]
    e = view.eye
    lam = ((mesh.v[va, 0] - e[0]) * nx + (mesh.v[va, 1] - e[1]) * ny + (mesh.v[va, 2] - e[2]) * nz) / den
    cx = e[0] + lam * dx
    cy = e[1] + lam * dy
    cz = e[2] + lam * dz
    uz = _to_view(view, cx, cy, cz)[2]
    if uz <= NEAR:
        return -1.0, 0.0, 0.0, 0.0, 0.0
    return lam, cx, cy, cz, uz


@njit_inline
def _onto_curved_as_stored(mesh, e, lam, cx, cy, cz, la, lb, lc, T):
    """The eye ray's crossing C = E + lam d of triangle ``T``'s plane, inside
    it at barycentric areas (la, lb, lc) (:func:`_on_triangle`), moved onto
    its curved surface as back-projection moves a stored point (one
    :func:`engine.store._curved_kernels.curved_crossing` from C, along E C):
    (curved, lam, x, y, z, normal x, y, z, u, v); not curved (False, and
    the rest unused) for a flat triangle."""
    mv, mn = mesh.v, mesh.n
    ia, ib, ic = mesh.t[T, 0], mesh.t[T, 1], mesh.t[T, 2]
    flat = mn[T, 0] == 0.0 and mn[T, 1] == 0.0 and mn[T, 2] == 0.0  # degenerate: no plane to leave
    if flat or not (mv[ia, V_BEND] > 0.0 or mv[ib, V_BEND] > 0.0 or mv[ic, V_BEND] > 0.0):
        return False, lam, cx, cy, cz, 0.0, 0.0, 0.0, 0.0, 0.0
    tot = la + lb + lc
    la /= tot
    lb /= tot
    lc /= tot
    qx, qy, qz, ql = _blend_normal(mv, ia, ib, ic, la, lb, lc)
    if ql > 0.0:
        qx /= ql
        qy /= ql
        qz /= ql
    ct = _curved_of(mesh, T, ia, ib, ic)
    ux, uy, uz = cx - e[0], cy - e[1], cz - e[2]
    f, (ma, mb, mc), (qx, qy, qz) = curved_crossing(ct, (e[0], e[1], e[2]), (ux, uy, uz), 1.0, (la, lb, lc),
                                                    (qx, qy, qz))
    hu = min(max(ma * mv[ia, 6] + mb * mv[ib, 6] + mc * mv[ic, 6], 0.0), 1.0)
    hv = min(max(ma * mv[ia, 7] + mb * mv[ib, 7] + mc * mv[ic, 7], 0.0), 1.0)
    return True, lam * f, e[0] + f * ux, e[1] + f * uy, e[2] + f * uz, qx, qy, qz, hu, hv


@njit_force
def sample_hit(store, mesh, view, n, i, j, dx, dy, dz, reads_row, rgw):
    """The first point of sample (i, j)'s eye ray (direction (dx, dy, dz),
    :func:`sample_ray`) where the store holds one point per pixel, at the
    base samples (docs/scene-format.md "Adaptive anti-aliasing"), as a
    :class:`Hit` (``h`` -1: none).

    A triangle that covers the sample covers the store pixel centres near
    it, so the candidates are the triangles of the points of the 2 x 2
    store pixels whose centres surround the sample: the eye ray's nearest
    crossing that lies on one of them, or on one up to :data:`SAMPLE_WALK` edge
    neighbours away (``mesh.adj``, across the edge the crossing lies beyond:
    a triangle smaller than a pixel), is the point, moved onto the
    triangle's curved surface where it has one as back-projection moves
    its points (:func:`_onto_curved_as_stored`).  Crossings that coincide (:data:`COINCIDENT`) go to the
    surface first in the scene, as in :func:`_bound`.  The point's handle is
    the candidate's, as a march's hit is.  Marks the groups of the four
    pixels in ``reads_row`` (``rgw`` groups a row).
    """
    seq, seq_start, seq_len, sid, tri, z = store.seq, store.seq_start, store.seq_len, store.sid, store.tri, store.z
    b = n // 2
    X = (i - b) / n + 0.5 + view.guard_x  # the sample in continuous store pixels
    Y = (j - b) / n + 0.5 + view.guard_y
    i0 = int(math.floor(X - 0.5))
    j0 = int(math.floor(Y - 0.5))
    W = view.store_width
    e = view.eye
    best = _no_hit()
    best_z = np.inf
    s = view.s
    # the last four triangles tested: the same triangle tested again gives the same crossing, which
    # can no longer win (a big triangle's points fill all four pixels)
    t0 = t1 = t2 = t3 = np.int64(-1)
    for cj in range(j0, j0 + 2):
        if cj < 0 or cj >= view.store_height:
            continue
        for ci in range(i0, i0 + 2):
            if ci < 0 or ci >= W:
                continue
            _mark(reads_row, (cj // TILE // GROUP) * rgw + ci // TILE // GROUP)
            p = cj * W + ci
            start = seq_start[p]
            for k in range(seq_len[p]):
                g = np.int64(seq[start + k])
                # a point this much deeper than the best cannot be nearer within the two pixels its
                # triangle's plane is followed over (not a break: a deeper point may spread further)
                if z[g] * (1.0 - min(3.0 * spread(store.flags[g] >> 1, s), 0.9)) > best_z:
                    continue
                T = np.int64(mesh.tri_off[sid[g]] + tri[g])
                if T == t0 or T == t1 or T == t2 or T == t3:
                    continue
                t0, t1, t2, t3 = T, t0, t1, t2
                lam, cx, cy, cz, uz = _eye_crossing(view, mesh, dx, dy, dz, T)
                if lam <= 0.0:
                    continue
                la, lb, lc, ok = _on_triangle(mesh, T, cx, cy, cz)
                hops = 0
                while not ok and hops < SAMPLE_WALK:
                    hops += 1
                    N = np.int64(mesh.adj[T, 0 if la <= lb and la <= lc else (1 if lb <= lc else 2)])
                    if N < 0:
                        break
                    T = N
                    lam, cx, cy, cz, uz = _eye_crossing(view, mesh, dx, dy, dz, T)
                    if lam <= 0.0:
                        break
                    la, lb, lc, ok = _on_triangle(mesh, T, cx, cy, cz)
                if not ok:
                    continue
                curved, lam, cx, cy, cz, hnx, hny, hnz, hu, hv = _onto_curved_as_stored(mesh, e, lam, cx, cy, cz,
                                                                                     la, lb, lc, T)
                if curved:
                    uz = _to_view(view, cx, cy, cz)[2]
                    if lam <= 0.0 or uz <= NEAR:
                        continue
                if best.h >= 0:
                    tol = COINCIDENT * 0.05 * s * uz
                    a, c = sid[g], sid[best.h]
                    bound = best.lam if a == c else (best.lam + tol if a < c else best.lam - tol)
                    if lam >= bound:
                        continue
                if not curved:
                    hnx, hny, hnz, hu, hv = _interpolate(mesh.v, mesh.t[T, 0], mesh.t[T, 1], mesh.t[T, 2], cx, cy,
                                                         cz, mesh.n[T, 0], mesh.n[T, 1], mesh.n[T, 2])
                best = Hit(g, lam, cx, cy, cz, 0.0, ci, cj, hnx, hny, hnz, hu, hv)
                best_z = uz
    return best


@njit_inline
def _record(chain, depth, p, n, sid, opacity, thr, handle, cell):
    """Row ``depth`` of the chain record (columns C_*)."""
    chain[depth, C_X] = p[0]
    chain[depth, C_Y] = p[1]
    chain[depth, C_Z] = p[2]
    chain[depth, C_SID] = sid
    chain[depth, C_OPACITY] = opacity
    chain[depth, C_NX] = n[0]
    chain[depth, C_NY] = n[1]
    chain[depth, C_NZ] = n[2]
    chain[depth, C_THRESHOLD] = thr
    chain[depth, C_HANDLE] = handle
    chain[depth, C_PI] = cell[0]
    chain[depth, C_PJ] = cell[1]


SCRATCH_COLS = max(STACK_COLS, CHAIN_COLS)


@njit_inline
def _pop_ray(row):
    """The ray of a ray-stack row (S_* columns): its Ray, weight, absorption
    and event number."""
    return (Ray(row[S_PX], row[S_PY], row[S_PZ], row[S_DX], row[S_DY], row[S_DZ], np.int64(row[S_CUR]), row[S_SIDE]),
            (row[S_WR], row[S_WG], row[S_WB]), (row[S_AR], row[S_AG], row[S_AB]), int(row[S_EVENTS]))


@njit_nonrt
def trace_tiles(tile_list, store, pyramid, mesh, view, shading, opts, lights, out, depth_out, reads, chain):
    """Trace the image tiles (IMAGE_TILE x IMAGE_TILE pixels) listed in
    ``tile_list``: each pixel's tree of refracted and reflected rays (2.5,
    and docs/scene-format.md "Reflection, Fresnel and absorption").

    From the pixel's first point: shade, composite front to back, and follow
    the rays that leave it (marching each, :func:`march`, to the next
    point): the refracted ray (:func:`refract`) of a transparent point,
    weighted 1 - t (times 1 - F with ``fresnel``), and the mirror-reflected
    ray, weighted t m + (1 - t) F.  A ray that goes inside its surface is
    weighted exp(-a d) by the surface's absorption over the distance d to
    what it finds.  A ray that finds nothing takes the environment; a point
    found after ``shading.max_depth`` events sends its rays to the
    environment untraced; a ray weighing less than :data:`BRANCH_CUTOFF`
    adds nothing.  Refracted rays are followed first, reflected ones wait on
    a stack: the first :func:`stack_rows` rows of ``chain`` (SCRATCH_COLS
    columns, float64), zeroed per tile.  For the image pixel
    ``opts.record`` (a flat index j w + i; -1 for none) the points found go, in
    that order, to the rows of ``chain`` after the stack (CHAIN_COLS
    columns; as many as fit): :meth:`engine.trace.refract.Tracer.trace_pixel`.

    With ``opts.sub`` N > 1 the image is an N x N sample grid over a store
    of one point per pixel at its base samples (adaptive anti-aliasing,
    :func:`engine.camera.base_view_of`): image pixel (i, j) is a sample of
    store pixel (i // N, j // N) (plus the guard band); the base sample's
    first point is the pixel's first, another's is found among its
    neighbours' points (:func:`sample_hit`), and the rays it sends march
    over the same store.

    ``opts.select`` (h, w) uint8, if not empty, names the pixels to trace
    (non-zero); the others keep what ``out`` and ``depth_out`` hold.  With
    ``opts.accumulate`` 0 each listed tile's read set starts empty, else the
    reads are added to it (the tile's other pixels, traced before, still
    depend on what it holds).

    Writes the tiles' pixels of ``out`` (h, w, 3) float32 and ``depth_out``
    (h, w) int32 (the number of points found), and each tile's row of
    ``reads`` (image tiles, words) uint64: the bitset of the groups (GROUP x
    GROUP store tiles) its pixels' results depend on (those their marches
    walked, and their own, and the light-store groups of their points'
    shadow lookups: ``lights``, an
    :class:`engine.trace._shadow_kernels.LightStoreArrays`).  A pixel's result is
    a function of those groups' content only, so after an edit only the
    tiles whose reads meet the changed store tiles need tracing again, and
    the image stays bit-identical to a full trace.  Serial:
    :meth:`engine.trace.refract.Tracer.trace` runs chunks of the list on the numba
    threads (``engine.jit.split_run``), each with a ``chain`` of its own.

    Without the runtime, so that reading the tuples' arrays counts no
    references per pixel.  One kernel level for the tiles and the chain:
    every kernel level re-optimises and re-emits the machine code of all
    the trace it links, which cost a cold start 3-4 s for the chain's.
    """
    pos, nrm, uv, sid, cells = store.pos, store.nrm, store.uv, store.sid, pyramid.cells
    materials, light_rows, ambient = shading.materials, shading.lights, shading.ambient
    h_img, w_img = out.shape[0], out.shape[1]
    twi = (w_img + IMAGE_TILE - 1) // IMAGE_TILE
    rgw = (pyramid.tiles.shape[1] + GROUP - 1) // GROUP
    base = stack_rows(shading.max_depth)
    f64 = np.float64  # the chain carries the hits' float64 and int64 values from the start
    select = opts.select
    some = select.shape[0] > 0
    sub = opts.sub  # samples per store pixel side: 1, or N with one stored point per pixel (adaptive)
    bo = sub // 2
    for q in range(tile_list.shape[0]):
        tile = tile_list[q]
        row = reads[tile]
        oi = tile % twi
        oj = tile // twi
        if opts.accumulate == 0:
            row[:] = 0
        chain[:] = 0.0
        for j in range(oj * IMAGE_TILE, min(oj * IMAGE_TILE + IMAGE_TILE, h_img)):
            for i in range(oi * IMAGE_TILE, min(oi * IMAGE_TILE + IMAGE_TILE, w_img)):
                if some and select[j, i] == 0:
                    continue  # not asked for (adaptive anti-aliasing): its pixel and reads stay as they are
                si = i // sub + view.guard_x
                sj = j // sub + view.guard_y
                found = 0
                if sub == 1 or (i % sub == bo and j % sub == bo):
                    # the store pixel's own sample: its first point is its sequence's first
                    _mark(row, (sj // TILE // GROUP) * rgw + si // TILE // GROUP)
                    dx, dy, dz = pixel_ray(view, si, sj)
                    c = cell_index(pyramid.tiles.shape[1], si, sj)  # the pixel's record: its length, first handle
                    met = cells[c, R_LEN] > 0
                    cur = np.int64(-1)
                    px = py = pz = nx = ny = nz = cu = cv = 0.0
                    if met:
                        cur = np.int64(cells[c, R_H])
                        px = f64(pos[cur, 0])
                        py = f64(pos[cur, 1])
                        pz = f64(pos[cur, 2])
                        nx = f64(nrm[cur, 0])
                        ny = f64(nrm[cur, 1])
                        nz = f64(nrm[cur, 2])
                        cu = f64(uv[cur, 0])
                        cv = f64(uv[cur, 1])
                    ci = si
                    cj = sj
                else:  # another sample of the pixel (adaptive anti-aliasing): found among its neighbours' points
                    dx, dy, dz = sample_ray(view, sub, i, j)
                    first = sample_hit(store, mesh, view, sub, i, j, dx, dy, dz, row, rgw)
                    met = first.h >= 0
                    cur = first.h
                    px, py, pz = first.x, first.y, first.z
                    nx, ny, nz = first.nx, first.ny, first.nz
                    cu, cv = first.u, first.v
                    ci, cj = first.i, first.j
                if not met:
                    acc = environment_color(shading.env_params, shading.env_image, dx, dy, dz)
                else:
                    record = j * w_img + i == opts.record
                    thr = 0.0
                    acc = (0.0, 0.0, 0.0)
                    w = (1.0, 1.0, 1.0)
                    events = 0
                    top = 0
                    while True:
                        # -- the point found: its own colour, and the rays that leave it
                        m = shading.mat_of[sid[cur]]
                        t = materials[m, M_OPACITY]
                        mirror = materials[m, M_MIRROR]
                        if record and base + found < chain.shape[0]:
                            _record(chain, base + found, (px, py, pz), (nx, ny, nz), sid[cur], t, thr, cur,
                                    (ci, cj))
                        found += 1
                        if t > 0.0:  # a fully transparent point's own colour adds w 0 C = 0: not shaded (exact)
                            color = shade(materials, light_rows, ambient, m, surface_color(shading, m, cu, cv),
                                          (px, py, pz), (nx, ny, nz), (-dx, -dy, -dz), lights, row)
                            keep = 1.0 - mirror  # exact 1 without a mirror: (w t) C as the paper's chain
                            acc = (acc[0] + w[0] * t * (keep * color[0]), acc[1] + w[1] * t * (keep * color[1]),
                                   acc[2] + w[2] * t * (keep * color[2]))
                        dn = dx * nx + dy * ny + dz * nz
                        fres = 0.0
                        tw = (0.0, 0.0, 0.0)
                        tx, ty, tz, tir = dx, dy, dz, False
                        if t < 1.0:
                            ior = materials[m, M_IOR]
                            tx, ty, tz, tir = refract(dx, dy, dz, nx, ny, nz, ior, shading.ambient_ior)
                            if materials[m, M_FRESNEL] > 0.0:
                                eta = ior / shading.ambient_ior if dn > 0.0 else shading.ambient_ior / ior
                                fres = fresnel_reflectance(abs(dn), eta)
                            tw = (w[0] * (1.0 - t) * (1.0 - fres), w[1] * (1.0 - t) * (1.0 - fres),
                                  w[2] * (1.0 - t) * (1.0 - fres))
                        share = t * mirror + (1.0 - t) * fres
                        absorb = (materials[m, M_ABS_R], materials[m, M_ABS_G], materials[m, M_ABS_B])
                        none = (0.0, 0.0, 0.0)
                        if share > 0.0 and max(w[0], w[1], w[2]) * share >= BRANCH_CUTOFF:
                            # reflected: stays on the side it arrived from (inside if it came from inside)
                            rx, ry, rz = dx - 2.0 * dn * nx, dy - 2.0 * dn * ny, dz - 2.0 * dn * nz
                            rl = math.sqrt(rx * rx + ry * ry + rz * rz)
                            inside = dn > 0.0
                            top = push_ray(chain, top, (px, py, pz), (rx / rl, ry / rl, rz / rl),
                                           (w[0] * share, w[1] * share, w[2] * share), events + 1, cur,
                                           1.0 if inside else -1.0, absorb if inside else none)
                        if max(tw[0], tw[1], tw[2]) >= BRANCH_CUTOFF:
                            # refracted: inside after entering, or after reflecting inside
                            inside = (dn < 0.0) != tir
                            ray = Ray(px, py, pz, tx, ty, tz, cur, 1.0 if inside else -1.0)
                            w = tw
                            ab = absorb if inside else none
                            events += 1
                            dx, dy, dz = tx, ty, tz
                        elif top > 0:
                            top -= 1
                            ray, w, ab, events = _pop_ray(chain[top])
                            dx, dy, dz = ray.tx, ray.ty, ray.tz
                        else:
                            break
                        # -- follow rays until one finds a point (or none is left)
                        done = False
                        while True:
                            if events <= shading.max_depth:  # the ray is event number ``events``
                                hit = march(store, pyramid, mesh, view, opts, ray, row)
                            else:
                                hit = _no_hit()
                            if hit.h >= 0:
                                w = absorbed(w, ab, hit.lam)
                                if max(w[0], w[1], w[2]) >= BRANCH_CUTOFF:
                                    break
                            else:
                                w = absorbed(w, ab, np.inf)
                                if max(w[0], w[1], w[2]) >= BRANCH_CUTOFF:
                                    env = environment_color(shading.env_params, shading.env_image, dx, dy, dz)
                                    acc = (acc[0] + w[0] * env[0], acc[1] + w[1] * env[1],
                                           acc[2] + w[2] * env[2])
                            if top == 0:
                                done = True
                                break
                            top -= 1
                            ray, w, ab, events = _pop_ray(chain[top])
                            dx, dy, dz = ray.tx, ray.ty, ray.tz
                        if done:
                            break
                        cur = hit.h
                        px, py, pz = hit.x, hit.y, hit.z
                        nx, ny, nz = hit.nx, hit.ny, hit.nz
                        cu, cv = hit.u, hit.v
                        thr, ci, cj = hit.thr, hit.i, hit.j
                out[j, i, 0] = acc[0]
                out[j, i, 1] = acc[1]
                out[j, i, 2] = acc[2]
                depth_out[j, i] = found


@njit
def tile_intervals(tile_ids, store, view, pyramid):
    """Per store tile and layer, the depth interval of the sequences' entries,
    and per tile their largest depth spread, for the listed tiles (flat
    indices tj * TW + ti).

    ``pyramid.tiles`` (TH, TW, KL, 2) float32: layer L < KL-1 holds the L-th
    entries of the tile's sequences, the last layer all the entries from KL-1
    on; empty layers are (+inf, -inf).  The march skips a tile when the
    ray's depth over it meets none of these intervals.

    ``pyramid.tile_m`` (TH, TW) float64: the depths of a point's triangle
    plane seen through its pixel lie within z (1 +- m) (its spread class in
    ``store.flags``, see :func:`spread`), and a surfel crossing in the pixel
    lies there; the largest m of the tile's points.  Facing the eye, m is
    below a pixel footprint; a floor seen at a grazing angle spreads over
    many.
    """
    seq, seq_start, seq_len, zs, flags = store.seq, store.seq_start, store.seq_len, store.z, store.flags
    tiles, tile_m, cells, cell_z, own = pyramid.tiles, pyramid.tile_m, pyramid.cells, pyramid.cell_z, pyramid.tile_own
    s, W, H = view.s, view.store_width, view.store_height
    TW, KL = tiles.shape[1], tiles.shape[2]
    sid, nrm = store.sid, store.nrm
    for q in range(tile_ids.shape[0]):
        tj = tile_ids[q] // TW
        ti = tile_ids[q] % TW
        for L in range(KL):
            tiles[tj, ti, L, 0] = np.inf
            tiles[tj, ti, L, 1] = -np.inf
        cls = 0
        # the layers' normal boxes and surface ids (Pyramid.tile_own), in locals, in the same pass
        b0 = b1 = b2 = b3 = _EMPTY_BOX
        for j in range(tj * TILE, min(tj * TILE + TILE, H)):
            row = cell_index(TW, ti * TILE, j) - ti * TILE  # the records of row j of the tile: row + i
            for i in range(ti * TILE, min(ti * TILE + TILE, W)):
                p = j * W + i
                s0 = seq_start[p]
                c = row + i
                n = seq_len[p]
                cells[c, R_LEN] = n
                if n > 0:
                    cell_z[c, R_LAST] = _f32_up(zs[seq[s0 + n - 1]])
                for k in range(n):
                    g = seq[s0 + k]
                    z = zs[g]
                    if k < CELL_ENTRIES:
                        cells[c, R_H + k] = g
                        cell_z[c, R_Z + k] = _f32_down(z)
                    cls = max(cls, flags[g] >> 1)
                    L = min(k, KL - 1)
                    if z < tiles[tj, ti, L, 0]:
                        tiles[tj, ti, L, 0] = z
                    if z > tiles[tj, ti, L, 1]:
                        tiles[tj, ti, L, 1] = z
                    s_g = np.float32(sid[g])
                    if L == 0:
                        b0 = _box_add(b0, s_g, nrm[g, 0], nrm[g, 1], nrm[g, 2])
                    elif L == 1:
                        b1 = _box_add(b1, s_g, nrm[g, 0], nrm[g, 1], nrm[g, 2])
                    elif L == 2:
                        b2 = _box_add(b2, s_g, nrm[g, 0], nrm[g, 1], nrm[g, 2])
                    else:
                        b3 = _box_add(b3, s_g, nrm[g, 0], nrm[g, 1], nrm[g, 2])
        tile_m[tj, ti] = spread(cls, s)
        _put_box(own, tj, ti, 0, b0)
        _put_box(own, tj, ti, 1, b1)
        _put_box(own, tj, ti, 2, b2)
        _put_box(own, tj, ti, 3, b3)


# tile_intervals keeps one box per layer in locals, b0..b3
assert TILE_LAYERS == 4, "tile_intervals' layer boxes are written out for four layers"
#: An empty layer's box (``Pyramid.tile_own``): surface id O_NONE, (min, max) of each normal component.
_EMPTY_BOX = (O_NONE, np.float32(np.inf), np.float32(-np.inf), np.float32(np.inf), np.float32(-np.inf),
              np.float32(np.inf), np.float32(-np.inf))


@njit_inline
def _box_add(box, s_g, nx, ny, nz):
    """A layer's box (surface id, then the normals' (min, max) per component)
    with one more entry, of surface ``s_g`` (float32) and normal n."""
    one, x0, x1, y0, y1, z0, z1 = box
    if one == O_NONE:
        one = s_g
    elif one != s_g:
        one = O_MIXED
    if not (nx == nx and ny == ny and nz == nz):  # a NaN normal is in no box: never left out
        one = O_MIXED
    return (one, min(x0, nx), max(x1, nx), min(y0, ny), max(y1, ny), min(z0, nz), max(z1, nz))


@njit_inline
def _put_box(own, tj, ti, L, box):
    """Row ``own[tj, ti, L]`` (see ``Pyramid.tile_own``) from a layer's box (:func:`_box_add`)."""
    one, x0, x1, y0, y1, z0, z1 = box
    own[tj, ti, L, O_NX] = x0
    own[tj, ti, L, O_NX + 1] = x1
    own[tj, ti, L, O_NY] = y0
    own[tj, ti, L, O_NY + 1] = y1
    own[tj, ti, L, O_NZ] = z0
    own[tj, ti, L, O_NZ + 1] = z1
    own[tj, ti, L, O_SID] = one
    own[tj, ti, L, OWN_COLS - 1] = 0.0


@njit_inline
def cell_index(TW, i, j):
    """Row of store pixel (i, j) in ``Pyramid.cells`` (TW tiles a row): tile
    order, the TILE x TILE pixels of a tile together, row by row, so that a
    walk's next pixels share its cache lines in either direction."""
    return ((j // TILE) * TW + i // TILE) * (TILE * TILE) + (j % TILE) * TILE + i % TILE


@njit_inline
def _f32_down(z):
    """The largest float32 not above ``z`` (``z`` itself for a float32)."""
    f = np.float32(z)
    return np.nextafter(f, np.float32(-np.inf)) if f > z else f


@njit_inline
def _f32_up(z):
    """The smallest float32 not below ``z`` (``z`` itself for a float32)."""
    f = np.float32(z)
    return np.nextafter(f, np.float32(np.inf)) if f < z else f


@njit_inline
def spread(cls, s):
    """The relative depth spread of spread class ``cls`` (flags bits 1-7, set
    by back-projection: :func:`engine.store._raster_kernels.spread_class`), at
    most :data:`SPREAD_CAP`."""
    if cls == 0:
        return SPREAD_FREE * s
    if cls >= SPREAD_EDGE_ON:
        return SPREAD_CAP
    return min((2.0 ** (cls / 8.0) - 1.0) * s, SPREAD_CAP)


@njit
def group_intervals(group_ids, pyramid):
    """Per group of GROUP x GROUP tiles and layer, the union of its tiles'
    intervals, and the largest of their depth spreads (see
    :func:`tile_intervals`), for the listed groups (flat indices
    gj * GW + gi): the march's coarsest level."""
    tiles, groups, tile_m, group_m = pyramid.tiles, pyramid.groups, pyramid.tile_m, pyramid.group_m
    tile_own, group_own = pyramid.tile_own, pyramid.group_own
    TH, TW, KL = tiles.shape[0], tiles.shape[1], tiles.shape[2]
    GW = groups.shape[1]
    for q in range(group_ids.shape[0]):
        gj = group_ids[q] // GW
        gi = group_ids[q] % GW
        for L in range(KL):
            lo = np.float32(np.inf)
            hi = np.float32(-np.inf)
            for c in range(OWN_COLS - 1):
                group_own[gj, gi, L, c] = np.inf if c % 2 == 0 else -np.inf
            group_own[gj, gi, L, O_SID] = O_NONE
            group_own[gj, gi, L, OWN_COLS - 1] = 0.0
            for tj in range(gj * GROUP, min(gj * GROUP + GROUP, TH)):
                for ti in range(gi * GROUP, min(gi * GROUP + GROUP, TW)):
                    lo = min(lo, tiles[tj, ti, L, 0])
                    hi = max(hi, tiles[tj, ti, L, 1])
                    # the union of the tiles' normal boxes, and their one surface (if one)
                    t_sid = tile_own[tj, ti, L, O_SID]
                    g_sid = group_own[gj, gi, L, O_SID]
                    if g_sid == O_NONE or t_sid == O_MIXED:
                        group_own[gj, gi, L, O_SID] = t_sid
                    elif t_sid != O_NONE and t_sid != g_sid:
                        group_own[gj, gi, L, O_SID] = O_MIXED
                    for c in range(0, OWN_COLS - 2, 2):
                        group_own[gj, gi, L, c] = min(group_own[gj, gi, L, c], tile_own[tj, ti, L, c])
                        group_own[gj, gi, L, c + 1] = max(group_own[gj, gi, L, c + 1], tile_own[tj, ti, L, c + 1])
            groups[gj, gi, L, 0] = lo
            groups[gj, gi, L, 1] = hi
        m = 0.0
        for tj in range(gj * GROUP, min(gj * GROUP + GROUP, TH)):
            for ti in range(gi * GROUP, min(gi * GROUP + GROUP, TW)):
                m = max(m, tile_m[tj, ti])
        group_m[gj, gi] = m


@njit
def mark_tiles(pix, W, tw, dirty):
    """Set ``dirty[tile]`` for the store tile of every pixel index in ``pix``."""
    for k in range(pix.shape[0]):
        p = pix[k]
        dirty[(p // W // TILE) * tw + (p % W) // TILE] = True


@njit
def sample_cover(mask, n, store, mesh, view, lo, hi, hits, scratch):
    """Rows ``lo..hi-1`` of ``hits`` (h, w) int32, for the pixels ``mask``
    ((h, w) bool) names: how many of the pixel's n x n samples meet a
    surface, over a store of one point per pixel at the base samples
    (:func:`sample_hit`; the base sample: whether its pixel's sequence is
    empty).  ``scratch`` takes the reads :func:`sample_hit` marks (a row of
    at least store_width // (TILE GROUP) // 64 + 1 words)."""
    W = view.store_width
    b = n // 2
    for pj in range(lo, hi):
        for pi in range(hits.shape[1]):
            if not mask[pj, pi]:
                continue
            count = 0
            for a in range(n):
                j = pj * n + a
                for c in range(n):
                    i = pi * n + c
                    if a == b and c == b:
                        if store.seq_len[(pj + view.guard_y) * W + pi + view.guard_x] > 0:
                            count += 1
                    else:
                        dx, dy, dz = sample_ray(view, n, i, j)
                        if sample_hit(store, mesh, view, n, i, j, dx, dy, dz, scratch, 0).h >= 0:
                            count += 1
            hits[pj, pi] = count
