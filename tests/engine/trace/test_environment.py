"""engine.trace.environment against direct numpy evaluations of its conventions."""

import math

import numpy as np
import pytest

from engine.trace.environment import (ENV_COLS, ENV_GRADIENT, ENV_IMAGE, ENV_KIND, ENV_NONE, ENV_ROTATE,
                                direction_to_uv, environment_arrays, environment_color)
from engine.scene import Environment, Scene


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


def _color(params, image, d):
    d = _unit(d)
    return np.array(environment_color(params, image, d[0], d[1], d[2]))


def _write_png(path, pixels):
    import imageio.v3 as iio

    iio.imwrite(path, pixels)


def test_none_gives_background():
    params, image = environment_arrays(Scene(background=(0.2, 0.4, 0.6)))
    assert params.shape == (ENV_COLS,) and params.dtype == np.float64
    assert image.shape == (1, 1, 3) and image.dtype == np.float32
    assert params[ENV_KIND] == ENV_NONE
    for d in [(0, 1, 0), (1, -2, 3), (0, 0, -1)]:
        np.testing.assert_array_equal(_color(params, image, d), [0.2, 0.4, 0.6])


def test_gradient_linear_in_y():
    zen, hor, nad = np.array([0.3, 0.5, 0.9]), np.array([0.9, 0.9, 1.0]), np.array([0.2, 0.1, 0.0])
    env = Environment(kind="gradient", zenith=tuple(zen), horizon=tuple(hor), nadir=tuple(nad))
    params, image = environment_arrays(Scene(environment=env))
    assert params[ENV_KIND] == ENV_GRADIENT
    np.testing.assert_allclose(_color(params, image, (0, 1, 0)), zen, atol=1e-15)
    np.testing.assert_allclose(_color(params, image, (0, -1, 0)), nad, atol=1e-15)
    np.testing.assert_allclose(_color(params, image, (1, 0, 0)), hor, atol=1e-15)
    rng = np.random.default_rng(1)
    for d in rng.normal(size=(50, 3)):
        d = _unit(d)
        y = d[1]
        expect = hor + y * (zen - hor) if y >= 0 else hor + (-y) * (nad - hor)
        np.testing.assert_allclose(_color(params, image, d), expect, atol=1e-12)


def _uv_numpy(d, rotate_deg):
    a = math.radians(rotate_deg)
    x = math.cos(a) * d[0] - math.sin(a) * d[2]
    z = math.sin(a) * d[0] + math.cos(a) * d[2]
    u = 0.5 + math.atan2(x, -z) / (2 * math.pi)
    v = math.acos(d[1]) / math.pi
    return u, v


def _bilinear_numpy(img, u, v):
    h, w, _ = img.shape
    x, y = u * w - 0.5, v * h - 0.5
    x0, y0 = math.floor(x), math.floor(y)
    fx, fy = x - x0, y - y0
    out = np.zeros(3)
    for dx, wx in ((0, 1 - fx), (1, fx)):
        for dy, wy in ((0, 1 - fy), (1, fy)):
            out += wx * wy * img[min(max(y0 + dy, 0), h - 1), (x0 + dx) % w]
    return out


@pytest.fixture
def sky(tmp_path):
    rng = np.random.default_rng(7)
    pixels = rng.integers(0, 256, size=(8, 16, 3), dtype=np.uint8)
    path = tmp_path / "sky.png"
    _write_png(path, pixels)
    return str(path), pixels.astype(np.float64) / 255.0


def test_image_loaded_linear(sky):
    path, expect = sky
    params, image = environment_arrays(Scene(environment=Environment(kind="image", path=path)))
    assert params[ENV_KIND] == ENV_IMAGE
    assert image.shape == (8, 16, 3) and image.dtype == np.float32
    np.testing.assert_allclose(image, expect, atol=1e-7)


def test_image_relative_to_scene_file(sky, tmp_path):
    path, _ = sky
    scene = Scene(environment=Environment(kind="image", path="sky.png"),
                  source=str(tmp_path / "scene.toml"))
    _, image = environment_arrays(scene)
    assert image.shape == (8, 16, 3)


def test_image_convention_axes():
    # -z looks at the centre column, +x a quarter to the right, +y the top row.
    for d, (u, v) in [((0, 0, -1), (0.5, 0.5)), ((1, 0, 0), (0.75, 0.5)),
                      ((-1, 0, 0), (0.25, 0.5)), ((0, 1, 0), (None, 0.0)), ((0, -1, 0), (None, 1.0))]:
        got_u, got_v = direction_to_uv(0.0, *map(float, d))
        if u is not None:
            assert got_u == pytest.approx(u)
        assert got_v == pytest.approx(v)
    # rotate = 90 degrees about +y carries the image's centre column (-z) to -x
    got_u, got_v = direction_to_uv(math.radians(90.0), -1.0, 0.0, 0.0)
    assert got_u == pytest.approx(0.5) and got_v == pytest.approx(0.5)


@pytest.mark.parametrize("rotate", [0.0, 37.0, -120.0])
def test_image_bilinear_matches_numpy(sky, rotate):
    path, img = sky
    params, image = environment_arrays(Scene(environment=Environment(kind="image", path=path, rotate=rotate)))
    assert params[ENV_ROTATE] == pytest.approx(math.radians(rotate))
    rng = np.random.default_rng(3)
    for d in rng.normal(size=(200, 3)):
        d = _unit(d)
        u, v = _uv_numpy(d, rotate)
        np.testing.assert_allclose(_color(params, image, d), _bilinear_numpy(img, u, v), atol=1e-6)


def test_image_known_texels(sky):
    path, img = sky
    params, image = environment_arrays(Scene(environment=Environment(kind="image", path=path)))
    h, w, _ = img.shape

    def direction(u, v):
        lon, theta = (u - 0.5) * 2 * math.pi, v * math.pi
        return np.array([math.sin(theta) * math.sin(lon), math.cos(theta), -math.sin(theta) * math.cos(lon)])

    # at a texel centre: that texel exactly
    for i, j in [(3, 2), (10, 5), (0, 4), (15, 3)]:
        got = _color(params, image, direction((i + 0.5) / w, (j + 0.5) / h))
        np.testing.assert_allclose(got, img[j, i], atol=1e-6)
    # half-way between two texel centres in a row: their mean
    got = _color(params, image, direction(4.0 / w, (2 + 0.5) / h))
    np.testing.assert_allclose(got, 0.5 * (img[2, 3] + img[2, 4]), atol=1e-6)
    # at the centre of four texels: their mean
    got = _color(params, image, direction(6.0 / w, 3.0 / h))
    np.testing.assert_allclose(got, 0.25 * (img[2, 5] + img[2, 6] + img[3, 5] + img[3, 6]), atol=1e-6)
    # across the seam (u = 0): wraps to the last column
    got = _color(params, image, direction(1e-9, (1 + 0.5) / h))
    np.testing.assert_allclose(got, 0.5 * (img[1, 0] + img[1, w - 1]), atol=1e-6)
    # near the pole: clamped to the top row
    got = _color(params, image, direction((7 + 0.5) / w, 0.1 / h))
    np.testing.assert_allclose(got, img[0, 7], atol=1e-6)
