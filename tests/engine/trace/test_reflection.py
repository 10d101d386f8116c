"""Mirrors, Fresnel reflection and absorption (docs/scene-format.md "Reflection,
Fresnel and absorption"), in the engine's trace and the exact tracer,
against closed forms."""

import math
import os

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import edited_states, images_per_thread_count
from engine.reference import render_reference
from engine.render import Renderer
from engine.scene import Camera, Checker, Environment, Light, Material, Scene, Surface
from engine.trace.shade import fresnel_reflectance

ZENITH, HORIZON, NADIR = (0.9, 0.6, 0.3), (0.5, 0.5, 0.5), (0.1, 0.3, 0.8)
ENV = Environment(kind="gradient", zenith=ZENITH, horizon=HORIZON, nadir=NADIR)
# straight down onto the origin; odd sizes, so the centre pixel's ray is the axis
DOWN = Camera(eye=(0.0, 5.0, 0.0), look_at=(0.0, 0.0, 0.0), up=(0.0, 0.0, -1.0), fov=30.0, width=33, height=33)


def centre(scene):
    """The centre pixel of the engine's image and of the exact tracer's."""
    engine = Renderer(scene).render()[16, 16].astype(np.float64)
    exact = render_reference(scene).image[16, 16]
    return engine, exact


def plane(material):
    return Surface("plane", "rectangle", {"corner": (-3.0, 0.0, 3.0), "edge_u": (6.0, 0.0, 0.0),
                                          "edge_v": (0.0, 0.0, -6.0)}, (2, 2), material=material)


def scene(*surfaces, **kw):
    kw.setdefault("environment", ENV)
    return Scene(camera=DOWN, surfaces=surfaces, lights=(Light(direction=(0.0, -1.0, 0.0)),), ambient=0.0,
                 guard_band=0.0, **kw)


@pytest.mark.parametrize("n", [1.33, 1.5, 2.4])
def test_fresnel_at_normal_incidence(n):
    assert fresnel_reflectance(1.0, 1.0 / n) == pytest.approx(((n - 1.0) / (n + 1.0)) ** 2, rel=1e-12)
    assert fresnel_reflectance(1.0, n) == pytest.approx(((n - 1.0) / (n + 1.0)) ** 2, rel=1e-12)


def test_fresnel_rises_to_one_at_grazing_and_under_total_internal_reflection():
    eta = 1.0 / 1.5
    values = [fresnel_reflectance(math.cos(math.radians(a)), eta) for a in range(0, 90)]
    assert fresnel_reflectance(0.0, eta) == pytest.approx(1.0)
    assert values[-1] > 0.85 and values[-1] < 1.0
    # leaving glass: 1 from the critical angle on
    critical = math.degrees(math.asin(1.0 / 1.5))
    assert fresnel_reflectance(math.cos(math.radians(critical + 0.5)), 1.5) == 1.0
    assert fresnel_reflectance(math.cos(math.radians(critical - 1.0)), 1.5) < 1.0
    assert fresnel_reflectance(math.cos(math.radians(80.0)), 1.5) == 1.0


def test_a_fresnel_interface_reflects_f_and_passes_one_minus_f():
    """A clear pane seen straight down: F of the zenith (the mirror ray goes
    up) and 1 - F of the nadir (the refracted ray goes on down)."""
    f = ((1.5 - 1.0) / (1.5 + 1.0)) ** 2
    expected = f * np.array(ZENITH) + (1.0 - f) * np.array(NADIR)
    for image in centre(scene(plane(Material(opacity=0.0, ior=1.5, fresnel=True)))):
        assert image == pytest.approx(expected, rel=1e-6)


def test_a_mirror_mixes_its_colour_with_what_it_reflects():
    mat = Material(color=(0.2, 0.8, 0.4), shading="unlit", mirror=0.3)
    expected = 0.7 * np.array(mat.color) + 0.3 * np.array(ZENITH)
    for image in centre(scene(plane(mat))):
        assert image == pytest.approx(expected, rel=1e-6)


def test_a_branch_below_the_cutoff_adds_nothing():
    mat = Material(color=(0.2, 0.8, 0.4), shading="unlit", mirror=1.0 / 2048.0)
    engine, exact = centre(scene(plane(mat)))
    assert np.array_equal(engine, (np.float32(1.0 - 1.0 / 2048.0) * np.array(mat.color, np.float32)).astype(np.float64)) \
        or engine == pytest.approx((1.0 - 1.0 / 2048.0) * np.array(mat.color), rel=1e-7)
    assert exact == pytest.approx((1.0 - 1.0 / 2048.0) * np.array(mat.color), rel=1e-12)


