"""engine.reference, the exact tracer, against analytic answers."""

import math

import numpy as np
import pytest

from engine.kinds import surfaces as sf
from engine.kinds import box, cylinder, disk, rectangle, sphere, torus
from engine.camera import make_view, view_of
from engine.trace.environment import environment_arrays, environment_color
from engine.reference import build_tables, ray_color, render_reference, trace_ray
from engine.scene import Camera, Checker, Environment, Light, Material, Scene, Surface

GLASS = Material(opacity=0.0, ior=1.5, shading="unlit")
CHECKER = Material(color=(0.9, 0.9, 0.9), shading="unlit", checker=Checker(checks=(8, 6), color=(0.1, 0.1, 0.1)))


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def _rot_y(deg):
    a = math.radians(deg)
    return np.array([[math.cos(a), 0, math.sin(a)], [0, 1, 0], [-math.sin(a), 0, math.cos(a)]])


def _checker_color(material, u, v):
    cu, cv = material.checker.checks
    iu, iv = min(math.floor(u * cu), cu - 1), min(math.floor(v * cv), cv - 1)
    return np.array(material.checker.color if (iu + iv) % 2 else material.color)


def _wall(z=-10.0, half=6.0, material=CHECKER):
    return Surface(id="wall", kind="rectangle", material=material,
                   geometry=dict(corner=(-half, -half, z), edge_u=(2 * half, 0.0, 0.0), edge_v=(0.0, 2 * half, 0.0)))


def _slab(thickness=1.0, z_front=-3.0, ior=1.5, material=None):
    mat = material or Material(opacity=0.0, ior=ior, shading="unlit")
    return Surface(id="slab", kind="box", material=mat,
                   geometry=dict(center=(0.0, 0.0, z_front - thickness / 2), size=(20.0, 20.0, thickness)))


def _scene(*surfaces, **kw):
    kw.setdefault("camera", Camera(width=64, height=48))
    return Scene(surfaces=tuple(surfaces), **kw)


@pytest.fixture(scope="session", autouse=True)
def warm_kernels():
    render_reference(_scene(_wall(), Surface(id="b", kind="sphere", geometry=dict(center=(0, 0, -5), radius=1.0),
                                            material=GLASS), camera=Camera(width=4, height=3)))


# ---------------------------------------------------------------- refraction


def test_snell_at_30_degrees_into_a_slab():
    theta1 = math.radians(30.0)
    d = np.array([math.sin(theta1), 0.0, -math.cos(theta1)])
    hits = trace_ray(_scene(_slab()), (0.0, 0.0, 0.0), d)
    assert [h.surface_id for h in hits] == ["slab", "slab"]
    front, back = hits
    assert front.entering and not back.entering
    np.testing.assert_allclose(front.normal, (0, 0, 1), atol=1e-15)
    np.testing.assert_allclose(front.point, (3 * math.tan(theta1), 0, -3), atol=1e-12)
    t = front.direction_out
    sin2 = np.linalg.norm(np.cross(t, front.normal))
    assert sin2 == pytest.approx(math.sin(theta1) / 1.5, abs=1e-14)
    assert t[2] < 0 and t[0] > 0 and abs(t[1]) < 1e-15
    # leaving a parallel slab restores the direction
    np.testing.assert_allclose(back.direction_out, d, atol=1e-14)
    assert not front.total_internal_reflection and not back.total_internal_reflection


