"""The refraction trace (engine/trace/refract.py, kernels in engine/trace/_refract_kernels.py) against independent answers.

- the exact tracer (engine/reference/tracer.py) on the accuracy scenes
  (scenes/accuracy/*.toml, the report is ``python -m tools.accuracy``);
- closed forms: Snell's law at a known angle, the lateral offset of a slab,
  the mirror direction of a total internal reflection;
- the same scene without the object, for a sphere that should change nothing.
"""

import functools
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from conftest import glass_scene, to8
from engine.trace import _refract_kernels as RK
from engine.scene.loader import load_scene
from engine.camera import ViewArrays, make_view
from engine.reference import build_tables, render_reference, trace_ray
from engine.trace.refract import StoreArrays
from engine.render import HIT_TESTS, Renderer
from engine.scene import Camera, Checker, Light, Material, Scene, Surface

ACCURACY_DIR = Path(__file__).resolve().parents[3] / "scenes" / "accuracy"
ACCURACY = sorted(p.stem for p in ACCURACY_DIR.glob("*.toml"))
TOL8 = 8  # 8-bit units: a pixel agrees when every channel is within this
#: The issue's bar for the better hit test, on pixels whose exact path stays in view.
SURFEL_BAR = 0.995
#: Floors that the current kernels clear with a margin (measured at 320 x 240:
#: surfel 98.3-99.9 %, paper 88.6-94.4 %, tools/accuracy).  They catch
#: regressions; the issue's bar above is the goal.
FLOOR = {"surfel": 0.975, "paper": 0.85}
#: Measured on-path agreement of the surfel test at 320 x 240 where it is
#: below SURFEL_BAR: none since 2026-12-17 (curved triangles and the walk
#: over edge neighbours: every accuracy scene at 99.64-99.99 %; lens,
#: two_spheres, fresnel_sphere and mirror_floor were below it until then).
#: Most misses left are at pattern edges: the chain lands within about a
#: pixel of the exact point, on the wrong side of an edge.
SURFEL_MEASURED: dict[str, float] = {}
#: Scenes where a hit test's measured floor is below FLOOR (the paper's test
#: on mirror rays that leave the floor at grazing angles: 84.9 %).
FLOOR_MEASURED = {("mirror_floor", "paper"): 0.84}
GLASS = Material(opacity=0.0, ior=1.5, shading="unlit")
CHECKER = Material(color=(0.9, 0.9, 0.9), shading="lambert", checker=Checker((16, 16), (0.1, 0.1, 0.1)))


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def _rot_y(deg):
    """Right-handed rotation about +y (engine/surfaces: R = Rz Ry Rx)."""
    a = math.radians(deg)
    return np.array([[math.cos(a), 0.0, math.sin(a)], [0.0, 1.0, 0.0], [-math.sin(a), 0.0, math.cos(a)]])


@functools.lru_cache(maxsize=None)
def _scene(name, size=None):
    scene = load_scene(ACCURACY_DIR / f"{name}.toml")
    return scene.with_size(*size) if size else scene


@functools.lru_cache(maxsize=None)
def _reference(name, size=None):
    return render_reference(_scene(name, size))


@functools.lru_cache(maxsize=None)
def _agreement(name, hit_test, size=None):
    """(on-path fraction within TOL8, our float image)."""
    image = Renderer(_scene(name, size), hit_test).render()
    ref = _reference(name, size)
    ok = np.abs(to8(image) - to8(ref.image)).max(axis=-1) <= TOL8
    return float(ok[ref.on_path].mean()), image


def test_accuracy_scenes_exist():
    assert {"cube", "sphere"} <= set(ACCURACY)  # the paper's two experiments (figures 10, 11)
    assert len(ACCURACY) >= 6


def _surfel_case(name):
    if name in SURFEL_MEASURED and SURFEL_MEASURED[name] < SURFEL_BAR:
        return pytest.param(name, marks=pytest.mark.xfail(
            strict=False, reason=f"measured {SURFEL_MEASURED[name]:.2%} on path at 320x240: "
                                 "pattern edges (sub-pixel landing errors amplified by curved glass)"))
    return name


@pytest.mark.parametrize("name", [_surfel_case(n) for n in ACCURACY])
def test_surfel_matches_reference_on_path(name):
    within, _ = _agreement(name, "surfel")
    assert within >= SURFEL_BAR, f"{name}: {within:.2%} of on-path pixels within {TOL8}/255"