@pytest.mark.parametrize("thickness", [0.25, 0.8])
def test_absorption_through_a_slab_is_beer_lambert(thickness):
    """Straight through a clear, non-refracting slab of thickness d: the
    nadir times exp(-a d) per channel."""
    a = np.array([0.4, 1.5, 3.0])
    slab = Surface("slab", "box", {"center": (0.0, 1.0, 0.0), "size": (4.0, thickness, 4.0)}, (2, 2),
                   material=Material(opacity=0.0, ior=1.0, absorption=tuple(a)))
    expected = np.array(NADIR) * np.exp(-a * thickness)
    for image in centre(scene(slab)):
        assert image == pytest.approx(expected, rel=1e-5)


def test_max_depth_counts_reflections():
    """Straight down through a half-clear pane onto a half mirror, whose
    reflection comes back up to the pane: each refraction and reflection is
    an event, and the rays leaving the find after max_depth events take the
    environment untraced."""
    green, red = np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0])
    pane = Surface("pane", "rectangle", {"corner": (-3.0, 1.0, 3.0), "edge_u": (6.0, 0.0, 0.0),
                                         "edge_v": (0.0, 0.0, -6.0)}, (2, 2),
                   material=Material(color=tuple(green), shading="unlit", opacity=0.5, ior=1.0))
    floor = plane(Material(color=tuple(red), shading="unlit", mirror=0.5))
    z = np.array(ZENITH)
    # eye ray -> pane (no event); refracted (1) -> mirror; reflected (2) -> pane's
    # underside; refracted up (3) -> nothing
    expected = {1: 0.5 * green + 0.25 * red + 0.25 * z,
                2: 0.5 * green + 0.25 * red + 0.125 * green + 0.125 * z,
                3: 0.5 * green + 0.25 * red + 0.125 * green + 0.125 * z}
    for depth, colour in expected.items():
        for image in centre(scene(pane, floor, max_depth=depth)):
            assert image == pytest.approx(colour, rel=1e-6)


def _mirror_scene(width=96, height=72):
    camera = Camera(eye=(0.0, 1.6, 4.5), look_at=(0.0, 0.5, 0.0), fov=50.0, width=width, height=height)
    surfaces = (
        Surface("floor", "rectangle", {"corner": (-4.0, 0.0, 4.0), "edge_u": (8.0, 0.0, 0.0),
                                       "edge_v": (0.0, 0.0, -8.0)}, (2, 2),
                material=Material(shading="lambert", mirror=0.35, checker=Checker((8, 8), (0.1, 0.1, 0.1)))),
        Surface("glass", "sphere", {"center": (-0.6, 0.6, 0.0), "radius": 0.6}, (48, 24),
                material=Material(opacity=0.05, ior=1.5, fresnel=True)),
        Surface("amber", "box", {"center": (0.8, 0.4, 0.5), "size": (0.6, 0.8, 0.6)}, (2, 2),
                material=Material(opacity=0.0, ior=1.45, fresnel=True, absorption=(0.3, 1.2, 3.0))),
        Surface("wall", "rectangle", {"corner": (-4.0, 0.0, -3.0), "edge_u": (8.0, 0.0, 0.0),
                                      "edge_v": (0.0, 4.0, 0.0)}, (2, 2),
                material=Material(color=(0.8, 0.3, 0.2), shading="lambert", checker=Checker((8, 4), (0.9, 0.9, 0.3)))),
        Surface("small", "sphere", {"center": (0.2, 0.2, 1.4), "radius": 0.2}, (24, 12),
                material=Material(color=(0.2, 0.4, 0.9))),
    )
    return Scene(camera=camera, surfaces=surfaces, lights=(Light(direction=(-0.6, -1.0, -0.5)),), ambient=0.15,
                 environment=ENV, guard_band=0.25)


MIRRORED = _mirror_scene()
edit = st.tuples(st.integers(0, len(MIRRORED.surfaces) - 1), st.floats(-0.4, 0.4), st.floats(-0.3, 0.3),
                 st.booleans())


@settings(max_examples=15, deadline=None)
@given(st.lists(edit, min_size=1, max_size=4))
def test_random_edits_with_reflection_equal_a_full_rebuild(edits):
    renderer = Renderer(MIRRORED)
    renderer.render()
    for index, scene in edited_states(MIRRORED, edits):
        renderer.update(scene, [index])
        assert np.array_equal(renderer.render(), Renderer(scene).render())


_SCRIPT = """
import numpy as np
from test_reflection import MIRRORED
from engine.render import Renderer
np.save(sys.argv[1], Renderer(MIRRORED).render())
"""


def test_reflected_images_are_identical_for_one_and_two_threads(tmp_path):
    images = images_per_thread_count(tmp_path, _SCRIPT, os.path.dirname(os.path.abspath(__file__)))
    assert np.array_equal(images[0], images[1])


def test_mirror_scene_is_close_to_the_exact_tracer():
    """Most pixels of a scene with a mirror floor, Fresnel glass and coloured
    glass agree with the exact tracer (the accuracy scenes measure it in
    full)."""
    image = Renderer(MIRRORED).render()
    exact = render_reference(MIRRORED).image
    close = (np.abs(image - exact) <= 8.0 / 255.0).all(axis=-1)
    assert close.mean() > 0.95  # measured 0.966 at 96 x 72
