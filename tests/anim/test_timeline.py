"""anim.timeline: keys, eases, holds, steps and animators (docs/scene-format.md, "Animation")."""

import pytest

from anim.timeline import Timeline, evaluate
from engine.scene import Camera, Checker, Key, Light, Material, Scene, Surface


def ball(*keys, animators=None, **kw):
    return Surface(id="ball", kind="sphere", geometry={"center": (0.0, 0.0, -5.0), "radius": 1.0},
                   keys=tuple(keys), animators=animators or {}, **kw)


def scene_of(*surfaces, camera=None, lights=()):
    return Scene(camera=camera or Camera(), surfaces=surfaces, lights=lights, fps=4, duration=2.0)


def at(surface, t):
    return evaluate(scene_of(surface), t).surface(surface.id)


def test_linear_between_base_and_key():
    s = ball(Key(2.0, {"center": (1.0, 0.0, -5.0)}))
    assert at(s, 0.0).geometry["center"] == (0.0, 0.0, -5.0)  # base value is the key at 0
    assert at(s, 0.5).geometry["center"] == (0.25, 0.0, -5.0)
    assert at(s, 1.0).geometry["center"] == (0.5, 0.0, -5.0)
    assert at(s, 2.0).geometry["center"] == (1.0, 0.0, -5.0)


def test_smooth_is_smoothstep():
    s = ball(Key(4.0, {"radius": 3.0}, ease="smooth"))
    # s = 1/4 -> 3 s^2 - 2 s^3 = 3/16 - 2/64 = 5/32; radius = 1 + 2 * 5/32
    assert at(s, 1.0).geometry["radius"] == pytest.approx(1.0 + 2.0 * 5.0 / 32.0, abs=1e-15)
    assert at(s, 2.0).geometry["radius"] == pytest.approx(2.0, abs=1e-15)
    assert at(s, 3.0).geometry["radius"] == pytest.approx(1.0 + 2.0 * 27.0 / 32.0, abs=1e-15)


def test_step_holds_previous_until_key_time():
    s = ball(Key(1.0, {"radius": 2.0}), Key(2.0, {"radius": 5.0}, ease="step"))
    assert at(s, 1.5).geometry["radius"] == 2.0
    assert at(s, 1.999999).geometry["radius"] == 2.0
    assert at(s, 2.0).geometry["radius"] == 5.0


def test_ease_of_later_key_decides_each_segment():
    s = ball(Key(1.0, {"radius": 2.0}, ease="step"), Key(2.0, {"radius": 4.0}, ease="linear"))
    assert at(s, 0.5).geometry["radius"] == 1.0  # reaching the step key
    assert at(s, 1.5).geometry["radius"] == 3.0  # reaching the linear key


def test_hold_after_last_key_and_before_first():
    s = ball(Key(0.5, {"radius": 1.5}), Key(1.0, {"radius": 2.0}))
    assert at(s, 1.0).geometry["radius"] == 2.0
    assert at(s, 7.0).geometry["radius"] == 2.0
    assert at(s, -1.0).geometry["radius"] == 1.0  # before time 0: the base (the first key)


def test_key_at_time_zero_overrides_base():
    s = ball(Key(0.0, {"radius": 4.0}), Key(2.0, {"radius": 2.0}))
    assert at(s, 0.0).geometry["radius"] == 4.0
    assert at(s, 1.0).geometry["radius"] == 3.0


def test_values_exact_at_key_times():
    vals = [0.1, 0.7, 1.0 / 3.0, 2.0 ** 0.5]
    s = ball(*(Key(0.3 * (i + 1), {"radius": v, "translate": (v, -v, 0.2)}, ease=e)
               for i, (v, e) in enumerate(zip(vals, ["linear", "smooth", "linear", "smooth"]))))
    for i, v in enumerate(vals):
        got = at(s, 0.3 * (i + 1))
        assert got.geometry["radius"] == v  # exactly, not approximately
        assert got.translate == (v, -v, 0.2)


def test_component_equal_in_both_keys_stays_bit_identical():
    s = ball(Key(0.0, {"center": (0.0, 0.1, -5.0)}), Key(1.0, {"center": (1.0, 0.1, -5.0)}, ease="smooth"))
    for t in (0.1, 0.3, 0.77):
        c = at(s, t).geometry["center"]
        assert c[1] == 0.1 and c[2] == -5.0


def test_bool_str_and_counts_step():
    s = ball(Key(1.0, {"visible": False, "material.shading": "unlit", "resolution": (8, 4)}),
             Key(2.0, {"visible": True}))
    mid = at(s, 0.99)
    assert mid.visible is True and mid.material.shading == "phong" and mid.resolution == ball().resolution
    got = at(s, 1.0)
    assert got.visible is False and got.material.shading == "unlit" and got.resolution == (8, 4)
    assert at(s, 1.5).visible is False
    assert at(s, 2.0).visible is True


def test_material_fields_interpolate():
    s = ball(Key(2.0, {"material.opacity": 0.0, "material.color": (0.0, 1.0, 0.5),
                       "material.checker.color": (1.0, 1.0, 1.0)}),
             material=Material(color=(1.0, 1.0, 0.5), opacity=1.0, checker=Checker(color=(0.0, 0.0, 0.0))))
    m = at(s, 1.0).material
    assert m.opacity == 0.5
    assert m.color == (0.5, 1.0, 0.5)
    assert m.checker == Checker(checks=(8, 8), color=(0.5, 0.5, 0.5))
    assert m.ior == 1.5


