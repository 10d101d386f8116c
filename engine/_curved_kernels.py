"""numba kernels of curved triangles: the surface a curved patch's flat
triangles stand for, used by back-projection and by the surfel hit test.

A parametric surface's triangles are flat, but their vertices carry the
surface's exact normals.  The curved surface of a triangle is Phong
tessellation's: flat point P (barycentrics l_k) goes to

    C = P + sum_k bend_k l_k ((V_k - P).N_k) N_k

(V_k, N_k the vertices' positions and unit normals).  With bend 1/2
(:data:`engine.tessellate.CURVED`) it follows a quadric to second order: on
a 64 x 32 ellipsoid it lies 6e-6 of the ellipsoid's size from it on average,
the flat triangle 7e-4.  A triangle whose vertices have bend 0 (a flat
patch, a mesh file) is never curved: callers test the bend first.

Its normal (:func:`smooth_normal`) is the quadratic that takes the vertex
normals at the vertices and the curved surface's own normals
(:func:`curved_normal`) at the edge midpoints (:func:`mid_normals`, computed
once per triangle): 0.039 degrees off on the same ellipsoid on average,
against 0.056 for the curved surface's own normal and 0.15 for the blended
vertex normals.
"""

import math
from typing import NamedTuple

import numpy as np

from engine._jit import njit_inline

#: :func:`graze_step`: below this cosine between a line and the plane's
#: normal, the step onto the plane is that of this cosine.
GRAZE = 0.05
#: :func:`curved_crossing`: Newton steps onto a curved triangle (one was as
#: accurate as three on every accuracy scene), and how far (in triangle
#: sizes, as a barycentric below zero) the crossing may leave the triangle
#: and still follow its curved surface (1 measured better than 2 and 4).
CURVE_STEPS = 1
EXTEND = 1.0


class CurvedTriangle(NamedTuple):
    """One triangle of a curved surface, as the kernels read it.

    Attributes
    ----------
    pos, nrm : ndarray of shape (V, 3), float64
        Vertex positions and unit normals (world space).
    bend : ndarray of shape (V,), float64
    ia, ib, ic : int
        The triangle's vertex rows.
    n : (float, float, float)
        Its face normal (b - a) x (c - a), unnormalised.
    mids : tuple of 9 floats
        :func:`mid_normals` (zeros where only :func:`curved_normal` is used).
    """

    pos: np.ndarray
    nrm: np.ndarray
    bend: np.ndarray
    ia: int
    ib: int
    ic: int
    n: tuple
    mids: tuple


@njit_inline
def curved_offset(tri, lam, p, g):
    """(C - P).g for the curved point C of flat point P (barycentrics
    ``lam`` = (la, lb, lc)) and a unit normal g."""
    pos, nrm, bend = tri.pos, tri.nrm, tri.bend
    px, py, pz = p
    ox = oy = oz = 0.0
    for k, lk in ((tri.ia, lam[0]), (tri.ib, lam[1]), (tri.ic, lam[2])):
        w = bend[k] * lk * ((pos[k, 0] - px) * nrm[k, 0] + (pos[k, 1] - py) * nrm[k, 1]
                            + (pos[k, 2] - pz) * nrm[k, 2])
        ox += w * nrm[k, 0]
        oy += w * nrm[k, 1]
        oz += w * nrm[k, 2]
    return ox * g[0] + oy * g[1] + oz * g[2]


@njit_inline
def _bent(tri, k, p):
    """bend_k ((P - V_k).N_k) for flat point P."""
    pos, nrm = tri.pos, tri.nrm
    return tri.bend[k] * ((p[0] - pos[k, 0]) * nrm[k, 0] + (p[1] - pos[k, 1]) * nrm[k, 1]
                          + (p[2] - pos[k, 2]) * nrm[k, 2])


@njit_inline
def _bent_tangent(tri, lam, e, sv):
    """The curved point's derivative along barycentric direction e (sum 0):
    dP - sum_k (e_k s_k + l_k bend_k dP.N_k) N_k, dP = sum e_k V_k, with
    s_k = :func:`_bent` of vertex k at P (``sv``)."""
    pos, nrm, bend = tri.pos, tri.nrm, tri.bend
    dx = dy = dz = 0.0
    for k, ek in ((tri.ia, e[0]), (tri.ib, e[1]), (tri.ic, e[2])):
        dx += ek * pos[k, 0]
        dy += ek * pos[k, 1]
        dz += ek * pos[k, 2]
    tx, ty, tz = dx, dy, dz
    for k, ek, lk, sk in ((tri.ia, e[0], lam[0], sv[0]), (tri.ib, e[1], lam[1], sv[1]),
                          (tri.ic, e[2], lam[2], sv[2])):
        w = ek * sk + lk * bend[k] * (dx * nrm[k, 0] + dy * nrm[k, 1] + dz * nrm[k, 2])
        tx -= w * nrm[k, 0]
        ty -= w * nrm[k, 1]
        tz -= w * nrm[k, 2]
    return tx, ty, tz


