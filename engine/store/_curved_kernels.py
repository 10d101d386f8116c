"""numba kernels of curved triangles: the surface a curved patch's flat
triangles stand for, used by back-projection and by the surfel hit test.

A parametric surface's triangles are flat, but their vertices carry the
surface's exact normals.  The curved surface of a triangle is Phong
tessellation's: flat point P (barycentrics l_k) goes to

    C = P + sum_k bend_k l_k ((V_k - P).N_k) N_k

(V_k, N_k the vertices' positions and unit normals).  With bend 1/2
(:data:`engine.kinds.tessellate.CURVED`) it follows a quadric to second order: on
a 64 x 32 ellipsoid it lies 6e-6 of the ellipsoid's size from it on average,
the flat triangle 7e-4.  A triangle whose vertices have bend 0 (a flat
patch, a mesh file) is never curved: callers test the bend first.

Its normal (:func:`smooth_normal`) is the quadratic that takes the vertex
normals at the vertices and the curved surface's own normals at the edge
midpoints (:func:`mid_normals`, computed once per triangle): 0.039 degrees off on the same ellipsoid on average,
against 0.056 for the curved surface's own normal and 0.15 for the blended
vertex normals.

:func:`curved_gap` is how far a point lies off the curved surface: the surfel
hit test takes a crossing only where it is small (a ray that passes just
outside a silhouette has no crossing for the Newton steps to find).

:func:`curved_crossing`, which the kernels call, is compiled once and inlined
by LLVM (``njit_force``); IR-inlining it into the hit test and the
rasteriser cost a cold start about 20 s of compiling.  The midpoint normals
(:func:`mid_normals`) are computed once per mesh, or per batch of meshes, by
a kernel that sums in the order numpy's einsum did when they were numpy (the
same bits; 10 times faster for a full build's batch).
"""

import math
from typing import NamedTuple

import numpy as np

from engine.jit import njit, njit_force, njit_inline, split_run

#: :func:`graze_step`: below this cosine between a line and the plane's
#: normal, the step onto the plane is that of this cosine.
GRAZE = 0.05
#: :func:`curved_crossing`: Newton steps onto a curved triangle (one was as
#: accurate as three on every accuracy scene), and how far (in triangle
#: sizes, as a barycentric below zero) the crossing may leave the triangle
#: and still follow its curved surface (1 measured better than 2 and 4).
CURVE_STEPS = 1
EXTEND = 1.0


#: Columns of a vertex row (``engine.store.meshpool.MeshTable.v``): position,
#: normal, (u, v), bend.
V_POS = 0
V_NRM = 3
V_UV = 6
V_BEND = 8
V_COLS = 9


class CurvedTriangle(NamedTuple):
    """One triangle of a curved surface, as the kernels read it.

    Attributes
    ----------
    v : ndarray of shape (V, V_COLS), float64
        Vertex rows: world position, unit normal, (u, v), bend.
    ia, ib, ic : int
        The triangle's vertex rows.
    n : (float, float, float)
        Its face normal (b - a) x (c - a), unnormalised.
    mids : tuple of 9 floats
        Its row of :func:`mid_normals`.
    """

    v: np.ndarray
    ia: int
    ib: int
    ic: int
    n: tuple
    mids: tuple


@njit_inline
def _weights(tri, lam, p):
    """w_k = bend_k l_k ((V_k - P).N_k) for the three vertices."""
    v = tri.v
    px, py, pz = p
    ia, ib, ic = tri.ia, tri.ib, tri.ic
    wa = v[ia, V_BEND] * lam[0] * ((v[ia, 0] - px) * v[ia, 3] + (v[ia, 1] - py) * v[ia, 4] + (v[ia, 2] - pz) * v[ia, 5])
    wb = v[ib, V_BEND] * lam[1] * ((v[ib, 0] - px) * v[ib, 3] + (v[ib, 1] - py) * v[ib, 4] + (v[ib, 2] - pz) * v[ib, 5])
    wc = v[ic, V_BEND] * lam[2] * ((v[ic, 0] - px) * v[ic, 3] + (v[ic, 1] - py) * v[ic, 4] + (v[ic, 2] - pz) * v[ic, 5])
    return wa, wb, wc


