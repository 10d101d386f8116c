"""Tessellation: parameterisations against docs/scene-format.md, and watertightness.

Shared vertices must be bit-identical (the rasteriser relies on it), so those
checks compare bytes (``-0.0`` and ``0.0`` differ there), not values.
"""

import math

import numpy as np
import pytest

from engine.kinds import surfaces as sf
from engine.kinds import bezier, box, hair
from engine.scene import Surface
from engine.kinds.tessellate import Patch, tessellate

TAU = 2 * math.pi
TRANSFORM = dict(scale=(1.5, 0.7, 2.0), rotate=(30.0, -45.0, 70.0),
                 translate=(0.3, -1.0, 2.5), pivot=(0.2, 0.1, -0.4))


def bits_equal(a, b):
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and np.ascontiguousarray(a).tobytes() == np.ascontiguousarray(b).tobytes()


def all_rows_equal(rows):
    """Every entry along axis 0 bit-identical to the first: rows (n, 3)."""
    return all(bits_equal(r, rows[0]) for r in rows)


def surf(kind, res=(8, 6), transform=False, **geometry):
    extra = TRANSFORM if transform else {}
    return Surface("s", kind, geometry, resolution=res, **extra)


def grid(nu, nv):
    return np.arange(nu + 1)[:, None] / nu, np.arange(nv + 1)[None, :] / nv


def assert_unit(n):
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-12)


def check_patch_shapes(patches, nu, nv):
    U, V = grid(nu, nv)
    for p in patches:
        assert isinstance(p, Patch)
        for arr, d in ((p.positions, 3), (p.normals, 3), (p.uv, 2)):
            assert arr.shape == (nu + 1, nv + 1, d)
            assert arr.dtype == np.float64
            assert arr.flags.c_contiguous
        np.testing.assert_array_equal(p.uv[..., 0], np.broadcast_to(U, (nu + 1, nv + 1)))
        np.testing.assert_array_equal(p.uv[..., 1], np.broadcast_to(V, (nu + 1, nv + 1)))
        assert p.uv[-1, -1, 0] == 1.0 and p.uv[-1, -1, 1] == 1.0
        assert_unit(p.normals)


# -- axis frame ------------------------------------------------------------------


def test_axis_frame_plus_y_matches_sphere_phi():
    e0, e1, a = sf.axis_frame((0.0, 3.0, 0.0))
    np.testing.assert_array_equal(e0, (1.0, 0.0, 0.0))
    np.testing.assert_array_equal(e1, (0.0, 0.0, -1.0))
    np.testing.assert_array_equal(a, (0.0, 1.0, 0.0))


@pytest.mark.parametrize("axis", [(1, 2, 3), (-0.2, 0.1, 5), (1, 0, 0), (-1, 0.05, 0.1),
                                  (0.95, 0.3, 0.0), (0, 0, -1)])
def test_axis_frame_orthonormal_right_handed(axis):
    e0, e1, a = sf.axis_frame(axis)
    F = np.stack([e0, e1, a])
    np.testing.assert_allclose(F @ F.T, np.eye(3), atol=1e-14)
    np.testing.assert_allclose(np.cross(e0, e1), a, atol=1e-14)
    np.testing.assert_allclose(a, np.asarray(axis) / np.linalg.norm(axis))
    h = np.array([1.0, 0, 0]) if abs(a[0]) <= 0.9 else np.array([0, 0, -1.0])
    ref = h - (h @ a) * a
    np.testing.assert_allclose(e0, ref / np.linalg.norm(ref), atol=1e-15)


def test_axis_frame_rejects_zero():
    with pytest.raises(ValueError):
        sf.axis_frame((0, 0, 0))


# -- sphere ------------------------------------------------------------------------


