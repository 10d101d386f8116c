"""numba kernels of back-projection (paper 1.2): triangles -> surface points.

Coverage is decided in view space with the three planes through the eye
and each triangle edge: the pixel ray d = (x, y, 1) meets the triangle at a
positive distance iff d is a non-negative combination of its vertices, i.e.
all of lambda = M^-1 d are >= 0 (M = [va vb vc]).  lambda_k is an edge
function ((vb x vc).d for a, ...) over det M.  Because a x b = -(b x a)
holds exactly in IEEE arithmetic, the two triangles sharing an edge see
exactly opposite values; an exact zero is broken by a fixed symbolic
perturbation of d (the sign of the edge plane's normal, lexicographically),
so a pixel centre on a shared edge or vertex belongs to exactly one
triangle.  The test needs no projection, so triangles crossing the eye's
plane are handled exactly and the near plane clips per pixel.
"""

import math

import numpy as np

from engine._jit import njit, pjit, prange

FRONT = 1  # flags bit: the eye sees the side the normal points to


@njit
def _inside(e, wx, wy, wz):
    """Edge value e (already oriented by sign(det)) with the tie rule."""
    if e > 0.0:
        return True
    if e < 0.0:
        return False
    if wx != 0.0:
        return wx > 0.0
    if wy != 0.0:
        return wy > 0.0
    return wz > 0.0


@njit
def _bbox(v, tri, a, b, gx, gy, s, width, height, near):
    """Store pixel bounds (i0, i1, j0, j1) inclusive of a triangle clipped to z >= near.

    a, b are the image's half sizes; store pixel i is image pixel i - gx.
    """
    xmin = 1e300
    xmax = -1e300
    ymin = 1e300
    ymax = -1e300
    count = 0
    for k in range(3):
        p = tri[k]
        q = tri[(k + 1) % 3]
        zp = v[p, 2]
        zq = v[q, 2]
        if zp >= near:
            X = (v[p, 0] / zp + a) / s + gx
            Y = (b - v[p, 1] / zp) / s + gy
            xmin = min(xmin, X)
            xmax = max(xmax, X)
            ymin = min(ymin, Y)
            ymax = max(ymax, Y)
            count += 1
        if (zp - near) * (zq - near) < 0.0:
            t = (near - zp) / (zq - zp)
            x = v[p, 0] + t * (v[q, 0] - v[p, 0])
            y = v[p, 1] + t * (v[q, 1] - v[p, 1])
            X = (x / near + a) / s + gx
            Y = (b - y / near) / s + gy
            xmin = min(xmin, X)
            xmax = max(xmax, X)
            ymin = min(ymin, Y)
            ymax = max(ymax, Y)
            count += 1
    if count == 0:
        return 0, -1, 0, -1
    # pixel centres i + 0.5 inside [xmin, xmax], one pixel of slack for rounding
    i0 = max(0, int(math.floor(xmin - 0.5)) - 1) if xmin > -1e9 else 0
    i1 = min(width - 1, int(math.ceil(xmax - 0.5)) + 1) if xmax < 1e9 else width - 1
    j0 = max(0, int(math.floor(ymin - 0.5)) - 1) if ymin > -1e9 else 0
    j1 = min(height - 1, int(math.ceil(ymax - 0.5)) + 1) if ymax < 1e9 else height - 1
    return i0, i1, j0, j1


