"""numba side of shadows from light stores (docs/scene-format.md "Shadows").

Every light's view of the scene is a point store like the camera's
(:mod:`engine.trace.shadow` builds it by the same back-projection): one *face*
for a directional light (orthographic, along the light), six for a point
light (perspective, a cube around it).  All faces of all lights are stacked
in one store of R x (R * faces) pixels: face f's pixel (i, j) is store
pixel (f R + j) R + i.

The visibility of light k from a shaded point P (:func:`store_visibility`,
registered as :func:`engine.trace.shade.light_visibility` for
:class:`LightStoreArrays`)
reads the sequence of the light pixel P projects into: every stored point
nearer the light than P, by more than the depth bias, multiplies the
visibility by 1 - its surface's opacity.

Depth bias.  A stored point e is the centre sample of its light pixel; the
plane of e's triangle, through the pixel, has depths within e's depth +-
``spread(e)``, the first-order depth change over half a pixel in each axis
(:func:`_spread`, from e's normal).  P lies in that pixel, so P on e's own
plane is never shadowed by e (no acne), and an occluder is lost only where
its plane passes within one light pixel of P (contact shadows stay within
a light pixel).  P's own spread is added for creases (P on the next
triangle of a bent surface), and both are capped at :data:`SPREAD_CAP_PIXELS`
pixel footprints (a plane seen edge-on by the light, where P's light term
is near zero anyway).

Within a light pixel.  That answer places an occluder's edge only to a
light pixel, and loses an occluder whose plane passes within the bias of P
(a contact shadow).  So the lookup also reads the 2 x 2 light pixels whose
centres surround P's ray, and keeps the answer only where they agree: each
gives the same product over its points nearer than P by more than their
band (:func:`_band`: twice the spreads, P's ray being within a pixel of
each centre), and none holds a point of another orientation than P's
within its band.  Elsewhere, near an edge of occlusion or a contact
(:func:`_exact_visibility`), the visibility is the product over the
triangles P's light ray crosses of 1 - their surface's opacity, each
triangle once: the triangles of those pixels' points, or up to
:data:`WALK` edge neighbours away from one (:func:`_crossing`), but P's own
surface (a plane within a light pixel of P, facing nearly as P does).
"""

import math
from typing import NamedTuple

import numpy as np
from numba.extending import overload

from engine.store._curved_kernels import sub_area as _sub_area
from engine.jit import OVERLOAD_OPTIONS, njit, njit_force, njit_inline, njit_sub
from engine.trace.shade import light_visibility

# face table columns (float64)
F_KIND, F_OX, F_OY, F_OZ = range(4)  # kind: ORTHO or PERSPECTIVE; origin (the light's position)
F_RX, F_RY, F_RZ, F_UX, F_UY, F_UZ, F_FX, F_FY, F_FZ = range(4, 13)  # basis rows right, up, forward
F_CX, F_CY, F_HALF = range(13, 16)  # orthographic window: centre (right, up) and half its side
F_A, F_S = range(16, 18)  # half-width of the face on its plane z = 1, and its pixel size there
FACE_COLS = 18
ORTHO, PERSPECTIVE = 0.0, 1.0
#: Light pixels per side of the groups light-store reads are recorded in.
READ_GROUP = 32
#: Largest depth bias of one point, in light pixel footprints.
SPREAD_CAP_PIXELS = 8.0
#: Relative float rounding allowance of a stored depth (float32 points).
DEPTH_EPS = 1e-6
#: A triangle's plane within a light pixel of P whose normal's cosine with
#: P's is above sqrt(OWN_COS2) is P's own surface to the exact lookup.
OWN_COS2 = 0.81
#: Edge neighbours the exact lookup walks (as the surfel hit test's WALK).
WALK = 4


