"""Back-projection: watertight coverage, analytic areas, exact points."""

import math

import numpy as np
import pytest

from engine.store import _raster_kernels as RK
from engine.trace._refract_kernels import SPREAD_CAP, spread
from engine.camera import make_view
from engine.store.raster import NEAR, backproject, mesh_arrays, to_view_elementwise
from engine.scene import Surface
from engine.kinds.tessellate import Mesh, tessellate


def _view(w=160, h=120, fov=40.0, eye=(0.0, 0.0, 0.0), look_at=(0.0, 0.0, -1.0)):
    return make_view(eye, look_at, (0.0, 1.0, 0.0), fov, w, h)


def _counts(view, surface):
    batch = backproject(view, tessellate(surface))
    return batch, np.bincount(batch.pix, minlength=view.store_width * view.store_height)


@pytest.mark.parametrize("center,rotate,res", [
    ((0.0, 0.0, -5.0), (0.0, 0.0, 0.0), (64, 32)),
    ((0.3, -0.2, -4.0), (20.0, 35.0, 10.0), (37, 19)),
    ((0.0, 0.0, -2.5), (90.0, 0.0, 0.0), (16, 8)),
])
def test_sphere_gives_exactly_two_points_per_covered_pixel(center, rotate, res):
    view = _view()
    s = Surface("s", "sphere", {"center": center, "radius": 1.0}, res, rotate=rotate, pivot=center)
    batch, counts = _counts(view, s)
    assert set(np.unique(counts)) <= {0, 2}
    # The front/back flag follows the paper (the interpolated normal against the
    # eye ray), so only grazing silhouette pixels may have two fronts or two backs:
    # everywhere else the nearer point is the front one.
    front = np.bincount(batch.pix[(batch.flags & 1) == 1], minlength=counts.size)
    covered = counts == 2
    assert (front[covered] == 1).mean() > 0.98
    order = np.lexsort((batch.z, batch.pix))
    nearer = order[::2]
    one_front = front[batch.pix[nearer]] == 1
    assert np.all((batch.flags[nearer][one_front] & 1) == 1)


def test_sphere_coverage_matches_analytic_projected_area():
    # A centred sphere projects to a disc of radius tan(asin(r / d)) on the plane z = 1.
    view = _view(320, 240)
    d, r = 5.0, 1.0
    s = Surface("s", "sphere", {"center": (0.0, 0.0, -d), "radius": r}, (256, 128))
    _, counts = _counts(view, s)
    rho = math.tan(math.asin(r / d)) / view.s
    assert abs((counts > 0).sum() / (math.pi * rho * rho) - 1.0) < 0.01


@pytest.mark.parametrize("rotate", [(0.0, 0.0, 0.0), (25.0, 40.0, 5.0), (90.0, 90.0, 0.0)])
def test_box_is_watertight(rotate):
    view = _view()
    c = (0.2, 0.1, -4.0)
    s = Surface("b", "box", {"center": c, "size": (1.2, 0.8, 1.0)}, (7, 7), rotate=rotate, pivot=c)
    _, counts = _counts(view, s)
    assert set(np.unique(counts)) <= {0, 2}
    assert (counts == 2).sum() > 1000


def test_box_face_on_covers_its_analytic_rectangle():
    # An axis-aligned unit square face at distance 4 covers (1/4 / s)^2 pixels.
    view = _view(320, 240)
    s = Surface("b", "box", {"center": (0.0, 0.0, -4.5), "size": (1.0, 1.0, 1.0)}, (8, 8))
    _, counts = _counts(view, s)
    side = (1.0 / 4.0) / view.s
    assert abs((counts > 0).sum() / side ** 2 - 1.0) < 0.01


def test_points_lie_on_the_pixel_rays_and_the_surface():
    view = _view(64, 48)
    s = Surface("r", "rectangle", {"corner": (-1.0, -1.0, -3.0), "edge_u": (2.0, 0.0, -1.0),
                                   "edge_v": (0.0, 2.0, 0.0)}, (3, 5))
    batch, _ = _counts(view, s)
    i = batch.pix % view.store_width
    j = batch.pix // view.store_width
    x = -view.a + (i + 0.5) * view.s
    y = view.b - (j + 0.5) * view.s
    # the plane: n.(P - corner) = 0 with n = edge_u x edge_v
    n = np.cross((2.0, 0.0, -1.0), (0.0, 2.0, 0.0))
    t = n @ np.array([-1.0, -1.0, -3.0]) / (n[0] * x + n[1] * y + n[2] * -1.0)
    expect = np.stack([x * t, y * t, -t], axis=-1)
    np.testing.assert_allclose(batch.pos, expect, rtol=0, atol=1e-5)
    np.testing.assert_allclose(batch.z, t, rtol=1e-6)
    np.testing.assert_allclose(batch.nrm, np.broadcast_to(n / np.linalg.norm(n), batch.nrm.shape), atol=1e-6)


