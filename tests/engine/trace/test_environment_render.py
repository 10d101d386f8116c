"""Rendering with an environment (docs/scene-format.md ``environment``, issue 10).

Rays that find nothing take the environment's colour in their direction.  An
empty scene's image must therefore be the environment sampled at every
pixel's view direction: compared here with a direct numpy evaluation of the
documented formulas (gradient: linear in the direction's y between horizon
and zenith or nadir; image: engine/trace/environment.py's equirectangular
convention, bilinear, wrapping in longitude and clamping in latitude),
computed from :meth:`engine.camera.View.world_directions` and not from the
engine's kernels.  Then a glass sphere: what its refracted rays leave to
takes environment colours, and the exact tracer agrees.
"""

import math
from dataclasses import replace

import numpy as np
import pytest

from engine.reference import render_reference
from engine.render import Renderer, render, view_of
from engine.scene import Camera, Environment, Material, Scene, Surface

from conftest import to8

ZENITH = np.array([0.3, 0.5, 0.9])
HORIZON = np.array([0.9, 0.85, 0.7])
NADIR = np.array([0.1, 0.2, 0.05])
GRADIENT = Environment(kind="gradient", zenith=tuple(ZENITH), horizon=tuple(HORIZON), nadir=tuple(NADIR))
ATOL = 1e-5  # the image is float32
TOLERANCE = 8  # tools/accuracy: agreement within 8 of 255 per channel
#: Cameras that see up, down and across the +z seam of the image's longitude.
CAMERAS = {
    "forward": Camera(eye=(0.0, 0.0, 0.0), look_at=(0.0, 0.0, -1.0), fov=100.0, width=48, height=36),
    "up-left": Camera(eye=(1.0, 2.0, 3.0), look_at=(0.0, 3.5, 3.4), fov=120.0, width=40, height=30),
    "back-down": Camera(eye=(0.0, 1.0, 0.0), look_at=(0.3, -0.2, 2.0), fov=150.0, width=45, height=31),
}


def empty_scene(camera: Camera, environment: Environment, how: str) -> Scene:
    """A scene whose only surface the camera cannot see."""
    if how == "invisible":
        s = Surface("ghost", "sphere", {"center": camera.look_at, "radius": 0.5}, (8, 4), visible=False)
    else:  # behind the camera
        eye, at = np.array(camera.eye), np.array(camera.look_at)
        f = (at - eye) / np.linalg.norm(at - eye)
        s = Surface("behind", "sphere", {"center": tuple(eye - 3.0 * f), "radius": 0.5}, (8, 4))
    return Scene(camera=camera, surfaces=(s,), background=(1.0, 0.0, 1.0), environment=environment)


def gradient_numpy(d):
    """docs/scene-format.md: zenith at +y, horizon at y = 0, nadir at -y, linear in y."""
    y = np.clip(d[..., 1:2], -1.0, 1.0)
    return np.where(y >= 0.0, (1.0 - y) * HORIZON + y * ZENITH, (1.0 + y) * HORIZON - y * NADIR)


def equirect_numpy(d, image, rotate_deg):
    """engine/trace/environment.py's docstring convention, evaluated with numpy."""
    a = math.radians(rotate_deg)
    x = math.cos(a) * d[..., 0] - math.sin(a) * d[..., 2]  # R_y(-rotate) d
    z = math.sin(a) * d[..., 0] + math.cos(a) * d[..., 2]
    u = 0.5 + np.arctan2(x, -z) / (2.0 * math.pi)
    v = np.arccos(np.clip(d[..., 1], -1.0, 1.0)) / math.pi
    h, w = image.shape[:2]
    tx, ty = u * w - 0.5, v * h - 0.5
    x0, y0 = np.floor(tx), np.floor(ty)
    fx, fy = (tx - x0)[..., None], (ty - y0)[..., None]
    x0, y0 = x0.astype(int), y0.astype(int)

    def texel(ix, iy):
        return image[np.clip(iy, 0, h - 1), ix % w]

    return ((1 - fx) * (1 - fy) * texel(x0, y0) + fx * (1 - fy) * texel(x0 + 1, y0)
            + (1 - fx) * fy * texel(x0, y0 + 1) + fx * fy * texel(x0 + 1, y0 + 1))


@pytest.fixture
def sky_png(tmp_path):
    """A small random equirectangular PNG and its pixels as floats in [0, 1]."""
    import imageio.v3 as iio

    pixels = np.random.default_rng(7).integers(0, 256, size=(12, 24, 3), dtype=np.uint8)
    path = tmp_path / "sky.png"
    iio.imwrite(path, pixels)
    return path, pixels.astype(np.float64) / 255.0


