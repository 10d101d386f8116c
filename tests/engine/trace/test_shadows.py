"""Shadows from light stores (docs/scene-format.md "Shadows"), checked against
analytic shadows, against the images without shadows where nothing is in
the way, and incrementally against full rebuilds."""

import os
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import edited_states, images_per_thread_count
from engine.camera import view_of
from engine.render import Renderer
from engine.scene import Camera, Light, Material, Scene, Surface

WHITE = Material(color=(1.0, 1.0, 1.0), shading="lambert")
FLOOR = Surface("floor", "rectangle", {"corner": (-6.0, 0.0, 6.0), "edge_u": (12.0, 0.0, 0.0),
                                       "edge_v": (0.0, 0.0, -12.0)}, (2, 2), material=WHITE)
CENTRE, RADIUS = np.array([0.0, 2.0, 0.0]), 0.6
# straight down from high above, so that the floor fills the image
TOP = Camera(eye=(1.6, 12.0, 0.6), look_at=(1.6, 0.0, 0.6), up=(0.0, 0.0, -1.0), fov=40.0, width=240, height=180)


def ball(opacity=1.0, centre=CENTRE, radius=RADIUS):
    return Surface("ball", "sphere", {"center": tuple(centre), "radius": radius}, (64, 32),
                   material=Material(color=(1.0, 0.0, 0.0), shading="lambert", opacity=opacity, ior=1.0))


def scene(surfaces, light, camera=TOP, **kw):
    kw.setdefault("shadows", True)
    return Scene(camera=camera, surfaces=tuple(surfaces), lights=(light,), ambient=0.0, background=(0.0, 0.0, 1.0),
                 **kw)


def floor_points(camera):
    """The world point on the floor (y = 0) of every image pixel's centre ray."""
    view = view_of(camera, 0.0)
    d = view.world_directions()
    return view.eye + (-view.eye[1] / d[..., 1])[..., None] * d, view, d


def ray_meets_sphere(origin, direction, centre, radius, limit=np.inf):
    """Whether origin + s direction (unit), 0 < s < limit, meets the sphere."""
    oc = origin - centre
    b = (oc * direction).sum(-1)
    disc = b * b - ((oc * oc).sum(-1) - radius * radius)
    root = np.sqrt(np.maximum(disc, 0.0))
    near, far = -b - root, -b + root
    return (disc > 0) & (far > 0) & (np.maximum(near, 0.0) < limit)


def analytic_shadow(light, camera=TOP):
    """Per pixel: the floor is seen (not the ball) and the ball shadows it."""
    x, view, d = floor_points(camera)
    if light.kind == "directional":
        towards = -np.asarray(light.direction) / np.linalg.norm(light.direction)
        direction, limit = np.broadcast_to(towards, x.shape), np.inf
    else:
        to = np.asarray(light.position) - x
        limit = np.linalg.norm(to, axis=-1)
        direction = to / limit[..., None]
    shadowed = ray_meets_sphere(x, direction, CENTRE, RADIUS, limit)
    floor_seen = ~ray_meets_sphere(view.eye, d, CENTRE, RADIUS)
    return shadowed & floor_seen, floor_seen, (shadowed & ~floor_seen).any()


@pytest.mark.parametrize("light", [
    Light(kind="directional", direction=(0.8, -1.0, 0.3)),
    Light(kind="directional", direction=(0.3, -1.0, -0.2)),
    Light(kind="point", position=(-1.5, 5.0, -1.0)),
], ids=["directional", "steep", "point"])
def test_the_shadow_of_a_sphere_is_the_analytic_one(light):
    """Directional: an ellipse of area pi r^2 / cos(angle to the normal);
    point light: the cone's section.  The shadowed floor pixels match the
    exact per-pixel test except along the edge, and their count (the area)
    is within 1 %."""
    image = Renderer(scene([FLOOR, ball()], light)).render()
    expected, floor_seen, partly_hidden = analytic_shadow(light)
    dark = (image[..., 0] == 0.0) & floor_seen  # ambient 0: a shadowed floor is black
    assert expected.sum() > 500
    assert abs(dark.sum() / expected.sum() - 1.0) < 0.01
    wrong = dark != expected
    # every wrong pixel lies on the edge: a neighbour has the other analytic value
    pad = np.pad(expected, 1, mode="edge")
    edge = np.zeros_like(expected)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            edge |= pad[1 + dy:1 + dy + expected.shape[0], 1 + dx:1 + dx + expected.shape[1]] != expected
    assert not (wrong & ~edge).any()
    if light.kind == "directional" and not partly_hidden:
        d = -np.asarray(light.direction) / np.linalg.norm(light.direction)
        x, view, _ = floor_points(TOP)
        # the floor area of the dark pixels (each pixel's footprint on the
        # floor) against the ellipse's, where the ball hides none of it
        area = np.pi * RADIUS ** 2 / d[1]
        xs = x[..., 0]
        zs = x[..., 2]
        pixel_area = np.abs(np.gradient(xs, axis=1) * np.gradient(zs, axis=0))
        assert abs(pixel_area[dark].sum() / area - 1.0) < 0.01


