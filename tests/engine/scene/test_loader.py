"""engine.scene.loader: scene files and Python scenes against docs/scene-format.md.

Each file in tests/data/bad/ holds one mistake; tests/data/bad/expected.toml
gives the message loading it must raise (``[exact]``: the whole message,
``[contains]``: a fragment, where the rest depends on the machine).
"""

import math
import shutil
import tomllib
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from engine.scene.loader import SceneError, load_scene, scene_from_dict, validate_scene
from engine.scene import (DEFAULT_RESOLUTION, Camera, Checker, Environment, Key, Light, Material,
                          Scene, Surface)

DATA = Path(__file__).resolve().parents[2] / "data"
BAD = DATA / "bad"
GOOD = DATA / "good"
EXPECTED = tomllib.loads((BAD / "expected.toml").read_text())


def _bad_cases():
    for name, message in EXPECTED["exact"].items():
        yield pytest.param(name, message, True, id=name)
    for name, message in EXPECTED["contains"].items():
        yield pytest.param(name, message, False, id=name)


@pytest.mark.parametrize("name, message, exact", list(_bad_cases()))
def test_bad_file_message(name, message, exact):
    with pytest.raises(SceneError) as info:
        load_scene(BAD / name)
    if exact:
        assert str(info.value) == message
    else:
        assert message in str(info.value)


def test_every_bad_file_has_an_expected_message():
    files = {p.name for p in BAD.glob("*.toml")} - {"expected.toml"}
    listed = set(EXPECTED["exact"]) | set(EXPECTED["contains"])
    assert files == listed
    assert len(files) >= 30


def test_every_geometry_field_has_a_check():
    from engine.scene.fields import GEOMETRY_CHECKS
    from engine.scene import KIND_FIELDS

    assert set(GEOMETRY_CHECKS) == {f for fields in KIND_FIELDS.values() for f in fields}


def test_scene_error_is_a_value_error():
    assert issubclass(SceneError, ValueError)


def test_missing_file(tmp_path):
    path = tmp_path / "nowhere.toml"
    with pytest.raises(SceneError, match="^scene file not found: .*nowhere.toml$"):
        load_scene(path)


def test_directory_is_not_a_scene(tmp_path):
    with pytest.raises(SceneError, match="cannot read the scene file"):
        load_scene(tmp_path)


def test_toml_error_keeps_the_parser_message():
    with pytest.raises(SceneError) as info:
        load_scene(BAD / "toml_syntax.toml")
    with pytest.raises(tomllib.TOMLDecodeError) as parser:
        tomllib.loads((BAD / "toml_syntax.toml").read_text())
    assert str(info.value) == f"toml_syntax.toml: invalid TOML: {parser.value}"


def test_byte_order_mark_is_not_a_mistake(tmp_path):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + (GOOD / "minimal.toml").read_bytes())
    assert replace(load_scene(path), source="") == replace(load_scene(GOOD / "minimal.toml"), source="")


# ---------------------------------------------------------------- good files