@pytest.mark.parametrize("transform", [False, True])
def test_sphere(transform):
    c, r, (nu, nv) = np.array([0.5, -1.0, -5.0]), 2.0, (12, 7)
    s = surf("sphere", (nu, nv), transform, center=tuple(c), radius=r)
    (p,) = tessellate(s)
    check_patch_shapes([p], nu, nv)
    U, V = grid(nu, nv)
    phi, th = TAU * U, math.pi * V
    ref = c + r * np.stack(np.broadcast_arrays(np.sin(th) * np.cos(phi), np.cos(th),
                                               -np.sin(th) * np.sin(phi)), axis=-1)
    np.testing.assert_allclose(p.positions, sf.transform_points(s, ref), atol=1e-12)
    # Seams and poles, bit-identical.
    assert bits_equal(p.positions[-1], p.positions[0])
    assert bits_equal(p.normals[-1], p.normals[0])
    for j in (0, -1):
        assert all_rows_equal(p.positions[:, j]) and all_rows_equal(p.normals[:, j])
    # Outward normals (also under non-uniform scale).
    cw = sf.transform_points(s, c)
    assert np.all(np.sum((p.positions - cw) * p.normals, axis=-1) > 0)
    if not transform:
        np.testing.assert_array_equal(p.positions[0, 0], c + (0, r, 0))
        np.testing.assert_array_equal(p.positions[0, -1], c + (0, -r, 0))
        np.testing.assert_allclose(p.normals, (p.positions - c) / r, atol=1e-14)


# -- rectangle ------------------------------------------------------------------------


def test_rectangle():
    corner, eu, ev = np.array([1.0, 2, 3]), np.array([2.0, 0, 1]), np.array([0.0, 3, 0])
    (p,) = tessellate(surf("rectangle", (4, 3), corner=corner, edge_u=eu, edge_v=ev))
    check_patch_shapes([p], 4, 3)
    U, V = grid(4, 3)
    np.testing.assert_allclose(p.positions, corner + U[..., None] * eu + V[..., None] * ev,
                               atol=1e-14)
    n = np.cross(eu, ev)
    np.testing.assert_allclose(p.normals, np.broadcast_to(n / np.linalg.norm(n), p.normals.shape))


# -- box ---------------------------------------------------------------------------------


def assert_coincident_vertices_bit_identical(patches, tol=1e-9):
    pts = np.concatenate([p.positions.reshape(-1, 3) for p in patches])
    d = np.linalg.norm(pts[:, None] - pts[None, :], axis=-1)
    ii, jj = np.nonzero(d < tol)
    for i, j in zip(ii, jj):
        assert bits_equal(pts[i], pts[j]), (pts[i], pts[j])
    distinct_bits = {q.tobytes() for q in pts}
    return len(distinct_bits)