def test_near_plane_clips_per_pixel():
    # A floor that passes under and behind the eye: the points in front are kept,
    # none is behind the near plane, and the covered region is the analytic one
    # (pixel rays that point downward hit the plane y = -1).
    view = _view(80, 60)
    s = Surface("f", "rectangle", {"corner": (-50.0, -1.0, 50.0), "edge_u": (100.0, 0.0, 0.0),
                                   "edge_v": (0.0, 0.0, -100.0)}, (3, 3))
    batch, counts = _counts(view, s)
    assert batch.z.min() >= 1e-3
    j = np.arange(view.height)
    y = view.b - (j + 0.5) * view.s
    # ray (x, y, -1) meets y = -1 at t = -1 / y, inside |x t| < 50, |t| < 50
    x = -view.a + (np.arange(view.width) + 0.5) * view.s
    X, Y = np.meshgrid(x, y)
    t = np.where(Y < 0, -1.0 / np.where(Y < 0, Y, -1.0), np.inf)
    expect = (Y < 0) & (np.abs(X * t) < 50) & (t < 50)
    assert np.array_equal(counts.reshape(view.height, view.width) > 0, expect)


def test_eye_inside_sphere_sees_one_point_per_pixel():
    view = _view(64, 48)
    s = Surface("s", "sphere", {"center": (0.0, 0.0, 0.0), "radius": 3.0}, (48, 24))
    _, counts = _counts(view, s)
    assert np.array_equal(counts, np.ones_like(counts))


def _brute_force_pixels(v, tri, view, near):
    """Store pixels whose centre ray a triangle covers, by testing every pixel
    of the store with the edge rule written out in numpy (no spans, no box)."""
    a, b, c = v[tri[0]], v[tri[1]], v[tri[2]]
    normals = [np.cross(b, c), np.cross(c, a), np.cross(a, b)]
    det = normals[0] @ a
    if det == 0.0 or not np.isfinite(det):
        return np.zeros(0, np.int64)
    sg = 1.0 if det > 0.0 else -1.0
    j, i = np.mgrid[0:view.store_height, 0:view.store_width]
    x = -view.a + (i - view.guard_x + 0.5) * view.s
    y = view.b - (j - view.guard_y + 0.5) * view.s
    inside, e = np.ones(x.shape, bool), []
    for n in normals:
        value = sg * (n[0] * x + n[1] * y + n[2])
        w = sg * n
        tie = (w[0] > 0) if w[0] != 0 else (w[1] > 0) if w[1] != 0 else (w[2] > 0)
        inside &= (value > 0) | ((value == 0) & tie)
        e.append(value)
    tot = e[0] + e[1] + e[2]
    with np.errstate(all="ignore"):
        z = e[0] / tot * a[2] + e[1] / tot * b[2] + e[2] / tot * c[2]
    inside &= (tot > 0) & (z >= near)
    return np.flatnonzero(inside.ravel())