def test_minimal_defaults():
    scene = load_scene(GOOD / "minimal.toml")
    assert scene.source == str(GOOD / "minimal.toml")
    assert (scene.name, scene.fps, scene.duration) == ("", 24.0, 0.0)
    assert scene.frame_count == 1
    assert scene.background == (0.0, 0.0, 0.0)
    assert (scene.ambient_ior, scene.ambient, scene.max_depth, scene.guard_band) == (1.0, 0.1, 8, 0.0)
    assert scene.environment is None and scene.shadows is False
    # a format 1 camera: Camera()'s fields, with format 1's aa (Scene resolves it)
    assert scene.camera == replace(Camera(), aa="full") and Camera().aa is None
    assert (scene.format, scene.view, scene.exposure) == (1, "raw", 0.0)
    assert scene.lights == ()
    (ball,) = scene.surfaces
    assert ball == Surface(id="ball", kind="sphere",
                           geometry={"center": (0.0, 0.0, -5.0), "radius": 1.0})
    assert ball.resolution == DEFAULT_RESOLUTION
    assert ball.visible is True
    assert (ball.scale, ball.rotate, ball.translate, ball.pivot) == (
        (1.0, 1.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    m = ball.material
    assert (m.color, m.opacity, m.ior, m.shading, m.specular, m.shininess, m.checker) == (
        (1.0, 1.0, 1.0), 1.0, 1.5, "phong", 0.5, 32.0, None)


def _all_types(value):
    """Every leaf of a model value is a float, int, bool or str; containers tuples."""
    if isinstance(value, (dict,)):
        return all(isinstance(k, str) and _all_types(v) for k, v in value.items())
    if isinstance(value, tuple):
        return all(_all_types(v) for v in value)
    return type(value) in (float, int, bool, str)


@pytest.fixture(scope="module")
def full():
    return load_scene(GOOD / "full.toml")


def test_full_scene_settings(full):
    assert full.name == "everything"
    assert (full.fps, full.duration, full.frame_count) == (30.0, 2.5, 75)
    assert full.background == (0.1, 0.2, 0.3)
    assert (full.ambient_ior, full.ambient, full.max_depth, full.guard_band) == (1.33, 0.25, 4, 0.5)
    assert full.shadows is True
    assert full.environment == Environment(kind="gradient", zenith=(0.0, 0.0, 1.0),
                                           horizon=(1.0, 1.0, 1.0), nadir=(0.2, 0.2, 0.2))
    assert type(full.fps) is float and type(full.max_depth) is int


def test_full_scene_camera_and_lights(full):
    assert full.camera == Camera(eye=(0.0, 1.0, 5.0), look_at=(0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0),
                                 fov=60.0, width=96, height=72, aa="full",
                                 keys=(Key(2.0, {"eye": (1.0, 1.0, 5.0), "fov": 50.0}, "smooth"),))
    sun, lamp = full.lights
    assert sun == Light(kind="directional", direction=(-1.0, -1.0, -1.0), intensity=0.8)
    assert lamp.kind == "point" and lamp.position == (0.0, 5.0, 0.0)
    assert lamp.color == (2.0, 1.5, 1.0)  # light colours may exceed 1
    assert lamp.keys == (Key(1.0, {"position": (0.0, 6.0, 0.0), "intensity": 0.5}),)


def test_full_scene_ball(full):
    ball = full.surface("ball")
    assert ball.resolution == (64, 32)
    assert ball.scale == (2.0, 2.0, 2.0)  # a number scales uniformly
    assert (ball.rotate, ball.translate, ball.pivot) == ((0.0, 90.0, 0.0), (1.0, 2.0, 3.0),
                                                         (0.0, 0.0, -5.0))
    assert ball.material == Material(color=(0.9, 0.95, 1.0), opacity=0.0, ior=1.5,
                                     shading="lambert", specular=0.2, shininess=8.0,
                                     checker=Checker(checks=(4, 2), color=(0.1, 0.1, 0.1)))
    # sorted by time; a dotted key in [[surface.keys]] is flattened
    assert ball.keys == (
        Key(0.0, {"radius": 1.5}, "step"),
        Key(1.0, {"visible": False}, "step"),
        Key(2.0, {"center": (1.0, 0.0, -5.0), "material.opacity": 0.5,
                  "material.color": (1.0, 0.0, 0.0)}, "linear"),
    )


def test_full_scene_kinds(full):
    geometry = {s.id: (s.kind, s.geometry) for s in full.surfaces}
    assert geometry["panel"] == ("rectangle", {"corner": (-1.0, -1.0, -8.0),
                                               "edge_u": (2.0, 0.0, 0.0), "edge_v": (0.0, 2.0, 0.0)})
    assert full.surface("panel").scale == (1.0, 2.0, 3.0)
    assert full.surface("panel").visible is False
    assert geometry["crate"] == ("box", {"center": (2.0, 0.0, -6.0), "size": (1.0, 0.5, 2.0)})
    assert geometry["plate"] == ("disk", {"center": (0.0, -1.0, -5.0), "normal": (0.0, 1.0, 0.0),
                                          "radius": 3.0})
    assert geometry["can"][1]["caps"] is True  # KIND_DEFAULTS
    assert geometry["lid"][1]["caps"] is False
    assert geometry["ring"] == ("torus", {"center": (0.0, 2.0, -6.0), "axis": (0.0, 1.0, 0.0),
                                          "major": 1.0, "minor": 0.25})
    assert full.surface("ring").keys == (Key(1.0, {"minor": 0.5}),)
    control = geometry["patch"][1]["control"]
    assert len(control) == 4 and all(len(row) == 4 for row in control)
    assert control[1][2] == (1.0, 2.0, 1.0)
    strands = geometry["fur"][1]["strands"]
    assert strands == (((0.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
                       ((1.0, 0.0, 0.0), (1.0, 1.0, 0.0), (1.5, 2.0, 0.0)))
    assert full.surface("fur").resolution == (4, 8)


def test_full_scene_is_plain_values(full):
    for s in full.surfaces:
        assert _all_types(s.geometry)
        for key in s.keys:
            assert _all_types(dict(key.values))
    hash(tuple(s.geometry_state() for s in full.surfaces))


def test_validation_is_idempotent(full):
    assert validate_scene(full) == full


def test_image_environment_resolved_from_the_scene_folder(tmp_path, monkeypatch):
    folder = tmp_path / "scenes"
    folder.mkdir()
    shutil.copy(GOOD / "image_environment.toml", folder / "sky.toml")
    import imageio.v3 as iio
    iio.imwrite(folder / "sky.png", np.zeros((4, 8, 3), np.uint8))  # the loader decodes it
    monkeypatch.chdir(tmp_path)  # relative to the file, not the working folder
    scene = load_scene(Path("scenes") / "sky.toml")
    env = scene.environment
    assert env.kind == "image" and env.rotate == 90.0
    assert Path(env.path).is_absolute()
    assert Path(env.path) == (folder / "sky.png").resolve()
    monkeypatch.chdir(folder.parent.parent)
    assert validate_scene(scene) == scene


def test_scene_from_dict_names_the_source():
    doc = tomllib.loads((GOOD / "minimal.toml").read_text())
    assert scene_from_dict(doc).source == "name.toml"
    doc["surface"][0]["radius"] = 0
    with pytest.raises(SceneError, match=r'^name\.toml: surface "ball": radius must be > 0, got 0$'):
        scene_from_dict(doc)
    with pytest.raises(SceneError, match=r'^glass\.toml: '):
        scene_from_dict(doc, source="some/folder/glass.toml")


def test_ints_where_floats_go_become_floats():
    doc = {"format": 1, "scene": {"fps": 25}, "camera": {"fov": 45},
           "surface": [{"id": "b", "kind": "sphere", "center": [0, 0, -3], "radius": 2}]}
    scene = scene_from_dict(doc)
    assert type(scene.fps) is float and type(scene.camera.fov) is float
    assert all(type(x) is float for x in scene.surfaces[0].geometry["center"])


def test_frame_count():
    doc = tomllib.loads((GOOD / "minimal.toml").read_text())
    doc["scene"] = {"fps": 24, "duration": 1.01}
    assert scene_from_dict(doc).frame_count == 24
    doc["scene"] = {"fps": 10, "duration": 0.01}
    assert scene_from_dict(doc).frame_count == 1


# ---------------------------------------------------------------- between keys

def _animated(tables, fps=2, duration=2.0):
    """A document of ``duration`` s at ``fps`` (frame 2 at t = 1 by default) with
    these tables (TOML text), a camera and a ball unless the tables give them."""
    text = f"format = 1\n[scene]\nfps = {fps}\nduration = {duration}\n{tables}"
    if "[camera]" not in text:
        text += "\n[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\n"
    if "[[surface]]" not in text:
        text += '\n[[surface]]\nid = "ball"\nkind = "sphere"\ncenter = [0, 0, -8]\nradius = 1\n'
    return tomllib.loads(text)


def _keyed_surface(kind, fields, key, time=2.0, ease="linear"):
    return (f'[[surface]]\nid = "s"\nkind = "{kind}"\n{fields}\n'
            f'[[surface.keys]]\ntime = {time}\nease = "{ease}"\n{key}')


@pytest.mark.parametrize("table, message", [
    (_keyed_surface("cylinder", "base = [0, 0, 0]\naxis = [0, 1, 0]\nradius = 0.5",
                    "axis = [0, -1, 0]"),
     'surface "s": at time 1 (frame 2): axis must be non-zero, got [0.0, 0.0, 0.0]'),
    (_keyed_surface("torus", "center = [0, 0, 0]\naxis = [0, 1, 0]\nmajor = 1\nminor = 0.2",
                    "axis = [0, -1, 0]", ease="smooth"),
     'surface "s": at time 1 (frame 2): axis must be non-zero, got [0.0, 0.0, 0.0]'),
    (_keyed_surface("disk", "center = [0, 0, 0]\nnormal = [0, 0, 1]\nradius = 1",
                    "normal = [0, 0, -1]"),
     'surface "s": at time 1 (frame 2): normal must be non-zero, got [0.0, 0.0, 0.0]'),
    (_keyed_surface("rectangle", "corner = [0, 0, 0]\nedge_u = [1, 0, 0]\nedge_v = [0, 1, 0]",
                    "edge_u = [-1, 2, 0]"),
     'surface "s": at time 1 (frame 2): edge_u and edge_v must not be parallel, '
     'got edge_u = [0.0, 1.0, 0.0], edge_v = [0.0, 1.0, 0.0]'),
    # major and minor are each fine, but eased differently they cross between the keys
    (_keyed_surface("torus", "center = [0, 0, 0]\naxis = [0, 1, 0]\nmajor = 1\nminor = 0.95",
                    "major = 2\n[[surface.keys]]\ntime = 2.0\nease = \"smooth\"\nminor = 1.95"),
     'surface "s": at time 1.5 (frame 3): major must be > minor, got major = 1.75, minor = 1.79375'),
    (_keyed_surface("hair", "radius = 0.05\nstrands = [[[0, 0, 0], [0, 1, 0]]]",
                    "strands = [[[0, 1, 0], [0, 0, 0]]]"),
     'surface "s": at time 1 (frame 2): strands[0] must have at least 2 different points, '
     'got [[0.0, 0.5, 0.0], [0.0, 0.5, 0.0]]'),
    ("[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\n"
     "[[camera.keys]]\ntime = 2.0\nup = [0, -1, 0]",
     "camera: at time 1 (frame 2): up must be non-zero, got [0.0, 0.0, 0.0]"),
    ("[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\n"
     "[[camera.keys]]\ntime = 2.0\neye = [0, 0, -5]",
     "camera: at time 1 (frame 2): eye and look_at must differ, got [0.0, 0.0, 0.0] for both"),
    ("[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\nup = [0, 1, -1]\n"
     "[[camera.keys]]\ntime = 2.0\nup = [0, -1, -1]",
     "camera: at time 1 (frame 2): up must not be parallel to the view direction look_at - eye = "
     "[0.0, 0.0, -5.0], got [0.0, 0.0, -1.0]"),
    ("[[light]]\nkind = \"directional\"\ndirection = [1, 0, 0]\n"
     "[[light.keys]]\ntime = 2.0\ndirection = [-1, 0, 0]",
     "light 1: at time 1 (frame 2): direction must be non-zero, got [0.0, 0.0, 0.0]"),
], ids=["cylinder axis", "torus axis smooth", "disk normal", "rectangle edges", "torus eases",
        "hair strand", "camera up", "camera eye", "camera up parallel", "light direction"])
def test_keyed_values_are_checked_at_every_frame_between_keys(table, message):
    with pytest.raises(SceneError) as info:
        scene_from_dict(_animated(table))
    assert str(info.value) == f"name.toml: {message}"


def test_only_frame_times_are_checked_between_keys():
    # the axis is zero at t = 0.75, between frames 1 and 2 (2 fps) ...
    flip = _keyed_surface("cylinder", "base = [0, 0, 0]\naxis = [0, 1, 0]\nradius = 0.5",
                          "axis = [0, -1, 0]", time=1.5)
    assert scene_from_dict(_animated(flip)).surfaces[0].geometry["axis"] == (0.0, 1.0, 0.0)
    # ... and at t = 1 after the last frame (0.5 s: frames 0 at t = 0 and 1 at t = 0.5)
    flip = flip.replace("time = 1.5", "time = 2.0")
    scene_from_dict(_animated(flip, duration=0.5))
    with pytest.raises(SceneError, match=r"at time 1 \(frame 2\): axis must be non-zero"):
        scene_from_dict(_animated(flip, duration=1.5))


def test_states_visit_key_times_and_the_frames_between():
    from engine.scene.timeline import states

    base = {"center": (0.0, 0.0, 0.0), "radius": 1.0}
    keys = (Key(2.0, {"radius": 3.0, "center": (0.0, 0.0, 0.0)}, "step"),
            Key(3.0, {"center": (1.0, 0.0, 0.0)}))
    visited = list(states(base, keys, fps=2.0, count=100))
    # both step to their keys at 2, so only the frame inside the center's segment (2, 3) is visited
    assert visited == [
        ("", base, []),
        ("at time 2: ", {"center": (0.0, 0.0, 0.0), "radius": 3.0}, []),
        ("at time 2.5 (frame 5): ", {"center": (0.5, 0.0, 0.0), "radius": 3.0}, ["center"]),
        ("at time 3: ", {"center": (1.0, 0.0, 0.0), "radius": 3.0}, []),
    ]
    assert len(list(states(base, keys, fps=2.0, count=5))) == 3  # frame 5 is past the end


def test_keys_overridden_by_an_animator_are_not_checked_between():
    flip = Surface("can", "cylinder", {"base": (0, 0, 0), "axis": (0, 1, 0), "radius": 0.5},
                   keys=(Key(2.0, {"axis": (0, -1, 0)}),))
    with pytest.raises(SceneError, match=r"at time 1 \(frame 24\): axis must be non-zero"):
        validate_scene(Scene(surfaces=(flip,), duration=2.0))
    turned = replace(flip, animators={"axis": lambda t: (0.0, 1.0, t)})  # the timeline ignores the keys
    validate_scene(Scene(surfaces=(turned,), duration=2.0))


# ---------------------------------------------------------------- checker keys

CHECKER_FLOOR = """
[[surface]]
id = "floor"
kind = "rectangle"
corner = [-1, -1, 0]
edge_u = [2, 0, 0]
edge_v = [0, 2, 0]
[surface.material]
checker = { checks = [4, 4], color = [0, 0, 0] }
"""


@pytest.mark.parametrize("key", [
    "material.checker.color = [1, 1, 0]\nmaterial.checker.checks = [2, 8]",
    "material.checker = { color = [1, 1, 0], checks = [2, 8] }",
    '"material.checker.color" = [1, 1, 0]\n"material.checker.checks" = [2, 8]',
], ids=["dotted", "inline table", "quoted"])
def test_checker_fields_are_keyable(key):
    from anim.timeline import evaluate

    scene = scene_from_dict(_animated(CHECKER_FLOOR + f"[[surface.keys]]\ntime = 1\n{key}"))
    (floor,) = scene.surfaces
    assert floor.keys == (Key(1.0, {"material.checker.color": (1.0, 1.0, 0.0),
                                    "material.checker.checks": (2, 8)}),)
    assert evaluate(scene, 0.5).surfaces[0].material.checker == Checker((4, 4), (0.5, 0.5, 0.0))
    assert evaluate(scene, 1.0).surfaces[0].material.checker == Checker((2, 8), (1.0, 1.0, 0.0))


@pytest.mark.parametrize("key, message", [
    ("material.checker.color = [2, 0, 0]",
     "keys[0].material.checker.color must have each component in [0, 1], got [2, 0, 0]"),
    ("material.checker.checks = [0, 4]",
     "keys[0].material.checker.checks must have each component >= 1, got [0, 4]"),
    ("material.checker.checks = [2.0, 4.0]",
     "keys[0].material.checker.checks must be 2 integers, got [2.0, 4.0]"),
    ("material.checker.colour = [1, 1, 1]",
     'unknown key "keys[0].material.checker.colour" (did you mean "keys[0].material.checker.color"?)'),
    ('material.checker.color = [1, 1, 1]\n"material.checker.color" = [1, 1, 1]',
     "keys[0] sets material.checker.color twice"),
])
def test_checker_key_messages(key, message):
    with pytest.raises(SceneError) as info:
        scene_from_dict(_animated(CHECKER_FLOOR + f"[[surface.keys]]\ntime = 1\n{key}"))
    assert str(info.value) == f'name.toml: surface "floor": {message}'


def test_checker_fields_need_a_base_checker():
    plain = CHECKER_FLOOR.replace("checker = { checks = [4, 4], color = [0, 0, 0] }", "")
    with pytest.raises(SceneError) as info:
        scene_from_dict(_animated(plain + "[[surface.keys]]\ntime = 1\nmaterial.checker.color = [1, 1, 0]"))
    assert str(info.value) == ('name.toml: surface "floor": keys[0].material.checker.color cannot be '
                               'keyed: the surface has no material.checker to animate')


# ---------------------------------------------------------------- Python scenes

def _ball(**kw):
    return Surface(id="ball", kind="sphere", geometry={"center": (0, 0, -5), "radius": 1}, **kw)


def test_python_scene_is_normalised():
    scene = Scene(surfaces=[_ball(scale=2, keys=(Key(2, {"material": {"opacity": 0.5}}),
                                                 Key(1, {"center": np.array([1, 0, -5])})))],
                  camera=Camera(eye=np.array([0.0, 0.0, 1.0]), fov=np.float32(30)))
    out = validate_scene(scene)
    ball = out.surfaces[0]
    assert ball.scale == (2.0, 2.0, 2.0)
    assert ball.geometry == {"center": (0.0, 0.0, -5.0), "radius": 1.0}
    assert ball.keys == (Key(1.0, {"center": (1.0, 0.0, -5.0)}), Key(2.0, {"material.opacity": 0.5}))
    assert out.camera.eye == (0.0, 0.0, 1.0) and type(out.camera.fov) is float
    assert isinstance(out.surfaces, tuple)


@pytest.mark.parametrize("scene, message", [
    (Scene(surfaces=(_ball(material=Material(ior=-1.5)),), source="scenes/glass.py"),
     'glass.py: surface "ball": material.ior must be > 0, got -1.5'),
    (Scene(surfaces=(_ball(),), camera=Camera(fov=200)),
     "<python>: camera: fov must be in (0, 180), got 200"),
    (Scene(surfaces=(_ball(), _ball())), '<python>: duplicate surface id "ball"'),
    (Scene(surfaces=()), "<python>: a scene needs at least one surface ([[surface]]), got none"),
    (Scene(surfaces=(_ball(),), lights=(Light(), Light(kind="spot"))),
     '<python>: light 2: kind must be "directional" or "point", got "spot"'),
    (Scene(surfaces=(Surface("ball", "sphere", {"center": (0, 0, 0)}),)),
     '<python>: surface "ball": missing required key "radius"'),
    (Scene(surfaces=(_ball(keys=(Key(-1, {"radius": 2}),)),)),
     '<python>: surface "ball": keys[0].time must be >= 0, got -1'),
    (Scene(surfaces=(_ball(keys=(Key(1, {"radius": 2}, ease="bounce"),)),)),
     '<python>: surface "ball": keys[0].ease must be one of "linear", "smooth", "step", got "bounce"'),
    (Scene(surfaces=(_ball(visible=1),)), '<python>: surface "ball": visible must be true or false, got 1'),
    (Scene(surfaces=(_ball(),), fps=True), "<python>: scene: fps must be a number, got true"),
    (Scene(surfaces=(_ball(),), ambient=math.nan), "<python>: scene: ambient must be finite, got nan"),
    (Scene(surfaces=(_ball(animators={"centre": lambda t: (0, 0, t)}),)),
     '<python>: surface "ball": animators: unknown field "centre" (did you mean "center"?)'),
    (Scene(surfaces=(_ball(animators={"center": (0, 0, 1)}),)),
     '<python>: surface "ball": animators[center] must be a function of time, got [0, 0, 1]'),
    (Scene(surfaces=(Surface("", "sphere", {"center": (0, 0, 0), "radius": 1}),)),
     '<python>: surface 1: id must not be empty, got ""'),
    (Scene(surfaces=(_ball(material=Material(checker=Checker()),
                           keys=(Key(1, {"material.checker": Checker()}),)),)),
     '<python>: surface "ball": keys[0].material.checker cannot be keyed as a whole; key its fields '
     '(material.checker.color, material.checker.checks)'),
    (Scene(surfaces=(_ball(),), environment=Environment(kind="image", path="no-such-sky.png")),
     '<python>: scene: environment.path must name an existing file, got "no-such-sky.png"'),
], ids=lambda x: "" if isinstance(x, Scene) else x.split(": ", 1)[1][:40])
def test_python_scene_messages(scene, message):
    with pytest.raises(SceneError) as info:
        validate_scene(scene)
    assert str(info.value).startswith(message)


def test_python_and_file_scenes_agree(full):
    rebuilt = replace(full, surfaces=tuple(replace(s, geometry={k: (list(v) if isinstance(v, tuple) else v)
                                                               for k, v in s.geometry.items()})
                                           for s in full.surfaces))
    assert validate_scene(rebuilt) == full


# ---------------------------------------------------------------- the table and the model

def test_the_table_of_fields_covers_the_model():
    """Every attribute of the model is a field of engine.scene.fields and back (besides
    the structure: the objects a scene holds, keys, animators, the source)."""
    from dataclasses import fields

    from engine.scene.fields import children

    def names(cls, *structure):
        return {f.name for f in fields(cls)} - set(structure)

    # the format version is the file's top-level key, not a field of [scene]
    assert names(Scene, "camera", "surfaces", "lights", "source", "format") == set(children("scene"))
    assert names(Environment) == set(children("scene", "environment."))
    assert names(Camera, "animators") == set(children("camera"))
    assert names(Light, "animators") == set(children("light"))
    assert names(Surface, "geometry", "animators") == {
        k for k, f in children("surface").items() if not f.kinds}
    assert names(Material) == set(children("surface", "material."))
    assert names(Checker) == set(children("surface", "material.checker."))


GLASS_MODULE = """from engine.scene import Material, Scene, Surface


def scene():
    return Scene(surfaces=(Surface("ball", "sphere", {"center": (0, 0, -5), "radius": 1},
                                   material=Material(opacity=0.0)),))
"""
GLASS_FILE = """format = 1
[[surface]]
id = "ball"
kind = "sphere"
center = [0, 0, -5]
radius = 1
material.opacity = 0.0
"""


def test_a_glass_scene_gets_the_same_guard_band_from_a_file_and_a_module(tmp_path):
    from anim.sceneio import load

    (tmp_path / "glass.py").write_text(GLASS_MODULE)
    (tmp_path / "glass.toml").write_text(GLASS_FILE)
    module, file = load(tmp_path / "glass.py"), load(tmp_path / "glass.toml")
    assert module.guard_band == file.guard_band == 0.25
    assert replace(module, source="") == replace(file, source="")


def test_the_guard_band_default_is_resolved_by_the_scene():
    glass = _ball(material=Material(opacity=0.5))
    assert Scene(surfaces=(glass,)).guard_band == 0.25
    assert Scene(surfaces=(_ball(),)).guard_band == 0.0
    assert Scene(surfaces=(glass,), guard_band=0.0).guard_band == 0.0  # set: kept
    # transparent at a key (flat or nested, as a TOML dotted key reads) or by an animator
    for keyed in (_ball(keys=(Key(1, {"material.opacity": 0.5}),)),
                  _ball(keys=(Key(1, {"material": {"opacity": np.float32(0.5)}}),)),
                  _ball(animators={"material.opacity": lambda t: 0.5})):
        assert Scene(surfaces=(keyed,)).guard_band == 0.25
    # not yet validated: what is not a number counts as opaque (validation names it)
    assert Scene(surfaces=(_ball(material=Material(opacity="0.5")),)).guard_band == 0.0
    assert Scene(surfaces=5).guard_band == 0.0
    # resolved once: a changed copy keeps its band, as every frame of a timeline does
    assert replace(Scene(surfaces=(glass,)), surfaces=(_ball(),)).guard_band == 0.25
