"""Parametric surface kinds: evaluation at (u, v) and the rigid transform.

Every function here is vectorised numpy in float64.  The ``*_eval``
functions take arrays ``u`` and ``v`` that broadcast against each other
(any shape ``S``) and return object-space positions and unit normals of shape
``S + (3,)``.  They follow docs/scene-format.md "Surface kinds and their (u, v)
parameters"; ``docs/surfaces.md`` is the user-facing summary.  Building
watertight grids from them (seams, poles, shared box edges) is the job of
:mod:`engine.kinds.tessellate`.

The transform of docs/scene-format.md (scale, then the ``quaternion``, then
rotate about x, y, z, both around the pivot, then translate) is written as
one affine map ``P' = M P + offset`` with ``M = R S``, ``R = Rz Ry Rx Q``
and ``offset = pivot - R pivot + translate`` (the same as
``pivot + R (S P - pivot) + translate``), applied
component by component with the same expression for every point, so that
bit-identical inputs give bit-identical outputs.
"""

from __future__ import annotations

import math

import numpy as np

TAU = 2.0 * math.pi

# -- small vector helpers (elementwise, so results never depend on layout) ----


def _vec3(x) -> np.ndarray:
    return np.asarray(x, dtype=np.float64).reshape(3)


def _dot(a, b):
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def _cross(a, b):
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    a, b = np.broadcast_arrays(a, b)
    out = np.empty(a.shape, dtype=np.float64)
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def _norm(a):
    return np.sqrt(_dot(a, a))


#: Lengths outside [TINY, HUGE] are measured on the vector scaled to its
#: largest component first: their squares would underflow or overflow.
TINY, HUGE = 1e-100, 1e100


def _normalize(a):
    """Unit vectors along ``a`` (..., 3), at any finite scale; zero vectors stay zero."""
    a = np.asarray(a, dtype=np.float64)
    n = _norm(a)
    extreme = ~((n >= TINY) & (n <= HUGE))
    if extreme.any():
        big = np.max(np.abs(a), axis=-1, keepdims=True)
        a = np.where(extreme[..., None], a / np.where(big > 0.0, big, 1.0), a)
        n = _norm(a)
    safe = np.where(n > 0.0, n, 1.0)
    return a / safe[..., None]


def _full(shape, vec):
    return np.broadcast_to(_vec3(vec), tuple(shape) + (3,)).copy()


# -- the axis frame -------------------------------------------------------------


def axis_frame(a):
    """The frame that "around an axis" starts from (docs/scene-format.md).

    ``ahat = a / |a|``; ``h = (1, 0, 0)`` if ``|ahat_x| <= 0.9`` else
    ``(0, 0, -1)``; ``e0 = normalize(h - (h . ahat) ahat)``;
    ``e1 = ahat x e0``.  Going around the axis at parameter u is
    ``rho(u) = cos(2 pi u) e0 + sin(2 pi u) e1``, so u = 0 is at ``e0`` and
    u increases counter-clockwise seen from the tip of ``a`` (right-handed).
    For ``a = +y`` this gives ``e0 = +x``, ``e1 = -z``, the sphere's phi.

    Parameters
    ----------
    a : array_like of shape (3,)
        The axis; non-zero.

    Returns
    -------
    e0, e1, ahat : ndarray of shape (3,), float64
        A right-handed orthonormal frame (``e0 x e1 = ahat``).
    """
    a = _vec3(a)
    if not (np.all(np.isfinite(a)) and np.any(a != 0.0)):
        raise ValueError(f"axis must be a finite non-zero vector, got {a.tolist()}")
    ahat = _normalize(a)
    h = np.array([1.0, 0.0, 0.0]) if abs(ahat[0]) <= 0.9 else np.array([0.0, 0.0, -1.0])
    e0 = h - float(_dot(h, ahat)) * ahat
    e0 = e0 / float(_norm(e0))
    e1 = _cross(ahat, e0)
    return e0, e1, ahat


