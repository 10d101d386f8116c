"""tools.bench --mitsuba: the comparison with Mitsuba 3 (an optional extra)."""

import builtins
import json
import math

import numpy as np
import pytest

from tools import _mitsuba, bench


def _without_mitsuba(monkeypatch):
    real = builtins.__import__

    def fake(name, *args, **kwargs):
        if name == "mitsuba" or name.startswith("mitsuba."):
            raise ImportError("No module named 'mitsuba'")
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", fake)


def test_without_mitsuba_the_bench_says_why(monkeypatch, capsys, tmp_path):
    _without_mitsuba(monkeypatch)
    out = tmp_path / "m.json"
    assert bench.main(["--mitsuba", "--sizes", "8x6", "--repeat", "1", "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    assert "Mitsuba not measured" in printed and "pip install mitsuba" in printed
    assert "pip install mitsuba" in json.loads(out.read_text())["reason"]


def test_the_mitsuba_scene_is_the_engine_scene():
    mi, reason = _mitsuba.load_mitsuba()
    if mi is None:
        pytest.skip(reason)
    scene = bench.glass_scene(64, 48)
    d = _mitsuba.mitsuba_dict(scene)
    shapes = {k: v for k, v in d.items() if isinstance(v, dict) and v.get("type") in ("sphere", "rectangle")}
    assert set(shapes) == {s.id for s in scene.surfaces}
    ball = scene.surfaces[0]
    assert shapes["ball"]["center"] == list(ball.geometry["center"]) and shapes["ball"]["radius"] == 0.8
    assert shapes["ball"]["bsdf"] == {"type": "dielectric", "int_ior": 1.5}
    # the rectangle's corners: Mitsuba's (-1, -1) and (1, 1) map to the engine's corner and opposite corner
    floor = scene.surfaces[1].geometry
    m = np.array(shapes["floor"]["to_world"].matrix)
    c = np.asarray(floor["corner"])
    far = c + np.asarray(floor["edge_u"]) + np.asarray(floor["edge_v"])
    assert np.allclose((m @ [-1, -1, 0, 1])[:3], c) and np.allclose((m @ [1, 1, 0, 1])[:3], far)
    # the camera: Mitsuba's view direction is the engine's, its horizontal field of view the engine's
    cam = scene.camera
    to_world = np.array(d["sensor"]["to_world"].matrix)
    forward = (np.asarray(cam.look_at) - cam.eye) / np.linalg.norm(np.subtract(cam.look_at, cam.eye))
    assert np.allclose(to_world[:3, 2], forward) and np.allclose(to_world[:3, 3], cam.eye)
    assert d["sensor"]["fov"] == cam.fov and d["sensor"]["fov_axis"] == "x"
    # it renders: the wall's colour behind the scene's top left, nothing undefined
    img = np.array(mi.render(mi.load_dict(d), spp=4))
    assert img.shape == (48, 64, 3) and np.isfinite(img).all()
    assert not math.isclose(float(img.mean()), 0.0)
