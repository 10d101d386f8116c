"""engine.reference's exact shadow rays (docs/scene-format.md "Shadows") against
answers computed here with numpy: the ellipse of a sphere's shadow, the
factors 1 - t of crossed surfaces, point lights, and no bit changed without
shadows."""

import math
from dataclasses import replace

import numpy as np
import pytest

from engine.camera import view_of
from engine.reference import build_tables, light_visibility, ray_color, render_reference
from engine.scene import Camera, Light, Material, Scene, Surface

AMBIENT = 0.2
WHITE = Material(color=(1.0, 1.0, 1.0), shading="lambert")
OPAQUE = Material(color=(0.8, 0.2, 0.1), shading="phong")


def _floor(material=WHITE, half=20.0):
    return Surface(id="floor", kind="rectangle", material=material,
                   geometry=dict(corner=(-half, 0.0, half), edge_u=(2 * half, 0.0, 0.0), edge_v=(0.0, 0.0, -2 * half)))


def _sphere(center, radius, material=OPAQUE, id="ball"):
    return Surface(id=id, kind="sphere", geometry=dict(center=center, radius=radius), material=material)


def _scene(*surfaces, lights, camera=None, shadows=True):
    return Scene(camera=camera or Camera(eye=(3.0, 4.0, 6.0), look_at=(0.0, 0.0, 0.0), width=32, height=24),
                 surfaces=tuple(surfaces), lights=tuple(lights), ambient=AMBIENT, background=(0.0, 0.0, 0.0),
                 shadows=shadows)


def _seen(scene, point, eye=(3.0, 4.0, 6.0)):
    """The colour the reference sees along the ray from ``eye`` to ``point``."""
    return ray_color(scene, eye, np.asarray(point, dtype=np.float64) - np.asarray(eye, dtype=np.float64))


def _light_part(scene, point, eye=(3.0, 4.0, 6.0)):
    """The seen colour less its ambient part (an opaque white lambert or
    phong floor: C = 1), the light term alone."""
    return _seen(scene, point, eye) - AMBIENT


@pytest.fixture(scope="module", autouse=True)
def warm_kernels():
    scene = _scene(_floor(), _sphere((0, 1, 0), 0.5), lights=[Light(direction=(0, -1, 0))],
                   camera=Camera(width=4, height=3))
    render_reference(scene)
    render_reference(replace(scene, shadows=False))


# ---------------------------------------------------------------- the ellipse

THETA = math.radians(50.0)  # the light's angle from the vertical
CENTER = np.array([0.0, 1.5, 0.0])
RADIUS = 0.5


def _ellipse_scene(shadows=True):
    d = (math.sin(THETA), -math.cos(THETA), 0.0)  # the way the light travels
    x0 = CENTER[1] * math.tan(THETA)  # the shadow's centre on the floor
    camera = Camera(eye=(x0, 10.0, 0.0), look_at=(x0, 0.0, 0.0), up=(0.0, 0.0, -1.0), fov=14.0,
                    width=320, height=240)
    return _scene(_floor(), _sphere(tuple(CENTER), RADIUS), lights=[Light(direction=d, intensity=0.7)],
                  camera=camera, shadows=shadows)


def _floor_points(scene):
    """Each pixel ray's point on the floor y = 0, (h, w, 3)."""
    view = view_of(scene.camera)
    dirs = view.world_directions()
    eye = np.asarray(view.eye, dtype=np.float64)
    t = -eye[1] / dirs[..., 1]
    return eye + t[..., None] * dirs


def _ray_meets_sphere(points, direction, center, radius):
    """Does the half-line points + s direction, s > 0, meet the sphere? (numpy, (h, w))."""
    w = points - center
    b = w @ direction
    c = np.einsum("...i,...i", w, w) - radius * radius
    disc = b * b - c
    far = -b + np.sqrt(np.maximum(disc, 0.0))
    return (disc > 0.0) & (far > 0.0)