UNOCCLUDED = {
    "floor, high sun": ([FLOOR], Light(kind="directional", direction=(0.3, -1.0, 0.2))),
    "floor, low sun": ([FLOOR], Light(kind="directional", direction=(1.0, -0.18, 0.1))),
    "floor, point light": ([FLOOR], Light(kind="point", position=(0.5, 3.0, 0.5))),
    "sphere": ([ball()], Light(kind="directional", direction=(0.4, -1.0, -0.7))),
    "sphere, point light": ([ball()], Light(kind="point", position=(2.0, 4.0, 1.0))),
    "box": ([Surface("box", "box", {"center": (1.0, 1.0, 0.5), "size": (1.0, 1.4, 0.8)}, (3, 3), rotate=(20.0, 35.0, 10.0),
                     material=WHITE)], Light(kind="directional", direction=(-0.5, -1.0, -0.3))),
}


@pytest.mark.parametrize("name", sorted(UNOCCLUDED))
def test_no_acne_where_nothing_is_in_the_way(name):
    """Convex surfaces that nothing occludes (a floor under a high and a
    grazing sun, a sphere, a box): every lit point keeps its light, so the
    image equals the one without shadows, except on a curved surface's
    terminator, where the light grazes it (n.l below 0.02: a light pixel
    there spans more depth than the bias allows) and its term is nearly 0."""
    surfaces, light = UNOCCLUDED[name]
    camera = replace(TOP, eye=(3.0, 4.0, 5.0), look_at=(0.5, 0.8, 0.0), up=(0.0, 1.0, 0.0))
    on = Renderer(scene(surfaces, light, camera)).render()
    off = Renderer(scene(surfaces, light, camera, shadows=False)).render()
    lit = (off[..., 2] != 1.0) & (off[..., 0] > 0.0)
    assert lit.sum() > 1000
    if any(s.kind == "sphere" for s in surfaces):
        assert np.abs(on - off).max() <= 0.02 * light.intensity
        assert (on != off).any(-1).sum() < 0.01 * lit.sum()
    else:
        assert np.array_equal(on, off)


def _pixel_at(camera, point):
    view = view_of(camera, 0.0)
    x, y = view.project(view.to_view(np.asarray(point, dtype=np.float64)))
    return int(y), int(x)


@pytest.mark.parametrize("opacity", [0.0, 0.3, 0.75])
def test_a_glass_ball_passes_one_minus_opacity_squared(opacity):
    """Straight down, the centre of the ball's shadow is crossed twice: the
    light there is (1 - opacity)^2 of the light outside (clear glass: no
    shadow at all)."""
    light = Light(kind="directional", direction=(0.0, -1.0, 0.0), intensity=0.8)
    camera = replace(TOP, eye=(2.5, 6.0, 4.0), look_at=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0))
    image = Renderer(scene([FLOOR, ball(opacity)], light, camera)).render()
    j, i = _pixel_at(camera, (0.0, 0.0, 0.0))
    lit_j, lit_i = _pixel_at(camera, (1.5, 0.0, -1.0))
    assert image[lit_j, lit_i, 0] == pytest.approx(0.8, rel=1e-6)
    assert image[j, i, 0] == pytest.approx(0.8 * (1.0 - opacity) ** 2, rel=1e-6, abs=1e-7)
    if opacity == 0.0:
        off = Renderer(scene([FLOOR, ball(opacity)], light, camera, shadows=False)).render()
        assert np.array_equal(image, off)


