"""tools.bench --mitsuba: the comparison with Mitsuba 3 (an optional extra)."""

import builtins
import json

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


def test_the_mitsuba_scene_is_the_engine_scene(tmp_path):
    mi, reason = _mitsuba.load_mitsuba()
    if mi is None:
        pytest.skip(reason)
    from engine.store.raster import surface_mesh

    scene = bench.glass_scene(64, 48)
    d = _mitsuba.mitsuba_dict(scene, str(tmp_path))
    loaded = mi.load_dict(d)
    # every surface, as the triangles the engine back-projects: read back from Mitsuba's own scene
    shapes = {s.id(): s for s in loaded.shapes()}
    assert len(shapes) == len(scene.surfaces)
    for k, surface in enumerate(scene.surfaces):
        mesh, shape = surface_mesh(surface), shapes[f"surface{k}"]
        assert shape.vertex_count() == mesh.pos.shape[0] and shape.face_count() == mesh.tris.shape[0]
        box = shape.bbox()
        assert np.allclose([box.min, box.max], [mesh.pos.min(axis=0), mesh.pos.max(axis=0)], atol=1e-5)
    assert d["surface0"]["bsdf"] == {"type": "dielectric", "int_ior": 1.5}
    # the camera: Mitsuba's view direction is the engine's, its horizontal field of view the engine's
    cam = scene.camera
    to_world = np.array(d["sensor"]["to_world"].matrix)
    forward = (np.asarray(cam.look_at) - cam.eye) / np.linalg.norm(np.subtract(cam.look_at, cam.eye))
    assert np.allclose(to_world[:3, 2], forward) and np.allclose(to_world[:3, 3], cam.eye)
    assert d["sensor"]["fov"] == cam.fov and d["sensor"]["fov_axis"] == "x"
    img = np.array(mi.render(loaded, spp=4))
    assert img.shape == (48, 64, 3) and np.isfinite(img).all() and float(img.mean()) > 0.0
