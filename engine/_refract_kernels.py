"""numba kernels of the paper's transparency-refraction trace (section 2).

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
    its pixel that the segment heads towards (2.4).
``HIT_SURFEL``
    L1 crosses the point's tangent plane inside the point's pixel footprint
    (the pixel's view cone); the crossing itself becomes the next point.

All 3-vector arithmetic is scalar: small array temporaries in these loops
cost an order of magnitude.
"""

import math

import numpy as np

from engine._jit import njit, njit_inline, njit_nonrt, pjit, prange
from engine._raster_kernels import SPREAD_EDGE_ON, SPREAD_FREE
from engine.environment import environment_color
from engine.shade import M_IOR, M_OPACITY, shade, surface_color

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
# chain record columns (trace_pixel)
C_X, C_Y, C_Z, C_SID, C_OPACITY, C_NX, C_NY, C_NZ, C_THRESHOLD, C_HANDLE, C_PI, C_PJ = range(12)
CHAIN_COLS = 12


@njit_inline
def _to_view(basis, eye, px, py, pz):
    dx = px - eye[0]
    dy = py - eye[1]
    dz = pz - eye[2]
    return (basis[0, 0] * dx + basis[0, 1] * dy + basis[0, 2] * dz,
            basis[1, 0] * dx + basis[1, 1] * dy + basis[1, 2] * dz,
            basis[2, 0] * dx + basis[2, 1] * dy + basis[2, 2] * dz)


@njit_inline
def _dir_to_view(basis, dx, dy, dz):
    return (basis[0, 0] * dx + basis[0, 1] * dy + basis[0, 2] * dz,
            basis[1, 0] * dx + basis[1, 1] * dy + basis[1, 2] * dz,
            basis[2, 0] * dx + basis[2, 1] * dy + basis[2, 2] * dz)


@njit_inline
def pixel_ray(basis, A, B, GX, GY, s, i, j):
    """Unit world direction of store pixel (i, j)'s centre ray.

    A, B are the *image's* half-width and half-height and (GX, GY) the guard
    band in pixels: store pixel i is image pixel i - GX, and its centre is
    computed from that integer, so a guard band leaves the image's own rays
    bit-identical.
    """
    x = -A + (i - GX + 0.5) * s
    y = B - (j - GY + 0.5) * s
    dx = basis[0, 0] * x + basis[1, 0] * y + basis[2, 0]
    dy = basis[0, 1] * x + basis[1, 1] * y + basis[2, 1]
    dz = basis[0, 2] * x + basis[1, 2] * y + basis[2, 2]
    n = math.sqrt(dx * dx + dy * dy + dz * dz)
    return dx / n, dy / n, dz / n


@njit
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
def _ray_line_dist(basis, A, B, GX, GY, s, qi, qj, ex, ey, ez):
    """Distance from point (ex, ey, ez) (relative to the eye, world) to pixel
    (qi, qj)'s view ray."""
    dx, dy, dz = pixel_ray(basis, A, B, GX, GY, s, qi, qj)
    cx = ey * dz - ez * dy
    cy = ez * dx - ex * dz
    cz = ex * dy - ey * dx
    return math.sqrt(cx * cx + cy * cy + cz * cz)


@njit
def threshold(basis, eye, A, B, GX, GY, s, W, H, qi, qj, px, py, pz, gx, gy):
    """The paper's dynamic threshold (2.4) of a point in pixel (qi, qj).

    Half the smallest distance from the point to the view rays of those
    neighbours of (qi, qj) that the checking segment (direction gx, gy on
    the screen) heads towards; all eight if the direction is zero.
    """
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
            d = _ray_line_dist(basis, A, B, GX, GY, s, qi + di, qj + dj, ex, ey, ez)
            if d < best:
                best = d
    return 0.5 * best


@njit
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


@njit_inline
def _sub_area(mesh_v, i, j, cx, cy, cz, nx, ny, nz):
    """((Vj - Vi) x (C - Vi)) . n: twice the signed area of (Vi, Vj, C) times |n|."""
    ax = mesh_v[j, 0] - mesh_v[i, 0]
    ay = mesh_v[j, 1] - mesh_v[i, 1]
    az = mesh_v[j, 2] - mesh_v[i, 2]
    bx = cx - mesh_v[i, 0]
    by = cy - mesh_v[i, 1]
    bz = cz - mesh_v[i, 2]
    return (ay * bz - az * by) * nx + (az * bx - ax * bz) * ny + (ax * by - ay * bx) * nz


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


