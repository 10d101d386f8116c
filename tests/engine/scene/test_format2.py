"""Format 2 in the loader (docs/scene-format.md "Format 2"): the version is
accepted beside 1, its fields are checked with messages that name the file,
the table and the key, and the defaults follow the format-1/format-2 table."""

import tomllib
from dataclasses import replace

import numpy as np
import pytest

from engine.scene import Camera, Environment, Light, Material, Scene, Surface, Texture
from engine.scene.loader import SceneError, scene_from_dict, validate_scene
from engine.trace.shade import L_FALLOFF, light_table

BALL = """format = {fmt}
[scene]
{scene}
[camera]
{camera}
[[light]]
kind = "point"
position = [0, 3, 0]
{light}
[[surface]]
id = "ball"
kind = "sphere"
center = [0, 0, -5]
radius = 1
{surface}
"""


def load(fmt=2, scene="", camera="", light="", surface="", base_dir=None):
    text = BALL.format(fmt=fmt, scene=scene, camera=camera, light=light, surface=surface)
    return scene_from_dict(tomllib.loads(text), source="f2.toml", base_dir=base_dir)


def test_the_defaults_of_each_format():
    one, two = load(fmt=1), load(fmt=2)
    assert (one.format, one.view, one.exposure, one.camera.aa) == (1, "raw", 0.0, "full")
    assert (two.format, two.view, two.exposure, two.camera.aa) == (2, "srgb", 0.0, "adaptive")
    for s in (one, two):
        assert s.camera.aa_threshold == 2 / 255
        assert s.lights[0].falloff == "none"


def test_format_2_fields_are_read_in_either_format():
    for fmt in (1, 2):
        s = load(fmt, scene='view = "srgb"\nexposure = -1.5', camera='aa = "adaptive"\naa_threshold = 0.05',
                 light='falloff = "inverse_square"')
        assert (s.view, s.exposure, s.camera.aa, s.camera.aa_threshold) == ("srgb", -1.5, "adaptive", 0.05)
        assert s.lights[0].falloff == "inverse_square"
    assert load(2, scene='view = "raw"', camera='aa = "full"').view == "raw"


@pytest.mark.parametrize("part, text, message", [
    ("scene", 'view = "linear"', 'f2.toml: scene: view must be "raw" or "srgb", got "linear"'),
    ("scene", 'exposure = "2"', 'f2.toml: scene: exposure must be a number, got "2"'),
    ("scene", "exposure = 100", "f2.toml: scene: exposure must be in [-64, 64], got 100"),
    ("camera", 'aa = "smart"', 'f2.toml: camera: aa must be "full" or "adaptive", got "smart"'),
    ("camera", "aa_threshold = -0.1", "f2.toml: camera: aa_threshold must be >= 0, got -0.1"),
    ("light", 'falloff = "linear"',
     'f2.toml: light 1: falloff must be "none" or "inverse_square", got "linear"'),
])
def test_bad_values_name_the_file_table_and_key(part, text, message):
    with pytest.raises(SceneError) as info:
        load(**{part: text})
    assert str(info.value) == message


def test_unknown_format_2_keys_are_named():
    with pytest.raises(SceneError, match=r'^f2.toml: camera: unknown key "aa_treshold" \(did you mean "aa_threshold"\?\)$'):
        load(camera="aa_treshold = 0.1")


def test_python_scenes_take_their_format_s_defaults():
    ball = Surface("ball", "sphere", {"center": (0.0, 0.0, -5.0), "radius": 1.0})
    one = validate_scene(Scene(surfaces=(ball,)))
    two = validate_scene(Scene(surfaces=(ball,), format=2))
    assert (one.view, one.camera.aa) == ("raw", "full")
    assert (two.view, two.camera.aa) == ("srgb", "adaptive")
    # what a scene says wins over the format
    three = validate_scene(Scene(surfaces=(ball,), format=2, view="raw", camera=Camera(aa="full")))
    assert (three.view, three.camera.aa) == ("raw", "full")
    with pytest.raises(SceneError, match=r"^<python>: format must be 1 or 2, got 3$"):
        validate_scene(Scene(surfaces=(ball,), format=3))


def _texture_scene(tmp_path, fmt, colorspace=None, name="tex.png", data=None):
    import imageio.v3 as iio

    data = np.array([[[0, 128, 255], [10, 20, 30]]], np.uint8) if data is None else data
    iio.imwrite(tmp_path / name, data)
    tex = f'path = "{name}"' + ("" if colorspace is None else f'\ncolorspace = "{colorspace}"')
    return load(fmt, surface=f"[surface.material.texture]\n{tex}", base_dir=tmp_path)