@pytest.mark.parametrize("hit_test", sorted(HIT_TESTS))
@pytest.mark.parametrize("name", ACCURACY)
def test_hit_tests_clear_their_floor(name, hit_test):
    within, _ = _agreement(name, hit_test)
    floor = FLOOR_MEASURED.get((name, hit_test), FLOOR[hit_test])
    assert within >= floor, f"{name} ({hit_test}): {within:.2%} of on-path pixels within {TOL8}/255"


@pytest.mark.slow
def test_sphere_at_640x480():  # measured 99.63 %
    within, _ = _agreement("sphere", "surfel", (640, 480))
    assert within >= SURFEL_BAR


@pytest.mark.parametrize("hit_test", sorted(HIT_TESTS))
@pytest.mark.parametrize("name", ACCURACY)
def test_no_nan_on_accuracy_scenes(name, hit_test):
    _, image = _agreement(name, hit_test)  # the render of the tests above, at the scene's size
    assert image.shape == (240, 320, 3)
    assert np.isfinite(image).all()


# -- closed forms --------------------------------------------------------------


def _look_down_z(width, height, surfaces, fov=45.0, eye_z=5.0):
    return Scene(camera=Camera(eye=(0.0, 0.0, eye_z), look_at=(0.0, 0.0, 0.0), fov=fov, width=width, height=height),
                 surfaces=tuple(surfaces), lights=(Light(direction=(-0.3, -0.5, -1.0)),), background=(0.2, 0.3, 0.5))


def _wall(z):
    return Surface("wall", "rectangle", {"corner": (-8.0, -6.0, z), "edge_u": (16.0, 0.0, 0.0),
                                         "edge_v": (0.0, 12.0, 0.0)}, (4, 4), material=CHECKER)


def test_max_depth_counts_refraction_events():
    """docs/scene-format.md: max_depth is the most refraction events per pixel.  Two
    quarter-opaque red panes of ior 1 (rays go straight) before an unlit green
    wall: one refraction finds the second pane and beyond it the background;
    two find the wall."""
    def pane(z):
        return Surface(f"pane{z}", "rectangle", {"corner": (-8.0, -6.0, z), "edge_u": (16.0, 0.0, 0.0),
                                                 "edge_v": (0.0, 12.0, 0.0)}, (2, 2),
                       material=Material(color=(1.0, 0.0, 0.0), opacity=0.25, ior=1.0, shading="unlit"))

    wall = Surface("wall", "rectangle", {"corner": (-8.0, -6.0, -4.0), "edge_u": (16.0, 0.0, 0.0),
                                         "edge_v": (0.0, 12.0, 0.0)}, (2, 2),
                   material=Material(color=(0.0, 1.0, 0.0), shading="unlit"))
    scene = replace(_look_down_z(16, 12, (pane(0.0), pane(-2.0), wall)), background=(0.0, 0.0, 1.0))
    red = 0.25 + 0.75 * 0.25
    for depth, expect in ((1, (red, 0.0, 0.75 * 0.75)), (2, (red, 0.75 * 0.75, 0.0))):
        for hit_test in HIT_TESTS:
            image = Renderer(replace(scene, max_depth=depth), hit_test).render()
            np.testing.assert_allclose(image[3:9, 4:12], np.broadcast_to(expect, (6, 8, 3)), atol=1e-6,
                                       err_msg=f"max_depth {depth}, {hit_test}")


def _pixel_dir(scene, i, j):
    """Unit world direction of pixel (i, j) for a camera at (0, 0, z) looking down -z (docs/how-it-works.md)."""
    c = scene.camera
    a = math.tan(math.radians(c.fov) / 2.0)
    s = 2.0 * a / c.width
    b = s * c.height / 2.0
    return _unit((-a + (i + 0.5) * s, b - (j + 0.5) * s, -1.0))


def _project(scene, p):
    """Continuous pixel coordinates of world point p, same camera as :func:`_pixel_dir`."""
    c = scene.camera
    a = math.tan(math.radians(c.fov) / 2.0)
    s = 2.0 * a / c.width
    b = s * c.height / 2.0
    z = c.eye[2] - p[2]
    return np.array([(p[0] / z + a) / s, (b - p[1] / z) / s])


PAPER_MISSES_GRAZING_BACK_FACE = pytest.mark.xfail(
    strict=False, reason="measured: the paper's point-to-line test misses the far face seen at a grazing angle "
                         "(stored points there are spaced wider than twice its threshold)")