@njit
def _triangle(v, tris, t, a, b, gx, gy, s, width, height, near, write, out_start,
              wpos, nrm, uv, o_pix, o_z, o_pos, o_nrm, o_uv, o_flags, o_tri, eye):
    """Count (write=False) or emit the points of triangle t; returns the count."""
    tri = tris[t]
    ia, ib, ic = tri[0], tri[1], tri[2]
    ax, ay, az = v[ia, 0], v[ia, 1], v[ia, 2]
    bx, by, bz = v[ib, 0], v[ib, 1], v[ib, 2]
    cx, cy, cz = v[ic, 0], v[ic, 1], v[ic, 2]
    # edge plane normals (through the eye): opposite vertex a -> b x c, ...
    nax, nay, naz = by * cz - bz * cy, bz * cx - bx * cz, bx * cy - by * cx
    nbx, nby, nbz = cy * az - cz * ay, cz * ax - cx * az, cx * ay - cy * ax
    ncx, ncy, ncz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
    det = nax * ax + nay * ay + naz * az
    if det == 0.0 or not math.isfinite(det):
        return 0
    sg = 1.0 if det > 0.0 else -1.0
    i0, i1, j0, j1 = _bbox(v, tri, a, b, gx, gy, s, width, height, near)
    n = 0
    for j in range(j0, j1 + 1):
        y = b - (j - gy + 0.5) * s
        for i in range(i0, i1 + 1):
            x = -a + (i - gx + 0.5) * s
            ea = sg * (nax * x + nay * y + naz)
            if not _inside(ea, sg * nax, sg * nay, sg * naz):
                continue
            eb = sg * (nbx * x + nby * y + nbz)
            if not _inside(eb, sg * nbx, sg * nby, sg * nbz):
                continue
            ec = sg * (ncx * x + ncy * y + ncz)
            if not _inside(ec, sg * ncx, sg * ncy, sg * ncz):
                continue
            tot = ea + eb + ec
            if tot <= 0.0:
                continue
            la = ea / tot
            lb = eb / tot
            lc = ec / tot
            z = la * az + lb * bz + lc * cz
            if z < near:
                continue
            if write:
                k = out_start + n
                o_pix[k] = j * width + i
                o_z[k] = z
                px = la * wpos[ia, 0] + lb * wpos[ib, 0] + lc * wpos[ic, 0]
                py = la * wpos[ia, 1] + lb * wpos[ib, 1] + lc * wpos[ic, 1]
                pz = la * wpos[ia, 2] + lb * wpos[ib, 2] + lc * wpos[ic, 2]
                o_pos[k, 0] = px
                o_pos[k, 1] = py
                o_pos[k, 2] = pz
                qx = la * nrm[ia, 0] + lb * nrm[ib, 0] + lc * nrm[ic, 0]
                qy = la * nrm[ia, 1] + lb * nrm[ib, 1] + lc * nrm[ic, 1]
                qz = la * nrm[ia, 2] + lb * nrm[ib, 2] + lc * nrm[ic, 2]
                ql = math.sqrt(qx * qx + qy * qy + qz * qz)
                if ql > 0.0:
                    qx /= ql
                    qy /= ql
                    qz /= ql
                o_nrm[k, 0] = qx
                o_nrm[k, 1] = qy
                o_nrm[k, 2] = qz
                o_uv[k, 0] = la * uv[ia, 0] + lb * uv[ib, 0] + lc * uv[ic, 0]
                o_uv[k, 1] = la * uv[ia, 1] + lb * uv[ib, 1] + lc * uv[ic, 1]
                facing = qx * (px - eye[0]) + qy * (py - eye[1]) + qz * (pz - eye[2])
                o_flags[k] = FRONT if facing < 0.0 else 0
                o_tri[k] = t
            n += 1
    return n


@pjit
def count_points(v, tris, a, b, gx, gy, s, width, height, near, counts):
    """Points each triangle back-projects to: counts (T,) int64."""
    dummy_i = np.zeros(1, np.int32)
    dummy_f = np.zeros(1, np.float32)
    dummy_f2 = np.zeros((1, 3), np.float32)
    dummy_u = np.zeros((1, 2), np.float32)
    dummy_b = np.zeros(1, np.uint8)
    dummy_w = np.zeros((1, 3))
    eye = np.zeros(3)
    for t in prange(tris.shape[0]):
        counts[t] = _triangle(v, tris, t, a, b, gx, gy, s, width, height, near, False, 0,
                              dummy_w, dummy_w, dummy_w[:, :2], dummy_i, dummy_f,
                              dummy_f2, dummy_f2, dummy_u, dummy_b, dummy_i, eye)


@pjit
def emit_points(v, tris, a, b, gx, gy, s, width, height, near, offsets, wpos, nrm, uv, eye,
                o_pix, o_z, o_pos, o_nrm, o_uv, o_flags, o_tri):
    """Write every triangle's points at its offset (prefix sum of the counts)."""
    for t in prange(tris.shape[0]):
        _triangle(v, tris, t, a, b, gx, gy, s, width, height, near, True, offsets[t],
                  wpos, nrm, uv, o_pix, o_z, o_pos, o_nrm, o_uv, o_flags, o_tri, eye)