def test_a_pane_passes_one_minus_opacity():
    """A semi-transparent pane: crossed once, the light times 1 - opacity; the
    pane is not refracting the shadow ray (its ior does not matter)."""
    pane = Surface("pane", "rectangle", {"corner": (-1.0, 1.5, 1.0), "edge_u": (2.0, 0.0, 0.0),
                                         "edge_v": (0.0, 0.0, -2.0)}, (2, 2),
                   material=Material(color=(0.2, 0.9, 0.2), opacity=0.4, ior=1.7, shading="lambert"))
    light = Light(kind="directional", direction=(0.0, -1.0, 0.0))
    camera = replace(TOP, eye=(3.0, 3.0, 4.0), look_at=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0))
    renderer = Renderer(scene([FLOOR, pane], light, camera))
    image = renderer.render()
    lit_j, lit_i = _pixel_at(camera, (1.6, 0.0, 0.0))
    j, i = _pixel_at(camera, (0.0, 0.0, 0.0))  # under the pane, seen past its edge
    assert [c.surface_id for c in renderer.trace_pixel(i, j)[1]] == ["floor"]
    assert image[lit_j, lit_i, 0] == pytest.approx(1.0, rel=1e-6)
    assert image[j, i, 0] == pytest.approx(0.6, rel=1e-6)


def _shadow_scene(width=96, height=72):
    camera = Camera(eye=(0.0, 2.0, 5.0), look_at=(0.0, 0.5, 0.0), fov=50.0, width=width, height=height)
    surfaces = (
        FLOOR,
        Surface("glass", "sphere", {"center": (0.0, 0.7, 0.0), "radius": 0.7}, (48, 24),
                material=Material(opacity=0.2, ior=1.5)),
        Surface("cube", "box", {"center": (-1.2, 0.35, 0.6), "size": (0.7, 0.7, 0.7)}, (2, 2),
                material=Material(color=(0.8, 0.3, 0.2), shading="lambert")),
        Surface("pane", "rectangle", {"corner": (0.8, 1.4, 1.0), "edge_u": (1.0, 0.0, 0.0),
                                      "edge_v": (0.0, 0.0, -1.0)}, (2, 2),
                material=Material(opacity=0.5, shading="lambert")),
        Surface("small", "sphere", {"center": (1.0, 0.25, 1.2), "radius": 0.25}, (24, 12),
                material=Material(color=(0.2, 0.4, 0.9), shading="phong")),
    )
    lights = (Light(kind="directional", direction=(-0.6, -1.0, -0.5), intensity=0.7),
              Light(kind="point", position=(1.5, 3.0, 2.0), intensity=0.4))
    return Scene(camera=camera, surfaces=surfaces, lights=lights, ambient=0.15, background=(0.3, 0.4, 0.6),
                 shadows=True, shadow_resolution=256, guard_band=0.0)


SHADOWED = _shadow_scene()
edit = st.tuples(st.integers(0, len(SHADOWED.surfaces) - 1), st.floats(-0.5, 0.5), st.floats(-0.3, 0.3),
                 st.booleans())


@settings(max_examples=20, deadline=None)
@given(st.lists(edit, min_size=1, max_size=5))
def test_random_edits_with_shadows_equal_a_full_rebuild(edits):
    """Moved and hidden surfaces are replaced in the light stores too, and
    the pixels whose lookups read changed light-store groups are traced
    again: the image equals a fresh renderer's, bit for bit."""
    renderer = Renderer(SHADOWED)
    renderer.render()
    for index, scene in edited_states(SHADOWED, edits):
        renderer.update(scene, [index])
        image = renderer.render()
        fresh = Renderer(scene)
        assert renderer.shadows.store.digest() == fresh.shadows.store.digest()
        assert np.array_equal(image, fresh.render())