class LightStoreArrays(NamedTuple):
    """The light stores as the kernels read them (:class:`engine.trace.shadow.ShadowStores`).

    Attributes
    ----------
    seq, seq_start, seq_len : ndarray
        The stacked faces' sequences (as in ``engine.trace.refract.StoreArrays``).
    z : ndarray of shape (N,), float32 or float64
        Per point: depth along its face's forward axis.
    nrm : ndarray of shape (N, 3)
        Unit normal.
    sid : ndarray of shape (N,), int32
        Surface index.
    tri : ndarray of shape (N,), int32
        The point's triangle in its surface's mesh (a row of ``mesh``
        after ``mesh.tri_off[sid]``).
    opacity : ndarray of shape (S,), float64
        Per surface, its material's opacity.
    faces : ndarray of shape (F, FACE_COLS), float64
    light_face : ndarray of shape (L, 2), int64
        Light k's first face and its number of faces (0: no shadows from k).
    R : int
        Pixels per side of a face.
    bit0 : int
        The read sets' bit of the first light-store group (the camera
        store's groups come first).
    mesh : engine.store.meshpool.MeshTable
        Every stored surface's triangles (the renderer's mesh pool), where
        the lookup locates an occluder's edge within a light pixel.
    """

    seq: np.ndarray
    seq_start: np.ndarray
    seq_len: np.ndarray
    z: np.ndarray
    nrm: np.ndarray
    sid: np.ndarray
    tri: np.ndarray
    opacity: np.ndarray
    faces: np.ndarray
    light_face: np.ndarray
    R: int
    bit0: int
    mesh: tuple


@njit_inline
def _face_coords(faces, f, px, py, pz):
    """P in face f: (x, y) on its plane z = 1 (orthographic: the window
    scaled to [-1, 1]), depth along its forward axis, and the world size
    of a pixel at that depth."""
    if faces[f, F_KIND] == ORTHO:
        qx = faces[f, F_RX] * px + faces[f, F_RY] * py + faces[f, F_RZ] * pz
        qy = faces[f, F_UX] * px + faces[f, F_UY] * py + faces[f, F_UZ] * pz
        qz = faces[f, F_FX] * px + faces[f, F_FY] * py + faces[f, F_FZ] * pz
        half = faces[f, F_HALF]
        return (qx - faces[f, F_CX]) / half, (qy - faces[f, F_CY]) / half, qz, half * faces[f, F_S]
    dx = px - faces[f, F_OX]
    dy = py - faces[f, F_OY]
    dz = pz - faces[f, F_OZ]
    qx = faces[f, F_RX] * dx + faces[f, F_RY] * dy + faces[f, F_RZ] * dz
    qy = faces[f, F_UX] * dx + faces[f, F_UY] * dy + faces[f, F_UZ] * dz
    qz = faces[f, F_FX] * dx + faces[f, F_FY] * dy + faces[f, F_FZ] * dz
    return qx / qz, qy / qz, qz, qz * faces[f, F_S]


@njit_inline
def _spread(faces, f, x, y, w, nx, ny, nz):
    """Depth change of the plane with normal n over half a pixel (footprint
    w) in each axis, seen along face f's ray through (x, y): 0.5 w
    (|n.r| + |n.u|) / |n.d|, d = (x, y, 1) in face coordinates (orthographic:
    d = (0, 0, 1)); at most :data:`SPREAD_CAP_PIXELS` footprints."""
    nr = faces[f, F_RX] * nx + faces[f, F_RY] * ny + faces[f, F_RZ] * nz
    nu = faces[f, F_UX] * nx + faces[f, F_UY] * ny + faces[f, F_UZ] * nz
    nf = faces[f, F_FX] * nx + faces[f, F_FY] * ny + faces[f, F_FZ] * nz
    nd = nf if faces[f, F_KIND] == ORTHO else nr * x + nu * y + nf
    lateral = 0.5 * (abs(nr) + abs(nu))
    cap = SPREAD_CAP_PIXELS
    if lateral >= cap * abs(nd):
        return cap * w
    return w * lateral / abs(nd)