@njit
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


@njit_nonrt
def march(seq, seq_start, seq_len, zs, tiles, groups, tile_m, group_m, pos, nrm, uvs, sid, tri, mesh_v, mesh_t,
          mesh_n, tri_off, basis, eye, A, B, GX, GY, s, W, H,
          px, py, pz, tx, ty, tz, cur, side, hit_test, margin, work, reads_row):
    """First point along L1 = P + lam T (T unit), found on its checking segment.

    The segment is walked at three levels: over groups of GROUP x GROUP
    tiles, over the tiles of TILE x TILE pixels inside the groups it may
    meet, and over the pixels of the tiles it may meet; a group or tile is
    skipped when its per-layer depth intervals (``groups``, ``tiles``, see
    :func:`tile_intervals`, :func:`group_intervals`) cannot hold a point
    near the ray's depth there (Amanatides & Woo at every level: no pixel
    the segment crosses is missed).  The walk ends with the pixel of the
    first hit (surfel test) or one pixel of path later (paper's test), and
    the hit nearest along the ray wins.

    Returns (handle or -1, lam, hit x, y, z, threshold used, pixel i, j,
    normal x, y, z, u, v at the hit).  ``work[0]`` counts the groups and
    tiles visited, ``work[1]`` the pixels whose sequences were read.
    """
    vx, vy, vz = _to_view(basis, eye, px, py, pz)
    wx, wy, wz = _dir_to_view(basis, tx, ty, tz)
    sx = (vx / vz + A) / s + GX
    sy = (B - vy / vz) / s + GY
    if wz > 1e-12:
        # the parallel ray through the eye meets the screen: vanishing point
        ex = (wx / wz + A) / s + GX
        ey = (B - wy / wz) / s + GY
    else:
        # through the projection of a point Q of L1 in front of the eye, to the border
        lq = 1.0 if wz == 0.0 else 0.5 * (vz - NEAR) / (-wz)
        qx = vx + lq * wx
        qy = vy + lq * wy
        qz = vz + lq * wz
        bx = (qx / qz + A) / s + GX
        by = (B - qy / qz) / s + GY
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
    ex = sx + t1 * (ex - sx)
    ey = sy + t1 * (ey - sy)
    dx = ex - sx
    dy = ey - sy
    seg = math.sqrt(dx * dx + dy * dy)  # segment length in pixels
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
    slack = 1.0 if hit_test == HIT_PAPER else 0.5
    if gz > 0.0:
        inv0 = 1.0 / vz
        inv1 = wz / gz
    else:  # the path is P's pixel: the ray runs along its view ray
        inv0 = 1.0 / vz
        # away from the eye: depths from about pz to infinity (1 / z down to
        # 0 at the slack's end); towards it: leave the range open
        inv1 = inv0 / (slack * s) if wz >= 0.0 else 1e300
    eps = 0.05 * s * vz  # a twentieth of a pixel footprint at P
    pix_t = 1.0 / seg if seg > 0.0 else 1.0  # one pixel of path, in t
    bh, blam, bx, by, bz, bthr, bi, bj = -1, 1e300, 0.0, 0.0, 0.0, 0.0, -1, -1
    bnx, bny, bnz, bu, bv = 0.0, 0.0, 0.0, 0.0, 0.0
    t_stop = 2.0
    TW = tiles.shape[1]
    TH = tiles.shape[0]
    # coarse walk over groups of GROUP x GROUP tiles, then over the tiles of
    # the groups the ray may meet, then over the pixels of such tiles
    GW = groups.shape[1]
    GH = groups.shape[0]
    fx = sx / TILE
    fy = sy / TILE
    gxf = fx / GROUP
    gyf = fy / GROUP
    gi = min(max(int(math.floor(gxf)), 0), GW - 1)
    gj = min(max(int(math.floor(gyf)), 0), GH - 1)
    gstep_i, gmax_i, gdel_i = _dda_setup(gi, gxf, dx / (TILE * GROUP))
    gstep_j, gmax_j, gdel_j = _dda_setup(gj, gyf, dy / (TILE * GROUP))
    tg_in = 0.0
    guard = 0
    while True:
        tg_out = min(gmax_i, gmax_j, 1.0)
        work[0] += 1
        _mark(reads_row, gj * GW + gi)
        m = max(margin, group_m[gj, gi])
        if _near(groups, gj, gi, inv0 - (tg_in * seg - slack) * s * inv1,
                 inv0 - (tg_out * seg + slack) * s * inv1, 1.0 - m, 1.0 + m):
            # walk over this group's tiles, from where the segment enters it
            ti_lo = gi * GROUP
            tj_lo = gj * GROUP
            ti_hi = min(ti_lo + GROUP, TW) - 1
            tj_hi = min(tj_lo + GROUP, TH) - 1
            ti = min(max(int(math.floor(fx + tg_in * dx / TILE)), ti_lo), ti_hi)
            tj = min(max(int(math.floor(fy + tg_in * dy / TILE)), tj_lo), tj_hi)
            tstep_i, tmax_i, tdel_i = _dda_setup(ti, fx, dx / TILE)
            tstep_j, tmax_j, tdel_j = _dda_setup(tj, fy, dy / TILE)
            tc_in = tg_in
            while True:
                tc_out = min(tmax_i, tmax_j, tg_out)
                work[0] += 1
                m = max(margin, tile_m[tj, ti])
                c_lo = 1.0 - m
                c_hi = 1.0 + m
                if _near(tiles, tj, ti, inv0 - (tc_in * seg - slack) * s * inv1,
                         inv0 - (tc_out * seg + slack) * s * inv1, c_lo, c_hi):
                    # fine walk over this tile's pixels, from where the segment enters it
                    xs = sx + tc_in * dx
                    ys = sy + tc_in * dy
                    i_lo = ti * TILE
                    j_lo = tj * TILE
                    i_hi = min(i_lo + TILE, W) - 1
                    j_hi = min(j_lo + TILE, H) - 1
                    ci = min(max(int(math.floor(xs)), i_lo), i_hi)
                    cj = min(max(int(math.floor(ys)), j_lo), j_hi)
                    step_i, tmaxi, tdi = _dda_setup(ci, sx, dx)
                    step_j, tmaxj, tdj = _dda_setup(cj, sy, dy)
                    t_in = tc_in
                    while True:
                        t_out = min(tmaxi, tmaxj, tc_out)
                        ia = inv0 - (t_in * seg - slack) * s * inv1
                        ib = inv0 - (t_out * seg + slack) * s * inv1
                        inv_hi = max(ia, ib)
                        inv_lo = min(ia, ib)
                        had = bh
                        work[1] += 1
                        # -- the candidates of cell (ci, cj) near the ray's depth there --
                        p = cj * W + ci
                        s0 = seq_start[p]
                        n = seq_len[p]
                        k0 = 0
                        # sequences are sorted by z: skip what lies in front, stop behind
                        while k0 < n and zs[seq[s0 + k0]] * inv_hi < c_lo:
                            k0 += 1
                        for k in range(k0, n):
                            g = seq[s0 + k]
                            if inv_lo > 0.0 and zs[g] * inv_lo > c_hi:
                                break
                            if g == cur:
                                continue
                            if sid[g] == sid[cur] and side * (tx * nrm[g, 0] + ty * nrm[g, 1] + tz * nrm[g, 2]) < 0.0:
                                continue
                            qx = pos[g, 0]
                            qy = pos[g, 1]
                            qz = pos[g, 2]
                            rx = qx - px
                            ry = qy - py
                            rz = qz - pz
                            if hit_test == HIT_PAPER:
                                lam = rx * tx + ry * ty + rz * tz
                                if lam <= eps or lam >= blam:
                                    continue
                                d2 = rx * rx + ry * ry + rz * rz - lam * lam
                                # cheap reject: the threshold never exceeds a pixel footprint
                                foot = 1.5 * s * zs[g]
                                if d2 >= foot * foot:
                                    continue
                                thr = threshold(basis, eye, A, B, GX, GY, s, W, H, ci, cj, qx, qy, qz, dx, dy)
                                if d2 < thr * thr:
                                    bh, blam, bx, by, bz, bthr, bi, bj = g, lam, qx, qy, qz, thr, ci, cj
                                    bnx, bny, bnz = nrm[g, 0], nrm[g, 1], nrm[g, 2]
                                    bu, bv = uvs[g, 0], uvs[g, 1]
                            else:
                                # the plane of the point's own triangle (its quad's half)
                                T = tri_off[sid[g]] + tri[g]
                                nx = mesh_n[T, 0]
                                ny = mesh_n[T, 1]
                                nz = mesh_n[T, 2]
                                den = tx * nx + ty * ny + tz * nz
                                if den == 0.0:
                                    continue
                                lam = (rx * nx + ry * ny + rz * nz) / den
                                if lam <= eps or lam >= blam:
                                    continue
                                cx = px + lam * tx
                                cy = py + lam * ty
                                cz = pz + lam * tz
                                uvx, uvy, uvz = _to_view(basis, eye, cx, cy, cz)
                                if uvz <= NEAR:
                                    continue
                                X = (uvx / uvz + A) / s + GX
                                Y = (B - uvy / uvz) / s + GY
                                if X >= ci and X < ci + 1.0 and Y >= cj and Y < cj + 1.0:
                                    bh, blam, bx, by, bz, bthr, bi, bj = g, lam, cx, cy, cz, 0.5 * s * uvz, ci, cj
                                    # locate the crossing on the triangle: normal and (u, v) there
                                    bnx, bny, bnz, bu, bv = _interpolate(mesh_v, mesh_t[T, 0], mesh_t[T, 1],
                                                                         mesh_t[T, 2], cx, cy, cz, nx, ny, nz)
                        if had < 0 and bh >= 0:
                            # crossings found further on lie further along the
                            # ray (the projection is monotone): the surfel test
                            # may stop here; the paper's hits are stored points
                            # off the ray, looked for one pixel further
                            t_stop = t_out + (pix_t if hit_test == HIT_PAPER else 0.0)
                        if t_out >= tc_out or t_out >= t_stop:
                            break
                        ci, cj, t_in, tmaxi, tmaxj = _dda_step(ci, cj, tmaxi, tmaxj, step_i, step_j, tdi, tdj)
                        if ci < i_lo or ci > i_hi or cj < j_lo or cj > j_hi:
                            break
                if tc_out >= tg_out or tc_out >= t_stop:
                    break
                ti, tj, tc_in, tmax_i, tmax_j = _dda_step(ti, tj, tmax_i, tmax_j, tstep_i, tstep_j,
                                                          tdel_i, tdel_j)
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
    return bh, blam, bx, by, bz, bthr, bi, bj, bnx, bny, bnz, bu, bv