@pytest.mark.parametrize("deg", [10.0, 30.0, 55.0])
def test_slab_shifts_the_wall_by_the_lateral_offset(deg):
    thickness, z_wall = 1.2, -10.0
    theta1 = math.radians(deg)
    theta2 = math.asin(math.sin(theta1) / 1.5)
    offset = thickness * math.sin(theta1 - theta2) / math.cos(theta2)
    d = np.array([math.sin(theta1), 0.0, -math.cos(theta1)])
    scene = _scene(_slab(thickness), _wall(z_wall, half=20.0))
    hits = trace_ray(scene, (0.0, 0.0, 0.0), d)
    assert [h.surface_id for h in hits] == ["slab", "slab", "wall"]
    wall_hit = hits[-1]
    # distance of the wall point from the unrefracted line = the lateral offset
    p = wall_hit.point
    assert np.linalg.norm(np.cross(p, d)) == pytest.approx(offset, abs=1e-12)
    # along the wall, the pattern moves by offset / cos(theta1) towards the normal
    x_straight = -z_wall * math.tan(theta1)
    assert p[0] == pytest.approx(x_straight - offset / math.cos(theta1), abs=1e-12)
    # and the pixel shows the checker colour there (glass: opacity 0, so I = I_far)
    u, v = (p[0] + 20.0) / 40.0, (p[1] + 20.0) / 40.0
    assert (wall_hit.u, wall_hit.v) == pytest.approx((u, v), abs=1e-12)
    np.testing.assert_allclose(ray_color(scene, (0, 0, 0), d), _checker_color(CHECKER, u, v), atol=1e-15)


def test_total_internal_reflection_at_ior_2_4():
    # enter the +z face at 40 degrees; inside, the +x side face is met at
    # 90 - 15.5 degrees, beyond the critical angle asin(1/2.4) = 24.6 degrees
    box = Surface(id="gem", kind="box", geometry=dict(center=(0.0, 0.0, -5.0), size=(1.0, 4.0, 4.0)),
                  material=Material(opacity=0.0, ior=2.4, shading="unlit", color=(0.3, 0.6, 0.9)))
    theta1 = math.radians(40.0)
    d = np.array([math.sin(theta1), 0.0, -math.cos(theta1)])
    entry = np.array([0.4, 0.0, -3.0])
    origin = entry - 2.0 * d
    scene = _scene(box, _wall(-12.0, half=30.0), max_depth=8)
    hits = trace_ray(scene, origin, d)
    np.testing.assert_allclose(hits[0].point, entry, atol=1e-12)
    assert hits[1].surface_id == "gem" and hits[1].total_internal_reflection
    np.testing.assert_allclose(hits[1].normal, (1, 0, 0), atol=1e-15)
    t_in = hits[0].direction_out
    np.testing.assert_allclose(hits[1].direction_out, t_in * (-1, 1, 1), atol=1e-14)
    color = ray_color(scene, origin, d)
    assert np.all(np.isfinite(color))
    # a glass sphere of ior 2.4 renders finite colours
    ball = Surface(id="ball", kind="sphere", geometry=dict(center=(0, 0, -5), radius=1.5),
                   material=Material(opacity=0.1, ior=2.4))
    res = render_reference(_scene(ball, _wall(), lights=(Light(),)))
    assert np.all(np.isfinite(res.image))
    assert res.depth.max() >= 3


def test_ior_one_sphere_leaves_the_background_unchanged():
    ball = Surface(id="ball", kind="sphere", geometry=dict(center=(0.2, -0.1, -5.0), radius=1.3),
                   material=Material(opacity=0.0, ior=1.0, shading="phong"))
    plain = render_reference(_scene(_wall(), lights=(Light(),)))
    through = render_reference(_scene(ball, _wall(), lights=(Light(),)))
    assert (through.hit_surface == 0).sum() > 300  # the ball covers many pixels
    differ = np.any(np.abs(through.image - plain.image) > 1e-12, axis=-1)
    assert differ.sum() <= 0.005 * differ.size