def around(e0, e1, u):
    """``rho(u) = cos(2 pi u) e0 + sin(2 pi u) e1``.

    Parameters
    ----------
    e0, e1 : array_like of shape (3,)
    u : array_like of shape S

    Returns
    -------
    ndarray of shape S + (3,), float64
    """
    u = np.asarray(u, dtype=np.float64)
    c = np.cos(TAU * u)[..., None]
    s = np.sin(TAU * u)[..., None]
    return c * _vec3(e0) + s * _vec3(e1)


# -- kinds ----------------------------------------------------------------------


def sphere_eval(center, radius, u, v):
    """Sphere: phi = 2 pi u, theta = pi v,
    P = center + radius (sin(theta) cos(phi), cos(theta), -sin(theta) sin(phi)).

    v = 0 is the north pole (+y).  Normal (P - center) / radius.

    Parameters
    ----------
    center : array_like of shape (3,)
    radius : float
    u, v : array_like, broadcasting to shape S

    Returns
    -------
    positions, normals : ndarray of shape S + (3,), float64
    """
    u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
    phi = TAU * u
    theta = math.pi * v
    st = np.sin(theta)
    d = np.stack([st * np.cos(phi), np.cos(theta), -(st * np.sin(phi))], axis=-1)
    return _vec3(center) + float(radius) * d, _normalize(d)


def rectangle_eval(corner, edge_u, edge_v, u, v):
    """Rectangle: P = corner + u edge_u + v edge_v; N = normalize(edge_u x edge_v).

    Parameters
    ----------
    corner, edge_u, edge_v : array_like of shape (3,)
    u, v : array_like, broadcasting to shape S

    Returns
    -------
    positions, normals : ndarray of shape S + (3,), float64
    """
    u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
    eu, ev = _vec3(edge_u), _vec3(edge_v)
    p = _vec3(corner) + u[..., None] * eu + v[..., None] * ev
    return p, _full(u.shape, _normalize(_cross(eu, ev)))


#: Box faces in patch order: (name, corner sign, edge_u axis and sign,
#: edge_v axis and sign); edge_u x edge_v is the outward normal.
BOX_FACES = (
    ("+x", (+1, -1, +1), (2, -1), (1, +1)),
    ("-x", (-1, -1, -1), (2, +1), (1, +1)),
    ("+y", (-1, +1, +1), (0, +1), (2, -1)),
    ("-y", (-1, -1, -1), (0, +1), (2, +1)),
    ("+z", (-1, -1, +1), (0, +1), (1, +1)),
    ("-z", (+1, -1, -1), (0, -1), (1, +1)),
)


def box_faces(center, size):
    """The six faces of a box as rectangles, in patch order +x, -x, +y, -y, +z, -z.

    Parameters
    ----------
    center : array_like of shape (3,)
    size : array_like of shape (3,)
        Side lengths (sx, sy, sz), each > 0.

    Returns
    -------
    list of 6 tuples (corner, edge_u, edge_v), each ndarray of shape (3,), float64
        u runs along edge_u, v along edge_v; edge_u x edge_v points outwards.
    """
    c, s = _vec3(center), _vec3(size)
    h = s / 2.0
    faces = []
    for _name, sign, (au, su), (av, sv) in BOX_FACES:
        corner = c + np.asarray(sign, np.float64) * h
        eu = np.zeros(3)
        ev = np.zeros(3)
        eu[au] = su * s[au]
        ev[av] = sv * s[av]
        faces.append((corner, eu, ev))
    return faces


def disk_eval(center, normal, radius, u, v):
    """Disk: P = center + v radius rho(u) with the frame of ``normal``; N = normal.

    Parameters
    ----------
    center, normal : array_like of shape (3,)
    radius : float
    u, v : array_like, broadcasting to shape S

    Returns
    -------
    positions, normals : ndarray of shape S + (3,), float64
    """
    u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
    e0, e1, ahat = axis_frame(normal)
    p = _vec3(center) + (v * float(radius))[..., None] * around(e0, e1, u)
    return p, _full(u.shape, ahat)