def test_a_small_move_retraces_few_tiles_and_rebuilds_no_light_store():
    renderer = Renderer(SHADOWED)
    renderer.render()
    total = renderer.last_retraced_tiles
    k = [s.id for s in SHADOWED.surfaces].index("small")
    moved = replace(SHADOWED, surfaces=SHADOWED.surfaces[:k] + (replace(SHADOWED.surfaces[k], translate=(0.05, 0, 0)),)
                    + SHADOWED.surfaces[k + 1:])
    renderer.update(moved, [k])
    image = renderer.render()
    assert renderer.shadows.rebuilds == 1
    assert 0 < renderer.last_retraced_tiles < total / 2
    assert np.array_equal(image, Renderer(moved).render())


def test_moving_a_light_or_the_camera():
    """A light that moves rebuilds the light stores; a camera move keeps a
    point light's cube (it depends on nothing else) and refits only a
    directional light's window; both give the full rebuild's image."""
    point_only = replace(SHADOWED, lights=SHADOWED.lights[1:])
    renderer = Renderer(point_only)
    renderer.render()
    orbit = replace(point_only, camera=replace(point_only.camera, eye=(1.5, 2.2, 4.6)))
    renderer.update(orbit, [])
    assert renderer.shadows.rebuilds == 1
    assert np.array_equal(renderer.render(), Renderer(orbit).render())
    lit = replace(orbit, lights=(replace(orbit.lights[0], position=(1.0, 3.5, 2.0)),))
    renderer.update(lit, [])
    assert renderer.shadows.rebuilds == 2
    assert np.array_equal(renderer.render(), Renderer(lit).render())



def test_a_rebuild_not_told_what_changed_keeps_the_light_store_of_the_same_surfaces():
    """``rebuild(scene)`` without ``changed`` takes the surfaces that are the
    very objects it holds as unchanged: a camera move keeps a point light's
    cube, a new surface object is replaced in it, and both give a fresh
    renderer's light store and image; ``update`` told nothing rebuilds it."""
    point_only = replace(SHADOWED, lights=SHADOWED.lights[1:])
    renderer = Renderer(point_only)
    renderer.render()
    orbit = replace(point_only, camera=replace(point_only.camera, eye=(1.5, 2.2, 4.6)))
    renderer.rebuild(orbit)
    assert renderer.shadows.rebuilds == 1
    fresh = Renderer(orbit)
    assert renderer.shadows.store.digest() == fresh.shadows.store.digest()
    assert np.array_equal(renderer.render(), fresh.render())
    k = [s.id for s in orbit.surfaces].index("small")
    moved = replace(orbit, surfaces=orbit.surfaces[:k] + (replace(orbit.surfaces[k], translate=(0.3, 0, 0)),)
                    + orbit.surfaces[k + 1:])
    renderer.rebuild(moved)
    assert renderer.shadows.rebuilds == 1
    fresh = Renderer(moved)
    assert renderer.shadows.store.digest() == fresh.shadows.store.digest()
    assert np.array_equal(renderer.render(), fresh.render())
    hidden = replace(moved, surfaces=moved.surfaces[:k] + (replace(moved.surfaces[k], visible=False),)
                     + moved.surfaces[k + 1:])
    renderer.rebuild(hidden)
    assert renderer.shadows.rebuilds == 1
    assert renderer.shadows.store.digest() == Renderer(hidden).shadows.store.digest()
    renderer.update(moved)  # told nothing (the driver's full=True): everything from scratch
    assert renderer.shadows.rebuilds == 2
    assert np.array_equal(renderer.render(), fresh.render())

def test_shadows_off_or_no_lights_build_no_light_store():
    assert Renderer(replace(SHADOWED, shadows=False)).shadows is None
    assert Renderer(replace(SHADOWED, lights=())).shadows is None


_SCRIPT = """
import numpy as np
from test_shadows import SHADOWED
from engine.render import Renderer
np.save(sys.argv[1], Renderer(SHADOWED).render())
"""


def test_shadowed_images_are_identical_for_one_and_two_threads(tmp_path):
    images = images_per_thread_count(tmp_path, _SCRIPT, os.path.dirname(os.path.abspath(__file__)))
    assert np.array_equal(images[0], images[1])
    assert not np.array_equal(images[0], Renderer(replace(SHADOWED, shadows=False)).render())