def test_nested_tuples_interpolate_and_unlike_shapes_step():
    control0 = tuple(tuple((float(i), float(j), 0.0) for j in range(4)) for i in range(4))
    control1 = tuple(tuple((float(i), float(j), 2.0) for j in range(4)) for i in range(4))
    patch = Surface(id="p", kind="bezier", geometry={"control": control0},
                    keys=(Key(1.0, {"control": control1}),))
    got = evaluate(scene_of(patch), 0.5).surface("p").geometry["control"]
    assert got == tuple(tuple((float(i), float(j), 1.0) for j in range(4)) for i in range(4))

    strands0 = (((0.0, 0.0, 0.0), (0.0, 1.0, 0.0)),)
    strands1 = (((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 2.0, 0.0)),)
    hair = Surface(id="h", kind="hair", geometry={"strands": strands0, "radius": 0.1},
                   keys=(Key(1.0, {"strands": strands1}),))
    assert evaluate(scene_of(hair), 0.5).surface("h").geometry["strands"] == strands0
    assert evaluate(scene_of(hair), 1.0).surface("h").geometry["strands"] == strands1


def test_lists_come_out_as_tuples_and_scale_number_expands():
    s = ball(Key(1.0, {"translate": [2.0, 0.0, 0.0], "scale": 3.0}))
    got = at(s, 0.5)
    assert got.translate == (1.0, 0.0, 0.0)
    assert got.scale == (2.0, 2.0, 2.0)
    assert at(s, 1.0).translate == (2.0, 0.0, 0.0)


def test_animator_overrides_keys():
    s = ball(Key(1.0, {"radius": 9.0, "center": (1.0, 0.0, -5.0)}),
             animators={"radius": lambda t: 1.0 + t * t})
    got = at(s, 0.5)
    assert got.geometry["radius"] == 1.25
    assert got.geometry["center"] == (0.5, 0.0, -5.0)  # other keys still apply


def test_camera_and_light_keys():
    cam = Camera(eye=(0.0, 0.0, 0.0), fov=40.0, width=64, height=48,
                 keys=(Key(2.0, {"eye": (0.0, 2.0, 0.0), "fov": 60.0}),))
    light = Light(kind="point", position=(0.0, 5.0, 0.0), intensity=1.0,
                  keys=(Key(1.0, {"intensity": 0.0, "color": (1.0, 0.0, 0.0)}, ease="step"),))
    sc = evaluate(scene_of(ball(), camera=cam, lights=(light,)), 1.0)
    assert sc.camera.eye == (0.0, 1.0, 0.0) and sc.camera.fov == 50.0
    assert (sc.camera.width, sc.camera.height) == (64, 48)
    assert sc.lights[0].intensity == 0.0 and sc.lights[0].color == (1.0, 0.0, 0.0)
    assert evaluate(scene_of(ball(), camera=cam, lights=(light,)), 0.5).lights[0].intensity == 1.0
    assert sc.camera.keys == () and sc.lights[0].keys == ()


def test_result_is_static_and_unanimated_objects_unchanged():
    still = Surface(id="wall", kind="rectangle",
                    geometry={"corner": (-1.0, -1.0, -9.0), "edge_u": (2.0, 0.0, 0.0),
                              "edge_v": (0.0, 2.0, 0.0)})
    moving = ball(Key(1.0, {"radius": 2.0}), animators={"translate": lambda t: (t, 0.0, 0.0)})
    scene = scene_of(still, moving, lights=(Light(),))
    out = evaluate(scene, 0.25)
    assert out.surface("wall") is still
    assert out.lights[0] is scene.lights[0] and out.camera is scene.camera
    assert all(s.keys == () and dict(s.animators) == {} for s in out.surfaces)
    assert out.surface("ball").translate == (0.25, 0.0, 0.0)
    assert (out.fps, out.duration, out.background) == (scene.fps, scene.duration, scene.background)


def test_timeline_frames():
    tl = Timeline(scene_of(ball(Key(2.0, {"radius": 3.0}))))
    frames = list(tl.frames())
    assert len(frames) == 8 == tl.frame_count  # round(2.0 * 4)
    assert [t for _, t, _ in frames] == [k / 4 for k in range(8)]
    assert frames[4][2].surface("ball").geometry["radius"] == 2.0


@pytest.mark.parametrize("key, message", [
    (Key(1.0, {"colour": (1.0, 0.0, 0.0)}), "unknown field 'colour'"),
    (Key(1.0, {"radius": 2.0}, ease="bounce"), "ease must be one of"),
])
def test_bad_keys_are_named(key, message):
    with pytest.raises(ValueError, match=message) as err:
        evaluate(scene_of(ball(key)), 0.0)
    assert "surface 'ball'" in str(err.value)


def test_camera_size_is_not_keyable():
    cam = Camera(keys=(Key(1.0, {"width": 100}),))
    with pytest.raises(ValueError, match="camera: .*unknown field 'width'"):
        evaluate(scene_of(ball(), camera=cam), 0.0)