@pytest.mark.parametrize("transform", [False, True])
def test_box_faces_formula_and_normals(transform):
    c, size, (nu, nv) = np.array([0.3, -0.2, -4.0]), np.array([1.0, 2.0, 0.5]), (5, 3)
    s = surf("box", (nu, nv), transform, center=tuple(c), size=tuple(size))
    patches = tessellate(s)
    assert len(patches) == 6
    check_patch_shapes(patches, nu, nv)
    U, V = grid(nu, nv)
    h, (sx, sy, sz) = size / 2, size
    hx, hy, hz = h
    spec = [  # SCENE_FORMAT / brief: corner, Eu, Ev for +x, -x, +y, -y, +z, -z
        ((hx, -hy, hz), (0, 0, -sz), (0, sy, 0)),
        ((-hx, -hy, -hz), (0, 0, sz), (0, sy, 0)),
        ((-hx, hy, hz), (sx, 0, 0), (0, 0, -sz)),
        ((-hx, -hy, -hz), (sx, 0, 0), (0, 0, sz)),
        ((-hx, -hy, hz), (sx, 0, 0), (0, sy, 0)),
        ((hx, -hy, -hz), (-sx, 0, 0), (0, sy, 0)),
    ]
    faces = box.faces(c, size)
    cw = sf.transform_points(s, c)
    for patch, (corner, eu, ev), (fc, feu, fev), axis in zip(patches, spec, faces, range(6)):
        corner, eu, ev = c + np.array(corner), np.array(eu, float), np.array(ev, float)
        np.testing.assert_allclose(fc, corner)
        np.testing.assert_array_equal(feu, eu)
        np.testing.assert_array_equal(fev, ev)
        ref = corner + U[..., None] * eu + V[..., None] * ev
        np.testing.assert_allclose(patch.positions, sf.transform_points(s, ref), atol=1e-12)
        outward = np.zeros(3)
        outward[axis // 2] = 1.0 if axis % 2 == 0 else -1.0
        np.testing.assert_allclose(np.cross(eu, ev) / np.linalg.norm(np.cross(eu, ev)), outward)
        np.testing.assert_allclose(patch.normals[0, 0], sf.transform_normals(s, outward),
                                   atol=1e-14)
        # The face centre lies outward of the box centre along the normal.
        mid = patch.positions.reshape(-1, 3).mean(axis=0)
        assert np.dot(mid - cw, patch.normals[0, 0]) > 0


@pytest.mark.parametrize("transform", [False, True])
@pytest.mark.parametrize("center,size", [((0.3, -0.2, -4.0), (1.0, 2.0, 0.5)),
                                         ((0.0, 0.0, 0.0), (0.1, 3.0, 7.0)),
                                         ((-1.1, 2.7, 0.0), (0.3, 0.3, 0.3))])
def test_box_edges_bit_identical(transform, center, size):
    n = 4
    patches = tessellate(surf("box", (n, n), transform, center=center, size=size))
    # A watertight quad mesh of a cube: V = 6 n^2 + 2 distinct vertices.
    assert assert_coincident_vertices_bit_identical(patches) == 6 * n * n + 2


def test_box_edges_unequal_resolution():
    """nu != nv: edges along z meet nu vertices against nv (T-junctions, see docs);
    edges along x and y match fully, and every vertex that coincides is bit-identical."""
    nu, nv = 2, 4
    patches = tessellate(surf("box", (nu, nv), True, center=(0.1, 0.2, 0.3), size=(1, 2, 3)))
    assert_coincident_vertices_bit_identical(patches)
    px, mx, py, my, pz, mz = (p.positions for p in patches)
    assert bits_equal(px[0, :], pz[-1, :])    # x = +hx, z = +hz: along y
    assert bits_equal(mz[-1, :], mx[0, :])    # x = -hx, z = -hz
    assert bits_equal(py[:, 0], pz[:, -1])    # y = +hy, z = +hz: along x
    assert bits_equal(my[:, 0], mz[::-1, 0])  # y = -hy, z = -hz
    # Along z (shared by +x and +y): vertices at common fractions coincide exactly.
    assert bits_equal(px[::-1, -1][[0, 1, 2]], py[-1, ::-1][[0, 2, 4]])


# -- disk --------------------------------------------------------------------------------


@pytest.mark.parametrize("transform", [False, True])
def test_disk(transform):
    c, nrm, r, (nu, nv) = np.array([1.0, 0, -3]), np.array([0.3, 1.0, -0.2]), 1.5, (9, 4)
    s = surf("disk", (nu, nv), transform, center=tuple(c), normal=tuple(nrm), radius=r)
    (p,) = tessellate(s)
    check_patch_shapes([p], nu, nv)
    e0, e1, a = sf.axis_frame(nrm)
    U, V = grid(nu, nv)
    rho = np.cos(TAU * U)[..., None] * e0 + np.sin(TAU * U)[..., None] * e1
    ref = c + r * V[..., None] * rho
    np.testing.assert_allclose(p.positions, sf.transform_points(s, ref), atol=1e-12)
    np.testing.assert_allclose(p.normals, np.broadcast_to(sf.transform_normals(s, a), ref.shape),
                               atol=1e-14)
    assert all_rows_equal(p.positions[:, 0])
    assert bits_equal(p.positions[-1], p.positions[0])
    if not transform:
        assert bits_equal(p.positions[0, 0], c)


# -- cylinder -----------------------------------------------------------------------------


@pytest.mark.parametrize("transform", [False, True])
def test_cylinder(transform):
    base, axis, r, (nu, nv) = np.array([0.0, -1, -4]), np.array([0.5, 2.0, 0.3]), 0.7, (10, 5)
    s = surf("cylinder", (nu, nv), transform, base=tuple(base), axis=tuple(axis), radius=r,
             caps=True)
    side, bottom, top = tessellate(s)
    check_patch_shapes([side, bottom, top], nu, nv)
    e0, e1, a = sf.axis_frame(axis)
    U, V = grid(nu, nv)
    rho = np.cos(TAU * U)[..., None] * e0 + np.sin(TAU * U)[..., None] * e1
    ref = base + V[..., None] * axis + r * rho
    np.testing.assert_allclose(side.positions, sf.transform_points(s, ref), atol=1e-12)
    np.testing.assert_allclose(side.normals, sf.transform_normals(s, np.broadcast_to(rho, ref.shape)),
                               atol=1e-14)
    for cap, centre, normal in ((bottom, base, -a), (top, base + axis, a)):
        ref = centre + r * V[..., None] * rho
        np.testing.assert_allclose(cap.positions, sf.transform_points(s, ref), atol=1e-12)
        np.testing.assert_allclose(cap.normals[3, 2], sf.transform_normals(s, normal), atol=1e-14)
        assert all_rows_equal(cap.positions[:, 0])
        assert bits_equal(cap.positions[-1], cap.positions[0])
    assert bits_equal(side.positions[-1], side.positions[0])
    assert bits_equal(side.normals[-1], side.normals[0])
    # Cap rims are the side's bottom and top rows, bit for bit.
    assert bits_equal(bottom.positions[:, -1], side.positions[:, 0])
    assert bits_equal(top.positions[:, -1], side.positions[:, -1])
    # Outward side normals.
    if not transform:
        d = side.positions - base
        radial = d - (d @ a)[..., None] * a
        assert np.all(np.sum(radial * side.normals, axis=-1) > 0)


def test_cylinder_without_caps():
    patches = tessellate(surf("cylinder", (6, 2), base=(0, 0, 0), axis=(0, 1, 0), radius=1,
                              caps=False))
    assert len(patches) == 1


# -- torus -----------------------------------------------------------------------------------


@pytest.mark.parametrize("transform", [False, True])
def test_torus(transform):
    c, axis, R, r, (nu, nv) = np.array([0.0, 0.5, -6]), np.array([0.2, 1, 0.4]), 2.0, 0.6, (16, 9)
    s = surf("torus", (nu, nv), transform, center=tuple(c), axis=tuple(axis), major=R, minor=r)
    (p,) = tessellate(s)
    check_patch_shapes([p], nu, nv)
    e0, e1, a = sf.axis_frame(axis)
    U, V = grid(nu, nv)
    rho = np.cos(TAU * U)[..., None] * e0 + np.sin(TAU * U)[..., None] * e1
    cv, sv = np.cos(TAU * V)[..., None], np.sin(TAU * V)[..., None]
    ref = c + (R + r * cv) * rho + r * sv * a
    np.testing.assert_allclose(p.positions, sf.transform_points(s, ref), atol=1e-12)
    np.testing.assert_allclose(p.normals, sf.transform_normals(s, cv * rho + sv * a), atol=1e-12)
    assert bits_equal(p.positions[-1], p.positions[0])
    assert bits_equal(p.normals[-1], p.normals[0])
    assert bits_equal(p.positions[:, -1], p.positions[:, 0])
    assert bits_equal(p.normals[:, -1], p.normals[:, 0])
    if not transform:
        ring = c + R * rho
        assert np.all(np.sum((p.positions - ring) * p.normals, axis=-1) > 0)


# -- bezier ---------------------------------------------------------------------------------------


def de_casteljau(ctrl, u, v):
    def curve(pts, t):
        pts = list(pts)
        while len(pts) > 1:
            pts = [(1 - t) * a + t * b for a, b in zip(pts[:-1], pts[1:])]
        return pts[0]
    return curve([curve(ctrl[i], v) for i in range(4)], u)


def wavy_control():
    rng = np.random.default_rng(3)
    ctrl = np.array([[(i, j, 0.0) for j in range(4)] for i in range(4)], float)
    ctrl[..., 2] = rng.uniform(-0.5, 0.5, (4, 4))
    return ctrl


def test_bezier_matches_de_casteljau():
    ctrl = wavy_control()
    nu, nv = 5, 4
    (p,) = tessellate(surf("bezier", (nu, nv), control=ctrl.tolist()))
    check_patch_shapes([p], nu, nv)
    for i in range(nu + 1):
        for j in range(nv + 1):
            np.testing.assert_allclose(p.positions[i, j], de_casteljau(ctrl, i / nu, j / nv),
                                       atol=1e-13)
    np.testing.assert_allclose(p.positions[0, 0], ctrl[0, 0], atol=1e-15)
    np.testing.assert_allclose(p.positions[-1, -1], ctrl[3, 3], atol=1e-15)
    # Normal = normalize(dP/du x dP/dv), by central differences.
    h = 1e-6
    u0, v0 = 0.4, 0.7
    du = (de_casteljau(ctrl, u0 + h, v0) - de_casteljau(ctrl, u0 - h, v0)) / (2 * h)
    dv = (de_casteljau(ctrl, u0, v0 + h) - de_casteljau(ctrl, u0, v0 - h)) / (2 * h)
    n = np.cross(du, dv)
    _, nn = bezier.evaluate(ctrl, u0, v0)
    np.testing.assert_allclose(nn, n / np.linalg.norm(n), atol=1e-7)


def test_bezier_degenerate_edge_has_finite_normals():
    ctrl = wavy_control()
    ctrl[0, :] = ctrl[0, 0]  # the whole u = 0 edge collapses to one point
    (p,) = tessellate(surf("bezier", (6, 6), control=ctrl.tolist()))
    assert np.all(np.isfinite(p.normals))
    assert_unit(p.normals)
    assert np.all(np.sum(p.normals[0] * p.normals[1], axis=-1) > 0.5)
    flat = np.array([[(i, j * i / 3.0, 0.0) for j in range(4)] for i in range(4)], float)
    (q,) = tessellate(surf("bezier", (4, 4), control=flat.tolist()))  # a triangle
    np.testing.assert_allclose(q.normals, np.broadcast_to((0, 0, 1.0), q.normals.shape),
                               atol=1e-12)


# -- hair --------------------------------------------------------------------------------------


def barry_goldman(pts, v):
    """Centripetal Catmull-Rom by the pyramid, the slow obvious way."""
    pts = np.asarray(pts, float)
    n = len(pts)
    ext = np.concatenate([[2 * pts[0] - pts[1]], pts, [2 * pts[-1] - pts[-2]]])
    x = v * (n - 1)
    k = min(int(math.floor(x)), n - 2)
    s = x - k
    P = ext[k:k + 4]
    t = [0.0]
    for a, b in zip(P[:-1], P[1:]):
        t.append(t[-1] + math.sqrt(np.linalg.norm(b - a)))
    T = t[1] + s * (t[2] - t[1])

    def lerp(a, b, ta, tb):
        return (tb - T) / (tb - ta) * a + (T - ta) / (tb - ta) * b
    A = [lerp(P[i], P[i + 1], t[i], t[i + 1]) for i in range(3)]
    B = [lerp(A[i], A[i + 1], t[i], t[i + 2]) for i in range(2)]
    return lerp(B[0], B[1], t[1], t[2])


STRAND = [(0, 0, 0), (1.0, 0.1, 0), (2.5, 1.0, 0), (2.7, 3.0, 0)]


def test_catmull_rom_centripetal():
    v = np.linspace(0, 1, 31)
    pos, der = hair.catmull_rom(STRAND, v)
    for vi, p in zip(v, pos):
        np.testing.assert_allclose(p, barry_goldman(STRAND, vi), atol=1e-12)
    # Through the points, at v = k / (n - 1).
    np.testing.assert_allclose(hair.catmull_rom(STRAND, np.arange(4) / 3)[0], STRAND, atol=1e-14)
    h = 1e-6
    vv = np.array([0.2, 0.5, 0.9])
    fd = (hair.catmull_rom(STRAND, vv + h)[0] - hair.catmull_rom(STRAND, vv - h)[0]) / (2 * h)
    np.testing.assert_allclose(hair.catmull_rom(STRAND, vv)[1], fd, atol=1e-6)


@pytest.mark.parametrize("transform", [False, True])
def test_hair_tubes(transform):
    strands = [STRAND, [(0, 0, 0), (0, 0.5, 0.2)], [(1, 1, 1), (1, 2, 1), (2, 2, 2)]]
    radius, (nu, nv) = 0.05, (8, 12)
    s = surf("hair", (nu, nv), transform, strands=strands, radius=radius)
    patches = tessellate(s)
    assert len(patches) == 3
    check_patch_shapes(patches, nu, nv)
    v = np.arange(nv + 1) / nv
    for patch, strand in zip(patches, strands):
        assert bits_equal(patch.positions[-1], patch.positions[0])
        assert bits_equal(patch.normals[-1], patch.normals[0])
        c, d = hair.catmull_rom(strand, v)
        if not transform:
            off = patch.positions - c[None]
            np.testing.assert_allclose(np.linalg.norm(off, axis=-1), radius, rtol=1e-12)
            np.testing.assert_allclose(patch.normals, off / radius, atol=1e-10)
            t = d / np.linalg.norm(d, axis=-1, keepdims=True)
            np.testing.assert_allclose(np.sum(patch.normals * t[None], axis=-1), 0, atol=1e-12)
        else:
            cw = sf.transform_points(s, c)
            assert np.all(np.sum((patch.positions - cw[None]) * patch.normals, axis=-1) > 0)


def test_hair_planar_strand_does_not_twist():
    # Starts along +x, so the frame starts at e0 = -z (axis_frame); a planar
    # curve in the xy plane transports that vector unchanged.
    (p,) = tessellate(surf("hair", (8, 40), strands=[STRAND], radius=0.1))
    np.testing.assert_allclose(p.normals[0], np.broadcast_to((0, 0, -1.0), (41, 3)), atol=1e-12)


def test_hair_frame_is_rotation_minimising_on_a_helix():
    th = np.linspace(0, 4 * math.pi, 30)
    helix = np.stack([np.cos(th), np.sin(th), 0.3 * th], axis=-1)
    nv = 400
    v = np.arange(nv + 1) / nv
    c, d = hair.catmull_rom(helix, v)
    r, b, t = hair.transport_frames(c[None], d[None])
    dr = np.diff(r[0], axis=0)
    bm = 0.5 * (b[0, 1:] + b[0, :-1])
    # No rotation about the tangent: dr has (almost) no component along b.
    twist = np.abs(np.sum(dr * bm, axis=-1))
    assert twist.max() < 1e-3 * np.linalg.norm(dr, axis=-1).max()
    np.testing.assert_allclose(np.cross(r[0], b[0]), t[0], atol=1e-12)



@pytest.mark.parametrize("scale", [1e-154, 1e-200, 1e150])
def test_hair_frames_do_not_depend_on_the_strand_scale(scale):
    # The frames are those of the curve's shape: scaling every sample scales
    # the chords, not the frames.  Squared chords of a strand 1e-154 across
    # are near the smallest normal double, where 2 / |chord|^2 overflows.
    th = np.linspace(0, 4 * math.pi, 30)
    helix = np.stack([np.cos(th), np.sin(th), 0.3 * th], axis=-1)
    v = np.arange(41) / 40
    c, d = hair.catmull_rom(helix, v)
    r1, b1, t1 = hair.transport_frames(c[None], d[None])
    rs, bs, ts = hair.transport_frames(scale * c[None], scale * d[None])
    assert np.all(np.isfinite(rs)) and np.all(np.isfinite(bs))
    np.testing.assert_allclose(rs, r1, atol=1e-12)
    np.testing.assert_allclose(bs, b1, atol=1e-12)
    np.testing.assert_allclose(ts, t1, atol=1e-12)

# -- transform ----------------------------------------------------------------------------


def T(**kw):
    return Surface("t", "sphere", {"center": (0, 0, 0), "radius": 1.0}, **kw)


def test_transform_by_hand():
    assert np.allclose(sf.transform_points(T(rotate=(0, 0, 90)), (1, 0, 0)), (0, 1, 0))
    assert np.allclose(sf.transform_points(T(rotate=(90, 0, 0)), (0, 1, 0)), (0, 0, 1))
    assert np.allclose(sf.transform_points(T(rotate=(0, 90, 0)), (0, 0, 1)), (1, 0, 0))
    # x first, then y: (0,1,0) -Rx90-> (0,0,1) -Ry90-> (1,0,0)
    assert np.allclose(sf.transform_points(T(rotate=(90, 90, 0)), (0, 1, 0)), (1, 0, 0))
    # y first would give (0,0,1) instead: the order matters and is x, y, z.
    assert np.allclose(sf.transform_points(T(rotate=(0, 90, 90)), (0, 0, 1)), (0, 1, 0))
    # scale (about the origin), rotate about the pivot, translate:
    # S P = (2,2,3); - pivot = (1,2,3); Rz90 -> (-2,1,3); + pivot -> (-1,1,3); + t -> (-1,1,13)
    s = T(scale=(2, 1, 1), rotate=(0, 0, 90), pivot=(1, 0, 0), translate=(0, 0, 10))
    np.testing.assert_allclose(sf.transform_points(s, [(1, 2, 3)]), [(-1, 1, 13)], atol=1e-14)
    # 30 degrees about x: (0,1,0) -> (0, cos30, sin30)
    np.testing.assert_allclose(sf.transform_points(T(rotate=(30, 0, 0)), (0, 1, 0)),
                               (0, math.cos(math.pi / 6), 0.5), atol=1e-15)
    np.testing.assert_allclose(sf.transform_points(T(scale=2.0), (1, 2, 3)), (2, 4, 6))


def test_transform_matches_formula_and_inverses():
    s = T(**TRANSFORM)
    rng = np.random.default_rng(0)
    P = rng.normal(size=(7, 5, 3))
    ax, ay, az = np.radians(TRANSFORM["rotate"])
    Rx = np.array([[1, 0, 0], [0, np.cos(ax), -np.sin(ax)], [0, np.sin(ax), np.cos(ax)]])
    Ry = np.array([[np.cos(ay), 0, np.sin(ay)], [0, 1, 0], [-np.sin(ay), 0, np.cos(ay)]])
    Rz = np.array([[np.cos(az), -np.sin(az), 0], [np.sin(az), np.cos(az), 0], [0, 0, 1]])
    R = Rz @ Ry @ Rx
    S = np.asarray(TRANSFORM["scale"])
    piv, tr = np.asarray(TRANSFORM["pivot"]), np.asarray(TRANSFORM["translate"])
    ref = piv + (S * P - piv) @ R.T + tr
    W = sf.transform_points(s, P)
    np.testing.assert_allclose(W, ref, atol=1e-13)
    np.testing.assert_allclose(sf.inverse_transform_points(s, W), P, atol=1e-13)
    # Rays keep their parameter.
    o, d, t = rng.normal(size=3), rng.normal(size=3), 1.7
    o2, d2 = sf.inverse_transform_points(s, o), sf.inverse_transform_directions(s, d)
    np.testing.assert_allclose(sf.inverse_transform_points(s, o + t * d), o2 + t * d2, atol=1e-13)
    # Normals stay perpendicular to transformed tangent vectors.
    N = np.array([0.3, -0.5, 0.8])
    t1, t2 = np.cross(N, (1, 0, 0)), np.cross(N, (0, 1, 0))
    Nw = sf.transform_normals(s, N)
    for tv in (t1, t2):
        tw = sf.transform_points(s, tv) - sf.transform_points(s, (0, 0, 0))
        assert abs(np.dot(Nw, tw)) < 1e-13
    np.testing.assert_allclose(np.linalg.norm(Nw), 1.0)


def test_identity_transform_is_exact_and_equal_inputs_give_equal_outputs():
    s = T()
    P = np.array([[0.1, 0.2, 0.3], [-0.0, 1e-300, 5.0]])
    assert bits_equal(sf.transform_points(s, P), P)
    s = T(**TRANSFORM)
    Q = np.random.default_rng(1).normal(size=(1, 3))
    big = np.repeat(Q, 37, axis=0)
    out = sf.transform_points(s, big)
    assert all_rows_equal(out) and bits_equal(out[0], sf.transform_points(s, Q)[0])


def test_tessellate_rejects_bad_input():
    with pytest.raises(ValueError):
        tessellate(Surface("x", "teapot", {}))
    with pytest.raises(ValueError):
        tessellate(Surface("x", "sphere", {"center": (0, 0, 0), "radius": 1}, resolution=(0, 4)))