def test_partial_opacity_composites_and_max_depth_counts_refractions():
    """docs/scene-format.md: max_depth is the most refraction events per pixel; the
    ray leaving the point found after the last one takes the environment."""
    def pane(z):
        return Surface(id=f"pane{z}", kind="rectangle",
                       geometry=dict(corner=(-5, -5, z), edge_u=(10, 0, 0), edge_v=(0, 10, 0)),
                       material=Material(opacity=0.25, ior=1.0, shading="unlit", color=(1.0, 0.0, 0.0)))

    wall = _wall(material=Material(shading="unlit", color=(0.0, 1.0, 0.0)))
    d = _unit((0.1, 0.05, -1.0))
    bg = (0.0, 0.0, 1.0)
    # one pane: its one refraction is allowed, so the wall behind is seen
    one = ray_color(_scene(pane(-3), wall, background=bg, max_depth=1), (0, 0, 0), d)
    np.testing.assert_allclose(one, [0.25, 0.75, 0.0], atol=1e-15)
    # two panes, one refraction: the second pane is found, and beyond it the environment
    two_panes = (pane(-3), pane(-4), wall)
    limited = ray_color(_scene(*two_panes, background=bg, max_depth=1), (0, 0, 0), d)
    np.testing.assert_allclose(limited, [0.25 + 0.75 * 0.25, 0.0, 0.75 * 0.75], atol=1e-15)
    full = ray_color(_scene(*two_panes, background=bg, max_depth=2), (0, 0, 0), d)
    np.testing.assert_allclose(full, [0.25 + 0.75 * 0.25, 0.75 * 0.75, 0.0], atol=1e-15)


# ---------------------------------------------------------------- geometry


def test_sphere_hit_point_and_normal_from_outside():
    c, r = np.array([0.3, -0.2, -5.0]), 1.2
    ball = Surface(id="ball", kind="sphere", geometry=dict(center=tuple(c), radius=r), material=Material())
    o = np.array([0.1, 0.4, 1.0])
    d = _unit(c + (0.5, 0.3, 0.2) - o)
    # |o + t d - c|^2 = r^2, nearest root
    w = o - c
    b = np.dot(w, d)
    t = -b - math.sqrt(b * b - (np.dot(w, w) - r * r))
    p = o + t * d
    hits = trace_ray(_scene(ball), o, d)
    assert len(hits) == 1
    assert hits[0].t == pytest.approx(t, rel=1e-14)
    np.testing.assert_allclose(hits[0].point, p, atol=1e-13)
    np.testing.assert_allclose(hits[0].normal, (p - c) / r, atol=1e-13)
    assert hits[0].entering


def test_ellipsoid_from_non_uniform_scale():
    scale, ang, move = np.array([2.0, 1.0, 0.5]), 30.0, np.array([0.5, 0.2, -5.0])
    ell = Surface(id="ell", kind="sphere", geometry=dict(center=(0.0, 0.0, 0.0), radius=1.0),
                  scale=tuple(scale), rotate=(0.0, ang, 0.0), translate=tuple(move), material=Material())
    rot = _rot_y(ang)
    rng = np.random.default_rng(5)
    scene = _scene(ell)
    tables = build_tables(scene)
    for _ in range(20):
        o = np.array([0.0, 0.0, 0.0])
        target = move + rot @ (scale * _unit(rng.normal(size=3)) * 0.8)
        d = _unit(target - o)
        # ellipsoid sum (q_k / s_k)^2 = 1 with q = R^T (P - move), P = o + t d
        qo, qd = rot.T @ (o - move) / scale, rot.T @ d / scale
        a, b, c = qd @ qd, 2 * qd @ qo, qo @ qo - 1.0
        t = (-b - math.sqrt(b * b - 4 * a * c)) / (2 * a)
        p = o + t * d
        q = rot.T @ (p - move)
        n = _unit(rot @ (q / scale ** 2))
        hit = trace_ray(scene, o, d, tables)[0]
        np.testing.assert_allclose(hit.point, p, atol=1e-12)
        np.testing.assert_allclose(hit.normal, n, atol=1e-12)
        # (u, v) of the unit sphere point q / scale
        s = q / scale
        assert hit.v == pytest.approx(math.acos(s[1]) / math.pi, abs=1e-12)
        assert hit.u == pytest.approx((math.atan2(-s[2], s[0]) / (2 * math.pi)) % 1.0, abs=1e-12)