@njit_inline
def _along_normals(tri, w):
    """sum_k w_k N_k."""
    v = tri.v
    ia, ib, ic = tri.ia, tri.ib, tri.ic
    return (w[0] * v[ia, 3] + w[1] * v[ib, 3] + w[2] * v[ic, 3],
            w[0] * v[ia, 4] + w[1] * v[ib, 4] + w[2] * v[ic, 4],
            w[0] * v[ia, 5] + w[1] * v[ib, 5] + w[2] * v[ic, 5])


@njit_inline
def curved_offset(tri, lam, p, g):
    """(C - P).g for the curved point C of flat point P (barycentrics
    ``lam`` = (la, lb, lc)) and a unit normal g."""
    ox, oy, oz = _along_normals(tri, _weights(tri, lam, p))
    return ox * g[0] + oy * g[1] + oz * g[2]


def mid_normals(v: np.ndarray, tris: np.ndarray) -> np.ndarray:
    """(T, 9) float64: each triangle's curved-surface unit normals at the
    midpoints of its edges ab, bc and ca (:attr:`CurvedTriangle.mids`),
    zeros for a triangle with no bend; once per mesh, or for a batch of
    meshes at once (:func:`_mid_normal_rows`, on the numba threads).

    The curved point C(l) = P + sum_k w_k N_k, w_k = bend_k l_k ((V_k - P).N_k),
    P = sum_k l_k V_k; its tangents along barycentric directions e = (-1, 1, 0)
    and (-1, 0, 1) are dP - sum_k (e_k s_k + l_k bend_k dP.N_k) N_k with
    s_k = bend_k (P - V_k).N_k, and the normal is their cross product,
    turned to the side of N_i + N_j for edge (i, j).
    """
    v = np.ascontiguousarray(v, np.float64)
    tris = np.ascontiguousarray(tris, np.int32)
    out = np.zeros((tris.shape[0], 9))
    if tris.shape[0]:
        split_run(tris.shape[0], lambda lo, hi: _mid_normal_rows(v, tris, out, lo, hi), MID_GRAIN)
    return out


#: Fewest triangles per thread of :func:`mid_normals`.
MID_GRAIN = 4096


@njit_inline
def _in3(a0, a1, a2):
    """A sum of three products in the order numpy's einsum took it over a
    contiguous axis (lanes 0 and 2 first, measured), so :func:`mid_normals`
    keeps the numbers it had when it was numpy, bit for bit."""
    return (a0 + a2) + a1


@njit_inline
def _tangent(v, ids, lam, s, e):
    """The curved surface's tangent along barycentric direction ``e`` at
    barycentrics ``lam`` (``s`` the vertices' s_k: :func:`mid_normals`)."""
    ia, ib, ic = ids
    # d = sum_k e_k V_k (over the vertices: numpy's order)
    dx = (e[0] * v[ia, 0] + e[1] * v[ib, 0]) + e[2] * v[ic, 0]
    dy = (e[0] * v[ia, 1] + e[1] * v[ib, 1]) + e[2] * v[ic, 1]
    dz = (e[0] * v[ia, 2] + e[1] * v[ib, 2]) + e[2] * v[ic, 2]
    wa = e[0] * s[0] + lam[0] * v[ia, V_BEND] * _in3(dx * v[ia, 3], dy * v[ia, 4], dz * v[ia, 5])
    wb = e[1] * s[1] + lam[1] * v[ib, V_BEND] * _in3(dx * v[ib, 3], dy * v[ib, 4], dz * v[ib, 5])
    wc = e[2] * s[2] + lam[2] * v[ic, V_BEND] * _in3(dx * v[ic, 3], dy * v[ic, 4], dz * v[ic, 5])
    return (dx - ((wa * v[ia, 3] + wb * v[ib, 3]) + wc * v[ic, 3]),
            dy - ((wa * v[ia, 4] + wb * v[ib, 4]) + wc * v[ic, 4]),
            dz - ((wa * v[ia, 5] + wb * v[ib, 5]) + wc * v[ic, 5]))