def cylinder_side_eval(base, axis, radius, u, v):
    """Cylinder side: P = base + v axis + radius rho(u); outward N = rho(u).

    Parameters
    ----------
    base, axis : array_like of shape (3,)
    radius : float
    u, v : array_like, broadcasting to shape S

    Returns
    -------
    positions, normals : ndarray of shape S + (3,), float64
    """
    u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
    e0, e1, _ = axis_frame(axis)
    rho = around(e0, e1, u)
    p = _vec3(base) + v[..., None] * _vec3(axis) + float(radius) * rho
    return p, _normalize(rho)


def cylinder_cap_eval(base, axis, radius, top, u, v):
    """Cylinder cap: a disk with the side's rho(u) (so the rims meet), v centre -> rim.

    The bottom cap is centred on ``base`` with normal -ahat, the top cap on
    ``base + axis`` with normal +ahat.

    Parameters
    ----------
    base, axis : array_like of shape (3,)
    radius : float
    top : bool
    u, v : array_like, broadcasting to shape S

    Returns
    -------
    positions, normals : ndarray of shape S + (3,), float64
    """
    u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
    e0, e1, ahat = axis_frame(axis)
    center = _vec3(base) + _vec3(axis) if top else _vec3(base)
    p = center + (v * float(radius))[..., None] * around(e0, e1, u)
    return p, _full(u.shape, ahat if top else -ahat)


def torus_eval(center, axis, major, minor, u, v):
    """Torus: P = center + (major + minor cos(2 pi v)) rho(u) + minor sin(2 pi v) ahat.

    v = 0 is the outer equator; v = 1/4 the side towards +ahat.  Outward
    normal cos(2 pi v) rho(u) + sin(2 pi v) ahat.

    Parameters
    ----------
    center, axis : array_like of shape (3,)
    major, minor : float
        major > minor > 0.
    u, v : array_like, broadcasting to shape S

    Returns
    -------
    positions, normals : ndarray of shape S + (3,), float64
    """
    u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
    e0, e1, ahat = axis_frame(axis)
    rho = around(e0, e1, u)
    cv = np.cos(TAU * v)[..., None]
    sv = np.sin(TAU * v)[..., None]
    p = _vec3(center) + (float(major) + float(minor) * cv) * rho + (float(minor) * sv) * ahat
    return p, _normalize(cv * rho + sv * ahat)


def _bernstein(t):
    """Cubic Bernstein basis and its derivative at t: two arrays of shape t.shape + (4,)."""
    s = 1.0 - t
    b = np.stack([s * s * s, 3.0 * t * s * s, 3.0 * t * t * s, t * t * t], axis=-1)
    db = np.stack([-3.0 * s * s, 3.0 * s * s - 6.0 * t * s, 6.0 * t * s - 3.0 * t * t,
                   3.0 * t * t], axis=-1)
    return b, db


def _bezier_point_and_derivatives(ctrl, u, v):
    bu, dbu = _bernstein(u)
    bv, dbv = _bernstein(v)
    p = np.einsum("...i,...j,ijk->...k", bu, bv, ctrl)
    pu = np.einsum("...i,...j,ijk->...k", dbu, bv, ctrl)
    pv = np.einsum("...i,...j,ijk->...k", bu, dbv, ctrl)
    return p, pu, pv