def _hit_grid(scene, n=9, spread=0.35, origin=(0.0, 0.0, 0.0), forward=(0.0, 0.0, -1.0)):
    """trace_ray hits of a fan of rays from ``origin`` around ``forward``."""
    tables = build_tables(scene)
    f = _unit(forward)
    side = _unit(np.cross(f, (0.0, 1.0, 0.0)))
    up = np.cross(side, f)
    out = []
    for x in np.linspace(-spread, spread, n):
        for y in np.linspace(-spread, spread, n):
            d = _unit(f + x * side + y * up)
            hits = trace_ray(scene, origin, d, tables)
            if hits:
                out.append((d, hits[0]))
    return out


def test_checker_uv_on_sphere():
    mat = Material(shading="unlit", checker=Checker(checks=(12, 7)))
    c, r = (0.1, 0.2, -4.0), 1.1
    ball = Surface(id="s", kind="sphere", geometry=dict(center=c, radius=r), material=mat)
    # from the front, and looking at the seam u = 0 (+x) from the side
    hits = _hit_grid(_scene(ball)) + _hit_grid(_scene(ball), origin=(4.0, 0.2, -4.0), forward=(-1.0, 0.0, 0.0))
    assert len(hits) > 60
    us = np.array([h.u for _, h in hits])
    assert us.min() < 0.05 and us.max() > 0.95  # both sides of the seam
    for _, h in hits:
        p, _ = sphere.evaluate(c, r, h.u, h.v)
        np.testing.assert_allclose(p, h.point, atol=1e-12)
        assert 0.0 <= h.u < 1.0 and 0.0 <= h.v <= 1.0
        np.testing.assert_allclose(h.color, _checker_color(mat, h.u, h.v))


def test_checker_uv_on_rectangle_both_sides():
    mat = Material(shading="unlit", checker=Checker(checks=(5, 3)))
    g = dict(corner=(-1.0, -0.8, -3.0), edge_u=(2.0, 0.3, -0.5), edge_v=(-0.2, 1.6, 0.4))
    for flip in (False, True):
        geo = dict(g)
        if flip:  # the same plane seen from its back side
            geo["edge_u"], geo["edge_v"] = g["edge_v"], g["edge_u"]
        rect = Surface(id="r", kind="rectangle", geometry=geo, material=mat)
        hits = _hit_grid(_scene(rect))
        assert len(hits) > 30
        for _, h in hits:
            p, n = rectangle.evaluate(geo["corner"], geo["edge_u"], geo["edge_v"], h.u, h.v)
            np.testing.assert_allclose(p, h.point, atol=1e-12)
            np.testing.assert_allclose(h.normal, n, atol=1e-14)
            np.testing.assert_allclose(h.color, _checker_color(mat, h.u, h.v))


def test_checker_uv_on_box_faces():
    mat = Material(shading="unlit", checker=Checker(checks=(4, 4)))
    center, size = (0.0, 0.0, 0.0), (1.0, 0.8, 1.4)
    cube = Surface(id="b", kind="box", geometry=dict(center=center, size=size), material=mat,
                   rotate=(25.0, 40.0, 10.0), translate=(0.0, 0.0, -4.0))
    faces = box.faces(center, size)
    normals = [_unit(np.cross(eu, ev)) for _, eu, ev in faces]
    rot = sf.affine(cube)[0]
    seen = set()
    scene = _scene(cube)
    tables = build_tables(scene)
    rng = np.random.default_rng(2)
    for _ in range(300):
        d = _unit((rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), -1.0))
        # the faces seen from the eye, and those seen from behind the box
        for origin, direction in (((0, 0, 0), d), ((0, 0, -8), -d)):
            hits = trace_ray(scene, origin, direction, tables)
            if not hits:
                continue
            h = hits[0]
            obj_n = rot.T @ h.normal  # no scale: the normal matrix is R
            k = int(np.argmax([np.dot(obj_n, n) for n in normals]))
            seen.add(k)
            corner, eu, ev = faces[k]
            p = sf.transform_points(cube, corner + h.u * eu + h.v * ev)
            np.testing.assert_allclose(p, h.point, atol=1e-12)
            np.testing.assert_allclose(h.normal, sf.transform_normals(cube, normals[k]), atol=1e-12)
            np.testing.assert_allclose(h.color, _checker_color(mat, h.u, h.v))
    assert len(seen) >= 5