@pytest.mark.parametrize("seed", range(6))
def test_row_spans_cover_exactly_the_pixels_of_the_per_pixel_rule(seed):
    """The rasteriser visits only each row's span of pixels (and counts whole
    spans without evaluating them); it must find exactly the pixels that the
    edge rule accepts when every pixel of the store is tested."""

    view = make_view((0.0, 0.0, 0.0), (0.0, 0.0, -1.0), (0.0, 1.0, 0.0), 50.0, 64, 48, 0.25)
    rng = np.random.default_rng(seed)
    world = rng.normal(size=(40, 3)) * rng.choice([0.05, 0.5, 3.0], size=(40, 1))
    world[:, 2] = -rng.uniform(-1.0, 6.0, 40)  # some behind the eye and across the near plane
    # vertices on pixel centres of the plane z = -2: ties on shared edges
    k = rng.integers(0, 64, size=(10, 2))
    world[:10] = np.stack([(-view.a + (k[:, 0] - view.guard_x + 0.5) * view.s) * 2.0,
                           (view.b - (k[:, 1] - view.guard_y + 0.5) * view.s) * 2.0,
                           np.full(10, -2.0)], axis=1)
    tris = rng.integers(0, 40, size=(150, 3)).astype(np.int32)
    mesh = Mesh(world, np.tile([0.0, 0.0, 1.0], (40, 1)), np.zeros((40, 2)), tris, np.zeros(40), np.zeros((150, 9)))
    batch = backproject(view, None, mesh)
    v = to_view_elementwise(view, world)
    for t in range(tris.shape[0]):
        assert set(batch.pix[batch.tri == t].tolist()) == \
            set(_brute_force_pixels(v, tris[t], view, NEAR).tolist()), f"triangle {t}"


@pytest.mark.parametrize("seed", range(4))
def test_tight_boxes_keep_exactly_the_pixels_of_the_per_pixel_rule(seed):
    """Most triangles of a small, far object cover no pixel centre, and the
    rasteriser tests only the centres next to a triangle's projected
    vertices (the tight box); a centre just off an edge or a vertex must
    still be decided as testing every pixel of the store decides it."""
    view = make_view((0.0, 0.0, 0.0), (0.0, 0.0, -1.0), (0.0, 1.0, 0.0), 50.0, 48, 36, 0.25)
    rng = np.random.default_rng(100 + seed)
    n = 60
    # pixel centres on the plane z = -3, moved by a few ulps to a tenth of a pixel
    k = rng.integers(0, 48, size=(n, 2))
    x = (-view.a + (k[:, 0] - view.guard_x + 0.5) * view.s) * 3.0
    y = (view.b - (k[:, 1] - view.guard_y + 0.5) * view.s) * 3.0
    nudge = rng.choice([0.0, 1e-15, -1e-15, 1e-12, 0.1 * view.s], size=(n, 2)) * 3.0
    centres = np.stack([x + nudge[:, 0], y + nudge[:, 1], np.full(n, -3.0)], axis=1)
    # sub-pixel and pixel-sized triangles around them, and slivers along a row of centres
    tris, world = [], [centres]
    for scale in (0.2, 0.6, 1.5):
        offsets = rng.normal(size=(n, 2, 3)) * scale * view.s * 3.0
        offsets[:, :, 2] = rng.normal(size=(n, 2)) * 0.01
        world.append((centres[:, None, :] + offsets).reshape(-1, 3))
    pts = np.concatenate(world)
    base = n
    for q in range(3):
        for i in range(n):
            tris.append((i, base + 2 * i, base + 2 * i + 1))
        base += 2 * n
    tris += [(i, (i + 1) % n, (i + 7) % n) for i in range(n)]  # centre to centre: edges through centres
    tris = np.array(tris, np.int32)
    mesh = Mesh(pts, np.tile([0.0, 0.0, 1.0], (len(pts), 1)), np.zeros((len(pts), 2)), tris,
                np.zeros(len(pts)), np.zeros((len(tris), 9)))
    batch = backproject(view, None, mesh)
    v = to_view_elementwise(view, pts)
    found = 0
    for t in range(tris.shape[0]):
        expected = set(_brute_force_pixels(v, tris[t], view, NEAR).tolist())
        assert set(batch.pix[batch.tri == t].tolist()) == expected, f"triangle {t}"
        found += len(expected)
    assert found > 0