def test_sphere_shadow_on_a_plane_is_the_analytic_ellipse():
    scene = _ellipse_scene()
    result = render_reference(scene)
    assert (result.hit_surface == 0).all()  # the camera sees only the floor
    towards = -np.array([math.sin(THETA), -math.cos(THETA), 0.0])
    expected = _ray_meets_sphere(_floor_points(scene), towards, CENTER, RADIUS)
    lit = AMBIENT + 0.7 * math.cos(THETA)
    image = result.image[..., 0]
    assert np.allclose(image[expected], AMBIENT, rtol=0, atol=1e-12)
    assert np.allclose(image[~expected], lit, rtol=0, atol=1e-12)
    shadowed = image < (AMBIENT + lit) / 2
    assert np.array_equal(shadowed, expected)
    # area: the sphere's disk projected along the light, pi r^2 / cos(theta);
    # the floor is parallel to the image plane, so every pixel covers the same area
    width_on_floor = 2.0 * 10.0 * math.tan(math.radians(14.0) / 2.0)
    pixel_area = (width_on_floor / scene.camera.width) ** 2
    area = math.pi * RADIUS ** 2 / math.cos(THETA)
    assert not shadowed[0].any() and not shadowed[-1].any() and not shadowed[:, 0].any() and not shadowed[:, -1].any()
    assert shadowed.sum() * pixel_area == pytest.approx(area, rel=0.01)


def test_without_shadows_the_image_is_the_unshadowed_lambert_term():
    scene = _ellipse_scene(shadows=False)
    image = render_reference(scene).image
    assert np.allclose(image, AMBIENT + 0.7 * math.cos(THETA), rtol=0, atol=1e-12)
    # the lit pixels with shadows on are these very bits (visibility exactly 1)
    on = render_reference(_ellipse_scene()).image
    lit = on[..., 0] > AMBIENT + 0.1
    assert lit.mean() > 0.5
    assert np.array_equal(on[lit], image[lit])


# ---------------------------------------------------------------- 1 - t per crossing


@pytest.mark.parametrize("shading", ["lambert", "phong"])
@pytest.mark.parametrize("t", [0.25, 0.5, 0.9])
def test_a_pane_of_opacity_t_passes_one_minus_t_of_the_light(t, shading):
    # a horizontal pane over the floor, light at 45 degrees: the shadow is
    # shifted by +1 in x; the eye sees the floor beside the pane, not through it
    pane = Surface(id="pane", kind="rectangle", material=Material(opacity=t, ior=1.0, shading="lambert"),
                   geometry=dict(corner=(-1.0, 1.0, 1.0), edge_u=(2.0, 0.0, 0.0), edge_v=(0.0, 0.0, -2.0)))
    floor = _floor(Material(color=(1.0, 1.0, 1.0), shading=shading, specular=0.5, shininess=8.0))
    light = Light(direction=(1.0, -1.0, 0.0), intensity=0.8)
    on = _scene(floor, pane, lights=[light])
    off = replace(on, shadows=False)
    eye = (1.0, 5.0, 8.0)
    inside, outside = (1.0, 0.0, 0.0), (3.0, 0.0, 0.0)
    assert ray_color(on, eye, np.subtract(inside, eye)).max() < ray_color(off, eye, np.subtract(inside, eye)).max()
    for point in (inside, outside):
        base = _light_part(off, point, eye)
        assert (base > 0.1).all()
    np.testing.assert_allclose(_light_part(on, inside, eye), (1.0 - t) * _light_part(off, inside, eye), rtol=1e-12)
    np.testing.assert_array_equal(_seen(on, outside, eye), _seen(off, outside, eye))


def test_clear_glass_casts_no_shadow():
    glass = Material(opacity=0.0, ior=1.5, shading="phong")
    on = _scene(_floor(), _sphere((0.0, 1.0, 0.0), 0.6, glass), lights=[Light(direction=(-0.3, -1.0, -0.2))],
                camera=Camera(eye=(0.0, 3.0, 4.0), look_at=(0.0, 0.5, 0.0), width=64, height=48))
    assert np.array_equal(render_reference(on).image, render_reference(replace(on, shadows=False)).image)
    assert light_visibility(on, 0, (0.3, 0.0, 0.2), (0.0, 1.0, 0.0)) == 1.0