@njit_inline
def _s(v, q, px, py, pz):
    """s_k = bend_k (P - V_k).N_k of vertex row q."""
    return v[q, V_BEND] * _in3((px - v[q, 0]) * v[q, 3], (py - v[q, 1]) * v[q, 4], (pz - v[q, 2]) * v[q, 5])


@njit
def _mid_normal_rows(v, tris, out, lo, hi):
    """Rows lo <= t < hi of :func:`mid_normals` (``out`` zeros beforehand)."""
    for t in range(lo, hi):
        ia, ib, ic = tris[t, 0], tris[t, 1], tris[t, 2]
        if not (v[ia, V_BEND] > 0.0 or v[ib, V_BEND] > 0.0 or v[ic, V_BEND] > 0.0):
            continue
        ids = (ia, ib, ic)
        for m in range(3):
            vi, vj = ids[m], ids[(m + 1) % 3]
            lam = (0.5 if m != 1 else 0.0, 0.5 if m != 2 else 0.0, 0.5 if m != 0 else 0.0)
            px = 0.5 * (v[vi, 0] + v[vj, 0])
            py = 0.5 * (v[vi, 1] + v[vj, 1])
            pz = 0.5 * (v[vi, 2] + v[vj, 2])
            s = (_s(v, ia, px, py, pz), _s(v, ib, px, py, pz), _s(v, ic, px, py, pz))
            ax, ay, az = _tangent(v, ids, lam, s, (-1.0, 1.0, 0.0))
            bx, by, bz = _tangent(v, ids, lam, s, (-1.0, 0.0, 1.0))
            gx = ay * bz - az * by
            gy = az * bx - ax * bz
            gz = ax * by - ay * bx
            qx = v[vi, 3] + v[vj, 3]
            qy = v[vi, 4] + v[vj, 4]
            qz = v[vi, 5] + v[vj, 5]
            gl = math.sqrt((gx * gx + gy * gy) + gz * gz)
            if _in3(gx * qx, gy * qy, gz * qz) < 0.0:
                gl = -gl
            if gl != 0.0:
                out[t, 3 * m], out[t, 3 * m + 1], out[t, 3 * m + 2] = gx / gl, gy / gl, gz / gl
            else:
                out[t, 3 * m], out[t, 3 * m + 1], out[t, 3 * m + 2] = qx, qy, qz


@njit_inline
def smooth_normal(tri, lam):
    """The curved triangle's unit normal at barycentrics ``lam`` (module
    docstring)."""
    v = tri.v
    abx, aby, abz, bcx, bcy, bcz, cax, cay, caz = tri.mids
    la, lb, lc = lam
    wa, wb, wc = la * (2.0 * la - 1.0), lb * (2.0 * lb - 1.0), lc * (2.0 * lc - 1.0)
    wab, wbc, wca = 4.0 * la * lb, 4.0 * lb * lc, 4.0 * lc * la
    ia, ib, ic = tri.ia, tri.ib, tri.ic
    qx = wa * v[ia, 3] + wb * v[ib, 3] + wc * v[ic, 3] + wab * abx + wbc * bcx + wca * cax
    qy = wa * v[ia, 4] + wb * v[ib, 4] + wc * v[ic, 4] + wab * aby + wbc * bcy + wca * cay
    qz = wa * v[ia, 5] + wb * v[ib, 5] + wc * v[ic, 5] + wab * abz + wbc * bcz + wca * caz
    ql = math.sqrt(qx * qx + qy * qy + qz * qz)
    if not ql > 0.0:
        return abx, aby, abz
    return qx / ql, qy / ql, qz / ql


@njit_force
def sub_area(mesh_v, i, j, cx, cy, cz, nx, ny, nz):
    """((Vj - Vi) x (C - Vi)) . n: twice the signed area of (Vi, Vj, C) times |n|."""
    return _sub(mesh_v, i, j, (cx, cy, cz), (nx, ny, nz))


