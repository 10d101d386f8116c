"""Image textures (engine/trace/texture.py, engine.trace.shade.surface_color) against a
direct numpy evaluation of docs/scene-format.md's formula: C = the texels / 255
sampled bilinearly at x = fract(u * repeat[0]) W - 0.5,
y = fract(v * repeat[1]) H - 0.5, image row 0 at v = 0, wrapping.
"""

from __future__ import annotations

from dataclasses import replace

import imageio.v3 as iio
import numpy as np
import pytest

from anim.driver import Driver
from engine.jit import njit
from engine.scene.loader import validate_scene
from engine.reference import render_reference
from engine.render import Renderer
from engine.scene import Camera, Checker, Key, Material, Scene, Surface, Texture
from engine.trace.environment import environment_arrays
from engine.trace.shade import Shading, light_table, material_table, surface_color
from engine.trace.texture import texture_arrays


@njit
def _colors(shading, mats, uv, out):
    for k in range(uv.shape[0]):
        out[k, 0], out[k, 1], out[k, 2] = surface_color(shading, mats[k], uv[k, 0], uv[k, 1])


def _evaluate(materials, mats, uv):
    # the engine's own tuple, so that no cache entry of engine's kernels names a type of this module
    scene = Scene()
    shading = Shading(material_table(materials), np.arange(len(materials), dtype=np.int32), light_table(()),
                      float(scene.ambient), float(scene.ambient_ior), int(scene.max_depth),
                      *environment_arrays(scene), *texture_arrays(materials))
    out = np.zeros((len(uv), 3))
    _colors(shading, np.asarray(mats, np.int64), np.ascontiguousarray(uv, np.float64), out)
    return out


def _numpy_bilinear(image, u, v, repeat):
    """The format's formula, straight from the decoded image (float (H, W, 3))."""
    h, w = image.shape[:2]
    s, t = u * repeat[0], v * repeat[1]
    x = (s - np.floor(s)) * w - 0.5
    y = (t - np.floor(t)) * h - 0.5
    x0, y0 = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = (x - x0)[:, None], (y - y0)[:, None]
    x1, y1 = (x0 + 1) % w, (y0 + 1) % h
    x0, y0 = x0 % w, y0 % h
    return ((1 - fx) * (1 - fy) * image[y0, x0] + fx * (1 - fy) * image[y0, x1]
            + (1 - fx) * fy * image[y1, x0] + fx * fy * image[y1, x1])


@pytest.fixture(scope="module")
def images(tmp_path_factory):
    """Small random images of odd sizes: RGB, grey, RGBA, 16-bit grey (Pillow writes no 16-bit RGB)."""
    rng = np.random.default_rng(19)
    folder = tmp_path_factory.mktemp("textures")
    out = {}
    for name, shape, dtype in (("rgb", (5, 7, 3), np.uint8), ("grey", (6, 4), np.uint8),
                               ("rgba", (3, 9, 4), np.uint8), ("deep", (4, 5), np.uint16)):
        data = rng.integers(0, np.iinfo(dtype).max + 1, size=shape, dtype=dtype)
        path = folder / f"{name}.png"
        iio.imwrite(path, data)
        out[name] = (str(path), data)
    return out


def _expected_image(data):
    """The documented decoding: / the type's maximum, grey repeated, alpha dropped."""
    img = data.astype(np.float64) / np.iinfo(data.dtype).max
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    return img[:, :, :3]


def _uv_cases(rng, n):
    """Random (u, v), the edges (0, 1, texel centres and borders) included."""
    uv = rng.uniform(0.0, 1.0, size=(n, 2))
    edges = np.array([0.0, 1.0, 1e-9, 1.0 - 1e-9, 0.5, 0.25, 0.999])
    grid = np.stack(np.meshgrid(edges, edges), -1).reshape(-1, 2)
    return np.vstack([uv, grid])


@pytest.mark.parametrize("name", ["rgb", "grey", "rgba", "deep"])
@pytest.mark.parametrize("repeat", [(1.0, 1.0), (3.0, 2.0), (0.37, 2.5)])
def test_sampling_matches_numpy_bilinear(images, name, repeat):
    path, data = images[name]
    uv = _uv_cases(np.random.default_rng(len(name)), 400)
    got = _evaluate([Material(texture=Texture(path, repeat))], np.zeros(len(uv)), uv)
    # the atlas holds float32 texels: that rounding, no more
    np.testing.assert_allclose(got, _numpy_bilinear(_expected_image(data), uv[:, 0], uv[:, 1], repeat),
                               rtol=0, atol=2e-7)