def bezier_eval(control, u, v):
    """Bicubic Bezier patch: P = sum_ij B_i(u) B_j(v) control[i][j].

    Normal normalize(dP/du x dP/dv).  Where that cross product vanishes (a
    collapsed edge or corner) the normal is taken from the nearest of a few
    evaluations moved towards the patch centre (0.5, 0.5) by 1e-6, 1e-4,
    1e-2, 0.1, then from the control polygon's diagonals, then +z.

    Parameters
    ----------
    control : array_like of shape (4, 4, 3)
        ``control[i][j]``, i along u, j along v.
    u, v : array_like, broadcasting to shape S

    Returns
    -------
    positions, normals : ndarray of shape S + (3,), float64
    """
    ctrl = np.asarray(control, dtype=np.float64).reshape(4, 4, 3)
    u, v = np.broadcast_arrays(np.asarray(u, np.float64), np.asarray(v, np.float64))
    p, pu, pv = _bezier_point_and_derivatives(ctrl, u, v)
    n = _cross(pu, pv)
    extent = float(np.max(np.ptp(ctrl.reshape(16, 3), axis=0)))
    tol = 1e-14 * extent * extent
    bad = ~(_norm(n) > tol)
    for delta in (1e-6, 1e-4, 1e-2, 0.1):
        if not bad.any():
            break
        ub = u[bad] + delta * np.sign(0.5 - u[bad])
        vb = v[bad] + delta * np.sign(0.5 - v[bad])
        _, pub, pvb = _bezier_point_and_derivatives(ctrl, ub, vb)
        nb = _cross(pub, pvb)
        ok = _norm(nb) > tol
        idx = tuple(ix[ok] for ix in np.nonzero(bad))
        n[idx] = nb[ok]
        bad[idx] = False
    if bad.any():
        fallback = _cross(ctrl[3, 3] - ctrl[0, 0], ctrl[0, 3] - ctrl[3, 0])
        if not float(_norm(fallback)) > tol:
            fallback = np.array([0.0, 0.0, 1.0])
        n[bad] = fallback
    return p, _normalize(n)


# -- hair -------------------------------------------------------------------------


def _dedupe(points):
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    keep = np.ones(len(pts), dtype=bool)
    keep[1:] = np.any(pts[1:] != pts[:-1], axis=1)
    pts = pts[keep]
    if len(pts) < 2:
        raise ValueError("a hair strand needs at least 2 distinct consecutive points")
    return pts


def catmull_rom(points, v):
    """Centripetal Catmull-Rom curve through ``points`` and its derivative in v.

    Centripetal knots (t_{k+1} - t_k = |P_{k+1} - P_k|^0.5, Yuksel et al.
    2011), so the curve has no cusps or self-intersections within a segment.
    The end tangents come from extrapolated ghost points
    ``P_-1 = 2 P_0 - P_1`` and ``P_n = 2 P_{n-1} - P_{n-2}``.  Point k is at
    v = k / (n - 1); inside a segment v is linear in the knot parameter.
    Each segment is evaluated in its cubic Hermite form (equal to the
    Barry-Goldman pyramid).  Consecutive duplicate points are dropped.

    Parameters
    ----------
    points : array_like of shape (n, 3), n >= 2
    v : array_like of shape S, values in [0, 1]

    Returns
    -------
    positions, derivatives : ndarray of shape S + (3,), float64
        C(v) and dC/dv.
    """
    pos, dpos = _catmull_rom_many(_dedupe(points)[None], v)
    return pos[0], dpos[0]


