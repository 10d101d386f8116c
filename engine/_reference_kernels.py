"""Kernels of the exact analytic tracer (:mod:`engine.reference`): arrays in, arrays out.

:mod:`engine.reference` flattens a scene into the tables below and calls
:func:`render_kernel` (every pixel) or :func:`trace_chain` (one ray).  The
kernels hold no state and check nothing; their tables come in small
NamedTuples (pynndescent's ``FlatTree`` is the model):

- :class:`Geometry`: the analytic primitives and the blocks of mesh triangles;
- :class:`Shading`: materials, lights, ambient and the environment;
- :class:`TraceParams`: ``max_depth``, the self-hit ``eps`` and the ambient ior;
- :class:`ViewParams`: the eye rays and the store's view, for :func:`render_kernel`;
- the occluders handed to :func:`engine.shade.shade`: :class:`engine.shade.NoShadows`
  or :class:`Occluders`, the exact shadow rays of SCENE_FORMAT.md "Shadows"
  (:func:`visibility`, registered as :func:`engine.shade.light_visibility`
  for that type, and :func:`transmission`).

Every call into :mod:`engine.shade` and :mod:`engine.environment` is in two
inline helpers, :func:`_shade_hit` and :func:`_background`.  One ``prange``
iteration of :func:`render_kernel` per image row writes only that row, so
images are bit-identical for any thread count.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba.extending import overload

from engine._jit import njit, njit_inline, njit_nonrt, pjit, prange
from engine.environment import environment_color
from engine.shade import L_KIND, L_X, L_Y, L_Z, M_IOR, M_OPACITY, light_visibility, shade, surface_color

# primitive kinds (analytic, object space)
K_SPHERE, K_RECT, K_DISK, K_CYLINDER = 0, 1, 2, 3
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
    """

    prim_i: np.ndarray
    prim_f: np.ndarray
    tri: np.ndarray
    blk_i: np.ndarray
    blk_f: np.ndarray


class Shading(NamedTuple):
    """What colours a hit, and a ray that leaves the scene.

    Attributes
    ----------
    materials : ndarray of shape (M, MAT_COLS), float64
        :func:`engine.shade.material_table`; row k is surface k's material.
    lights : ndarray of shape (L, LIGHT_COLS), float64
        :func:`engine.shade.light_table`.
    ambient : float
        The scene's ambient term.
    env_params : ndarray of shape (ENV_COLS,), float64
    env_image : ndarray of shape (H, W, 3), float32
        :func:`engine.environment.environment_arrays`.
    tex_atlas : ndarray of shape (T, 3), float32
    tex_table : ndarray of shape (K, TEX_COLS), int64
        :func:`engine.texture.texture_arrays`.
    """

    materials: np.ndarray
    lights: np.ndarray
    ambient: float
    env_params: np.ndarray
    env_image: np.ndarray
    tex_atlas: np.ndarray
    tex_table: np.ndarray


class TraceParams(NamedTuple):
    """The scalars of a chain.

    Attributes
    ----------
    max_depth : int
        Refractions followed; a chain holds at most ``max_depth + 1`` points.
    eps : float
        Hits nearer than this along the ray are ignored (self hits).
    ambient_ior : float
        Index of refraction outside every surface.
    """

    max_depth: int
    eps: float
    ambient_ior: float


class ViewParams(NamedTuple):
    """The eye rays and the store's view, for :func:`render_kernel`.

    Attributes
    ----------
    eye : ndarray of shape (3,), float64
    dirs : ndarray of shape (h, w, 3), float64
        Unit world directions of the pixel-centre rays
        (:meth:`engine.camera.View.world_directions`).
    basis : ndarray of shape (3, 3), float64
        Rows r, up', f (:attr:`engine.camera.View.basis`).
    store_a, store_b, s : float
        The store's half-width and half-height on the plane z = 1, and the
        pixel size.
    store_width, store_height : float
        The store's size in pixels, guard band included.
    """

    eye: np.ndarray
    dirs: np.ndarray
    basis: np.ndarray
    store_a: float
    store_b: float
    s: float
    store_width: float
    store_height: float