@pytest.mark.parametrize("hit_test", sorted(HIT_TESTS))
@pytest.mark.parametrize("angle", [20.0, 40.0, 60.0])
def test_snell_at_a_known_angle(angle, hit_test, request):
    """The chain's first segment obeys sin(theta2) = sin(theta1) / ior."""
    if hit_test == "paper" and angle >= 60.0:
        request.applymarker(PAPER_MISSES_GRAZING_BACK_FACE)
    ior = 1.5
    box = Surface("glass", "box", {"center": (0.0, 0.0, 0.0), "size": (3.0, 3.0, 1.5)}, (8, 8),
                  rotate=(0.0, angle, 0.0), material=replace(GLASS, ior=ior))
    scene = _look_down_z(97, 73, [box, _wall(-4.0)])  # odd: the centre pixel's ray is exactly -z
    colour, chain = Renderer(scene, hit_test).trace_pixel(48, 36)
    assert [c.surface_id for c in chain[:2]] == ["glass", "glass"]
    n_out = _rot_y(angle) @ np.array([0.0, 0.0, 1.0])  # the front face's outward normal
    d = np.array([0.0, 0.0, -1.0])
    sin1 = np.linalg.norm(np.cross(d, -n_out))
    assert sin1 == pytest.approx(math.sin(math.radians(angle)), abs=1e-12)
    p1, p2 = (np.asarray(c.position) for c in chain[:2])
    t = _unit(p2 - p1)
    sin2 = np.linalg.norm(np.cross(t, -n_out))
    # surfel: p2 lies on the refracted line; paper: within the point's threshold of it
    tol = 1e-5 if hit_test == "surfel" else 1.5 * chain[1].threshold / np.linalg.norm(p2 - p1)
    assert np.dot(t, -n_out) > 0.0  # into the glass
    assert sin2 == pytest.approx(sin1 / ior, abs=tol)
    assert abs(t[1]) < tol + 1e-6  # in the plane of incidence


def _slab_landings(hit_test):
    """Through a tilted slab the wall is seen along a line parallel to the eye
    ray, displaced by d = thickness sin(theta1 - theta2) / cos(theta2).

    Returns, for 25 pixels on the slab, (pixel, chain surface ids, pixel
    distance between the chain's last point and the analytic landing point,
    pixel distance between the undeviated and the analytic landing points).
    """
    ior, thick, angle, wall_z = 1.5, 0.6, 45.0, -3.0
    slab = Surface("slab", "box", {"center": (0.0, 0.0, 0.0), "size": (2.4, 2.4, thick)}, (8, 8),
                   rotate=(0.0, angle, 0.0), material=replace(GLASS, ior=ior))
    scene = _look_down_z(160, 120, [slab, _wall(wall_z)])
    renderer = Renderer(scene, hit_test)
    n = _rot_y(angle) @ np.array([0.0, 0.0, 1.0])
    eye = np.array(scene.camera.eye)
    out = []
    for i in range(70, 91, 5):
        for j in range(50, 71, 5):
            d = _pixel_dir(scene, i, j)
            # front face: n . (P - c) = thick / 2
            p1 = eye + (thick / 2.0 - n @ eye) / (n @ d) * d
            cos1 = -(n @ d)
            th1 = math.acos(cos1)
            th2 = math.asin(math.sin(th1) / ior)
            offset = thick * math.sin(th1 - th2) / math.cos(th2)
            e = (-n - cos1 * d) / math.sin(th1)  # perpendicular to d, towards the inside
            start = p1 + offset * e
            land = start + (wall_z - start[2]) / d[2] * d
            straight = p1 + (wall_z - p1[2]) / d[2] * d
            _, chain = renderer.trace_pixel(i, j)
            seen = _project(scene, np.asarray(chain[-1].position))
            out.append(((i, j), [c.surface_id for c in chain], np.linalg.norm(seen - _project(scene, land)),
                        np.linalg.norm(_project(scene, straight) - _project(scene, land))))
    return out


@pytest.mark.parametrize("hit_test", [
    "surfel", pytest.param("paper", marks=pytest.mark.xfail(
        strict=False, reason="measured: the paper's test misses the slab's far face on 9 of the 25 pixels"))])