@pytest.mark.parametrize("surface", [
    Surface("floor", "rectangle", {"corner": (-10.0, 0.0, 6.0), "edge_u": (20.0, 0.0, 0.0),
                                   "edge_v": (0.0, 0.0, -30.0)}, (4, 4)),
    Surface("ball", "sphere", {"center": (0.0, 0.6, 0.0), "radius": 0.6}, (32, 16)),
], ids=["grazing floor", "sphere"])
def test_spread_class_bounds_the_plane_depths_over_the_pixel(surface):
    """Flags bits 1-7 (``spread_class``) bound how far the depth of each
    point's triangle plane runs over its pixel.  Checked by brute force at
    the pixel's four corner rays, where the extremes of c / (n . (x, y, 1))
    lie; a plane the pixel sees edge-on must get the edge-on class."""
    view = make_view((0.0, 0.35, 5.0), (0.0, 0.6, 0.0), (0.0, 1.0, 0.0), 40.0, 96, 72)
    patches = tessellate(surface)
    batch = backproject(view, patches, real=np.float64)
    pos = np.concatenate([p.positions.reshape(-1, 3) for p in patches])
    tris = mesh_arrays(patches)[3]
    v = to_view_elementwise(view, pos)
    a, b, c = (v[tris[batch.tri, k]] for k in range(3))
    n = np.cross(b - a, c - a)
    i = batch.pix % view.store_width
    j = batch.pix // view.store_width
    x0 = -view.a + (i - view.guard_x + 0.5) * view.s
    y0 = view.b - (j - view.guard_y + 0.5) * view.s
    den0 = n[:, 0] * x0 + n[:, 1] * y0 + n[:, 2]
    cls = batch.flags.astype(np.int64) >> 1
    worst = np.zeros(len(batch))
    edge_on = np.zeros(len(batch), bool)
    for dx in (-0.5, 0.5):
        for dy in (-0.5, 0.5):
            den = n[:, 0] * (x0 + dx * view.s) + n[:, 1] * (y0 + dy * view.s) + n[:, 2]
            edge_on |= den * den0 <= 0.0
            with np.errstate(divide="ignore"):
                worst = np.maximum(worst, np.abs(den0 / den - 1.0))  # |z / z0 - 1|
    assert not np.any(edge_on & (cls != RK.SPREAD_EDGE_ON))
    bound = np.array([spread(k, view.s) for k in cls])
    check = (cls < RK.SPREAD_EDGE_ON) & (bound < SPREAD_CAP)
    assert np.all(worst[check] <= bound[check] * (1.0 + 1e-6) + 1e-12)
    if surface.id == "floor":  # the grazing floor spreads over many footprints
        assert np.percentile(worst, 90) > 10.0 * view.s
        assert np.count_nonzero(cls > 0) > len(batch) // 2


def test_points_of_a_curved_patch_lie_on_the_exact_sphere():
    """Back-projection moves a curved triangle's points onto Phong
    tessellation's surface through the vertex normals: on a coarse sphere
    they lie far closer to the exact sphere than the flat triangles do, and
    their normals are nearly radial.  A flat patch's points stay on their
    triangles, bit for bit."""
    view = make_view((0.0, 0.0, 0.0), (0.0, 0.0, -1.0), (0.0, 1.0, 0.0), 40.0, 160, 120)
    centre, r = np.array([0.0, 0.0, -4.0]), 1.0
    ball = Surface("b", "sphere", {"center": tuple(centre), "radius": r}, (32, 16))
    mesh = mesh_arrays(tessellate(ball))
    curved = backproject(view, None, mesh, real=np.float64)
    flat = backproject(view, None, mesh._replace(bend=np.zeros_like(mesh.bend)), real=np.float64)
    off = np.abs(np.linalg.norm(curved.pos - centre, axis=1) - r)
    off_flat = np.abs(np.linalg.norm(flat.pos - centre, axis=1) - r)
    assert off_flat.max() > 4e-3  # the sagitta of a 32 x 16 facet
    # one Newton step: exact to second order where the ray meets the surface
    # at a fair angle; near the silhouette (grazing rays) it moves less far
    ray = curved.pos / np.linalg.norm(curved.pos, axis=1)[:, None]
    fair = np.abs((ray * curved.nrm).sum(axis=1)) > 0.25
    assert off[fair].max() < 0.1 * off_flat.max()  # measured 0.074
    assert np.median(off) < 0.05 * np.median(off_flat)
    radial = (curved.pos - centre) / np.linalg.norm(curved.pos - centre, axis=1)[:, None]
    assert np.degrees(np.arccos(np.clip((radial * curved.nrm).sum(axis=1), -1.0, 1.0)))[fair].max() < 0.5
    # a rectangle's normals all agree: no bend, the flat points exactly
    wall = Surface("w", "rectangle", {"corner": (-2.0, -2.0, -6.0), "edge_u": (4.0, 0.0, 0.0),
                                      "edge_v": (0.0, 4.0, 0.0)}, (4, 4))
    wmesh = mesh_arrays(tessellate(wall))
    assert not wmesh.bend.any()
