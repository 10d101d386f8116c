"""Kernels of the exact analytic tracer (:mod:`engine.reference`): arrays in, arrays out.

:mod:`engine.reference` flattens a scene into the tables below and calls
:func:`render_kernel` (every pixel) or :func:`trace_chain` (one ray).  The
kernels hold no state and check nothing; their tables come in small
NamedTuples (pynndescent's ``FlatTree`` is the model):

- :class:`Geometry`: the analytic primitives, the blocks of mesh triangles and
  a bounding volume hierarchy over the blocks (:func:`build_bvh`);
- :class:`engine.trace.shade.Shading`: materials, lights, ambient, the
  environment, ``max_depth`` and the ambient ior (the trace's own);
- :class:`TraceParams`: the self-hit ``eps``;
- the camera, for :func:`render_kernel`: :class:`engine.camera.ViewArrays`, and
  the unit directions of its pixel-centre rays;
- the occluders handed to :func:`engine.trace.shade.shade`: :class:`engine.trace.shade.NoShadows`
  or :class:`Occluders`, the exact shadow rays of docs/scene-format.md "Shadows"
  (:func:`visibility`, registered as :func:`engine.trace.shade.light_visibility`
  for that type, and :func:`transmission`).

Every call into :mod:`engine.trace.shade` and :mod:`engine.trace.environment` is in two
inline helpers, :func:`_shade_hit` and :func:`_background`.  One ``prange``
iteration of :func:`render_kernel` per image row writes only that row, so
images are bit-identical for any thread count.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba.extending import overload

from engine.jit import OVERLOAD_OPTIONS, njit, njit_inline, njit_nonrt, pjit, prange
# the exact primitives (analytic, object space), by the codes their kinds' modules name:
# a box's faces are rectangles, a cylinder's side is K_CYLINDER and its caps disks
from engine.kinds.cylinder import PRIMITIVE as K_CYLINDER
from engine.kinds.disk import PRIMITIVE as K_DISK
from engine.kinds.rectangle import PRIMITIVE as K_RECT
from engine.kinds.sphere import PRIMITIVE as K_SPHERE
from engine.trace.environment import environment_color
from engine.trace.shade import (BRANCH_CUTOFF, L_KIND, L_X, L_Y, L_Z, M_ABS_B, M_ABS_G, M_ABS_R, M_FRESNEL, M_IOR, M_MIRROR,
                          M_OPACITY, S_AB, S_AG, S_AR, S_DX, S_DY, S_DZ, S_EVENTS, S_PX, S_PY, S_PZ, S_WB, S_WG, S_WR,
                          STACK_COLS, absorbed, fresnel_reflectance, light_visibility, push_ray, shade, stack_rows,
                          surface_color)

# prim_i columns
PI_KIND, PI_SURFACE, PI_MAT = 0, 1, 2
PI_COLS = 3
#: The read set shade's visibility lookups would mark (the reference records none).
_NO_READS = np.zeros(1, np.uint64)
# prim_f columns: inverse affine (3 x 4, row-major), normal matrix (3 x 3,
# row-major, R diag(1/scale)), then the kind's parameters from PF_PAR:
#   sphere:   center(3), radius
#   rect:     corner(3), edge_u(3), edge_v(3), unit normal(3)
#   disk:     center(3), e0(3), e1(3), unit normal(3), radius
#   cylinder: base(3), e0(3), e1(3), axis unit(3), radius, height
PF_INV = 0
PF_NRM = 12
PF_PAR = 21
PF_COLS = PF_PAR + 14
# tri columns: p0, p1, p2 (9), n0, n1, n2 (9), uv0, uv1, uv2 (6)
TRI_COLS = 24
# blk_i columns: first triangle, count, surface index, material row
BI_START, BI_COUNT, BI_SURFACE, BI_MAT = 0, 1, 2, 3
BI_COLS = 4
# blk_f columns: the block's bounding box xmin, ymin, zmin, xmax, ymax, zmax
BF_COLS = 6
# node_i columns of the BVH over the blocks (:func:`build_bvh`): first block and
# block count of a leaf (count 0: an inner node, whose children follow it), and
# the node after its subtree (depth-first order, so no stack is needed)
N_FIRST, N_COUNT, N_SKIP = 0, 1, 2
N_COLS = 3

# chain record columns (one row per chain point)
R_T = 0
R_PX, R_PY, R_PZ = 1, 2, 3
R_NX, R_NY, R_NZ = 4, 5, 6  # the surface's own (outward / stored) unit normal
R_U, R_V = 7, 8
R_SURFACE = 9
R_MESH = 10  # 0: analytic primitive, 1: mesh triangle
R_INDEX = 11  # primitive or triangle index
R_CR, R_CG, R_CB = 12, 13, 14  # C
R_IR, R_IG, R_IB = 15, 16, 17  # I_near
R_OPACITY = 18
R_ENTERING = 19
R_DX, R_DY, R_DZ = 20, 21, 22  # arriving direction
R_TX, R_TY, R_TZ = 23, 24, 25  # leaving direction (0 when opaque)
R_TIR = 26
REC_COLS = 27
#: Points recorded per event a chain can have (a tree with mirrors or Fresnel
#: interfaces has more points than max_depth + 1).
RECORD_POINTS = 4

_INF = np.inf


# --------------------------------------------------------------------------
# the kernels' arguments


class Geometry(NamedTuple):
    """The scene's surfaces, as the kernels intersect them.

    Attributes
    ----------
    prim_i : ndarray of shape (P, PI_COLS), int64
        Per analytic primitive: kind (``K_*``), surface index, material row.
    prim_f : ndarray of shape (P, PF_COLS), float64
        Inverse affine, normal matrix and the kind's parameters (``PF_*``).
    tri : ndarray of shape (T, TRI_COLS), float64
        Mesh triangles: vertices, vertex normals, vertex (u, v).
    blk_i : ndarray of shape (B, BI_COLS), int64
        Per block of triangles: first triangle, count, surface index, material row.
    blk_f : ndarray of shape (B, BF_COLS), float64
        The block's bounding box (widened by the self-hit epsilon).
    node_i : ndarray of shape (N, N_COLS), int64
    node_f : ndarray of shape (N, BF_COLS), float64
        A bounding volume hierarchy over the blocks (:func:`build_bvh`), in
        depth-first order: its leaves hold one block each, its boxes are the
        blocks' (widened alike).
    """

    prim_i: np.ndarray
    prim_f: np.ndarray
    tri: np.ndarray
    blk_i: np.ndarray
    blk_f: np.ndarray
    node_i: np.ndarray
    node_f: np.ndarray


class TraceParams(NamedTuple):
    """What the exact tracer's chain needs besides the scene's shading and
    geometry (``max_depth`` and the ambient ior are the shading's).

    Attributes
    ----------
    eps : float
        Hits nearer than this along the ray are ignored (self hits).
    """

    eps: float


class Occluders(NamedTuple):
    """What casts shadows, for exact shadow rays (docs/scene-format.md "Shadows").

    Handed to :func:`engine.trace.shade.shade` as its ``occ``: the light
    visibility of this type is :func:`visibility`.  Flat (no nested
    :class:`Geometry`): a parfor cannot take a tuple of tuples of arrays.

    Attributes
    ----------
    prim_i, prim_f, tri, blk_i, blk_f, node_i, node_f : ndarray
        The visible surfaces: :class:`Geometry`'s tables, the same the eye
        rays intersect.
    opacity : ndarray of shape (M,), float64
        Per material row (``PI_MAT``, ``BI_MAT``): the opacity of a crossed surface.
    lights : ndarray of shape (L, LIGHT_COLS), float64
        :func:`engine.trace.shade.light_table` (the shading's own).
    offset : float
        A shadow ray starts this far off P along the normal, on the light's
        side (the scene's self-hit epsilon, see :func:`visibility`).
    """

    prim_i: np.ndarray
    prim_f: np.ndarray
    tri: np.ndarray
    blk_i: np.ndarray
    blk_f: np.ndarray
    node_i: np.ndarray
    node_f: np.ndarray
    opacity: np.ndarray
    lights: np.ndarray
    offset: float


# --------------------------------------------------------------------------
# intersections: primitives in object space, triangles in world space


@njit
def _wrap01(x):
    if x < 0.0:
        x += 1.0
    if x >= 1.0:
        x -= 1.0
    return x


@njit
def _roots(a, bh, c):
    """Roots t1 <= t2 of a t^2 + 2 bh t + c = 0 (a > 0), in the stable form
    (no cancellation); (inf, inf) when there is none."""
    disc = bh * bh - a * c
    if disc < 0.0:
        return _INF, _INF
    sq = math.sqrt(disc)
    qq = -(bh + sq) if bh >= 0.0 else -(bh - sq)
    if qq == 0.0:
        return _INF, _INF
    t1 = qq / a
    t2 = c / qq
    if t1 > t2:
        t1, t2 = t2, t1
    return t1, t2


@njit_inline
def _hit_sphere(f, ox, oy, oz, dx, dy, dz, tmin, tmax):
    """Sphere (centre, radius); u = atan2(-z, x) / 2 pi from +x, v = theta / pi from +y."""
    q = PF_PAR
    cx, cy, cz, r = f[q], f[q + 1], f[q + 2], f[q + 3]
    wx, wy, wz = ox - cx, oy - cy, oz - cz
    a = dx * dx + dy * dy + dz * dz
    bh = dx * wx + dy * wy + dz * wz
    c = wx * wx + wy * wy + wz * wz - r * r
    t1, t2 = _roots(a, bh, c)
    t = t1
    if t <= tmin:
        t = t2
    if t <= tmin or t >= tmax:
        return _INF, 0.0, 0.0, 0.0, 0.0, 0.0
    nx = (wx + t * dx) / r
    ny = (wy + t * dy) / r
    nz = (wz + t * dz) / r
    theta = math.acos(min(1.0, max(-1.0, ny)))
    u = _wrap01(math.atan2(-nz, nx) / (2.0 * math.pi))
    return t, u, theta / math.pi, nx, ny, nz


@njit_inline
def _plane_hit(p, n, o, d, tmin, tmax):
    """Where the ray o + t d crosses the plane through p with normal n, if
    tmin < t < tmax: (t, the crossing minus p); t is inf otherwise."""
    den = n[0] * d[0] + n[1] * d[1] + n[2] * d[2]
    if den == 0.0:
        return _INF, 0.0, 0.0, 0.0
    t = (n[0] * (p[0] - o[0]) + n[1] * (p[1] - o[1]) + n[2] * (p[2] - o[2])) / den
    if t <= tmin or t >= tmax:
        return _INF, 0.0, 0.0, 0.0
    return t, o[0] + t * d[0] - p[0], o[1] + t * d[1] - p[1], o[2] + t * d[2] - p[2]


@njit_inline
def _hit_rect(f, ox, oy, oz, dx, dy, dz, tmin, tmax):
    """Two-sided parallelogram corner + u edge_u + v edge_v, (u, v) in [0, 1]^2."""
    q = PF_PAR
    px, py, pz = f[q], f[q + 1], f[q + 2]
    ux, uy, uz = f[q + 3], f[q + 4], f[q + 5]
    vx, vy, vz = f[q + 6], f[q + 7], f[q + 8]
    nx, ny, nz = f[q + 9], f[q + 10], f[q + 11]
    t, hx, hy, hz = _plane_hit((px, py, pz), (nx, ny, nz), (ox, oy, oz), (dx, dy, dz), tmin, tmax)
    if t == _INF:
        return _INF, 0.0, 0.0, 0.0, 0.0, 0.0
    g11 = ux * ux + uy * uy + uz * uz
    g12 = ux * vx + uy * vy + uz * vz
    g22 = vx * vx + vy * vy + vz * vz
    a1 = hx * ux + hy * uy + hz * uz
    a2 = hx * vx + hy * vy + hz * vz
    det = g11 * g22 - g12 * g12
    u = (g22 * a1 - g12 * a2) / det
    v = (g11 * a2 - g12 * a1) / det
    if u < 0.0 or u > 1.0 or v < 0.0 or v > 1.0:
        return _INF, 0.0, 0.0, 0.0, 0.0, 0.0
    return t, u, v, nx, ny, nz


@njit_inline
def _hit_disk(f, ox, oy, oz, dx, dy, dz, tmin, tmax):
    """Disk (centre, frame e0 e1, normal, radius); u around from e0, v = radius fraction."""
    q = PF_PAR
    cx, cy, cz = f[q], f[q + 1], f[q + 2]
    e0x, e0y, e0z = f[q + 3], f[q + 4], f[q + 5]
    e1x, e1y, e1z = f[q + 6], f[q + 7], f[q + 8]
    nx, ny, nz = f[q + 9], f[q + 10], f[q + 11]
    r = f[q + 12]
    t, hx, hy, hz = _plane_hit((cx, cy, cz), (nx, ny, nz), (ox, oy, oz), (dx, dy, dz), tmin, tmax)
    if t == _INF:
        return _INF, 0.0, 0.0, 0.0, 0.0, 0.0
    x = hx * e0x + hy * e0y + hz * e0z
    y = hx * e1x + hy * e1y + hz * e1z
    rr = math.sqrt(x * x + y * y)
    if rr > r:
        return _INF, 0.0, 0.0, 0.0, 0.0, 0.0
    u = _wrap01(math.atan2(y, x) / (2.0 * math.pi))
    return t, u, rr / r, nx, ny, nz


@njit_inline
def _hit_cylinder_side(f, ox, oy, oz, dx, dy, dz, tmin, tmax):
    """The side of a cylinder: u around the axis from e0, v along it."""
    q = PF_PAR
    bx, by, bz = f[q], f[q + 1], f[q + 2]
    e0x, e0y, e0z = f[q + 3], f[q + 4], f[q + 5]
    e1x, e1y, e1z = f[q + 6], f[q + 7], f[q + 8]
    ax, ay, az = f[q + 9], f[q + 10], f[q + 11]
    r, height = f[q + 12], f[q + 13]
    wx, wy, wz = ox - bx, oy - by, oz - bz
    w0 = wx * e0x + wy * e0y + wz * e0z
    w1 = wx * e1x + wy * e1y + wz * e1z
    wa = wx * ax + wy * ay + wz * az
    d0 = dx * e0x + dy * e0y + dz * e0z
    d1 = dx * e1x + dy * e1y + dz * e1z
    da = dx * ax + dy * ay + dz * az
    a = d0 * d0 + d1 * d1
    if a == 0.0:
        return _INF, 0.0, 0.0, 0.0, 0.0, 0.0
    bh = w0 * d0 + w1 * d1
    c = w0 * w0 + w1 * w1 - r * r
    t1, t2 = _roots(a, bh, c)
    for k in range(2):
        t = t1 if k == 0 else t2
        if t <= tmin or t >= tmax:
            continue
        h = wa + t * da
        if h < 0.0 or h > height:
            continue
        x = (w0 + t * d0) / r
        y = (w1 + t * d1) / r
        u = _wrap01(math.atan2(y, x) / (2.0 * math.pi))
        return (t, u, h / height, x * e0x + y * e1x, x * e0y + y * e1y, x * e0z + y * e1z)
    return _INF, 0.0, 0.0, 0.0, 0.0, 0.0


@njit
def _hit_prim(f, kind, ox, oy, oz, dx, dy, dz, tmin, tmax):
    """Object-space hit of one primitive of row ``f`` of ``prim_f``:
    (t, u, v, nx, ny, nz) with the object normal; t = inf if none."""
    if kind == K_SPHERE:
        return _hit_sphere(f, ox, oy, oz, dx, dy, dz, tmin, tmax)
    if kind == K_RECT:
        return _hit_rect(f, ox, oy, oz, dx, dy, dz, tmin, tmax)
    if kind == K_DISK:
        return _hit_disk(f, ox, oy, oz, dx, dy, dz, tmin, tmax)
    return _hit_cylinder_side(f, ox, oy, oz, dx, dy, dz, tmin, tmax)


@njit
def _box_range(bf, b, ox, oy, oz, dx, dy, dz, tmin, tmax):
    """Does the ray segment (tmin, tmax) meet block b's bounding box?"""
    t0 = tmin
    t1 = tmax
    for ax in range(3):
        o = ox if ax == 0 else (oy if ax == 1 else oz)
        d = dx if ax == 0 else (dy if ax == 1 else dz)
        lo = bf[b, ax]
        hi = bf[b, ax + 3]
        if d == 0.0:
            if o < lo or o > hi:
                return False
            continue
        ta = (lo - o) / d
        tb = (hi - o) / d
        if ta > tb:
            ta, tb = tb, ta
        if ta > t0:
            t0 = ta
        if tb < t1:
            t1 = tb
        if t0 > t1:
            return False
    return True


@njit
def _hit_triangle(tri, k, ox, oy, oz, dx, dy, dz, tmin, tmax):
    """Moller-Trumbore, two-sided: (t, b1, b2); t = inf if none."""
    p0x, p0y, p0z = tri[k, 0], tri[k, 1], tri[k, 2]
    e1x, e1y, e1z = tri[k, 3] - p0x, tri[k, 4] - p0y, tri[k, 5] - p0z
    e2x, e2y, e2z = tri[k, 6] - p0x, tri[k, 7] - p0y, tri[k, 8] - p0z
    px = dy * e2z - dz * e2y
    py = dz * e2x - dx * e2z
    pz = dx * e2y - dy * e2x
    det = e1x * px + e1y * py + e1z * pz
    if det == 0.0:
        return _INF, 0.0, 0.0
    inv = 1.0 / det
    tx, ty, tz = ox - p0x, oy - p0y, oz - p0z
    b1 = (tx * px + ty * py + tz * pz) * inv
    if b1 < -1e-12 or b1 > 1.0 + 1e-12:
        return _INF, 0.0, 0.0
    qx = ty * e1z - tz * e1y
    qy = tz * e1x - tx * e1z
    qz = tx * e1y - ty * e1x
    b2 = (dx * qx + dy * qy + dz * qz) * inv
    if b2 < -1e-12 or b1 + b2 > 1.0 + 1e-12:
        return _INF, 0.0, 0.0
    t = (e2x * qx + e2y * qy + e2z * qz) * inv
    if t <= tmin or t >= tmax:
        return _INF, 0.0, 0.0
    return t, b1, b2


@njit_inline
def _nearer(t, surface, best, best_surface, tie):
    """Does a hit at ``t`` on ``surface`` beat the best so far?  Nearer, but
    crossings of two surfaces within ``tie`` (the self-hit epsilon) of each
    other coincide (touching or coplanar surfaces: a box or a cylinder's
    base on the floor), and there the surface first in the scene wins: a
    rule, where rounding decided before (the speckles of issue 18)."""
    if surface == best_surface:
        return t < best
    if surface < best_surface:
        return t < best + tie
    return t < best - tie


@njit
def build_bvh(lo, hi, leaf_size):
    """A bounding volume hierarchy over N boxes, split at the median of the
    box centres along the longest axis of their spread, down to
    ``leaf_size`` boxes a leaf.

    Parameters
    ----------
    lo, hi : ndarray of shape (N, 3), float64
        The boxes' corners.
    leaf_size : int

    Returns
    -------
    perm : ndarray of shape (N,), int64
        The boxes in leaf order: leaf k holds ``perm[first:first + count]``.
    node_i : ndarray of shape (M, N_COLS), int64
        first, count (0 for an inner node) and the index of the node after
        the node's subtree, in depth-first order: an inner node's first
        child is the next node, a ray that misses a node's box goes on at
        its ``N_SKIP``, so traversal needs no stack.
    node_f : ndarray of shape (M, BF_COLS), float64
        Each node's box (the union of its boxes).
    """
    n = lo.shape[0]
    perm = np.arange(n)
    cap = max(2 * n, 1)
    first = np.zeros(cap, np.int64)
    count = np.zeros(cap, np.int64)
    left = np.full(cap, -1, np.int64)
    right = np.full(cap, -1, np.int64)
    box = np.zeros((cap, BF_COLS))
    stack = np.zeros((cap, 3), np.int64)  # node, start, end
    sp = 0
    made = 1
    if n > 0:
        stack[0, 0], stack[0, 1], stack[0, 2] = 0, 0, n
        sp = 1
    while sp > 0:
        sp -= 1
        node, start, end = stack[sp, 0], stack[sp, 1], stack[sp, 2]
        clo0 = clo1 = clo2 = np.inf
        chi0 = chi1 = chi2 = -np.inf
        for a in range(6):
            box[node, a] = np.inf if a < 3 else -np.inf
        for q in range(start, end):
            k = perm[q]
            for a in range(3):
                box[node, a] = min(box[node, a], lo[k, a])
                box[node, a + 3] = max(box[node, a + 3], hi[k, a])
            c0 = 0.5 * (lo[k, 0] + hi[k, 0])
            c1 = 0.5 * (lo[k, 1] + hi[k, 1])
            c2 = 0.5 * (lo[k, 2] + hi[k, 2])
            clo0, chi0 = min(clo0, c0), max(chi0, c0)
            clo1, chi1 = min(clo1, c1), max(chi1, c1)
            clo2, chi2 = min(clo2, c2), max(chi2, c2)
        ext0, ext1, ext2 = chi0 - clo0, chi1 - clo1, chi2 - clo2
        if end - start <= leaf_size or max(ext0, ext1, ext2) <= 0.0:
            first[node], count[node] = start, end - start
            continue
        axis = 0 if ext0 >= ext1 and ext0 >= ext2 else (1 if ext1 >= ext2 else 2)
        keys = np.empty(end - start)
        for q in range(start, end):
            k = perm[q]
            keys[q - start] = lo[k, axis] + hi[k, axis]
        order = np.argsort(keys, kind="mergesort")  # stable: the same tree every run
        part = perm[start:end].copy()
        for q in range(end - start):
            perm[start + q] = part[order[q]]
        mid = (start + end) // 2
        left[node], right[node] = made, made + 1
        made += 2
        stack[sp, 0], stack[sp, 1], stack[sp, 2] = made - 1, mid, end
        stack[sp + 1, 0], stack[sp + 1, 1], stack[sp + 1, 2] = made - 2, start, mid
        sp += 2
    if n == 0:
        made = 0
    # subtree sizes (children are made after their parent), then depth-first numbering
    size = np.ones(made, np.int64)
    for k in range(made - 1, -1, -1):
        if left[k] >= 0:
            size[k] = 1 + size[left[k]] + size[right[k]]
    node_i = np.zeros((made, N_COLS), np.int64)
    node_f = np.zeros((made, BF_COLS))
    sp = 0
    if made:
        stack[0, 0] = 0
        sp = 1
    index = 0
    while sp > 0:
        sp -= 1
        k = stack[sp, 0]
        node_i[index, N_FIRST] = first[k]
        node_i[index, N_COUNT] = count[k]
        node_i[index, N_SKIP] = index + size[k]
        for a in range(BF_COLS):
            node_f[index, a] = box[k, a]
        index += 1
        if left[k] >= 0:
            stack[sp, 0] = right[k]
            stack[sp + 1, 0] = left[k]
            sp += 2
    return perm, node_i, node_f


# Without reference counting: unpacking the Geometry tuple into locals costs
# ten atomic counts per call otherwise (4% of a sphere image); nothing here allocates.
@njit_nonrt
def nearest(geometry, origin, direction, tmin):
    """Nearest hit of the ray origin + t direction with t > ``tmin``.

    Parameters
    ----------
    geometry : Geometry
    origin, direction : tuple of 3 floats
    tmin : float

    Returns
    -------
    tuple
        (t, surface, mat, mesh, index, u, v, nx, ny, nz) with the world unit
        normal; t = inf and surface = -1 when nothing is hit.
    """
    prim_i = geometry.prim_i
    prim_f = geometry.prim_f
    tri = geometry.tri
    blk_i = geometry.blk_i
    ox, oy, oz = origin
    dx, dy, dz = direction
    best = _INF
    surf = -1
    mat = -1
    mesh = 0
    index = -1
    bu = 0.0
    bv = 0.0
    bnx = 0.0
    bny = 0.0
    bnz = 0.0
    for p in range(prim_i.shape[0]):
        f = prim_f[p]
        # object-space ray: o' = Ainv o + binv, d' = Ainv d (ray parameter kept)
        lox = f[0] * ox + f[1] * oy + f[2] * oz + f[3]
        loy = f[4] * ox + f[5] * oy + f[6] * oz + f[7]
        loz = f[8] * ox + f[9] * oy + f[10] * oz + f[11]
        ldx = f[0] * dx + f[1] * dy + f[2] * dz
        ldy = f[4] * dx + f[5] * dy + f[6] * dz
        ldz = f[8] * dx + f[9] * dy + f[10] * dz
        t, u, v, nx, ny, nz = _hit_prim(f, prim_i[p, PI_KIND], lox, loy, loz, ldx, ldy, ldz, tmin, best + tmin)
        if _nearer(t, prim_i[p, PI_SURFACE], best, surf, tmin):
            best = t
            surf = prim_i[p, PI_SURFACE]
            mat = prim_i[p, PI_MAT]
            mesh = 0
            index = p
            bu = u
            bv = v
            m = PF_NRM
            wx = f[m] * nx + f[m + 1] * ny + f[m + 2] * nz
            wy = f[m + 3] * nx + f[m + 4] * ny + f[m + 5] * nz
            wz = f[m + 6] * nx + f[m + 7] * ny + f[m + 8] * nz
            ln = math.sqrt(wx * wx + wy * wy + wz * wz)
            bnx = wx / ln
            bny = wy / ln
            bnz = wz / ln
    node_i = geometry.node_i
    node_f = geometry.node_f
    i = 0
    while i < node_i.shape[0]:  # the BVH, depth first without a stack
        if not _box_range(node_f, i, ox, oy, oz, dx, dy, dz, tmin, best + tmin):
            i = node_i[i, N_SKIP]
            continue
        if node_i[i, N_COUNT] == 0:
            i += 1  # an inner node: its first child
            continue
        # a leaf: its blocks (one, unless their centres coincide)
        first = node_i[i, N_FIRST]
        last = first + node_i[i, N_COUNT]
        i = node_i[i, N_SKIP]
        for b in range(first, last):
            start = blk_i[b, BI_START]
            for k in range(start, start + blk_i[b, BI_COUNT]):
                t, b1, b2 = _hit_triangle(tri, k, ox, oy, oz, dx, dy, dz, tmin, best + tmin)
                if _nearer(t, blk_i[b, BI_SURFACE], best, surf, tmin):
                    best = t
                    surf = blk_i[b, BI_SURFACE]
                    mat = blk_i[b, BI_MAT]
                    mesh = 1
                    index = k
                    b0 = 1.0 - b1 - b2
                    bu = b0 * tri[k, 18] + b1 * tri[k, 20] + b2 * tri[k, 22]
                    bv = b0 * tri[k, 19] + b1 * tri[k, 21] + b2 * tri[k, 23]
                    wx = b0 * tri[k, 9] + b1 * tri[k, 12] + b2 * tri[k, 15]
                    wy = b0 * tri[k, 10] + b1 * tri[k, 13] + b2 * tri[k, 16]
                    wz = b0 * tri[k, 11] + b1 * tri[k, 14] + b2 * tri[k, 17]
                    ln = math.sqrt(wx * wx + wy * wy + wz * wz)
                    if ln == 0.0:  # degenerate vertex normals: the facet's normal
                        e1x, e1y, e1z = tri[k, 3] - tri[k, 0], tri[k, 4] - tri[k, 1], tri[k, 5] - tri[k, 2]
                        e2x, e2y, e2z = tri[k, 6] - tri[k, 0], tri[k, 7] - tri[k, 1], tri[k, 8] - tri[k, 2]
                        wx = e1y * e2z - e1z * e2y
                        wy = e1z * e2x - e1x * e2z
                        wz = e1x * e2y - e1y * e2x
                        ln = math.sqrt(wx * wx + wy * wy + wz * wz)
                    bnx = wx / ln
                    bny = wy / ln
                    bnz = wz / ln
    return best, surf, mat, mesh, index, bu, bv, bnx, bny, bnz


# --------------------------------------------------------------------------
# shadow rays (docs/scene-format.md "Shadows")


# Without reference counting, as nearest: called per hit and light.
@njit_nonrt
def transmission(occ, origin, direction, tmax):
    """The product of 1 - opacity over every crossing of a surface by the
    segment origin + t direction, 0 < t < ``tmax`` (``inf``: the half-line).

    Every crossing counts: both of a sphere or a cylinder's side (a quadric
    is crossed at most twice), one of a plane primitive, one per mesh
    triangle (a closed mesh crossed through counts twice).  Clear surfaces
    (opacity 0) are not intersected; an opaque crossing returns 0 at once.
    A segment through a mesh edge or vertex (within the triangle test's
    1e-12 of barycentric slack) counts each triangle there: a case of
    measure zero, which a watertight test would remove.

    Parameters
    ----------
    occ : Occluders
    origin, direction : tuple of 3 floats
        ``direction`` need not be a unit vector (t is in its units).
    tmax : float

    Returns
    -------
    float
        In [0, 1].
    """
    prim_i = occ.prim_i
    prim_f = occ.prim_f
    tri = occ.tri
    blk_i = occ.blk_i
    opacity = occ.opacity
    ox, oy, oz = origin
    dx, dy, dz = direction
    vis = 1.0
    for p in range(prim_i.shape[0]):
        op = opacity[prim_i[p, PI_MAT]]
        if op <= 0.0:
            continue
        f = prim_f[p]
        lox = f[0] * ox + f[1] * oy + f[2] * oz + f[3]
        loy = f[4] * ox + f[5] * oy + f[6] * oz + f[7]
        loz = f[8] * ox + f[9] * oy + f[10] * oz + f[11]
        ldx = f[0] * dx + f[1] * dy + f[2] * dz
        ldy = f[4] * dx + f[5] * dy + f[6] * dz
        ldz = f[8] * dx + f[9] * dy + f[10] * dz
        kind = prim_i[p, PI_KIND]
        tmin = 0.0
        for _ in range(2):  # the next crossing after tmin, at most two
            t = _hit_prim(f, kind, lox, loy, loz, ldx, ldy, ldz, tmin, tmax)[0]
            if not t < tmax:  # none (inf; NaN too)
                break
            if op >= 1.0:
                return 0.0
            vis *= 1.0 - op
            tmin = t
    node_i = occ.node_i
    node_f = occ.node_f
    i = 0
    while i < node_i.shape[0]:  # the BVH, as in nearest
        if not _box_range(node_f, i, ox, oy, oz, dx, dy, dz, 0.0, tmax):
            i = node_i[i, N_SKIP]
            continue
        if node_i[i, N_COUNT] == 0:
            i += 1
            continue
        first = node_i[i, N_FIRST]
        last = first + node_i[i, N_COUNT]
        i = node_i[i, N_SKIP]
        for b in range(first, last):
            op = opacity[blk_i[b, BI_MAT]]
            if op <= 0.0:
                continue
            start = blk_i[b, BI_START]
            for k in range(start, start + blk_i[b, BI_COUNT]):
                t = _hit_triangle(tri, k, ox, oy, oz, dx, dy, dz, 0.0, tmax)[0]
                if t < tmax:
                    if op >= 1.0:
                        return 0.0
                    vis *= 1.0 - op
    return vis


@njit_nonrt
def visibility(occ, k, p, n):
    """Light ``k``'s visibility from point ``p`` (docs/scene-format.md "Shadows"):
    :func:`transmission` along the segment from P towards the light
    (directional: the half-line along the table's unit vector towards it;
    point: up to its position, exclusive).

    P's own point is not a crossing: the segment starts ``occ.offset`` off P
    along the unit normal ``n`` (either orientation), on the side of the
    surface the light is on (n.L >= 0 or < 0), and counts crossings at
    t > 0 from there.  So it leaves P's tangent plane on the light's side
    however grazing L is: a plane never meets itself (a crossing at
    t = -offset / (n.L) < 0), a sphere lit from outside is not met again,
    one lit from behind (its inside) is met where the segment leaves it.
    The offset is the scene's self-hit epsilon (``EPS_REL`` times its
    size), seven orders above the rounding of P, and far below anything
    visible: a crossing nearer to P than that is missed.  Mesh kinds near
    their terminator (the interpolated normal faces the light, the facet
    does not) shadow themselves: the segment enters the mesh, as it would
    the mesh's own surface, but not the smooth one.

    Parameters
    ----------
    occ : Occluders
    k : int
        Row of ``occ.lights``.
    p, n : tuple of 3 floats

    Returns
    -------
    float
        In [0, 1].
    """
    lights = occ.lights
    px, py, pz = p
    nx, ny, nz = n
    directional = lights[k, L_KIND] == 0.0
    if directional:
        lx, ly, lz = lights[k, L_X], lights[k, L_Y], lights[k, L_Z]
    else:
        lx, ly, lz = lights[k, L_X] - px, lights[k, L_Y] - py, lights[k, L_Z] - pz
    side = occ.offset if nx * lx + ny * ly + nz * lz >= 0.0 else -occ.offset
    ox = px + side * nx
    oy = py + side * ny
    oz = pz + side * nz
    if directional:
        return transmission(occ, (ox, oy, oz), (lx, ly, lz), _INF)
    # towards the light from the offset origin: t = 1 at the light
    return transmission(occ, (ox, oy, oz), (lights[k, L_X] - ox, lights[k, L_Y] - oy, lights[k, L_Z] - oz), 1.0)


@overload(light_visibility, inline="always", jit_options=OVERLOAD_OPTIONS)
def _exact_shadows(occ, reads, k, p, n):
    if getattr(occ, "instance_class", None) is Occluders:
        return lambda occ, reads, k, p, n: visibility(occ, k, p, n)
    return None


# --------------------------------------------------------------------------
# colour: the only calls into engine.trace.shade and engine.trace.environment


@njit_inline
def _shade_hit(shading, occ, mat, u, v, point, normal, view_dir):
    """C (texture, checker or material colour at (u, v)) and I_near of one hit.

    ``occ`` is what casts shadows (:class:`engine.trace.shade.NoShadows` or
    :class:`Occluders`); ``point``, ``normal`` and ``view_dir`` (unit, from
    the point back along the arriving ray) are tuples of 3 floats; returns
    (C, I_near), two such tuples.
    """
    cr, cg, cb = surface_color(shading, mat, u, v)
    ir, ig, ib = shade(shading.materials, shading.lights, shading.ambient, mat, (cr, cg, cb),
                       point, normal, view_dir, occ, _NO_READS)
    return (cr, cg, cb), (ir, ig, ib)


@njit_inline
def _background(shading, dx, dy, dz):
    """The environment's colour along the unit direction (dx, dy, dz)."""
    return environment_color(shading.env_params, shading.env_image, dx, dy, dz)


# --------------------------------------------------------------------------
# the chain


@njit_inline
def _record(row, t, point, normal, uv, hit, color, shaded, opacity, direction):
    """Write one chain point into its record row (the ``R_*`` columns).

    ``uv`` is (u, v) and ``hit`` (surface, mesh, index); ``point``,
    ``normal``, ``color``, ``shaded`` and the arriving ``direction`` are
    tuples of 3 floats.  The leaving direction and the TIR flag start at 0.
    """
    row[R_T] = t
    row[R_PX] = point[0]
    row[R_PY] = point[1]
    row[R_PZ] = point[2]
    row[R_NX] = normal[0]
    row[R_NY] = normal[1]
    row[R_NZ] = normal[2]
    row[R_U] = uv[0]
    row[R_V] = uv[1]
    row[R_SURFACE] = hit[0]
    row[R_MESH] = hit[1]
    row[R_INDEX] = hit[2]
    row[R_CR] = color[0]
    row[R_CG] = color[1]
    row[R_CB] = color[2]
    row[R_IR] = shaded[0]
    row[R_IG] = shaded[1]
    row[R_IB] = shaded[2]
    row[R_OPACITY] = opacity
    row[R_DX] = direction[0]
    row[R_DY] = direction[1]
    row[R_DZ] = direction[2]
    row[R_TX] = 0.0
    row[R_TY] = 0.0
    row[R_TZ] = 0.0
    row[R_TIR] = 0.0


@njit_inline
def _refract(view_dir, normal, dn, eta):
    """Snell's law at one point (docs/how-it-works.md "The refraction trace", step 1).

    N is turned to face V (``dn`` = D.N with D = -V), cos1 = N.V,
    k = 1 - eta^2 (1 - cos1^2); k >= 0: T = -eta V + (eta cos1 - sqrt(k)) N;
    k < 0, total internal reflection: T = 2 cos1 N - V.

    Returns
    -------
    tuple
        (tx, ty, tz, tir): the unit leaving direction, and whether it is a
        total internal reflection.
    """
    vx, vy, vz = view_dir
    fx, fy, fz = normal
    if dn > 0.0:  # turn N to face V
        fx, fy, fz = -fx, -fy, -fz
    cos1 = fx * vx + fy * vy + fz * vz
    kk = 1.0 - eta * eta * (1.0 - cos1 * cos1)
    tir = not kk >= 0.0  # NaN included, as a reflection
    if not tir:
        c2 = eta * cos1 - math.sqrt(kk)
        tx = -eta * vx + c2 * fx
        ty = -eta * vy + c2 * fy
        tz = -eta * vz + c2 * fz
    else:
        tx = 2.0 * cos1 * fx - vx
        ty = 2.0 * cos1 * fy - vy
        tz = 2.0 * cos1 * fz - vz
    ln = math.sqrt(tx * tx + ty * ty + tz * tz)
    return tx / ln, ty / ln, tz / ln, tir


@njit
def trace_chain(origin, direction, params, shading, geometry, occ, rec, stack):
    """Follow one ray and the rays it branches into (at most
    ``shading.max_depth`` events on any path).

    At each hit: C and I_near, composited front to back (the paper's
    I = t I_near + (1 - t) I_far, unrolled); then the rays that leave it: the
    refracted ray of a transparent point (:func:`_refract`; eta =
    ambient_ior / ior entering, that is D.N < 0, else ior / ambient_ior),
    weighted 1 - t (times 1 - F with ``fresnel``), and the mirror-reflected
    ray, weighted t m + (1 - t) F (docs/scene-format.md "Reflection, Fresnel and
    absorption"); a ray going inside its surface is weighted exp(-a d) over
    the distance d to what it finds.  A ray that finds nothing, and the rays
    leaving a point found after max_depth events, take the environment's
    colour; a ray weighing less than ``BRANCH_CUTOFF`` adds nothing.
    Refracted rays are followed first; reflected ones wait on ``stack``.

    Parameters
    ----------
    origin, direction : tuple of 3 floats
        The ray; ``direction`` is a unit vector.
    params : TraceParams
    shading : engine.trace.shade.Shading
    geometry : Geometry
    occ : NoShadows or Occluders
        What casts shadows on the points (:func:`_shade_hit`).
    rec : ndarray of shape (R, REC_COLS), float64
        Filled with the points found, in the order traced (output; as many
        as fit).
    stack : ndarray of shape (stack_rows(max_depth), STACK_COLS), float64
        Scratch.

    Returns
    -------
    tuple
        (n, r, g, b): the number of points found and the colour.
    """
    ox, oy, oz = origin
    dx, dy, dz = direction
    acc = (0.0, 0.0, 0.0)
    w = (1.0, 1.0, 1.0)
    ab = (0.0, 0.0, 0.0)
    none = (0.0, 0.0, 0.0)
    events = 0
    n = 0
    top = 0
    cur = -1
    while True:
        if events <= shading.max_depth:
            t, surf, mat, mesh, index, u, v, nx, ny, nz = nearest(geometry, (ox, oy, oz), (dx, dy, dz), params.eps)
        else:  # sent on from a point after max_depth events: untraced
            t, surf, mat, mesh, index, u, v, nx, ny, nz = np.inf, -1, -1, -1, -1, 0.0, 0.0, 0.0, 0.0, 0.0
        w = absorbed(w, ab, t if surf >= 0 else np.inf)
        if surf >= 0 and max(w[0], w[1], w[2]) >= BRANCH_CUTOFF:
            px = ox + t * dx
            py = oy + t * dy
            pz = oz + t * dz
            vx, vy, vz = -dx, -dy, -dz
            color, shaded = _shade_hit(shading, occ, mat, u, v, (px, py, pz), (nx, ny, nz), (vx, vy, vz))
            opacity = shading.materials[mat, M_OPACITY]
            mirror = shading.materials[mat, M_MIRROR]
            dn = dx * nx + dy * ny + dz * nz
            entering = dn < 0.0
            if n < rec.shape[0]:
                row = rec[n]
                _record(row, t, (px, py, pz), (nx, ny, nz), (u, v), (surf, mesh, index), color, shaded, opacity,
                        (dx, dy, dz))
                row[R_ENTERING] = 1.0 if entering else 0.0
            n += 1
            keep = 1.0 - mirror
            acc = (acc[0] + w[0] * opacity * (keep * shaded[0]), acc[1] + w[1] * opacity * (keep * shaded[1]),
                   acc[2] + w[2] * opacity * (keep * shaded[2]))
            fres = 0.0
            tw = (0.0, 0.0, 0.0)
            tx, ty, tz, tir = dx, dy, dz, False
            if opacity < 1.0:
                ior = shading.materials[mat, M_IOR]
                eta = shading.ambient_ior / ior if entering else ior / shading.ambient_ior
                tx, ty, tz, tir = _refract((vx, vy, vz), (nx, ny, nz), dn, eta)
                if n <= rec.shape[0]:
                    rec[n - 1, R_TIR] = 1.0 if tir else 0.0
                    rec[n - 1, R_TX] = tx
                    rec[n - 1, R_TY] = ty
                    rec[n - 1, R_TZ] = tz
                if shading.materials[mat, M_FRESNEL] > 0.0:
                    fres = fresnel_reflectance(abs(dn), eta)
                tw = (w[0] * (1.0 - opacity) * (1.0 - fres), w[1] * (1.0 - opacity) * (1.0 - fres),
                      w[2] * (1.0 - opacity) * (1.0 - fres))
            share = opacity * mirror + (1.0 - opacity) * fres
            absorb = (shading.materials[mat, M_ABS_R], shading.materials[mat, M_ABS_G],
                      shading.materials[mat, M_ABS_B])
            if share > 0.0 and max(w[0], w[1], w[2]) * share >= BRANCH_CUTOFF:
                rx, ry, rz = dx - 2.0 * dn * nx, dy - 2.0 * dn * ny, dz - 2.0 * dn * nz
                rl = math.sqrt(rx * rx + ry * ry + rz * rz)
                inside = dn > 0.0
                top = push_ray(stack, top, (px, py, pz), (rx / rl, ry / rl, rz / rl),
                               (w[0] * share, w[1] * share, w[2] * share), events + 1, cur, 0.0,
                               absorb if inside else none)
            if max(tw[0], tw[1], tw[2]) >= BRANCH_CUTOFF:
                inside = entering != tir
                ox, oy, oz = px, py, pz
                dx, dy, dz = tx, ty, tz
                w = tw
                ab = absorb if inside else none
                events += 1
                continue
        elif surf < 0 and max(w[0], w[1], w[2]) >= BRANCH_CUTOFF:
            env = _background(shading, dx, dy, dz)
            acc = (acc[0] + w[0] * env[0], acc[1] + w[1] * env[1], acc[2] + w[2] * env[2])
        if top == 0:
            return n, acc[0], acc[1], acc[2]
        top -= 1
        row = stack[top]
        ox, oy, oz = row[S_PX], row[S_PY], row[S_PZ]
        dx, dy, dz = row[S_DX], row[S_DY], row[S_DZ]
        w = (row[S_WR], row[S_WG], row[S_WB])
        ab = (row[S_AR], row[S_AG], row[S_AB])
        events = int(row[S_EVENTS])


@njit_inline
def _inside_store(view, rec, n):
    """Does each of the chain's ``n`` recorded points lie in front of the eye
    (view z > 0) and project inside the store's view, guard band included?"""
    eye = view.eye
    basis = view.basis
    # the store's half-width and half-height, as engine.camera.View.store_a and store_b are
    store_a = view.a + view.guard_x * view.s
    store_b = view.b + view.guard_y * view.s
    for k in range(n):
        qx = rec[k, R_PX] - eye[0]
        qy = rec[k, R_PY] - eye[1]
        qz = rec[k, R_PZ] - eye[2]
        vz = basis[2, 0] * qx + basis[2, 1] * qy + basis[2, 2] * qz
        if not vz > 0.0:
            return False
        vx = basis[0, 0] * qx + basis[0, 1] * qy + basis[0, 2] * qz
        vy = basis[1, 0] * qx + basis[1, 1] * qy + basis[1, 2] * qz
        X = (vx / vz + store_a) / view.s
        Y = (store_b - vy / vz) / view.s
        if not (X >= 0.0 and X < view.store_width and Y >= 0.0 and Y < view.store_height):
            return False
    return True


@pjit
def render_kernel(view, dirs, params, shading, geometry, occ, image, on_path, depth, hit_surface, first):
    """Trace every pixel's chain from the eye.

    Parameters
    ----------
    view : engine.camera.ViewArrays
        The camera: the eye, and the store's view :func:`_inside_store` checks.
    dirs : ndarray of shape (h, w, 3), float64
        Unit world directions of the pixel-centre rays
        (:meth:`engine.camera.View.world_directions`).
    params : TraceParams
    shading : engine.trace.shade.Shading
    geometry : Geometry
    occ : NoShadows or Occluders
        What casts shadows (:func:`trace_chain`).
    image : ndarray of shape (h, w, 3), float64
        Composited colours (output).
    on_path : ndarray of shape (h, w), bool
        Every chain point inside the store's view (output, :func:`_inside_store`).
    depth : ndarray of shape (h, w), int32
        Chain points (output).
    hit_surface : ndarray of shape (h, w), int32
        The first surface hit, -1 for none (output).
    first : ndarray of shape (h, w, 4), float64
        The first hit's view-space z and its surface's own unit normal
        (output; z +inf and normal 0 where there is none).
    """
    eye = view.eye
    h = dirs.shape[0]
    w = dirs.shape[1]
    for j in prange(h):  # one row per iteration: disjoint outputs
        rec = np.zeros((RECORD_POINTS * (shading.max_depth + 1), REC_COLS))
        stack = np.zeros((stack_rows(shading.max_depth), STACK_COLS))
        for i in range(w):
            n, r, g, b = trace_chain((eye[0], eye[1], eye[2]), (dirs[j, i, 0], dirs[j, i, 1], dirs[j, i, 2]),
                                     params, shading, geometry, occ, rec, stack)
            image[j, i, 0] = r
            image[j, i, 1] = g
            image[j, i, 2] = b
            depth[j, i] = n
            hit_surface[j, i] = int(rec[0, R_SURFACE]) if n > 0 else -1
            if n > 0:
                first[j, i, 0] = (view.basis[2, 0] * (rec[0, R_PX] - eye[0]) + view.basis[2, 1] * (rec[0, R_PY] - eye[1])
                                  + view.basis[2, 2] * (rec[0, R_PZ] - eye[2]))
                first[j, i, 1] = rec[0, R_NX]
                first[j, i, 2] = rec[0, R_NY]
                first[j, i, 3] = rec[0, R_NZ]
            else:
                first[j, i, 0] = np.inf
                first[j, i, 1] = 0.0
                first[j, i, 2] = 0.0
                first[j, i, 3] = 0.0
            # a tree larger than its record is not known to stay in the store's view
            on_path[j, i] = n <= rec.shape[0] and _inside_store(view, rec, n)