def _catmull_rom_many(pts, v):
    """:func:`catmull_rom` of S strands of n points each at once: ``pts`` (S, n, 3),
    ``v`` of shape V; returns (S,) + V + (3,) arrays.  The arithmetic per
    strand is the same as for one strand alone (elementwise, the knot sums
    along each strand), so the results are the same numbers."""
    n = pts.shape[1]
    ext = np.concatenate([2.0 * pts[:, :1] - pts[:, 1:2], pts, 2.0 * pts[:, -1:] - pts[:, -2:-1]], axis=1)
    seg = np.sqrt(_norm(np.diff(ext, axis=1)))
    knots = np.concatenate([np.zeros((pts.shape[0], 1)), np.cumsum(seg, axis=1)], axis=1)
    # Tangents dC/dt at the n real points (ext index k + 1).
    t0, t1, t2 = knots[:, :-2], knots[:, 1:-1], knots[:, 2:]
    p0, p1, p2 = ext[:, :-2], ext[:, 1:-1], ext[:, 2:]
    m = ((p1 - p0) / (t1 - t0)[..., None] - (p2 - p0) / (t2 - t0)[..., None]
         + (p2 - p1) / (t2 - t1)[..., None])
    v = np.asarray(v, dtype=np.float64)
    x = np.clip(v, 0.0, 1.0) * (n - 1)
    k = np.minimum(np.floor(x).astype(np.intp), n - 2)
    s = (x - k)[..., None]
    dt = (knots[:, k + 2] - knots[:, k + 1])[..., None]
    a, b = pts[:, k], pts[:, k + 1]
    ma, mb = dt * m[:, k], dt * m[:, k + 1]
    s2, s3 = s * s, s * s * s
    pos = ((2 * s3 - 3 * s2 + 1) * a + (s3 - 2 * s2 + s) * ma
           + (-2 * s3 + 3 * s2) * b + (s3 - s2) * mb)
    dpos = ((6 * s2 - 6 * s) * a + (3 * s2 - 4 * s + 1) * ma
            + (-6 * s2 + 6 * s) * b + (3 * s2 - 2 * s) * mb) * (n - 1)
    return pos, dpos


def transport_frames(centres, tangents):
    """Rotation-minimising frames along sampled curves (double reflection).

    Wang, Juttler, Zheng and Liu, "Computation of rotation minimizing frames",
    ACM TOG 27(1), 2008.  The first frame vector is ``axis_frame(T_0)[0]``.

    Parameters
    ----------
    centres : ndarray of shape (S, n, 3), float64
        Curve samples, S curves of n samples each.
    tangents : ndarray of shape (S, n, 3), float64
        Tangent directions at the samples (need not be unit; a zero tangent
        takes its predecessor's, or its successor's for the first).

    Returns
    -------
    r, b, t : ndarray of shape (S, n, 3), float64
        Unit frame vectors with ``r x b = t`` (t the unit tangent).
    """
    x = np.asarray(centres, dtype=np.float64)
    t = _normalize(tangents)
    S, n, _ = x.shape
    # Fill zero tangents from neighbours (forward, then backward for the start).
    for j in range(1, n):
        z = _norm(t[:, j]) == 0.0
        t[z, j] = t[z, j - 1]
    for j in range(n - 2, -1, -1):
        z = _norm(t[:, j]) == 0.0
        t[z, j] = t[z, j + 1]
    r = np.empty_like(x)
    for c in range(S):
        r[c, 0] = axis_frame(t[c, 0])[0]
    for j in range(n - 1):
        ri, ti = r[:, j], t[:, j]
        # reflections in the planes normal to the unit chord, then to the
        # unit difference of tangents (unit: the squared chord of a strand
        # at 1e-154 scene units underflows); a zero one reflects nothing
        u1 = _normalize(x[:, j + 1] - x[:, j])
        rl = ri - 2.0 * _dot(u1, ri)[:, None] * u1
        tl = ti - 2.0 * _dot(u1, ti)[:, None] * u1
        u2 = _normalize(t[:, j + 1] - tl)
        rn = rl - 2.0 * _dot(u2, rl)[:, None] * u2
        # Re-orthogonalise against the tangent so rounding does not drift.
        tn = t[:, j + 1]
        r[:, j + 1] = _normalize(rn - _dot(rn, tn)[:, None] * tn)
    return r, _cross(t, r), t