def test_texture_colorspace_defaults_by_format(tmp_path):
    assert _texture_scene(tmp_path, 1).surfaces[0].material.texture.colorspace == "linear"
    assert _texture_scene(tmp_path, 2).surfaces[0].material.texture.colorspace == "srgb"
    assert _texture_scene(tmp_path, 1, "srgb").surfaces[0].material.texture.colorspace == "srgb"
    assert _texture_scene(tmp_path, 2, "linear").surfaces[0].material.texture.colorspace == "linear"
    with pytest.raises(SceneError, match=r'^f2.toml: surface "ball": material.texture.colorspace must be '
                                         r'"srgb" or "linear", got "sRGB"$'):
        _texture_scene(tmp_path, 2, "sRGB")


def test_a_texture_s_colorspace_cannot_be_keyed(tmp_path):
    import imageio.v3 as iio

    iio.imwrite(tmp_path / "t.png", np.zeros((2, 2, 3), np.uint8))
    text = BALL.format(fmt=2, scene="", camera="", light="", surface=(
        '[surface.material.texture]\npath = "t.png"\n[[surface.keys]]\ntime = 1\n'
        'material.texture.colorspace = "linear"'))
    with pytest.raises(SceneError, match=r"keys\[0\].material.texture.colorspace cannot be keyed: the image "
                                         r"is decoded once"):
        scene_from_dict(tomllib.loads(text), source="f2.toml", base_dir=tmp_path)


def test_environment_colorspace(tmp_path):
    import imageio.v3 as iio

    iio.imwrite(tmp_path / "sky.png", np.zeros((4, 8, 3), np.uint8))
    env = 'environment = {{ kind = "image", path = "sky.png"{} }}'
    assert load(1, scene=env.format(""), base_dir=tmp_path).environment.colorspace == "linear"
    assert load(2, scene=env.format(""), base_dir=tmp_path).environment.colorspace == "srgb"
    assert load(2, scene=env.format(', colorspace = "linear"'), base_dir=tmp_path).environment.colorspace == "linear"
    with pytest.raises(SceneError, match=r'^f2.toml: scene: unknown key "environment.colorspace" for kind '
                                         r'"gradient"'):
        load(2, scene='environment = { kind = "gradient", colorspace = "srgb" }')


def test_point_light_falloff_in_the_light_table():
    table = light_table((Light(kind="point", falloff="inverse_square"), Light(kind="point"),
                         Light(kind="directional", falloff="inverse_square")))
    assert table[:, L_FALLOFF].tolist() == [1.0, 0.0, 0.0]


def test_falloff_divides_by_the_squared_distance():
    """A lambert floor under a point light: with inverse_square each pixel is
    the plain one's light term divided by r^2 (the ambient term is 0)."""
    from engine.render import Renderer

    floor = Surface("floor", "rectangle", {"corner": (-2.0, 0.0, 2.0), "edge_u": (4.0, 0.0, 0.0),
                                           "edge_v": (0.0, 0.0, -4.0)}, (2, 2),
                    material=Material(shading="lambert", color=(1.0, 1.0, 1.0)))
    light = Light(kind="point", position=(0.0, 2.0, 0.0), intensity=3.0)
    base = Scene(camera=Camera(eye=(0.0, 3.0, 3.0), look_at=(0.0, 0.0, 0.0), width=24, height=18),
                 surfaces=(floor,), lights=(light,), ambient=0.0)
    plain = Renderer(base).render()
    r = Renderer(replace(base, lights=(replace(light, falloff="inverse_square"),)))
    fallen = r.render()
    # r^2 per pixel from the store's first points (the floor, opaque: the point itself)
    store = r.store
    first = store.seq[store.seq_start[store.seq_len > 0]]
    pos = np.zeros((18 * 24, 3))
    pos[store.seq_len > 0] = store.pos[first]
    r2 = ((pos - np.array(light.position)) ** 2).sum(axis=1).reshape(18, 24)
    seen = (store.seq_len > 0).reshape(18, 24)
    assert seen.mean() > 0.5
    np.testing.assert_allclose(fallen[seen], (plain[seen] / r2[seen][:, None]), rtol=1e-5)
