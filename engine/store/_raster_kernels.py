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

Spans.  Along a row of store pixels y is fixed and x = -a + (i - gx + 0.5) s
is non-decreasing in i (s > 0, and IEEE rounding is monotone), so each edge
value sg ((n_x x + n_y y) + n_z), evaluated in that order, is monotone in i
because every operation is: non-decreasing if sg n_x > 0, non-increasing if
sg n_x < 0, and the same up to the sign of a zero if n_x = 0 (n_x x = +-0).
That needs no overflow anywhere (inf - inf would be NaN): :func:`_triangle`
bounds the edge values over the bounding box and, where the bound fails,
tests every pixel of the box.  The tie rule depends only on the normal, so
the pixels an edge accepts in a row are a suffix, a prefix, all or none of
it, and those all three accept one interval.  :func:`_edge_span` finds its
ends with the exact per-pixel test, starting where the edge's line crosses
the row, so exactly the pixels are visited that testing the whole box would
accept, in the same order.

Counting.  Inside a span every edge value is >= 0 (a tie is +-0), so
tot = (ea + eb) + ec >= max(ea, eb, ec) is > 0 unless all three are zero.
If tot > 0, each lambda = e / tot is in [0, 1], their sum is >= 1 - 3u
(u = 2^-53) and z >= min(za, zb, zc) (1 - 6u), up to underflow.  So
:func:`raster_points` counts a span without evaluating its pixels when every
vertex has z >= near (1 + 1e-12) and |det| > 1e-13 r^3, r being the largest
|coordinate| of the vertices (and near >= 1e-100, so that underflow stays
negligible): three zero edge values would bound each exact (vb x vc).d, ...
by about 30u r^2 |d|_inf (the rounding errors of the cross and dot
products), hence by Cramer's rule |det M| by about 90u r^3 and the computed
|det| by about 120u r^3 < 1e-13 r^3.