def test_several_textures_share_one_atlas(images):
    (p1, d1), (p2, d2) = images["rgb"], images["rgba"]
    materials = [Material(texture=Texture(p1, (2.0, 1.0))), Material(color=(0.2, 0.4, 0.6)),
                 Material(texture=Texture(p2)), Material(texture=Texture(p1, (1.0, 3.0))),
                 Material(checker=Checker((2, 2), (0.9, 0.1, 0.1)))]
    atlas, table = texture_arrays(materials)
    assert table.tolist() == [[0, 7, 5], [35, 9, 3]]  # offset, width, height, in first-seen order
    assert atlas.shape == (35 + 27, 3)
    assert material_table(materials)[:, 18].tolist() == [0, -1, 1, 0, -1]
    rng = np.random.default_rng(5)
    uv = rng.uniform(0, 1, size=(200, 2))
    mats = rng.integers(0, len(materials), size=len(uv))
    got = _evaluate(materials, mats, uv)
    for k, m in enumerate(materials):
        sel = mats == k
        if m.texture is not None:
            data = d1 if m.texture.path == p1 else d2
            want = _numpy_bilinear(_expected_image(data), uv[sel, 0], uv[sel, 1], m.texture.repeat)
        elif m.checker is not None:
            odd = (np.floor(uv[sel, 0] * 2) + np.floor(uv[sel, 1] * 2)) % 2 == 1
            want = np.where(odd[:, None], m.checker.color, m.color)
        else:
            want = np.broadcast_to(m.color, (sel.sum(), 3))
        np.testing.assert_allclose(got[sel], want, atol=2e-7)


def test_the_atlas_is_built_once_per_set_of_files(images):
    m = Material(texture=Texture(images["rgb"][0]))
    a = texture_arrays([m])
    b = texture_arrays([replace(m, texture=Texture(m.texture.path, (4.0, 4.0))), Material()])
    assert a[0] is b[0] and a[1] is b[1]  # Shading.same_as compares them at once
    assert not a[0].flags.writeable


def test_no_texture_gives_a_dummy_atlas():
    atlas, table = texture_arrays([Material(), Material(checker=Checker())])
    assert atlas.shape == (1, 3) and atlas.dtype == np.float32
    assert table.shape == (0, 3) and table.dtype == np.int64


# -- rendered: every pixel's (u, v) is known -------------------------------------------

#: The camera looks down -z at a square rectangle that exactly fills the
#: image: pixel (i, j) sees u = (i + 0.5) / W, v = (j + 0.5) / H.
SIDE = 40


def _square_scene(path, repeat=(1.0, 1.0), keys=()):
    half = 1.0  # the rectangle's half side, at distance 1 / tan(fov / 2) = 1 from the eye
    tex = Material(shading="unlit", texture=Texture(path, repeat))
    return validate_scene(Scene(
        camera=Camera(eye=(0.0, 0.0, 1.0), look_at=(0.0, 0.0, 0.0), fov=90.0, width=SIDE, height=SIDE),
        surfaces=(Surface("square", "rectangle", {"corner": (-half, half, 0.0), "edge_u": (2 * half, 0.0, 0.0),
                                                  "edge_v": (0.0, -2 * half, 0.0)}, (3, 2),
                          material=tex, keys=tuple(keys)),),
        fps=4.0, duration=1.0 if keys else 0.0))


def _pixel_uv():
    c = (np.arange(SIDE) + 0.5) / SIDE
    v, u = np.meshgrid(c, c, indexing="ij")
    return u.ravel(), v.ravel()


@pytest.mark.parametrize("repeat", [(1.0, 1.0), (2.5, 1.5)])
def test_a_textured_square_renders_the_formula(images, repeat):
    path, data = images["rgb"]
    scene = _square_scene(path, repeat)
    u, v = _pixel_uv()
    want = _numpy_bilinear(_expected_image(data), u, v, repeat).reshape(SIDE, SIDE, 3)
    for hit_test in ("surfel", "paper"):
        got = Renderer(scene, hit_test).render()
        np.testing.assert_allclose(got, want, atol=1e-4)  # the store's float32 (u, v)
    np.testing.assert_allclose(render_reference(scene).image, want, atol=1e-6)


def test_keyed_repeat_retraces_and_incremental_equals_full(images):
    scene = _square_scene(images["grey"][0], keys=(Key(1.0, {"material.texture.repeat": (3.0, 2.0)}),))
    inc, full = Driver(scene), Driver(scene, full=True)
    frames = [inc.render(k)[0] for k in range(scene.frame_count)]
    for k, image in enumerate(frames):
        np.testing.assert_array_equal(image, full.render(k)[0])
    assert not np.array_equal(frames[0], frames[-1])  # the texture's change reached the image
    u, v = _pixel_uv()
    want = _numpy_bilinear(_expected_image(images["grey"][1]), u, v, (2.0, 1.5)).reshape(SIDE, SIDE, 3)
    np.testing.assert_allclose(frames[2], want, atol=1e-4)  # time 0.5: halfway between the keys