@njit_nonrt
def trace_chain(si, sj, seq, seq_start, seq_len, zs, tiles, groups, tile_m, group_m, pos, nrm, uv, sid, tri,
                mesh_v, mesh_t, mesh_n, tri_off, mat_of,
                materials, lights, ambient, ambient_ior, max_depth, env_params, env_image,
                eye, basis, A, B, GX, GY, s, W, H, hit_test, margin, chain, record, work, reads_row):
    """Colour of store pixel (si, sj); the chain's points go to ``chain`` if
    ``record``.  Returns (r, g, b, number of chain points)."""
    dx, dy, dz = pixel_ray(basis, A, B, GX, GY, s, si, sj)
    p = sj * W + si
    if seq_len[p] == 0:
        r, g, b = environment_color(env_params, env_image, dx, dy, dz)
        return r, g, b, 0
    cur = seq[seq_start[p]]
    px = float(pos[cur, 0])
    py = float(pos[cur, 1])
    pz = float(pos[cur, 2])
    nx = float(nrm[cur, 0])
    ny = float(nrm[cur, 1])
    nz = float(nrm[cur, 2])
    cu = float(uv[cur, 0])
    cv = float(uv[cur, 1])
    thr = 0.0
    ci = si
    cj = sj
    acc_r = 0.0
    acc_g = 0.0
    acc_b = 0.0
    w = 1.0
    depth = 0
    while True:
        m = mat_of[sid[cur]]
        t = materials[m, M_OPACITY]
        cr, cg, cb = surface_color(materials, m, cu, cv)
        ir, ig, ib = shade(materials, lights, ambient, m, cr, cg, cb,
                           px, py, pz, nx, ny, nz, -dx, -dy, -dz)
        if record:
            chain[depth, C_X] = px
            chain[depth, C_Y] = py
            chain[depth, C_Z] = pz
            chain[depth, C_SID] = sid[cur]
            chain[depth, C_OPACITY] = t
            chain[depth, C_NX] = nx
            chain[depth, C_NY] = ny
            chain[depth, C_NZ] = nz
            chain[depth, C_THRESHOLD] = thr
            chain[depth, C_HANDLE] = cur
            chain[depth, C_PI] = ci
            chain[depth, C_PJ] = cj
        depth += 1
        acc_r += w * t * ir
        acc_g += w * t * ig
        acc_b += w * t * ib
        if t >= 1.0:
            return acc_r, acc_g, acc_b, depth
        w *= 1.0 - t
        tx, ty, tz, tir = refract(dx, dy, dz, nx, ny, nz, materials[m, M_IOR], ambient_ior)
        # inside the surface after this event: entered and refracted, or reflected inside
        inside = (dx * nx + dy * ny + dz * nz < 0.0) != tir
        side = 1.0 if inside else -1.0
        if depth <= max_depth:  # this point's refraction is event number ``depth``
            h, lam, hx, hy, hz, thr, ci, cj, hnx, hny, hnz, hu, hv = march(
                seq, seq_start, seq_len, zs, tiles, groups, tile_m, group_m, pos, nrm, uv, sid, tri, mesh_v, mesh_t,
                mesh_n, tri_off, basis, eye, A, B, GX, GY, s, W, H, px, py, pz, tx, ty, tz, cur, side, hit_test, margin,
                work, reads_row)
        else:
            h = -1
            hx = hy = hz = hnx = hny = hnz = hu = hv = 0.0
        if h < 0:
            r, g, b = environment_color(env_params, env_image, tx, ty, tz)
            return acc_r + w * r, acc_g + w * g, acc_b + w * b, depth
        cur = h
        px, py, pz = hx, hy, hz
        nx, ny, nz = hnx, hny, hnz
        cu, cv = hu, hv
        dx, dy, dz = tx, ty, tz