@njit_inline
def _sub(v, i, j, c, n):
    """((V_j - V_i) x (C - V_i)).n."""
    ax, ay, az = v[j, 0] - v[i, 0], v[j, 1] - v[i, 1], v[j, 2] - v[i, 2]
    bx, by, bz = c[0] - v[i, 0], c[1] - v[i, 1], c[2] - v[i, 2]
    return (ay * bz - az * by) * n[0] + (az * bx - ax * bz) * n[1] + (ax * by - ay * bx) * n[2]


@njit_inline
def barycentrics(tri, c):
    """The barycentrics of point C's foot on the triangle's plane."""
    n = tri.n
    nn = n[0] * n[0] + n[1] * n[1] + n[2] * n[2]
    la = _sub(tri.v, tri.ib, tri.ic, c, n) / nn
    lb = _sub(tri.v, tri.ic, tri.ia, c, n) / nn
    return la, lb, 1.0 - la - lb


@njit_inline
def graze_step(off, d, g):
    """How far along direction d a line crosses the plane with unit normal
    g that lies ``off`` along g from the line's point: off / (d.g), with
    |d.g| taken at least GRAZE |d|, so that at a grazing angle the step
    stays within 1 / GRAZE of the offset (and is 0 for a zero d)."""
    dn = d[0] * g[0] + d[1] * g[1] + d[2] * g[2]
    lim = GRAZE * math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    if abs(dn) < lim:
        dn = lim if dn >= 0.0 else -lim
    if dn == 0.0:
        return 0.0
    return off / dn


@njit_inline
def curved_gap(tri, o, d, s):
    """How far point X = O + s d lies off the curved triangle, along its
    unit face normal: (C - X).n / |n|, C the curved point of X's foot on
    the triangle's plane.  The curved surface is a polynomial of the
    barycentrics, so the gap is defined beyond the triangle too (its
    smooth extension); 0 on the surface."""
    v, n = tri.v, tri.n
    nl = math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    c = (o[0] + s * d[0], o[1] + s * d[1], o[2] + s * d[2])
    f = ((c[0] - v[tri.ia, 0]) * n[0] + (c[1] - v[tri.ia, 1]) * n[1] + (c[2] - v[tri.ia, 2]) * n[2]) / (nl * nl)
    foot = (c[0] - f * n[0], c[1] - f * n[1], c[2] - f * n[2])
    return curved_offset(tri, barycentrics(tri, c), foot, (n[0] / nl, n[1] / nl, n[2] / nl)) - f * nl


@njit_force
def curved_crossing(tri, o, d, s, lam, g):
    """Where the line O + s d crosses the curved triangle, from its
    crossing s of some plane near it, whose foot on the triangle has
    barycentrics ``lam``: CURVE_STEPS Newton steps, each to the plane
    through the curved point of the current foot, normal to g (first the
    given unit normal, then :func:`smooth_normal`).  The crossing may leave
    the triangle (a smooth surface's extension) up to EXTEND triangle sizes;
    the steps stop there.

    Returns (s, lam, g): the crossing, the barycentrics of its foot (of the
    last foot within reach) and the smooth normal there.
    """
    v, n = tri.v, tri.n
    nn = n[0] * n[0] + n[1] * n[1] + n[2] * n[2]
    for _ in range(CURVE_STEPS):
        c = (o[0] + s * d[0], o[1] + s * d[1], o[2] + s * d[2])
        f = ((c[0] - v[tri.ia, 0]) * n[0] + (c[1] - v[tri.ia, 1]) * n[1] + (c[2] - v[tri.ia, 2]) * n[2]) / nn
        foot = (c[0] - f * n[0], c[1] - f * n[1], c[2] - f * n[2])
        off = (curved_offset(tri, lam, foot, g) + (foot[0] - c[0]) * g[0] + (foot[1] - c[1]) * g[1]
               + (foot[2] - c[2]) * g[2])
        s += graze_step(off, d, g)
        m = barycentrics(tri, (o[0] + s * d[0], o[1] + s * d[1], o[2] + s * d[2]))
        if min(m[0], m[1], m[2]) < -EXTEND:
            break
        lam = m
        g = smooth_normal(tri, lam)
    return s, lam, g