@pytest.mark.parametrize("t", [0.2, 0.5])
def test_a_glass_sphere_of_opacity_t_is_crossed_twice(t):
    glass = Material(opacity=t, ior=1.5, shading="phong")
    on = _scene(_floor(), _sphere((0.0, 1.0, 0.0), 0.5, glass), lights=[Light(direction=(0.0, -1.0, 0.0))])
    off = replace(on, shadows=False)
    eye = (3.0, 2.0, 0.0)  # the ray to the shadow's centre passes 0.83 from the sphere's centre
    centre = (0.0, 0.0, 0.0)
    np.testing.assert_allclose(_light_part(on, centre, eye), (1.0 - t) ** 2 * _light_part(off, centre, eye),
                               rtol=1e-12)
    assert light_visibility(on, 0, centre, (0.0, 1.0, 0.0)) == pytest.approx((1.0 - t) ** 2, rel=1e-15)
    # through the rim: still two crossings; beside it: none
    assert light_visibility(on, 0, (0.49, 0.0, 0.0), (0.0, 1.0, 0.0)) == pytest.approx((1.0 - t) ** 2, rel=1e-15)
    assert light_visibility(on, 0, (0.51, 0.0, 0.0), (0.0, 1.0, 0.0)) == 1.0


def test_the_point_itself_is_not_a_crossing():
    glass = Material(opacity=0.3, ior=1.5, shading="phong")
    scene = _scene(_sphere((0.0, 0.0, 0.0), 1.0, glass), lights=[Light(direction=(0.0, -1.0, 0.0))])
    rng = np.random.default_rng(1)
    normals = rng.normal(size=(400, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    tables = build_tables(scene)
    for n in normals:
        vis = light_visibility(scene, 0, n, n, tables)  # on the unit sphere: point = normal
        if n[1] > 1e-9:  # lit side: the half-line leaves the sphere
            assert vis == 1.0
        elif n[1] < -1e-9:  # the far side: it crosses the sphere once more, not twice
            assert vis == pytest.approx(0.7, rel=1e-15)
        # either orientation of the normal gives the same
        assert light_visibility(scene, 0, n, -n, tables) == vis


@pytest.mark.parametrize("grazing", [1e-2, 1e-5, 1e-8, 0.0])
def test_a_plane_never_shadows_itself_even_at_grazing_light(grazing):
    floor = _floor(Material(color=(1.0, 1.0, 1.0), shading="phong"))
    box = Surface(id="box", kind="box", material=OPAQUE, geometry=dict(center=(0.0, 2.0, 0.0), size=(1.0, 1.0, 1.0)))
    d = (-math.sqrt(1.0 - grazing * grazing), -grazing, 0.0)
    scene = _scene(floor, box, lights=[Light(direction=d)])
    for x in np.linspace(-5.0, 5.0, 41):
        assert light_visibility(scene, 0, (x, 0.0, 0.3), (0.0, 1.0, 0.0)) == 1.0
        # and the box's faces lit from the side
        assert light_visibility(scene, 0, (0.5, 1.5 + x / 20.0, 0.1), (1.0, 0.0, 0.0)) == 1.0


def test_a_box_resting_on_the_floor_shadows_right_up_to_its_contact():
    box = Surface(id="box", kind="box", material=OPAQUE, geometry=dict(center=(0.0, 0.5, 0.0), size=(1.0, 1.0, 1.0)))
    scene = _scene(_floor(), box, lights=[Light(direction=(1.0, -1.0, 0.0))])
    up = (0.0, 1.0, 0.0)
    for gap in (1e-6, 1e-3, 0.5, 0.999):  # beside the face x = 0.5, away from the light: shadowed
        assert light_visibility(scene, 0, (0.5 + gap, 0.0, 0.0), up) == 0.0
    for gap in (1e-6, 1e-3):  # on the lit side
        assert light_visibility(scene, 0, (-0.5 - gap, 0.0, 0.0), up) == 1.0
    assert light_visibility(scene, 0, (1.501, 0.0, 0.0), up) == 1.0


# ---------------------------------------------------------------- point lights


def test_point_light_behind_an_occluder_is_dark_beyond_the_light_casts_nothing():
    light = Light(kind="point", position=(0.0, 2.0, 0.0), intensity=0.9)
    blocked = _scene(_floor(), _sphere((0.0, 1.0, 0.0), 0.3), lights=[light])
    beyond = _scene(_floor(), _sphere((0.0, 3.0, 0.0), 0.3), lights=[light])
    p = (0.0, 0.0, 0.0)
    np.testing.assert_allclose(_seen(blocked, p), AMBIENT, rtol=0, atol=1e-15)  # white floor: C * ambient
    assert (_light_part(replace(blocked, shadows=False), p) > 0.5).all()
    np.testing.assert_array_equal(_seen(beyond, p), _seen(replace(beyond, shadows=False), p))
    assert light_visibility(beyond, 0, p, (0.0, 1.0, 0.0)) == 1.0
    # the shadow is the sphere's cone from the light: radius 2 tan(asin 0.3) = 0.629 on the floor
    assert light_visibility(blocked, 0, (0.62, 0.0, 0.0), (0.0, 1.0, 0.0)) == 0.0
    assert light_visibility(blocked, 0, (0.0, 0.0, -0.64), (0.0, 1.0, 0.0)) == 1.0


def test_point_light_segment_ends_at_the_light():
    # an opaque pane just beyond the light: nothing; just before it: dark
    for y, expected in ((2.0 + 1e-6, 1.0), (2.0 - 1e-6, 0.0)):
        pane = Surface(id="pane", kind="rectangle", material=OPAQUE,
                       geometry=dict(corner=(-1.0, y, 1.0), edge_u=(2.0, 0.0, 0.0), edge_v=(0.0, 0.0, -2.0)))
        scene = _scene(_floor(), pane, lights=[Light(kind="point", position=(0.0, 2.0, 0.0))])
        assert light_visibility(scene, 0, (0.3, 0.0, -0.2), (0.0, 1.0, 0.0)) == expected


def test_directional_light_half_line_goes_towards_the_light_only():
    # an occluder on the far side of the point from the light casts nothing
    scene = _scene(_floor(), _sphere((0.0, -2.0, 0.0), 0.5), lights=[Light(direction=(0.0, -1.0, 0.0))])
    assert light_visibility(scene, 0, (0.0, 0.0, 0.0), (0.0, 1.0, 0.0)) == 1.0
    assert light_visibility(scene, 0, (0.0, -4.0, 0.0), (0.0, 1.0, 0.0)) == 0.0


# ---------------------------------------------------------------- meshes, kinds, lights


@pytest.mark.parametrize("t", [0.3, 1.0])
def test_a_closed_mesh_counts_each_crossing(t):
    torus = Surface(id="ring", kind="torus", material=Material(opacity=t, ior=1.5),
                    geometry=dict(center=(0.0, 1.0, 0.0), axis=(0.0, 0.0, 1.0), major=0.6, minor=0.2),
                    resolution=(64, 32))
    scene = _scene(_floor(), torus, lights=[Light(direction=(0.0, -1.0, 0.0))])
    up = (0.0, 1.0, 0.0)
    # (off the mesh's vertex rows at z = 0 and x = 0: a shadow ray through
    # an edge shared by two triangles counts both, a case of measure zero)
    # the tube stands along the vertical line x = 0.6: entered and left, twice
    assert light_visibility(scene, 0, (0.6, 0.0, 0.013), up) == pytest.approx((1.0 - t) ** 2, rel=1e-12)
    # x = 0: through the ring's top and bottom tubes, four crossings
    assert light_visibility(scene, 0, (0.013, 0.0, 0.011), up) == pytest.approx((1.0 - t) ** 4, rel=1e-12)
    # x = 0.3, z = 0.3: beside the ring's plane and its tube
    assert light_visibility(scene, 0, (0.3, 0.0, 0.3), up) == 1.0


def test_cylinder_disk_and_box_crossings():
    t = 0.4
    glass = Material(opacity=t, ior=1.5)
    capped = Surface(id="can", kind="cylinder", material=glass,
                     geometry=dict(base=(0.0, 1.0, 0.0), axis=(0.0, 1.0, 0.0), radius=0.5))
    side = Surface(id="tube", kind="cylinder", material=glass,
                   geometry=dict(base=(3.0, 1.0, 0.0), axis=(0.0, 0.0, 1.0), radius=0.5, caps=False))
    disk = Surface(id="disk", kind="disk", material=glass,
                   geometry=dict(center=(-3.0, 1.0, 0.0), normal=(0.3, 1.0, 0.0), radius=0.5))
    box = Surface(id="box", kind="box", material=glass, geometry=dict(center=(0.0, 1.0, 3.0), size=(1.0, 1.0, 1.0)),
                  rotate=(0.0, 30.0, 0.0), pivot=(0.0, 1.0, 3.0), scale=(1.0, 2.0, 1.0))
    scene = _scene(_floor(), capped, side, disk, box, lights=[Light(direction=(0.0, -1.0, 0.0))])
    up = (0.0, 1.0, 0.0)
    assert light_visibility(scene, 0, (0.1, 0.0, 0.1), up) == pytest.approx((1 - t) ** 2)  # both caps
    assert light_visibility(scene, 0, (3.2, 0.0, 0.5), up) == pytest.approx((1 - t) ** 2)  # the side, twice
    assert light_visibility(scene, 0, (-3.1, 0.0, 0.1), up) == pytest.approx(1 - t)  # a disk, once
    assert light_visibility(scene, 0, (0.1, 0.0, 3.1), up) == pytest.approx((1 - t) ** 2)  # top and bottom faces
    assert light_visibility(scene, 0, (1.5, 0.0, 1.5), up) == 1.0


def test_each_light_has_its_own_visibility_and_invisible_surfaces_cast_nothing():
    lights = [Light(direction=(0.0, -1.0, 0.0)), Light(direction=(1.0, -1.0, 0.0)),
              Light(kind="point", position=(0.0, 0.5, 0.0))]
    scene = _scene(_floor(), _sphere((0.0, 1.0, 0.0), 0.3), lights=lights)
    p, up = (0.0, 0.0, 0.0), (0.0, 1.0, 0.0)
    assert [light_visibility(scene, k, p, up) for k in range(3)] == [0.0, 1.0, 1.0]
    hidden = replace(scene, surfaces=(scene.surfaces[0], replace(scene.surfaces[1], visible=False)))
    assert light_visibility(hidden, 0, p, up) == 1.0
    with pytest.raises(IndexError):
        light_visibility(scene, 3, p, up)


def test_shadow_images_are_finite_and_the_same_on_any_thread_count():
    import numba

    scene = _scene(_floor(), _sphere((0.0, 1.0, 0.0), 0.5, Material(opacity=0.4)),
                   _sphere((1.0, 0.5, 0.5), 0.4), lights=[Light(direction=(-0.4, -1.0, -0.3)),
                                                         Light(kind="point", position=(1.0, 2.0, 1.0))],
                   camera=Camera(eye=(0.0, 3.0, 4.0), look_at=(0.0, 0.5, 0.0), width=48, height=36))
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        one = render_reference(scene).image
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        two = render_reference(scene).image
    finally:
        numba.set_num_threads(before)
    assert np.isfinite(one).all()
    assert np.array_equal(one, two)
    assert (one != render_reference(replace(scene, shadows=False)).image).any()