def hair_tubes(strands, radius, u, v):
    """Tubes of ``radius`` around each strand's Catmull-Rom curve, on a (u, v) grid.

    P = C(v) + radius (cos(2 pi u) r(v) + sin(2 pi u) b(v)), with (r, b) the
    rotation-minimising frame transported along the samples ``v`` (so it
    depends on the sampling, at the level of the curve's discretisation) and
    ``b = T x r``, the same handedness as :func:`axis_frame`.  Outward
    normal cos(2 pi u) r + sin(2 pi u) b.  The tube is open at both ends.

    Parameters
    ----------
    strands : sequence of array_like of shape (n_k, 3), n_k >= 2
    radius : float
    u : array_like of shape (A,)
        Around the tube.
    v : array_like of shape (B,)
        Along the strand (root 0, tip 1), increasing.

    Returns
    -------
    positions, normals : ndarray of shape (len(strands), A, B, 3), float64
    """
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    pts = [_dedupe(s) for s in strands]
    centres = np.empty((len(pts), v.size, 3))
    tangents = np.empty((len(pts), v.size, 3))
    by_length: dict[int, list[int]] = {}
    for k, p in enumerate(pts):
        by_length.setdefault(len(p), []).append(k)
    for idx in by_length.values():  # strands of equal length in one vectorised pass
        centres[idx], tangents[idx] = _catmull_rom_many(np.stack([pts[k] for k in idx]), v)
    r, b, _ = transport_frames(centres, tangents)
    cu = np.cos(TAU * u)[None, :, None, None]
    su = np.sin(TAU * u)[None, :, None, None]
    normals = cu * r[:, None] + su * b[:, None]
    positions = centres[:, None] + float(radius) * normals
    return positions, _normalize(normals)


# -- transform -------------------------------------------------------------------


def _cos_sin_degrees(angle):
    """cos and sin of an angle in degrees, exact at multiples of 90."""
    a = float(angle)
    q = a / 90.0
    if q == round(q):
        return ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))[int(round(q)) % 4]
    r = math.radians(a)
    return math.cos(r), math.sin(r)


def rotation_matrix(rotate):
    """R = Rz Ry Rx for ``rotate`` = (ax, ay, az) degrees (right-handed).

    Parameters
    ----------
    rotate : array_like of shape (3,)

    Returns
    -------
    ndarray of shape (3, 3), float64
    """
    (cx, sx), (cy, sy), (cz, sz) = (_cos_sin_degrees(a) for a in _vec3(rotate))
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]])
    ry = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
    rz = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    return rz @ ry @ rx


#: The quaternion (x, y, z, w) of no rotation: a surface's default.
IDENTITY_QUATERNION = (0.0, 0.0, 0.0, 1.0)