Tight boxes.  :func:`_bbox` pads the projected box by a pixel for
rounding; most of a small, far object's triangles cover no pixel centre,
and testing that padded box was most of their cost.  Where every vertex has
z >= near (1 + 1e-12), every projected coordinate is within 1e6 pixels and
|det| >= 1e-12 r^3, :func:`_tight_box` keeps only the centres within
:data:`TIGHT` of the vertices' projected box P, which holds every centre
the edge tests accept: for a pixel ray d, the computed edge values differ
from the exact ones by at most about 10u r^2 |d|_1 (the cross products and
the dot product), so an accepted d has exact lambda_k >= -10u r^2 |d|_1 /
|det| (|det| within 1 % of the computed one); d = sum_k lambda_k v_k makes
the projection of d the affine combination sum_k mu_k p_k of the projected
vertices p_k, mu_k = lambda_k z_k (sum 1), whose negative parts sum to at
most 31u (r^3 / |det|) |d|_1 =: e, and such a combination lies within
e * extent(P) of P.  The kernel takes the box only if that bound (3.4e-15
(r^3 / |det|) |d|_1 (extent + 1e-6), |d|_1 bounded over the padded box) is
at most TIGHT / 2; the projections themselves are off by less than 1e-9
pixels.  So the same pixels are accepted, in the same order, and a
triangle whose tight box holds no centre is done before its first row.
"""

import math
from typing import NamedTuple

import numpy as np

from engine.camera import NEAR
from engine.store._curved_kernels import V_BEND, CurvedTriangle, curved_crossing
from engine.jit import njit, njit_force, njit_inline, njit_nonrt_sub, njit_sub

FRONT = 1  # flags bit: the eye sees the side the normal points to
#: Flags bits 1-7 hold a point's *spread class* c (:func:`spread_class`):
#: the depths of its triangle's plane seen through its pixel lie within
#: z (1 +- (2^(c / 8) - 1) s), s the pixel footprint at unit depth; c = 0
#: for at most SPREAD_FREE footprints, SPREAD_EDGE_ON for a plane seen
#: (nearly) edge-on, whose depths over the pixel are unbounded.
SPREAD_FREE = 2.0
SPREAD_EDGE_ON = 127

class Triangles(NamedTuple):
    """Triangles and what their points interpolate: one surface's, or a
    table of many (the mesh pool's, :func:`engine.store.raster.prepare_table`).

    Attributes
    ----------
    v : ndarray of shape (V, 3), float64
        Vertices in view coordinates (coverage and depth).
    proj : ndarray of shape (V, 2), float64
        Their projections (x / z, y / z) on the plane z = 1, NaN where z <
        near (1 + 1e-12) (:func:`project`; only the tight boxes read them).
    tris : ndarray of shape (T, 3), int32
        Vertex rows of each triangle.
    vtx : ndarray of shape (V, V_COLS), float64
        The same vertices as rows of world position, unit normal, (u, v) and
        bend (Phong tessellation's blend, :data:`engine.kinds.tessellate.CURVED`,
        0 for a flat triangle): what the points interpolate and what
        :mod:`engine.store._curved_kernels` reads.
    mids : ndarray of shape (T, M), float64
        Each triangle's edge-midpoint normals
        (:func:`engine.store._curved_kernels.mid_normals`) in columns
        ``mid0 : mid0 + 9`` (a mesh's own (T, 9), or the mesh pool's face
        rows).
    mid0 : int
    eye : ndarray of shape (3,), float64
        The eye in world coordinates (front or back face; the rays along
        which curved points move).
    """

    v: np.ndarray
    proj: np.ndarray
    tris: np.ndarray
    vtx: np.ndarray
    mids: np.ndarray
    mid0: int
    eye: np.ndarray


@njit_sub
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


@njit_force
def _bbox(v, tri, view):
    """Store pixel bounds (i0, i1, j0, j1) inclusive of a triangle clipped to
    z >= near (``view`` an :class:`engine.camera.ViewArrays`)."""
    a, b, gx, gy, s, near = view.a, view.b, view.guard_x, view.guard_y, view.s, NEAR
    width, height = view.store_width, view.store_height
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


#: Boxes of at most this many pixels are tested pixel by pixel, not in spans.
FEW_PIXELS = 16
#: "Tight boxes" (module docstring): pixel centres within this many pixels
#: of the projected vertices' box are tested, when the rounding bound allows.
TIGHT = 2.0 ** -10


@njit_force
def _tight_box(v, proj, tri, view, r, det):
    """(True, (i0, i1, j0, j1)): the store pixels whose centres lie within
    :data:`TIGHT` of the box of the triangle's projected vertices, which
    hold every pixel the edge tests accept, where the module docstring's
    bound ("Tight boxes") holds; else (False, any box).

    ``proj`` holds the vertices' projections (:func:`project`), ``r`` is the
    largest |view coordinate| of the vertices and ``det`` their determinant.
    """
    a, b, gx, gy = view.a, view.b, view.guard_x, view.guard_y
    no = (False, (0, -1, 0, -1))
    inv_s = 1.0 / view.s
    xmin = 1e300
    xmax = -1e300
    ymin = 1e300
    ymax = -1e300
    xy = 0.0  # max |x| + max |y| of the projected vertices on the plane z = 1
    xabs = 0.0
    for k in range(3):
        p = tri[k]
        if not v[p, 2] >= NEAR * (1.0 + 1e-12):  # also NaN: the near plane clips
            return no
        px = proj[p, 0]
        py = proj[p, 1]
        xabs = max(xabs, abs(px))
        xy = max(xy, abs(py))
        X = (px + a) * inv_s + gx
        Y = (b - py) * inv_s + gy
        xmin = min(xmin, X)
        xmax = max(xmax, X)
        ymin = min(ymin, Y)
        ymax = max(ymax, Y)
    if not max(abs(xmin), abs(xmax), abs(ymin), abs(ymax)) <= 1e6:  # also NaN
        return no
    r3 = r * r * r
    if not abs(det) >= 1e-12 * r3:  # also inf and NaN
        return no
    # |d|_1 over the padded box of _bbox (2.5 pixels beyond the vertices, at most)
    d1 = 1.0 + xabs + xy + 5.0 * view.s
    # how far outside the vertices' box a centre the edge tests accept can lie,
    # 3.4e-15 (r^3 / |det|) d1 (extent + 1e-6), at most TIGHT / 2
    if not 3.4e-15 * r3 * d1 * (max(xmax - xmin, ymax - ymin) + 1e-6) <= 0.5 * TIGHT * abs(det):
        return no
    return True, (int(math.ceil(xmin - TIGHT - 0.5)), int(math.floor(xmax + TIGHT - 0.5)),
                  int(math.ceil(ymin - TIGHT - 0.5)), int(math.floor(ymax + TIGHT - 0.5)))


@njit_inline
def _edge_inside(i, n, ny_y, sg, w, view):
    """The edge test of _triangle at store pixel i of a row: edge plane
    normal ``n`` (3 floats), ny_y = n_y * y of the row, ``w`` = sg * n (the
    tie rule's), ``view`` an :class:`engine.camera.ViewArrays`."""
    x = -view.a + (i - view.guard_x + 0.5) * view.s
    return _inside(sg * (n[0] * x + ny_y + n[2]), w[0], w[1], w[2])


@njit_force
def _edge_span(lo, hi, guess, n, ny_y, sg, w, view):
    """The pixels of lo..hi of a row that one edge accepts: (lo', hi'), empty if lo' > hi'.

    The test (:func:`_edge_inside`) is monotone in i (module docstring);
    ``guess`` estimates, as a float, the pixel where it flips and only sets
    where the search starts.  Inlined by LLVM (``njit_force``): an ordinary
    call, once per row and edge, made back-projection 5 % slower and saved
    1 s of compiling; IR inlining copied it (and its four edge tests) into
    _triangle three times.  Compiled once and force-inlined: about 0.4 s
    less CPU to compile back-projection, as fast (A/B 0.99-1.02, noisy).
    """
    if lo > hi:
        return lo, hi
    wx = w[0]
    if wx == 0.0:  # the same outcome all along the row
        if _edge_inside(lo, n, ny_y, sg, w, view):
            return lo, hi
        return lo, lo - 1
    # the test gives `want` from the first such pixel f of lo..hi + 1 on
    want = wx > 0.0
    if guess > lo:  # false for NaN as well
        f = hi + 1 if guess >= hi + 1 else int(math.ceil(guess))
    else:
        f = lo
    if f > hi or _edge_inside(f, n, ny_y, sg, w, view) == want:
        while f > lo and _edge_inside(f - 1, n, ny_y, sg, w, view) == want:
            f -= 1
    else:
        f += 1
        while f <= hi and _edge_inside(f, n, ny_y, sg, w, view) != want:
            f += 1
    if want:
        return f, hi
    return lo, f - 1


@njit_force
def _crossing(n, view):
    """(c0, c1): the line of the edge plane normal ``n`` (3 floats),
    n . (x, y, 1) = 0, crosses row j at store pixel c0 + c1 j."""
    nx, ny, nz = n
    if nx == 0.0:
        return 0.0, 0.0
    c1 = ny / nx
    return (view.a - (ny * view.b + nz) / nx) / view.s + view.guard_x - 0.5 + c1 * (0.5 - view.guard_y), c1


@njit_inline
def spread_class(h, tot, s):
    """Spread class of a point whose triangle has view-space face normal n,
    h = (|n_x| + |n_y|) / 2, and tot = |n . (x0, y0, 1)| at its pixel centre.

    The plane's depth along view direction (x, y, 1) is c / (n . (x, y, 1));
    over the pixel (x, y within s / 2 of the centre's) the denominator
    changes by at most e tot, e = s h / tot, so the depths lie within
    z / (1 +- e), within z (1 +- m) for m = e / (1 - e) = s h / (tot - s h)
    if e < 1.  The class rounds m / s up on a scale of 2^(1/8).
    """
    d = tot - s * h
    if d <= 0.0:
        return SPREAD_EDGE_ON
    r = h / d  # m in footprints
    if r <= SPREAD_FREE:
        return 0
    c = math.ceil(8.0 * math.log2(1.0 + r) * (1.0 + 1e-12))
    return min(int(c), SPREAD_EDGE_ON)


@njit_force
def _triangle(src, view, t, out, out_start, limit):
    """Count (``limit`` < 0) or emit the points of triangle t; returns the count.

    One signature serves both passes (int64 arguments, no literal flag), so
    the function compiles once: a literal ``True``/``False`` argument, or
    a ``prange``'s unsigned index, would each compile another copy.

    Parameters
    ----------
    src : Triangles
    view : engine.camera.ViewArrays
    t : int64
        The triangle (row of ``src.tris``).
    out : PointBatch
        Where the points go (:class:`engine.store.pointstore.PointBatch`), from row
        ``out_start`` on, at most ``limit`` of them; ``limit`` < 0 counts
        without writing.
    """
    write = limit >= 0
    # world positions, normals and (u, v) are columns of the vertex rows (V_POS, V_NRM, V_UV)
    v, tris, vtx, eye = src.v, src.tris, src.vtx, src.eye
    a, b, gx, gy, s, near = view.a, view.b, view.guard_x, view.guard_y, view.s, NEAR
    width = view.store_width
    o_pix, o_z, o_pos, o_nrm, o_uv, o_flags, o_tri = (out.pix, out.z, out.pos, out.nrm, out.uv,
                                                      out.flags, out.tri)
    tri = tris[t]
    ia, ib, ic = tri[0], tri[1], tri[2]
    ax, ay, az = v[ia, 0], v[ia, 1], v[ia, 2]
    bx, by, bz = v[ib, 0], v[ib, 1], v[ib, 2]
    cx, cy, cz = v[ic, 0], v[ic, 1], v[ic, 2]
    # edge plane normals (through the eye): opposite vertex a -> b x c, ...
    nax, nay, naz = by * cz - bz * cy, bz * cx - bx * cz, bx * cy - by * cx
    nbx, nby, nbz = cy * az - cz * ay, cz * ax - cx * az, cx * ay - cy * ax
    ncx, ncy, ncz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
    # the face normal (b - a) x (c - a) is their sum; the spread class's h
    h = 0.5 * (abs(nax + nbx + ncx) + abs(nay + nby + ncy))
    det = nax * ax + nay * ay + naz * az
    if det == 0.0 or not math.isfinite(det):
        return 0
    r = max(abs(ax), abs(ay), abs(az), abs(bx), abs(by), abs(bz), abs(cx), abs(cy), abs(cz))
    # only the pixels the triangle can accept (module docstring, "Tight boxes"):
    # most of a small object's triangles hold no pixel centre at all, and are
    # done here
    tight, (i0, i1, j0, j1) = _tight_box(v, src.proj, tri, view, r, det)
    if tight:  # on the store, and within _bbox's box (module docstring)
        i0, i1, j0, j1 = max(i0, 0), min(i1, width - 1), max(j0, 0), min(j1, view.store_height - 1)
        if i0 > i1 or j0 > j1:
            return 0
    else:
        i0, i1, j0, j1 = _bbox(v, tri, view)
    curved = False
    fn = (0.0, 0.0, 0.0)
    mids = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    if write:  # counting never moves a point onto the curved surface
        curved = vtx[ia, V_BEND] > 0.0 or vtx[ib, V_BEND] > 0.0 or vtx[ic, V_BEND] > 0.0
        if curved:  # the face normal in world coordinates
            e1x, e1y, e1z = vtx[ib, 0] - vtx[ia, 0], vtx[ib, 1] - vtx[ia, 1], vtx[ib, 2] - vtx[ia, 2]
            e2x, e2y, e2z = vtx[ic, 0] - vtx[ia, 0], vtx[ic, 1] - vtx[ia, 1], vtx[ic, 2] - vtx[ia, 2]
            fn = (e1y * e2z - e1z * e2y, e1z * e2x - e1x * e2z, e1x * e2y - e1y * e2x)
            curved = fn[0] * fn[0] + fn[1] * fn[1] + fn[2] * fn[2] > 0.0
        m, m0 = src.mids, src.mid0
        mids = (m[t, m0], m[t, m0 + 1], m[t, m0 + 2], m[t, m0 + 3], m[t, m0 + 4], m[t, m0 + 5],
                m[t, m0 + 6], m[t, m0 + 7], m[t, m0 + 8])
    ct = CurvedTriangle(vtx, ia, ib, ic, fn, mids)
    e3 = (eye[0], eye[1], eye[2])
    sg = 1.0 if det > 0.0 else -1.0
    wax, way, waz = sg * nax, sg * nay, sg * naz  # oriented normals: the tie rule's
    wbx, wby, wbz = sg * nbx, sg * nby, sg * nbz
    wcx, wcy, wcz = sg * ncx, sg * ncy, sg * ncz
    # spans need monotone edge values: |n_x x| + |n_y y| + |n_z| over the box
    # far from overflow (false for inf and NaN); a few pixels are cheaper tested one by one
    xm = max(abs(-a + (i0 - gx + 0.5) * s), abs(-a + (i1 - gx + 0.5) * s))
    ym = max(abs(b - (j0 - gy + 0.5) * s), abs(b - (j1 - gy + 0.5) * s))
    spans = ((i1 - i0 + 1) * (j1 - j0 + 1) > FEW_PIXELS
             and abs(nax) * xm + abs(nay) * ym + abs(naz) < 1e300
             and abs(nbx) * xm + abs(nby) * ym + abs(nbz) < 1e300
             and abs(ncx) * xm + abs(ncy) * ym + abs(ncz) < 1e300)
    na, nb, nc = (nax, nay, naz), (nbx, nby, nbz), (ncx, ncy, ncz)
    wa, wb, wc = (wax, way, waz), (wbx, wby, wbz), (wcx, wcy, wcz)
    ga0, ga1 = _crossing(na, view)
    gb0, gb1 = _crossing(nb, view)
    gc0, gc1 = _crossing(nc, view)
    # whether the counting pass may take every pixel of a span as a point
    # (module docstring, "Counting")
    whole = (not write and spans and near >= 1e-100 and min(az, bz, cz) >= near * (1.0 + 1e-12)
             and abs(det) > 1e-13 * r * r * r)
    n = 0
    for j in range(j0, j1 + 1):
        y = b - (j - gy + 0.5) * s
        pa, pb, pc = nay * y, nby * y, ncy * y
        lo, hi = i0, i1
        if spans:
            lo, hi = _edge_span(lo, hi, ga0 + ga1 * j, na, pa, sg, wa, view)
            lo, hi = _edge_span(lo, hi, gb0 + gb1 * j, nb, pb, sg, wb, view)
            lo, hi = _edge_span(lo, hi, gc0 + gc1 * j, nc, pc, sg, wc, view)
        if whole:
            n += max(0, hi - lo + 1)
            continue
        for i in range(lo, hi + 1):
            x = -a + (i - gx + 0.5) * s
            ea = sg * (nax * x + pa + naz)
            eb = sg * (nbx * x + pb + nbz)
            ec = sg * (ncx * x + pc + ncz)
            if not spans and not (_inside(ea, wax, way, waz) and _inside(eb, wbx, wby, wbz)
                                  and _inside(ec, wcx, wcy, wcz)):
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
            if write and n < limit:  # never past the slots counted for it
                k = out_start + n
                o_pix[k] = j * width + i
                o_z[k] = z
                px = la * vtx[ia, 0] + lb * vtx[ib, 0] + lc * vtx[ic, 0]
                py = la * vtx[ia, 1] + lb * vtx[ib, 1] + lc * vtx[ic, 1]
                pz = la * vtx[ia, 2] + lb * vtx[ib, 2] + lc * vtx[ic, 2]
                qx = la * vtx[ia, 3] + lb * vtx[ib, 3] + lc * vtx[ic, 3]
                qy = la * vtx[ia, 4] + lb * vtx[ib, 4] + lc * vtx[ic, 4]
                qz = la * vtx[ia, 5] + lb * vtx[ib, 5] + lc * vtx[ic, 5]
                ql = math.sqrt(qx * qx + qy * qy + qz * qz)
                if ql > 0.0:
                    qx /= ql
                    qy /= ql
                    qz /= ql
                hu = la * vtx[ia, 6] + lb * vtx[ib, 6] + lc * vtx[ic, 6]
                hv = la * vtx[ia, 7] + lb * vtx[ib, 7] + lc * vtx[ic, 7]
                if curved:
                    # along the pixel's ray from the eye onto the curved surface: the
                    # point, its normal and (u, v) there
                    dx, dy, dz = px - eye[0], py - eye[1], pz - eye[2]
                    f, (ma, mb, mc), (qx, qy, qz) = curved_crossing(ct, e3, (dx, dy, dz), 1.0, (la, lb, lc),
                                                                    (qx, qy, qz))
                    px, py, pz = eye[0] + f * dx, eye[1] + f * dy, eye[2] + f * dz
                    z *= f
                    o_z[k] = z
                    hu = min(max(ma * vtx[ia, 6] + mb * vtx[ib, 6] + mc * vtx[ic, 6], 0.0), 1.0)
                    hv = min(max(ma * vtx[ia, 7] + mb * vtx[ib, 7] + mc * vtx[ic, 7], 0.0), 1.0)
                o_pos[k, 0] = px
                o_pos[k, 1] = py
                o_pos[k, 2] = pz
                o_nrm[k, 0] = qx
                o_nrm[k, 1] = qy
                o_nrm[k, 2] = qz
                o_uv[k, 0] = hu
                o_uv[k, 1] = hv
                facing = qx * (px - eye[0]) + qy * (py - eye[1]) + qz * (pz - eye[2])
                o_flags[k] = (FRONT if facing < 0.0 else 0) | (spread_class(h, tot, s) << 1)
                o_tri[k] = t
            n += 1
    return n


@njit
def raster_points(src, view, counts, offsets, out, t0, t1, emit):
    """The points triangles t0 <= t < t1 of ``src`` (:class:`Triangles`)
    back-project to on ``view`` (:class:`engine.camera.ViewArrays`): counted into
    ``counts`` (T,) int64, or with ``emit`` written into ``out``
    (:class:`engine.store.pointstore.PointBatch`) at their ``offsets`` (T,) int64 (the
    prefix sum of the counts).

    Counting never writes ``out``: only its types matter, float32 ones
    (those of the store's usual batches, so that :func:`_triangle` compiles
    once for both passes; passed in, not made here: four ``np.zeros``
    compiled for it cost a cold start about a second), and ``offsets`` is
    not read.  Emitting returns the number of those triangles whose points
    found differ from ``counts`` (0 unless the two passes disagree; none is
    written past its own slots either way); it skips the triangles counted
    empty (most of a small, far object's): counting takes every pixel the
    emitting pass could keep, so those have none.  A triangle whose ``counts``
    entry is set to 0 (a table's stale rows) is skipped alike.  One kernel, with one call of
    :func:`_triangle`, for both passes: each kernel that links it
    re-optimises and re-emits it, which cost a cold start 1-1.5 s.
    Serial: :func:`engine.store.raster.prepare` and :func:`engine.store.raster.emit` run
    chunks of the triangles on the numba threads (``engine.jit.split_run``).
    """
    bad = 0
    for t in range(t0, t1):
        if emit and counts[t] == 0:
            continue  # counting never finds fewer points than emitting
        start = offsets[t] if emit else np.int64(0)
        limit = counts[t] if emit else np.int64(-1)
        n = _triangle(src, view, np.int64(t), out, start, limit)
        if not emit:
            counts[t] = n
        elif n != counts[t]:
            bad += 1
    return bad


@njit
def view_coords(vtx, eye, basis, out, lo, hi):
    """Rows lo <= q < hi of ``out`` (V, 3): the view coordinates of vertex
    rows ``vtx`` (positions in columns 0-2) for ``eye`` and ``basis`` (rows
    r, up', f), with :func:`engine.store.raster.to_view_elementwise`'s
    arithmetic, so the same bits."""
    for q in range(lo, hi):
        dx = vtx[q, 0] - eye[0]
        dy = vtx[q, 1] - eye[1]
        dz = vtx[q, 2] - eye[2]
        for r in range(3):
            out[q, r] = dx * basis[r, 0] + dy * basis[r, 1] + dz * basis[r, 2]


@njit
def plane_coords(vtx, right, up, centre, half, out, lo, hi):
    """Rows lo <= q < hi of ``out`` (V, 3): vertex rows ``vtx`` on an
    orthographic face's plane z = 1, its window (``centre`` (2,) along
    ``right`` and ``up``, ``half`` its half side) mapped to [-1, 1]^2, with
    the arithmetic of ``engine.trace.shadow.ShadowStores._ortho_coords``."""
    for q in range(lo, hi):
        px, py, pz = vtx[q, 0], vtx[q, 1], vtx[q, 2]
        out[q, 0] = (px * right[0] + py * right[1] + pz * right[2] - centre[0]) / half
        out[q, 1] = (px * up[0] + py * up[1] + pz * up[2] - centre[1]) / half
        out[q, 2] = 1.0


@njit
def project(v, proj, lo, hi):
    """Rows lo <= q < hi of ``proj`` (V, 2): (x / z, y / z) of the view
    coordinates ``v`` (V, 3), NaN where z < near (1 + 1e-12)."""
    for q in range(lo, hi):
        z = v[q, 2]
        if z >= NEAR * (1.0 + 1e-12):
            proj[q, 0] = v[q, 0] / z
            proj[q, 1] = v[q, 1] / z
        else:
            proj[q, 0] = math.nan
            proj[q, 1] = math.nan