@njit_inline
def _light_face(ls, k, px, py, pz):
    """The face of light k that sees P (a point light: the cube face of
    the largest component of P - position), or -1 if it has none."""
    f0 = ls.light_face[k, 0]
    nf = ls.light_face[k, 1]
    if nf == 0:
        return -1
    if nf == 1:
        return f0
    faces = ls.faces
    dx = px - faces[f0, F_OX]
    dy = py - faces[f0, F_OY]
    dz = pz - faces[f0, F_OZ]
    ax, ay, az = abs(dx), abs(dy), abs(dz)
    if ax >= ay and ax >= az:
        return f0 + (1 if dx < 0.0 else 0)
    if ay >= az:
        return f0 + 2 + (1 if dy < 0.0 else 0)
    return f0 + 4 + (1 if dz < 0.0 else 0)


@njit_inline
def mark_bit(row, bit):
    """Set bit ``bit`` of the bitset ``row`` (uint64 words, little-endian bits)."""
    row[bit >> 6] |= np.uint64(1) << np.uint64(bit & 63)


@njit_sub
def _crossing(mesh, T, p, d, tmin, tmax, n, near):
    """The triangle (a row of ``mesh``) that P's light ray P + lam d,
    tmin < lam < tmax, crosses: ``T`` or one up to :data:`WALK` edge
    neighbours away (``mesh.adj``, across the edge the crossing of the last
    one's plane lies beyond: a facet seen edge-on by the light covers no
    light pixel centre); (-1, 0) if none.  A plane within ``near`` of P
    with its normal within about 25 degrees of n's is P's own surface
    (a curved triangle's point lies off its facet): no crossing."""
    px, py, pz = p
    dx, dy, dz = d
    nx, ny, nz = n
    mv = mesh.v
    for _ in range(WALK + 1):
        ia, ib, ic = mesh.t[T, 0], mesh.t[T, 1], mesh.t[T, 2]
        fx, fy, fz = mesh.n[T, 0], mesh.n[T, 1], mesh.n[T, 2]
        nn = fx * fx + fy * fy + fz * fz
        if nn == 0.0:
            return -1, 0.0
        h = (mv[ia, 0] - px) * fx + (mv[ia, 1] - py) * fy + (mv[ia, 2] - pz) * fz
        c = nx * fx + ny * fy + nz * fz
        if h * h < near * near * nn and c * c > OWN_COS2 * nn:
            return -1, 0.0
        den = dx * fx + dy * fy + dz * fz
        if den == 0.0:
            return -1, 0.0
        lam = h / den
        if not (lam > tmin and lam < tmax):
            return -1, 0.0
        cx = px + lam * dx
        cy = py + lam * dy
        cz = pz + lam * dz
        la = _sub_area(mv, ib, ic, cx, cy, cz, fx, fy, fz)
        lb = _sub_area(mv, ic, ia, cx, cy, cz, fx, fy, fz)
        lc = nn - la - lb
        if la >= 0.0 and lb >= 0.0 and lc >= 0.0:
            return T, lam
        T = mesh.adj[T, 0 if la <= lb and la <= lc else (1 if lb <= lc else 2)]
        if T < 0:
            return -1, 0.0
    return -1, 0.0


@njit_force
def _band(ls, faces, face, x, y, w, s, zp, spread_p, eps, e):
    """Depth of stored point e and half the width of the band around P's
    depth within which e's plane may pass P's light ray in the 2 x 2
    pixels around it (twice the spreads: P's ray is within a pixel of each
    centre)."""
    ze = np.float64(ls.z[e])
    we = w if faces[face, F_KIND] == ORTHO else ze * s
    se = _spread(faces, face, x, y, we, np.float64(ls.nrm[e, 0]), np.float64(ls.nrm[e, 1]),
                 np.float64(ls.nrm[e, 2]))
    return ze, se, 2.0 * (spread_p + se) + eps, 2.0 * (spread_p + SPREAD_CAP_PIXELS * we) + eps


