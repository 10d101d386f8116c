"""``kind = "hair"``: strands (polylines) and a radius: a tube around each strand's curve.

Each strand's curve is the centripetal Catmull-Rom curve through its points
(:func:`catmull_rom`); the tube of ``radius`` around it follows a
rotation-minimising frame (:func:`transport_frames`), u around the tube, v
along the strand from the root (docs/scene-format.md, docs/surfaces.md).
One patch per strand, open at both ends.  The reference tracer traces it as
fine triangles.
"""

from __future__ import annotations

import numpy as np

from engine.kinds.surfaces import (TAU, Kind, KindField, axis_frame, close_u, cross, dot, grid_mesh_size, norm, normalize,
                                   perpendiculars)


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
    seg = np.sqrt(norm(np.diff(ext, axis=1)))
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
    t = normalize(tangents)
    S, n, _ = x.shape
    # Fill zero tangents from neighbours (forward, then backward for the start).
    for j in range(1, n):
        z = norm(t[:, j]) == 0.0
        t[z, j] = t[z, j - 1]
    for j in range(n - 2, -1, -1):
        z = norm(t[:, j]) == 0.0
        t[z, j] = t[z, j + 1]
    r = np.empty_like(x)
    for c in range(S):
        r[c, 0] = axis_frame(t[c, 0])[0]
    for j in range(n - 1):
        ri, ti = r[:, j], t[:, j]
        # reflections in the planes normal to the unit chord, then to the
        # unit difference of tangents (unit: the squared chord of a strand
        # at 1e-154 scene units underflows); a zero one reflects nothing
        u1 = normalize(x[:, j + 1] - x[:, j])
        rl = ri - 2.0 * dot(u1, ri)[:, None] * u1
        tl = ti - 2.0 * dot(u1, ti)[:, None] * u1
        u2 = normalize(t[:, j + 1] - tl)
        rn = rl - 2.0 * dot(u2, rl)[:, None] * u2
        # Re-orthogonalise against the tangent so rounding does not drift.
        tn = t[:, j + 1]
        r[:, j + 1] = normalize(rn - dot(rn, tn)[:, None] * tn)
    return r, cross(t, r), t


def tubes(strands, radius, u, v):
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
    return positions, normalize(normals)


def grids(g, u, v):
    """One grid per strand, u closed."""
    strands = list(g["strands"])
    if not strands:
        return []
    ps, ns = tubes(strands, g["radius"], u, v)
    out = []
    for p, n in zip(ps, ns):
        p, n = np.ascontiguousarray(p), np.ascontiguousarray(n)
        close_u(p, n)
        out.append((p, n))
    return out


def bounds(g):
    """One box per strand segment: the polyline widened by the radius."""
    r = float(g["radius"])
    seg = [np.asarray(s, dtype=np.float64).reshape(-1, 3) for s in g["strands"]]
    a = np.concatenate([p[:-1] for p in seg])
    t = np.concatenate([p[1:] for p in seg]) - a
    keep = np.any(t != 0.0, axis=1)
    a, t = a[keep], t[keep]
    if not len(a):
        return np.zeros((0, 4, 3))
    e0, e1 = perpendiculars(t)
    return np.stack([a - r * (e0 + e1), 2 * r * e0, 2 * r * e1, t], axis=1)


def _shape(strands) -> list[int]:
    return [len(s) for s in strands]


def check_keys(where, g, keys):
    """Keyed strands have the base's number of strands and points per strand
    (they interpolate point by point)."""
    shape = _shape(g["strands"])
    for i, values in enumerate(keys):
        if "strands" in values and _shape(values["strands"]) != shape:
            raise where.error(
                f"keys[{i}].strands must have as many strands and points as strands "
                f"(points per strand {shape}), got {_shape(values['strands'])}")


def _strands(g) -> int:
    return len(g.get("strands", ()))


KIND = Kind(
    name="hair",
    fields={"strands": KindField("strands"), "radius": KindField("positive")},
    closed=True,
    bounds=bounds,
    mesh_size=grid_mesh_size(_strands),
    grids=grids,
    reference_resolution=(16, 64),
    check_keys=check_keys,
)