@njit_inline
def _mark(row, bit):
    row[bit >> 6] |= np.uint64(1) << np.uint64(bit & 63)


@pjit
def trace_tiles(tile_list, seq, seq_start, seq_len, zs, tiles, groups, tile_m, group_m, pos, nrm, uv, sid, tri,
                mesh_v, mesh_t, mesh_n, tri_off, mat_of, materials, lights, ambient, ambient_ior, max_depth, env_params,
                env_image, eye, basis, A, B, GX, GY, s, W, H, hit_test, margin,
                out, depth_out, cells_out, reads):
    """Trace the image tiles (IMAGE_TILE x IMAGE_TILE pixels) listed in ``tile_list``.

    Writes their pixels of ``out`` (h, w, 3) float32, ``depth_out`` (h, w)
    int32 chain lengths and ``cells_out`` (h, w) int32 (pixels whose
    sequences the marches read, plus tiles visited << 16), and each tile's
    row of ``reads`` (image tiles, words) uint64: the bitset of the groups
    (GROUP x GROUP store tiles) its pixels' results depend on (those their
    marches walked, and their own).  A pixel's result is a function of those
    groups' content only, so after an edit only the tiles whose reads meet
    the changed store tiles need tracing again, and the image stays
    bit-identical to a full trace.
    """
    h_img, w_img = out.shape[0], out.shape[1]
    twi = (w_img + IMAGE_TILE - 1) // IMAGE_TILE
    rgw = (tiles.shape[1] + GROUP - 1) // GROUP
    for q in prange(tile_list.shape[0]):
        t = tile_list[q]
        oi = t % twi
        oj = t // twi
        row = reads[t]
        row[:] = 0
        chain = np.zeros((1, CHAIN_COLS))
        work = np.zeros(2, np.int64)
        for j in range(oj * IMAGE_TILE, min(oj * IMAGE_TILE + IMAGE_TILE, h_img)):
            for i in range(oi * IMAGE_TILE, min(oi * IMAGE_TILE + IMAGE_TILE, w_img)):
                work[0] = 0
                work[1] = 0
                si = i + GX
                sj = j + GY
                _mark(row, (sj // TILE // GROUP) * rgw + si // TILE // GROUP)
                p = sj * W + si
                # fast path (no call): an empty sequence or an opaque first point
                if seq_len[p] == 0:
                    dx, dy, dz = pixel_ray(basis, A, B, GX, GY, s, si, sj)
                    r, g, b = environment_color(env_params, env_image, dx, dy, dz)
                    n = 0
                elif materials[mat_of[sid[seq[seq_start[p]]]], M_OPACITY] >= 1.0:
                    h = seq[seq_start[p]]
                    m = mat_of[sid[h]]
                    dx, dy, dz = pixel_ray(basis, A, B, GX, GY, s, si, sj)
                    cr, cg, cb = surface_color(materials, m, float(uv[h, 0]), float(uv[h, 1]))
                    r, g, b = shade(materials, lights, ambient, m, cr, cg, cb, float(pos[h, 0]),
                                    float(pos[h, 1]), float(pos[h, 2]), float(nrm[h, 0]),
                                    float(nrm[h, 1]), float(nrm[h, 2]), -dx, -dy, -dz)
                    n = 1
                else:
                    r, g, b, n = trace_chain(si, sj, seq, seq_start, seq_len, zs, tiles, groups, tile_m, group_m,
                                             pos, nrm, uv,
                                             sid, tri, mesh_v, mesh_t, mesh_n, tri_off, mat_of, materials,
                                             lights, ambient, ambient_ior, max_depth, env_params,
                                             env_image, eye, basis, A, B, GX, GY, s, W, H, hit_test,
                                             margin, chain, False, work, row)
                out[j, i, 0] = r
                out[j, i, 1] = g
                out[j, i, 2] = b
                depth_out[j, i] = n
                cells_out[j, i] = work[1] + (work[0] << 16)


@pjit
def tile_intervals(tile_ids, seq, seq_start, seq_len, zs, flags, s, W, H, tiles, tile_m):
    """Per store tile and layer, the depth interval of the sequences' entries,
    and per tile their largest depth spread, for the listed tiles (flat
    indices tj * TW + ti).

    ``tiles`` (TH, TW, KL, 2) float32: layer L < KL-1 holds the L-th entries
    of the tile's sequences, the last layer all the entries from KL-1 on;
    empty layers are (+inf, -inf).  The march skips a tile when the ray's
    depth over it meets none of these intervals.

    ``tile_m`` (TH, TW) float64: the depths of a point's triangle plane seen
    through its pixel lie within z (1 +- m) (its spread class in ``flags``,
    see :func:`spread`), and a surfel crossing in the pixel lies there; the
    largest m of the tile's points.  Facing the eye, m is below a pixel
    footprint; a floor seen at a grazing angle spreads over many.
    """
    TW, KL = tiles.shape[1], tiles.shape[2]
    for q in prange(tile_ids.shape[0]):
        tj = tile_ids[q] // TW
        ti = tile_ids[q] % TW
        for L in range(KL):
            tiles[tj, ti, L, 0] = np.inf
            tiles[tj, ti, L, 1] = -np.inf
        cls = 0
        for j in range(tj * TILE, min(tj * TILE + TILE, H)):
            for i in range(ti * TILE, min(ti * TILE + TILE, W)):
                p = j * W + i
                s0 = seq_start[p]
                for k in range(seq_len[p]):
                    g = seq[s0 + k]
                    z = zs[g]
                    cls = max(cls, flags[g] >> 1)
                    L = min(k, KL - 1)
                    if z < tiles[tj, ti, L, 0]:
                        tiles[tj, ti, L, 0] = z
                    if z > tiles[tj, ti, L, 1]:
                        tiles[tj, ti, L, 1] = z
        tile_m[tj, ti] = spread(cls, s)


@njit_inline
def spread(cls, s):
    """The relative depth spread of spread class ``cls`` (flags bits 1-7, set
    by back-projection: :func:`engine._raster_kernels.spread_class`), at
    most :data:`SPREAD_CAP`."""
    if cls == 0:
        return SPREAD_FREE * s
    if cls >= SPREAD_EDGE_ON:
        return SPREAD_CAP
    return min((2.0 ** (cls / 8.0) - 1.0) * s, SPREAD_CAP)


@pjit
def group_intervals(group_ids, tiles, groups, tile_m, group_m):
    """Per group of GROUP x GROUP tiles and layer, the union of its tiles'
    intervals, and the largest of their depth spreads (see
    :func:`tile_intervals`), for the listed groups (flat indices
    gj * GW + gi): the march's coarsest level."""
    TH, TW, KL = tiles.shape[0], tiles.shape[1], tiles.shape[2]
    GW = groups.shape[1]
    for q in prange(group_ids.shape[0]):
        gj = group_ids[q] // GW
        gi = group_ids[q] % GW
        for L in range(KL):
            lo = np.float32(np.inf)
            hi = np.float32(-np.inf)
            for tj in range(gj * GROUP, min(gj * GROUP + GROUP, TH)):
                for ti in range(gi * GROUP, min(gi * GROUP + GROUP, TW)):
                    lo = min(lo, tiles[tj, ti, L, 0])
                    hi = max(hi, tiles[tj, ti, L, 1])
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