@njit_inline
def curved_normal(tri, lam, p, q):
    """The unit normal of the curved surface at flat point P (barycentrics
    ``lam``), turned to the side of q; q itself where the curved surface's
    tangents are degenerate."""
    sv = (_bent(tri, tri.ia, p), _bent(tri, tri.ib, p), _bent(tri, tri.ic, p))
    ux, uy, uz = _bent_tangent(tri, lam, (-1.0, 1.0, 0.0), sv)
    vx, vy, vz = _bent_tangent(tri, lam, (-1.0, 0.0, 1.0), sv)
    gx, gy, gz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
    gl = math.sqrt(gx * gx + gy * gy + gz * gz)
    if not gl > 0.0:
        return q
    if gx * q[0] + gy * q[1] + gz * q[2] < 0.0:
        gl = -gl
    return gx / gl, gy / gl, gz / gl


@njit_inline
def _mid(tri, i, j, lam):
    """:func:`curved_normal` at the midpoint of edge (i, j) (barycentrics ``lam``)."""
    pos, nrm = tri.pos, tri.nrm
    p = (0.5 * (pos[i, 0] + pos[j, 0]), 0.5 * (pos[i, 1] + pos[j, 1]), 0.5 * (pos[i, 2] + pos[j, 2]))
    q = (nrm[i, 0] + nrm[j, 0], nrm[i, 1] + nrm[j, 1], nrm[i, 2] + nrm[j, 2])
    return curved_normal(tri, lam, p, q)


@njit_inline
def mid_normals(pos, nrm, bend, ia, ib, ic):
    """The curved surface's unit normals at the midpoints of triangle (ia,
    ib, ic)'s edges ab, bc and ca: 9 numbers (:attr:`CurvedTriangle.mids`)."""
    zero = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    tri = CurvedTriangle(pos, nrm, bend, ia, ib, ic, (0.0, 0.0, 0.0), zero)
    abx, aby, abz = _mid(tri, ia, ib, (0.5, 0.5, 0.0))
    bcx, bcy, bcz = _mid(tri, ib, ic, (0.0, 0.5, 0.5))
    cax, cay, caz = _mid(tri, ic, ia, (0.5, 0.0, 0.5))
    return abx, aby, abz, bcx, bcy, bcz, cax, cay, caz


@njit_inline
def smooth_normal(tri, lam):
    """The curved triangle's unit normal at barycentrics ``lam`` (module
    docstring)."""
    nrm = tri.nrm
    abx, aby, abz, bcx, bcy, bcz, cax, cay, caz = tri.mids
    la, lb, lc = lam
    wa, wb, wc = la * (2.0 * la - 1.0), lb * (2.0 * lb - 1.0), lc * (2.0 * lc - 1.0)
    wab, wbc, wca = 4.0 * la * lb, 4.0 * lb * lc, 4.0 * lc * la
    ia, ib, ic = tri.ia, tri.ib, tri.ic
    qx = wa * nrm[ia, 0] + wb * nrm[ib, 0] + wc * nrm[ic, 0] + wab * abx + wbc * bcx + wca * cax
    qy = wa * nrm[ia, 1] + wb * nrm[ib, 1] + wc * nrm[ic, 1] + wab * aby + wbc * bcy + wca * cay
    qz = wa * nrm[ia, 2] + wb * nrm[ib, 2] + wc * nrm[ic, 2] + wab * abz + wbc * bcz + wca * caz
    ql = math.sqrt(qx * qx + qy * qy + qz * qz)
    if not ql > 0.0:
        return abx, aby, abz
    return qx / ql, qy / ql, qz / ql


@njit_inline
def _sub(pos, i, j, c, n):
    """((V_j - V_i) x (C - V_i)).n."""
    ax, ay, az = pos[j, 0] - pos[i, 0], pos[j, 1] - pos[i, 1], pos[j, 2] - pos[i, 2]
    bx, by, bz = c[0] - pos[i, 0], c[1] - pos[i, 1], c[2] - pos[i, 2]
    return (ay * bz - az * by) * n[0] + (az * bx - ax * bz) * n[1] + (ax * by - ay * bx) * n[2]


@njit_inline
def barycentrics(tri, c):
    """The barycentrics of point C's foot on the triangle's plane."""
    n = tri.n
    nn = n[0] * n[0] + n[1] * n[1] + n[2] * n[2]
    la = _sub(tri.pos, tri.ib, tri.ic, c, n) / nn
    lb = _sub(tri.pos, tri.ic, tri.ia, c, n) / nn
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
    pos, n = tri.pos, tri.n
    nn = n[0] * n[0] + n[1] * n[1] + n[2] * n[2]
    for _ in range(CURVE_STEPS):
        c = (o[0] + s * d[0], o[1] + s * d[1], o[2] + s * d[2])
        f = ((c[0] - pos[tri.ia, 0]) * n[0] + (c[1] - pos[tri.ia, 1]) * n[1]
             + (c[2] - pos[tri.ia, 2]) * n[2]) / nn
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