def test_slab_shifts_the_wall_by_the_lateral_offset(hit_test):
    landings = _slab_landings(hit_test)
    assert len(landings) == 25
    for pixel, ids, error, shift in landings:
        assert ids == ["slab", "slab", "wall"], pixel
        assert error < 1.0, pixel
        assert shift > 3.0  # the shift itself is several pixels, so the check means something


def test_slab_offset_where_the_paper_test_finds_the_far_face():
    """The paper's test: where the chain is complete it lands within a pixel
    (measured: 16 of 25 complete, within 0.63 pixels)."""
    landings = _slab_landings("paper")
    complete = [(pixel, error) for pixel, ids, error, _ in landings if ids == ["slab", "slab", "wall"]]
    assert len(complete) >= 13
    for pixel, error in complete:
        assert error < 1.0, pixel


@pytest.mark.parametrize("hit_test", sorted(HIT_TESTS))
def test_invisible_sphere_changes_only_its_silhouette(hit_test):
    """ior 1 and opacity 0: the image equals the scene without the sphere,
    except within a pixel of the sphere's outline."""
    scene = glass_scene(160, 120, opacity=0.0, ior=1.0, shading="unlit")
    without = replace(scene, surfaces=scene.surfaces[1:])
    with_ball = Renderer(scene, hit_test).render()
    plain = Renderer(without, hit_test).render()
    ball = render_reference(scene).hit_surface == 0
    edge = np.zeros_like(ball)
    pad = np.pad(ball, 1, mode="edge")
    for dj in (-1, 0, 1):
        for di in (-1, 0, 1):
            edge |= pad[1 + dj:121 + dj, 1 + di:161 + di] != ball
    ring = edge.copy()  # the outline, widened by one pixel each side
    pad = np.pad(edge, 1)
    for dj in (-1, 0, 1):
        for di in (-1, 0, 1):
            ring |= pad[1 + dj:121 + dj, 1 + di:161 + di]
    assert (ball & ~ring).sum() > 1000  # plenty of pixels seen through the sphere
    changed = (with_ball != plain).any(axis=-1)
    assert not (changed & ~ring).any(), f"{(changed & ~ring).sum()} pixels changed away from the outline"


def test_total_internal_reflection_is_a_mirror():
    """k < 0: T = 2 cos1 N - V, the mirror of the arriving direction (unit)."""
    n = _unit((0.0, 1.0, 0.0))
    d = _unit((1.0, 0.3, 0.0))  # leaving glass of ior 2.4 at 73 degrees from the normal
    tx, ty, tz, tir = RK.refract(*d, *n, 2.4, 1.0)
    assert tir
    assert np.allclose((tx, ty, tz), d - 2.0 * (d @ n) * n, atol=1e-12)
    tx, ty, tz, tir = RK.refract(*d, *n, 1.05, 1.0)  # critical angle 72 degrees: still inside
    assert tir
    tx, ty, tz, tir = RK.refract(*_unit((1.0, 1.0, 0.0)), *n, 1.2, 1.0)  # 45 degrees leaves
    assert not tir
    assert math.hypot(tx, ty, tz) == pytest.approx(1.0)


def test_checking_segment_ends_at_the_vanishing_point_or_the_border():
    """2.3: from P's projection to the vanishing point of T when the ray runs
    away from the eye's plane, else through a nearer point's projection out to
    the screen's border (docs/how-it-works.md's projection, independent of the kernel)."""
    view = make_view((0.0, 0.0, 0.0), (0.0, 0.0, -1.0), (0.0, 1.0, 0.0), 60.0, 64, 48)
    vp = ViewArrays.of(view)

    def project(x, y, z):
        return np.array([(x / z + view.a) / view.s, (view.b - y / z) / view.s])

    p = np.array([0.1, 0.05, 2.0])  # view coordinates
    w = _unit((0.05, -0.02, 1.0))
    sx, sy, ex, ey = RK.checking_segment(vp, *p, *w)
    assert np.allclose((sx, sy), project(*p), atol=1e-9)
    assert np.allclose((ex, ey), project(*w), atol=1e-9)  # where p + lam w goes as lam grows
    w = _unit((0.3, 0.1, -0.2))  # towards the eye's plane: the path leaves the screen
    sx, sy, ex, ey = RK.checking_segment(vp, *p, *w)
    near = project(*(p + 1.0 * w))
    along = near - (sx, sy)
    assert abs(along[0] * (ey - sy) - along[1] * (ex - sx)) < 1e-6 * np.hypot(ex - sx, ey - sy)
    assert along @ (ex - sx, ey - sy) > 0.0
    assert min(abs(ex - 0.0), abs(ex - 64.0), abs(ey - 0.0), abs(ey - 48.0)) < 1e-9
    assert 0.0 <= ex <= 64.0 and 0.0 <= ey <= 48.0