def quaternion_matrix(q):
    """The rotation of quaternion ``q`` = (x, y, z, w), any non-zero length.

    ``R = I + s (w [v]x + [v]x^2)`` with ``s = 2 / |q|^2`` (v = (x, y, z)):
    the rotation by the angle 2 atan2(|v|, w) about v, the same for q and
    any multiple of it (glTF's ``rotation``, docs/scene-format.md).

    Parameters
    ----------
    q : array_like of shape (4,)

    Returns
    -------
    ndarray of shape (3, 3), float64
    """
    x, y, z, w = (float(c) for c in q)
    s = 2.0 / (x * x + y * y + z * z + w * w)
    return np.array([
        [1.0 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
        [s * (x * y + z * w), 1.0 - s * (x * x + z * z), s * (y * z - x * w)],
        [s * (x * z - y * w), s * (y * z + x * w), 1.0 - s * (x * x + y * y)]])


def surface_rotation(surface):
    """R = Rz Ry Rx Q of a surface: its ``quaternion`` first, then ``rotate``
    (exactly ``rotation_matrix(rotate)`` when the quaternion is the identity).

    Returns
    -------
    ndarray of shape (3, 3), float64
    """
    rot = rotation_matrix(surface.rotate)
    q = tuple(getattr(surface, "quaternion", IDENTITY_QUATERNION))
    if q == IDENTITY_QUATERNION:
        return rot
    return rot @ quaternion_matrix(q)


def _scale3(surface):
    s = np.asarray(surface.scale, dtype=np.float64)
    return np.broadcast_to(s, (3,)).astype(np.float64) if s.ndim == 0 else _vec3(s)


def _is_identity(surface):
    return (np.all(_scale3(surface) == 1.0) and np.all(_vec3(surface.rotate) == 0.0)
            and np.all(_vec3(surface.translate) == 0.0)
            and tuple(getattr(surface, "quaternion", IDENTITY_QUATERNION)) == IDENTITY_QUATERNION)


def affine(surface):
    """The surface's transform as ``P' = M P + offset``.

    Parameters
    ----------
    surface : engine.scene.Surface
        Uses ``scale`` (number or 3 numbers), ``quaternion``, ``rotate``
        (degrees), ``translate`` and ``pivot``.

    Returns
    -------
    M : ndarray of shape (3, 3), float64
        ``R S`` (R = :func:`surface_rotation`).
    offset : ndarray of shape (3,), float64
        ``pivot - R pivot + translate``.
    """
    rot = surface_rotation(surface)
    pivot = _vec3(surface.pivot)
    m = rot * _scale3(surface)[None, :]
    offset = (pivot - _apply_linear(rot, pivot)) + _vec3(surface.translate)
    return m, offset


def _apply_linear(m, p):
    p = np.asarray(p, dtype=np.float64)
    out = np.empty(p.shape, dtype=np.float64)
    for k in range(3):
        out[..., k] = m[k, 0] * p[..., 0] + m[k, 1] * p[..., 1] + m[k, 2] * p[..., 2]
    return out


def transform_points(surface, points):
    """Object-space points -> world: ``pivot + R (S P - pivot) + translate``.

    S = diag(scale), R = Rz Ry Rx Q (the quaternion first, then rotate
    degrees about x, then y, then z).  The same elementwise expression is used for every point, so equal
    input points give bit-identical outputs.  An identity transform returns
    an exact copy.

    Parameters
    ----------
    surface : engine.scene.Surface
    points : array_like of shape (..., 3)

    Returns
    -------
    ndarray of shape (..., 3), float64
    """
    p = np.asarray(points, dtype=np.float64)
    if _is_identity(surface):
        return p.copy()
    m, offset = affine(surface)
    out = _apply_linear(m, p)
    out += offset
    return out


def transform_normals(surface, normals):
    """Object-space normals -> world: ``normalize(R (N / scale))``.

    Parameters
    ----------
    surface : engine.scene.Surface
    normals : array_like of shape (..., 3)

    Returns
    -------
    ndarray of shape (..., 3), float64
        Unit normals (an identity transform returns an exact copy).
    """
    n = np.asarray(normals, dtype=np.float64)
    if _is_identity(surface):
        return n.copy()
    m = surface_rotation(surface) / _scale3(surface)[None, :]
    return _normalize(_apply_linear(m, n))


def inverse_transform_points(surface, points):
    """World points -> object space: ``S^-1 R^T (P' - offset)``.

    Parameters
    ----------
    surface : engine.scene.Surface
    points : array_like of shape (..., 3)

    Returns
    -------
    ndarray of shape (..., 3), float64
    """
    p = np.asarray(points, dtype=np.float64)
    if _is_identity(surface):
        return p.copy()
    _, offset = affine(surface)
    return inverse_transform_directions(surface, p - offset)


def inverse_transform_directions(surface, directions):
    """World directions -> object space: ``S^-1 R^T d``, not normalised.

    A ray o + t d in world space maps to o' + t d' in object space with the
    same t.

    Parameters
    ----------
    surface : engine.scene.Surface
    directions : array_like of shape (..., 3)

    Returns
    -------
    ndarray of shape (..., 3), float64
    """
    d = np.asarray(directions, dtype=np.float64)
    if _is_identity(surface):
        return d.copy()
    minv = surface_rotation(surface).T / _scale3(surface)[:, None]
    return _apply_linear(minv, d)