@pytest.mark.parametrize("how", ["invisible", "behind"])
@pytest.mark.parametrize("cam", sorted(CAMERAS))
def test_empty_scene_shows_the_gradient(cam, how):
    scene = empty_scene(CAMERAS[cam], GRADIENT, how)
    image = render(scene)
    d = view_of(scene.camera).world_directions()
    assert image.shape == d.shape and image.dtype == np.float32
    np.testing.assert_allclose(image, gradient_numpy(d), rtol=0, atol=ATOL)
    if how == "behind":
        assert Renderer(scene).store.npoints == 0


@pytest.mark.parametrize("rotate", [0.0, 30.0, -135.0])
@pytest.mark.parametrize("cam", sorted(CAMERAS))
def test_empty_scene_shows_the_image(cam, rotate, sky_png):
    path, pixels = sky_png
    env = Environment(kind="image", path=str(path), rotate=rotate)
    for how in ("invisible", "behind"):
        scene = empty_scene(CAMERAS[cam], env, how)
        image = render(scene)
        d = view_of(scene.camera).world_directions()
        np.testing.assert_allclose(image, equirect_numpy(d, pixels, rotate), rtol=0, atol=ATOL)


def test_numpy_convention_is_not_trivially_satisfied(sky_png):
    """The image check above would catch a flipped or shifted lookup."""
    path, pixels = sky_png
    scene = empty_scene(CAMERAS["forward"], Environment(kind="image", path=str(path)), "invisible")
    image = render(scene)
    d = view_of(scene.camera).world_directions()
    flipped = d * np.array([-1.0, 1.0, 1.0])
    assert np.abs(image - equirect_numpy(flipped, pixels, 0.0)).max() > 0.1
    assert np.abs(image - equirect_numpy(d, pixels, 10.0)).max() > 0.1


def glass_ball(environment, width=64, height=48, guard_band=0.0):
    """A lone glass sphere (opacity 0): every colour it shows comes from the environment."""
    return Scene(
        camera=Camera(eye=(0.0, 0.3, 3.0), look_at=(0.0, 0.0, 0.0), fov=50.0, width=width, height=height),
        surfaces=(Surface("ball", "sphere", {"center": (0.0, 0.0, 0.0), "radius": 0.8}, (64, 32),
                          material=Material(opacity=0.0, ior=1.5, specular=0.0)),),
        background=(1.0, 0.0, 1.0), environment=environment, guard_band=guard_band)


def _distance_to_gradient(colors):
    """Distance of each colour (..., 3) to the gradient's two segments in RGB."""
    best = np.full(colors.shape[:-1], np.inf)
    for end in (ZENITH, NADIR):
        seg = end - HORIZON
        t = np.clip(((colors - HORIZON) @ seg) / (seg @ seg), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(colors - (HORIZON + t[..., None] * seg), axis=-1))
    return best


#: Share of the sphere's pixels within 8/255 of the exact tracer, asserted
#: with a margin below the measured share (64 x 48, surfel hit test: gradient
#: 0.987, image 0.878; at 160 x 120 0.996 and 0.962: the random 24 x 12 image
#: seen magnified through the ball is all edges).
AGREE_ON_BALL = {"gradient": 0.97, "image": 0.85}


def test_glass_sphere_in_a_gradient():
    scene = glass_ball(GRADIENT)
    r = Renderer(scene)
    image = r.render()
    exact = render_reference(scene)
    ball = exact.hit_surface == 0
    assert 0.2 < ball.mean() < 0.8
    # rays that miss the ball: the environment in the pixel's direction
    d = view_of(scene.camera).world_directions()
    np.testing.assert_allclose(image[~ball], gradient_numpy(d)[~ball], rtol=0, atol=ATOL)
    # exact chains through it enter, leave and end on the environment; ours too
    assert (exact.depth[ball] == 2).all()
    assert (r.last_depth[ball] == 2).mean() > 0.99
    # whatever our chains found, what they leave to is the environment: its colours
    assert _distance_to_gradient(image[ball].astype(np.float64)).max() < ATOL
    assert not np.allclose(image[ball], gradient_numpy(d)[ball], atol=0.01)  # but bent ones
    diff = np.abs(to8(image) - to8(exact.image)).max(axis=-1)
    assert (diff[ball] <= TOLERANCE).mean() >= AGREE_ON_BALL["gradient"]


def test_glass_sphere_in_an_image(sky_png):
    path, pixels = sky_png
    scene = glass_ball(Environment(kind="image", path=str(path), rotate=20.0))
    image = render(scene)
    exact = render_reference(scene)
    ball = exact.hit_surface == 0
    d = view_of(scene.camera).world_directions()
    np.testing.assert_allclose(image[~ball], equirect_numpy(d, pixels, 20.0)[~ball], rtol=0, atol=ATOL)
    assert (exact.depth[ball] == 2).all()
    diff = np.abs(to8(image) - to8(exact.image)).max(axis=-1)
    assert (diff[ball] <= TOLERANCE).mean() >= AGREE_ON_BALL["image"]
    # a guard band changes nothing here: beyond the ball there is nothing to store
    wide = render(replace(scene, guard_band=0.5))
    assert np.array_equal(wide, image)