def test_uv_on_disk_and_cylinder():
    mat = Material(shading="unlit", checker=Checker(checks=(6, 4)))
    plate = Surface(id="d", kind="disk", geometry=dict(center=(0.0, 0.0, -4.0), normal=(0.2, 0.3, 1.0), radius=1.2),
                    material=mat)
    for _, h in _hit_grid(_scene(plate)):
        p, n = disk.evaluate((0.0, 0.0, -4.0), (0.2, 0.3, 1.0), 1.2, h.u, h.v)
        np.testing.assert_allclose(p, h.point, atol=1e-12)
        np.testing.assert_allclose(h.normal, n, atol=1e-14)
    g = dict(base=(0.0, -0.8, -4.0), axis=(0.3, 1.5, 0.4), radius=0.7, caps=True)
    cyl = Surface(id="c", kind="cylinder", geometry=g, material=mat)
    parts = set()
    for _, h in _hit_grid(_scene(cyl), n=13, spread=0.3):
        candidates = [cylinder.side(g["base"], g["axis"], g["radius"], h.u, h.v),
                      cylinder.cap(g["base"], g["axis"], g["radius"], False, h.u, h.v),
                      cylinder.cap(g["base"], g["axis"], g["radius"], True, h.u, h.v)]
        errs = [np.linalg.norm(p - h.point) + np.linalg.norm(n - h.normal) for p, n in candidates]
        k = int(np.argmin(errs))
        assert errs[k] < 1e-12
        parts.add(k)
    assert parts >= {0, 2}  # the side and the top cap face the eye


def test_invisible_surfaces_are_skipped():
    ball = Surface(id="ball", kind="sphere", geometry=dict(center=(0, 0, -5), radius=1.0), visible=False)
    res = render_reference(_scene(ball, _wall()))
    assert set(np.unique(res.hit_surface)) == {1}


def test_mesh_kinds_hit_near_the_true_surface():
    g = dict(center=(0.0, 0.0, -5.0), axis=(0.0, 1.0, 1.0), major=1.0, minor=0.35)
    donut = Surface(id="t", kind="torus", geometry=g, resolution=(16, 8), material=Material())
    e0, e1, ahat = sf.axis_frame(g["axis"])
    hits = _hit_grid(_scene(donut), n=15, spread=0.3)
    assert len(hits) > 40
    for _, h in hits:
        q = h.point - np.asarray(g["center"])
        radial = q - np.dot(q, ahat) * ahat
        ring = g["major"] * _unit(radial)
        assert abs(np.linalg.norm(q - ring) - g["minor"]) < 2e-3
        p, _ = torus.evaluate(g["center"], g["axis"], g["major"], g["minor"], h.u, h.v)
        assert np.linalg.norm(p - h.point) < 2e-2
        assert h.mesh


# ---------------------------------------------------------------- images