class Occluders(NamedTuple):
    """What casts shadows, for exact shadow rays (SCENE_FORMAT.md "Shadows").

    Handed to :func:`engine.shade.shade` as its ``occ``: the light
    visibility of this type is :func:`visibility`.  Flat (no nested
    :class:`Geometry`): a parfor cannot take a tuple of tuples of arrays.

    Attributes
    ----------
    prim_i, prim_f, tri, blk_i, blk_f : ndarray
        The visible surfaces: :class:`Geometry`'s tables, the same the eye
        rays intersect.
    opacity : ndarray of shape (M,), float64
        Per material row (``PI_MAT``, ``BI_MAT``): the opacity of a crossed surface.
    lights : ndarray of shape (L, LIGHT_COLS), float64
        :func:`engine.shade.light_table` (the shading's own).
    offset : float
        A shadow ray starts this far off P along the normal, on the light's
        side (the scene's self-hit epsilon, see :func:`visibility`).
    """

    prim_i: np.ndarray
    prim_f: np.ndarray
    tri: np.ndarray
    blk_i: np.ndarray
    blk_f: np.ndarray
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
def _hit_rect(f, ox, oy, oz, dx, dy, dz, tmin, tmax):
    """Two-sided parallelogram corner + u edge_u + v edge_v, (u, v) in [0, 1]^2."""
    q = PF_PAR
    px, py, pz = f[q], f[q + 1], f[q + 2]
    ux, uy, uz = f[q + 3], f[q + 4], f[q + 5]
    vx, vy, vz = f[q + 6], f[q + 7], f[q + 8]
    nx, ny, nz = f[q + 9], f[q + 10], f[q + 11]
    den = nx * dx + ny * dy + nz * dz
    if den == 0.0:
        return _INF, 0.0, 0.0, 0.0, 0.0, 0.0
    t = (nx * (px - ox) + ny * (py - oy) + nz * (pz - oz)) / den
    if t <= tmin or t >= tmax:
        return _INF, 0.0, 0.0, 0.0, 0.0, 0.0
    hx = ox + t * dx - px
    hy = oy + t * dy - py
    hz = oz + t * dz - pz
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
    den = nx * dx + ny * dy + nz * dz
    if den == 0.0:
        return _INF, 0.0, 0.0, 0.0, 0.0, 0.0
    t = (nx * (cx - ox) + ny * (cy - oy) + nz * (cz - oz)) / den
    if t <= tmin or t >= tmax:
        return _INF, 0.0, 0.0, 0.0, 0.0, 0.0
    hx = ox + t * dx - cx
    hy = oy + t * dy - cy
    hz = oz + t * dz - cz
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
    blk_f = geometry.blk_f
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
        t, u, v, nx, ny, nz = _hit_prim(f, prim_i[p, PI_KIND], lox, loy, loz, ldx, ldy, ldz, tmin, best)
        if t < best:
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
    for b in range(blk_i.shape[0]):
        if not _box_range(blk_f, b, ox, oy, oz, dx, dy, dz, tmin, best):
            continue
        start = blk_i[b, BI_START]
        for k in range(start, start + blk_i[b, BI_COUNT]):
            t, b1, b2 = _hit_triangle(tri, k, ox, oy, oz, dx, dy, dz, tmin, best)
            if t < best:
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
# shadow rays (SCENE_FORMAT.md "Shadows")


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
    blk_f = occ.blk_f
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
    for b in range(blk_i.shape[0]):
        op = opacity[blk_i[b, BI_MAT]]
        if op <= 0.0 or not _box_range(blk_f, b, ox, oy, oz, dx, dy, dz, 0.0, tmax):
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
    """Light ``k``'s visibility from point ``p`` (SCENE_FORMAT.md "Shadows"):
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


@overload(light_visibility, inline="always")
def _exact_shadows(occ, reads, k, p, n):
    if getattr(occ, "instance_class", None) is Occluders:
        return lambda occ, reads, k, p, n: visibility(occ, k, p, n)
    return None


# --------------------------------------------------------------------------
# colour: the only calls into engine.shade and engine.environment


@njit_inline
def _shade_hit(shading, occ, mat, u, v, point, normal, view_dir):
    """C (texture, checker or material colour at (u, v)) and I_near of one hit.

    ``occ`` is what casts shadows (:class:`engine.shade.NoShadows` or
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
    """Snell's law at one point (DESIGN.md "The refraction trace", step 1).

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


@njit_inline
def _composite(rec, n, far):
    """Colour of a chain of ``n`` recorded points, from the back (paper 2.5):
    I = t I_near + (1 - t) I_far, starting from the colour ``far`` (r, g, b)."""
    r, g, b = far
    for k in range(n - 1, -1, -1):
        op = rec[k, R_OPACITY]
        r = op * rec[k, R_IR] + (1.0 - op) * r
        g = op * rec[k, R_IG] + (1.0 - op) * g
        b = op * rec[k, R_IB] + (1.0 - op) * b
    return r, g, b


@njit
def trace_chain(origin, direction, params, shading, geometry, occ, rec):
    """Follow one ray through at most ``params.max_depth`` refractions.

    At each hit: C and I_near, then opacity 1 stops the chain, otherwise the
    ray refracts (:func:`_refract`; eta = ambient_ior / ior entering, that
    is D.N < 0, else ior / ambient_ior) and goes on from the hit.  A ray that
    finds nothing, and the ray leaving the chain's point max_depth + 1, take
    the environment's colour.

    Parameters
    ----------
    origin, direction : tuple of 3 floats
        The ray; ``direction`` is a unit vector.
    params : TraceParams
    shading : Shading
    geometry : Geometry
    occ : NoShadows or Occluders
        What casts shadows on the chain's points (:func:`_shade_hit`).
    rec : ndarray of shape (max_depth + 1, REC_COLS), float64
        Filled with the chain's points, nearest first (output).

    Returns
    -------
    tuple
        (n, r, g, b): the number of chain points and the composited colour.
    """
    ox, oy, oz = origin
    dx, dy, dz = direction
    far = (0.0, 0.0, 0.0)
    n = 0
    for k in range(params.max_depth + 1):
        t, surf, mat, mesh, index, u, v, nx, ny, nz = nearest(geometry, (ox, oy, oz), (dx, dy, dz), params.eps)
        if surf < 0:
            far = _background(shading, dx, dy, dz)
            break
        px = ox + t * dx
        py = oy + t * dy
        pz = oz + t * dz
        vx, vy, vz = -dx, -dy, -dz
        color, shaded = _shade_hit(shading, occ, mat, u, v, (px, py, pz), (nx, ny, nz), (vx, vy, vz))
        opacity = shading.materials[mat, M_OPACITY]
        row = rec[k]
        _record(row, t, (px, py, pz), (nx, ny, nz), (u, v), (surf, mesh, index), color, shaded, opacity,
                (dx, dy, dz))
        n = k + 1
        dn = dx * nx + dy * ny + dz * nz
        entering = dn < 0.0
        row[R_ENTERING] = 1.0 if entering else 0.0
        if opacity >= 1.0:
            break
        ior = shading.materials[mat, M_IOR]
        eta = params.ambient_ior / ior if entering else ior / params.ambient_ior
        tx, ty, tz, tir = _refract((vx, vy, vz), (nx, ny, nz), dn, eta)
        if tir:
            row[R_TIR] = 1.0
        row[R_TX] = tx
        row[R_TY] = ty
        row[R_TZ] = tz
        ox, oy, oz = px, py, pz
        dx, dy, dz = tx, ty, tz
        if k == params.max_depth:
            far = _background(shading, dx, dy, dz)
    r, g, b = _composite(rec, n, far)
    return n, r, g, b


@njit_inline
def _inside_store(view, rec, n):
    """Does each of the chain's ``n`` recorded points lie in front of the eye
    (view z > 0) and project inside the store's view, guard band included?"""
    eye = view.eye
    basis = view.basis
    for k in range(n):
        qx = rec[k, R_PX] - eye[0]
        qy = rec[k, R_PY] - eye[1]
        qz = rec[k, R_PZ] - eye[2]
        vz = basis[2, 0] * qx + basis[2, 1] * qy + basis[2, 2] * qz
        if not vz > 0.0:
            return False
        vx = basis[0, 0] * qx + basis[0, 1] * qy + basis[0, 2] * qz
        vy = basis[1, 0] * qx + basis[1, 1] * qy + basis[1, 2] * qz
        X = (vx / vz + view.store_a) / view.s
        Y = (view.store_b - vy / vz) / view.s
        if not (X >= 0.0 and X < view.store_width and Y >= 0.0 and Y < view.store_height):
            return False
    return True


@pjit
def render_kernel(view, params, shading, geometry, occ, image, on_path, depth, hit_surface):
    """Trace every pixel's chain from the eye.

    Parameters
    ----------
    view : ViewParams
    params : TraceParams
    shading : Shading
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
    """
    eye = view.eye
    dirs = view.dirs
    h = dirs.shape[0]
    w = dirs.shape[1]
    for j in prange(h):  # one row per iteration: disjoint outputs
        rec = np.zeros((params.max_depth + 1, REC_COLS))
        for i in range(w):
            n, r, g, b = trace_chain((eye[0], eye[1], eye[2]), (dirs[j, i, 0], dirs[j, i, 1], dirs[j, i, 2]),
                                     params, shading, geometry, occ, rec)
            image[j, i, 0] = r
            image[j, i, 1] = g
            image[j, i, 2] = b
            depth[j, i] = n
            hit_surface[j, i] = int(rec[0, R_SURFACE]) if n > 0 else -1
            on_path[j, i] = _inside_store(view, rec, n)