@njit_sub
def _exact_visibility(ls, block, p, n, x, y, w, zp, spread_p, eps, near):
    """Visibility from the crossings of P's light ray with the triangles of
    the points stored in the 2 x 2 light pixels ``block`` (face, i0, j0,
    and the pixels' count in each axis) within their bands (:func:`_band`),
    each triangle counted once: a crossing is counted by the first
    candidate (in reading order) that reaches it."""
    face, i0, j0, ni, nj = block
    faces = ls.faces
    mesh = ls.mesh
    R = ls.R
    s = faces[face, F_S]
    px, py, pz = p
    if faces[face, F_KIND] == ORTHO:
        d = (-faces[face, F_FX], -faces[face, F_FY], -faces[face, F_FZ])
        tmax = math.inf
        tmin = eps
    else:
        d = (faces[face, F_OX] - px, faces[face, F_OY] - py, faces[face, F_OZ] - pz)
        tmax = 1.0
        tmin = eps / max(math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]), 1e-300)
    vis = 1.0
    for c in range(ni * nj):
        pix = (face * R + j0 + c // ni) * R + i0 + c % ni
        s0 = ls.seq_start[pix]
        for q in range(ls.seq_len[pix]):
            e = ls.seq[s0 + q]
            ze, se, band, stop = _band(ls, faces, face, x, y, w, s, zp, spread_p, eps, e)
            if ze >= zp + stop:
                break
            if ze >= zp + band:
                continue
            sid = ls.sid[e]
            row = mesh.tri_off[sid] + ls.tri[e]
            T, lam = _crossing(mesh, row, p, d, tmin, tmax, n, near)
            if T < 0:
                continue
            # counted already by an earlier candidate?  (the same triangle, or one walking to T)
            seen = False
            for c2 in range(c + 1):
                pix2 = (face * R + j0 + c2 // ni) * R + i0 + c2 % ni
                s2 = ls.seq_start[pix2]
                for q2 in range(ls.seq_len[pix2] if c2 < c else q):
                    e2 = ls.seq[s2 + q2]
                    if ls.sid[e2] != sid:
                        continue
                    z2, _, band2, stop2 = _band(ls, faces, face, x, y, w, s, zp, spread_p, eps, e2)
                    if z2 >= zp + stop2:
                        break
                    if z2 >= zp + band2:
                        continue
                    row2 = mesh.tri_off[sid] + ls.tri[e2]
                    if row2 == row or _crossing(mesh, row2, p, d, tmin, tmax, n, near)[0] == T:
                        seen = True
                        break
                if seen:
                    break
            if not seen:
                vis *= 1.0 - ls.opacity[sid]
                if vis <= 0.0:
                    return 0.0
    return vis


@njit_force
def store_visibility(occ, reads, k, p, n):
    """Visibility of light k from P (normal n): see the module's docstring
    (the implementation of ``light_visibility`` for :class:`LightStoreArrays`);
    the light-store groups read are marked in ``reads``."""
    ls = occ
    px, py, pz = p
    face = _light_face(ls, k, px, py, pz)
    if face < 0:
        return 1.0
    faces = ls.faces
    x, y, zp, w = _face_coords(faces, face, px, py, pz)
    if not zp > 0.0 and faces[face, F_KIND] != ORTHO:
        return 1.0
    R = ls.R
    a = faces[face, F_A]
    s = faces[face, F_S]
    fu = (x + a) / s
    fv = (a - y) / s
    if not (fu >= 0.0 and fv >= 0.0 and fu <= R and fv <= R):  # outside the face (or NaN)
        return 1.0
    i = min(int(fu), R - 1)
    j = min(int(fv), R - 1)
    # the 2 x 2 pixels whose centres surround P's ray (fewer at the face's border)
    i0 = max(int(math.floor(fu - 0.5)), 0)
    j0 = max(int(math.floor(fv - 0.5)), 0)
    ni = min(i0 + 2, R) - i0
    nj = min(j0 + 2, R) - j0
    groups = (R + READ_GROUP - 1) // READ_GROUP
    for c in range(ni * nj):
        lrow = face * R + j0 + c // ni
        mark_bit(reads, ls.bit0 + (lrow // READ_GROUP) * groups + (i0 + c % ni) // READ_GROUP)
    eps = DEPTH_EPS * (abs(zp) + w * R)
    nx, ny, nz = n
    spread_p = _spread(faces, face, x, y, w, nx, ny, nz)
    bias_p = spread_p + eps
    lo = spread_p + eps  # no point at zp - lo or beyond is counted by either rule
    ortho = faces[face, F_KIND] == ORTHO
    # P's own pixel's answer (every point nearer the light by more than the depth bias), and
    # whether the 2 x 2 pixels agree on it: each pixel's points nearer by more than their
    # band (:func:`_band`), and no point of another orientation than P's within it
    vis = 1.0
    first = -1.0
    doubt = False
    for c in range(ni * nj):
        bi = i0 + c % ni
        bj = j0 + c // ni
        own = bi == i and bj == j
        pix = (face * R + bj) * R + bi
        s0 = ls.seq_start[pix]
        vq = 1.0
        for q in range(ls.seq_len[pix]):
            e = ls.seq[s0 + q]
            ze = np.float64(ls.z[e])
            if ze >= zp - lo:
                # not counted by either rule: only a point of another orientation in its band matters
                if ze >= zp + 2.0 * lo + 2.0 * SPREAD_CAP_PIXELS * (w if ortho else ze * s):
                    break  # beyond every band (the largest spread)
                dn = nx * np.float64(ls.nrm[e, 0]) + ny * np.float64(ls.nrm[e, 1]) + nz * np.float64(ls.nrm[e, 2])
                if dn * dn < OWN_COS2 and ze < zp + _band(ls, faces, face, x, y, w, s, zp, spread_p, eps, e)[2]:
                    doubt = True
                continue
            ze, se, band, stop = _band(ls, faces, face, x, y, w, s, zp, spread_p, eps, e)
            if own and ze < zp - bias_p - se:
                vis *= 1.0 - ls.opacity[ls.sid[e]]
            if ze < zp - band:
                vq *= 1.0 - ls.opacity[ls.sid[e]]
                if vq <= 0.0:
                    break
            elif ze < zp + band:
                dn = nx * np.float64(ls.nrm[e, 0]) + ny * np.float64(ls.nrm[e, 1]) + nz * np.float64(ls.nrm[e, 2])
                if dn * dn < OWN_COS2:
                    doubt = True
        if own and vq != vis:
            doubt = True
        if first < 0.0:
            first = vq
        elif vq != first:
            doubt = True
    if not doubt:
        return vis
    return _exact_visibility(ls, (face, i0, j0, ni, nj), p, n, x, y, w, zp, spread_p, eps, w)


@njit
def surface_bounds(pos, sid, basis, out):
    """Per surface s, the (min, max) of P.r and of P.u (rows 0 and 1 of
    ``basis``) over the points with sid == s (free slots have -1), into row s
    of ``out`` (S, 4) float64, which starts at (inf, -inf, inf, -inf).  The
    same arithmetic as ``engine.trace.shadow.ShadowStores._receiver_bounds``."""
    for q in range(pos.shape[0]):
        k = sid[q]
        if k < 0 or k >= out.shape[0]:
            continue
        px = np.float64(pos[q, 0])
        py = np.float64(pos[q, 1])
        pz = np.float64(pos[q, 2])
        x = px * basis[0, 0] + py * basis[0, 1] + pz * basis[0, 2]
        y = px * basis[1, 0] + py * basis[1, 1] + pz * basis[1, 2]
        out[k, 0] = min(out[k, 0], x)
        out[k, 1] = max(out[k, 1], x)
        out[k, 2] = min(out[k, 2], y)
        out[k, 3] = max(out[k, 3], y)


@njit
def light_depths(pos, fx, fy, fz, z):
    """Depth along the unit forward axis (fx, fy, fz) of each position (an
    orthographic face's points: their back-projected z is the plane z = 1)."""
    for q in range(pos.shape[0]):
        z[q] = np.float64(pos[q, 0]) * fx + np.float64(pos[q, 1]) * fy + np.float64(pos[q, 2]) * fz


@overload(light_visibility, inline="always", jit_options=OVERLOAD_OPTIONS)
def _light_store_visibility(occ, reads, k, p, n):
    if getattr(occ, "instance_class", None) is LightStoreArrays:
        return lambda occ, reads, k, p, n: store_visibility(occ, reads, k, p, n)
    return None