def _all_kinds_scene(**kw):
    glass = Material(opacity=0.1, ior=1.5)
    surfaces = (
        _wall(),
        Surface(id="ball", kind="sphere", geometry=dict(center=(-1.2, 0.6, -5), radius=0.7), material=glass),
        Surface(id="box", kind="box", geometry=dict(center=(1.2, 0.6, -5), size=(0.8, 0.8, 0.8)),
                rotate=(20, 30, 0), pivot=(1.2, 0.6, -5), material=glass),
        Surface(id="disk", kind="disk", geometry=dict(center=(0, 0.8, -4), normal=(0, 1, 1), radius=0.4),
                material=Material(opacity=0.5)),
        Surface(id="cyl", kind="cylinder", geometry=dict(base=(0, -1.2, -5), axis=(0.2, 0.9, 0), radius=0.4),
                scale=(1.0, 1.0, 2.0), pivot=(0, -1.2, -5), material=glass),
        Surface(id="torus", kind="torus", geometry=dict(center=(-1.2, -0.8, -5), axis=(0, 1, 0.5), major=0.5,
                                                          minor=0.2), resolution=(8, 4), material=glass),
        Surface(id="patch", kind="bezier", resolution=(4, 4), material=Material(opacity=0.3, ior=1.3),
                geometry=dict(control=[[(0.8 + 0.3 * i, -1.4 + 0.3 * j, -4.5 + 0.2 * (i == 1) * (j == 2))
                                        for j in range(4)] for i in range(4)])),
        Surface(id="hair", kind="hair", resolution=(6, 8), material=Material(color=(0.8, 0.5, 0.2)),
                geometry=dict(strands=[[(-0.3, -0.2, -4), (0.0, 0.1, -4.2), (0.3, -0.1, -4.1)]], radius=0.05)),
    )
    return _scene(*surfaces, lights=(Light(), Light(kind="point", position=(2, 3, 0))), **kw)


def test_no_nan_or_inf_and_consistent_with_trace_ray():
    scene = _all_kinds_scene()
    res = render_reference(scene)
    assert res.image.shape == (48, 64, 3) and res.image.dtype == np.float64
    assert np.all(np.isfinite(res.image))
    assert len(set(np.unique(res.hit_surface).tolist()) - {-1}) >= 6
    assert res.depth.max() <= scene.max_depth
    view = view_of(scene.camera)
    dirs = view.world_directions()
    tables = build_tables(scene)
    for j, i in [(10, 12), (24, 32), (30, 20), (5, 50), (40, 40)]:
        hits = trace_ray(scene, scene.camera.eye, dirs[j, i], tables)
        np.testing.assert_allclose(ray_color(scene, scene.camera.eye, dirs[j, i], tables), res.image[j, i],
                                   atol=1e-12)
        assert len(hits) == res.depth[j, i]
        assert res.hit_surface[j, i] == (hits[0].surface if hits else -1)


def test_environment_behind_everything():
    env = Environment(kind="gradient", zenith=(0.1, 0.2, 0.9), horizon=(1.0, 1.0, 1.0), nadir=(0.3, 0.2, 0.1))
    cam = Camera(look_at=(0.0, 0.5, -1.0), width=32, height=24, fov=90.0)
    scene = Scene(camera=cam, environment=env)
    res = render_reference(scene)
    view = view_of(cam)
    params, image = environment_arrays(scene)
    dirs = view.world_directions()
    expect = np.array([[environment_color(params, image, *d) for d in row] for row in dirs])
    np.testing.assert_allclose(res.image, expect, atol=1e-15)
    assert np.all(res.hit_surface == -1) and np.all(res.depth == 0) and np.all(res.on_path)


def _on_path_by_hand(view, hits):
    for h in hits:
        x, y, z = view.to_view(h.point)
        if not z > 0:
            return False
        px = (x / z + view.store_a) / view.s
        py = (view.store_b - y / z) / view.s
        if not (0 <= px < view.store_width and 0 <= py < view.store_height):
            return False
    return True


@pytest.mark.parametrize("guard_band", [0.0, 0.25])
def test_on_path_false_through_glass_to_outside_the_view(guard_band):
    ball = Surface(id="ball", kind="sphere", geometry=dict(center=(0.0, 0.0, -5.0), radius=1.6),
                   material=Material(opacity=0.0, ior=1.8, shading="unlit"))
    wall = _wall(-9.0, half=40.0)
    scene = _scene(ball, wall, guard_band=guard_band)
    res = render_reference(scene)
    cam = scene.camera
    view = view_of(cam, guard_band)
    through = res.hit_surface == 0
    direct = res.hit_surface == 1
    assert direct.any() and through.any()
    assert np.all(res.on_path[direct])  # a wall point seen directly is in the view
    assert not np.all(res.on_path[through])  # near the rim the ball looks outside
    assert np.any(res.on_path[through])
    dirs = view.world_directions()
    tables = build_tables(scene)
    js, is_ = np.nonzero(through)
    for j, i in list(zip(js, is_))[::7]:
        hits = trace_ray(scene, cam.eye, dirs[j, i], tables)
        assert res.on_path[j, i] == _on_path_by_hand(view, hits)
    if guard_band > 0:
        narrow = render_reference(_scene(ball, wall, guard_band=0.0))
        assert res.on_path.sum() > narrow.on_path.sum()