@pytest.mark.parametrize("hit_test", sorted(HIT_TESTS))
def test_diamond_total_internal_reflection_is_finite(hit_test):
    """ior 2.4 (a cube on its corner): the exact chains reflect inside; ours
    stay finite and plausible."""
    scene = _scene("diamond", (160, 120))
    renderer = Renderer(scene, hit_test)
    image = renderer.render()
    assert np.isfinite(image).all()
    assert image.min() >= 0.0
    ref = _reference("diamond", (160, 120))
    assert image.max() <= max(1.5, 1.1 * ref.image.max())
    dirs = renderer.view.world_directions()
    k_gem = [s.id for s in scene.surfaces].index("gem")
    gem = np.argwhere(ref.hit_surface == k_gem)
    tables = build_tables(scene)
    tir_pixels = [(i, j) for j, i in gem[::7]
                  if any(h.total_internal_reflection for h in trace_ray(scene, scene.camera.eye, dirs[j, i], tables))]
    assert len(tir_pixels) >= 5  # the scene does exercise total internal reflection
    for i, j in tir_pixels[::max(1, len(tir_pixels) // 20)]:
        colour, chain = renderer.trace_pixel(i, j)
        assert np.isfinite(colour).all() and 1 <= len(chain) <= scene.max_depth + 1
    ok = np.abs(to8(image) - to8(ref.image)).max(axis=-1) <= TOL8
    # on the gem itself (measured at 160 x 120: surfel 98.4 %, paper 51.5 %: the
    # paper's test loses the far faces met at grazing angles inside the stone)
    assert ok[ref.on_path & (ref.hit_surface == k_gem)].mean() > {"surfel": 0.95, "paper": 0.45}[hit_test]


@pytest.mark.parametrize("hit_test", sorted(HIT_TESTS))
def test_trace_pixel_matches_the_image(hit_test):
    """trace_pixel's colour is the rendered pixel exactly, and its chain fits."""
    scene = _scene("two_spheres", (96, 72))
    renderer = Renderer(scene, hit_test)
    image = renderer.render()
    depth = renderer.last_depth.copy()
    opacity = {s.id: s.material.opacity for s in scene.surfaces}
    chains = 0
    for j in range(1, 72, 4):  # a sample: trace_pixel re-reads the whole store per call
        for i in range(1, 96, 6):
            colour, chain = renderer.trace_pixel(i, j)
            assert np.array_equal(np.float32(colour), image[j, i]), (i, j)
            assert len(chain) == depth[j, i]
            if not chain:
                continue
            first = chain[0]
            assert first.pixel == (i, j) and first.threshold == 0.0
            assert np.all(np.floor(_project_view(renderer.view, first.position)) == (i, j))
            for k, c in enumerate(chain):
                assert scene.surfaces[c.surface].id == c.surface_id
                assert c.opacity == opacity[c.surface_id]
                assert math.hypot(*c.normal) == pytest.approx(1.0, abs=1e-5)
                assert np.isfinite(c.position).all()
                if k > 0:
                    assert c.threshold > 0.0
                if k < len(chain) - 1:
                    assert c.opacity < 1.0  # only the last point may be opaque
            chains += len(chain) >= 2
    assert chains > 30  # many sampled pixels see through glass


def _project_view(view, p):
    return view.project(view.to_view(np.asarray(p)))


def _first_hit(renderer, origin, direction, cur):
    """The march's first hit (``RK.Hit``) of the ray origin + lam direction
    over the renderer's store, as a chain's ray from stored point ``cur``
    (outside its surface) would find it."""
    tracer = renderer.tracer
    store = StoreArrays.of(renderer.store)
    ray = RK.Ray(*map(float, origin), *map(float, _unit(direction)), int(cur), -1.0)
    return RK.march(store, tracer._update_pyramid(store), renderer.mesh_tables(), tracer._params, tracer._opts,
                    ray, np.zeros(tracer._read_grid[2], np.uint64))


def test_rays_passing_a_curved_silhouette_miss_it():
    """Rays that pass a sphere just outside (0.1 and 0.3 pixel footprints at
    its silhouette, seen from the eye), nearly along the eye's rays, miss it:
    they cross the planes of the triangles there, which lie outside the
    sphere, and the Newton step from such a crossing onto the curved
    triangle has no root to go to; it stopped off the surface and was taken
    as a hit (107 and 47 of these 200 rays until 2026-12-17: the speckle
    clusters of scenes/paper_solids.toml, rays from the glass ball's rim
    meeting the torus).  Rays 0.3 footprints inside it hit it, on the
    sphere."""
    ball = Surface("ball", "sphere", {"center": (0.0, 0.0, -5.0), "radius": 1.0}, (32, 16),
                   material=Material(color=(0.9, 0.5, 0.1), shading="lambert"))
    scene = Scene(camera=Camera(eye=(0.0, 0.0, 0.0), look_at=(0.0, 0.0, -1.0), fov=40.0, width=160, height=120),
                  surfaces=(ball, _wall(-12.0)))
    renderer = Renderer(scene, "surfel")
    sid = renderer.store.sid[:renderer.store.z.shape[0]]
    cur = np.flatnonzero(sid == 1)[0]  # a wall point: the rays' origin is on no surface they may meet
    centre = np.array([0.0, 0.0, -5.0])
    sin_t = 1.0 / 5.0  # the silhouette: where the eye's rays touch the sphere
    rng = np.random.default_rng(7)
    for delta in (-0.3, 0.1, 0.3):  # pixel footprints, outwards
        taken = 0
        for _ in range(200):
            a = rng.uniform(0.0, 2.0 * math.pi)
            n = math.sqrt(1.0 - sin_t ** 2) * np.array([math.cos(a), math.sin(a), 0.0]) + sin_t * np.array([0, 0, 1.0])
            q = centre + n  # on the silhouette, normal n
            along = _unit(q - (q @ n) * n)  # the eye's ray there, tangent to the sphere
            side = _unit(np.cross(n, along))
            tilt = rng.uniform(-0.35, 0.35)
            d = math.cos(tilt) * along + math.sin(tilt) * side
            foot = renderer.view.s * -q[2]
            hit = _first_hit(renderer, q + delta * foot * n - 1.2 * d, d, cur)
            on_ball = hit.h >= 0 and sid[hit.h] == 0
            taken += on_ball
            if on_ball:
                assert np.linalg.norm(np.array([hit.x, hit.y, hit.z]) - centre) == pytest.approx(1.0, abs=2e-3)
        if delta > 0.0:
            assert taken == 0, delta
        else:
            assert taken >= 190  # measured 199 of 200


def test_hit_normals_follow_a_sphere_finer_than_the_pixels():
    """A sphere tessellated finer than the pixels: a surfel hit's crossing
    often lies outside the candidate point's own (small) triangle.  Its
    normal must still be the mesh's normal at the crossing, which on a
    sphere mesh (vertices c + r n_i, normals n_i) is the direction from the
    centre to the crossing, to within the curved surface's (Phong
    tessellation's) own error; clamping to the triangle was off by up to
    0.018 rad here.  The crossing lies within 1e-3 of the exact sphere: a
    crossing far off its triangle is the plane's, and a plane through a
    point of the unit sphere is within d^2 / 2 of it at distance d, here
    under 1.5 pixel footprints (0.045)."""
    ball = Surface("ball", "sphere", {"center": (0.0, 0.0, -4.0), "radius": 1.0}, (512, 256), material=GLASS)
    scene = Scene(camera=Camera(eye=(0.0, 0.0, 0.0), look_at=(0.0, 0.0, -1.0), fov=40.0, width=160, height=120),
                  surfaces=(ball, _wall(-9.0)))
    renderer = Renderer(scene)
    hits = 0
    for y in range(30, 90, 4):
        for x in range(50, 110, 4):
            for c in renderer.trace_pixel(x, y)[1][1:]:
                if c.surface_id == "ball":
                    offset = np.subtract(c.position, (0.0, 0.0, -4.0))
                    assert np.linalg.norm(offset) == pytest.approx(1.0, abs=1e-3), (x, y)
                    cross = np.linalg.norm(np.cross(_unit(offset), c.normal))
                    assert cross < 1e-4 and np.dot(offset, c.normal) > 0.0, (x, y)  # radians
                    hits += 1
    assert hits > 200