@pytest.mark.parametrize("guard_band", [0.0, 0.25])
def test_view_of_any_camera_is_make_view_of_its_fields(guard_band):
    from types import SimpleNamespace

    cam = Camera(eye=(1.0, 2.0, 3.0), look_at=(0.0, 0.5, -1.0), up=(0.1, 1.0, 0.0), fov=70.0, width=33, height=17)
    duck = SimpleNamespace(**{k: getattr(cam, k) for k in ("eye", "look_at", "up", "fov", "width", "height")})
    expect = make_view(cam.eye, cam.look_at, cam.up, cam.fov, cam.width, cam.height, guard_band)
    for view in (view_of(cam, guard_band), view_of(duck, guard_band)):
        assert (view.a, view.b, view.s, view.width, view.height, view.guard_x, view.guard_y) == (
            expect.a, expect.b, expect.s, expect.width, expect.height, expect.guard_x, expect.guard_y)
        assert np.array_equal(view.eye, expect.eye) and np.array_equal(view.basis, expect.basis)


@pytest.mark.parametrize("axis, degrees", [((0, 1, 0), 90.0), ((1, 2, -0.5), 37.0)])
def test_quaternion_turns_a_surface_as_the_same_rotation(axis, degrees):
    """A box turned by its ``quaternion`` (x, y, z, w) against the same turn as a
    rotation matrix (Rodrigues' formula here), in the transform and in the exact tracer."""
    a = np.asarray(axis, np.float64) / np.linalg.norm(axis)
    h = math.radians(degrees) / 2.0
    q = (*(a * math.sin(h)), math.cos(h))
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    r = np.eye(3) + math.sin(2 * h) * k + (1 - math.cos(2 * h)) * k @ k
    box = Surface("b", "box", {"center": (0.0, 0.0, 0.0), "size": (1.0, 0.6, 0.4)}, (2, 2),
                  scale=(1.2, 1.0, 0.8), translate=(0.1, 0.2, -0.3), pivot=(0.0, 0.1, 0.0), quaternion=q,
                  material=Material(checker=Checker((4, 4), (0.1, 0.2, 0.3))))
    m, offset = sf.affine(box)
    pivot = np.array([0.0, 0.1, 0.0])
    np.testing.assert_allclose(m, r * np.array([1.2, 1.0, 0.8])[None, :], atol=1e-15)
    np.testing.assert_allclose(offset, pivot - r @ pivot + np.array([0.1, 0.2, -0.3]), atol=1e-15)
    scene = Scene(camera=Camera(eye=(0.3, 1.2, 3.0), look_at=(0.0, 0.0, 0.0), width=48, height=36),
                  surfaces=(box,), lights=(Light(direction=(-1.0, -2.0, -1.0)),))
    # the same turn as rotate = (0, degrees, 0) where the axis is y: the two images agree
    if axis == (0, 1, 0):
        euler = Scene(camera=scene.camera, lights=scene.lights,
                      surfaces=(Surface("b", "box", box.geometry, (2, 2), scale=box.scale, rotate=(0.0, 90.0, 0.0),
                                        translate=box.translate, pivot=box.pivot, material=box.material),))
        a8 = np.rint(np.clip(render_reference(scene).image, 0, 1) * 255)
        b8 = np.rint(np.clip(render_reference(euler).image, 0, 1) * 255)
        assert np.mean(np.abs(a8 - b8).max(axis=2) <= 1) > 0.995
        assert a8.std() > 5
