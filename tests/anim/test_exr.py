"""OpenEXR in and out (docs/scene-format.md "Colour management", "Render
outputs"): ``-o x.exr`` and ``-o f_####.exr`` hold the linear colour and the
``--aov`` channels, read back by OpenEXR's own read API in a separate
process; ``.exr`` environments and textures are read as linear."""

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from anim.cli import main
from anim.frame import render_frame
from anim.sceneio import load
from engine.scene.loader import SceneError, scene_from_dict
from engine.trace.environment import load_image

ROOT = Path(__file__).resolve().parents[2]
EDITS = ROOT / "tests" / "data" / "anim" / "edits.toml"  # 10 frames, 64 x 48

#: Reads an EXR with OpenEXR's read API and prints its channels as JSON lists.
_READER = """
import json, sys
import OpenEXR
with OpenEXR.File(sys.argv[1], separate_channels=True) as f:
    out = {name: {"type": str(ch.type()), "values": ch.pixels.astype(float).tolist()}
           for name, ch in f.channels().items()}
print(json.dumps(out))
"""


def read_elsewhere(path: Path) -> dict:
    """The EXR's channels, read in a fresh interpreter that imports nothing of the project."""
    out = subprocess.run([sys.executable, "-I", "-c", _READER, str(path)], capture_output=True, text=True,
                         check=True, timeout=120).stdout
    data = json.loads(out)
    return {k: (v["type"], np.array(v["values"])) for k, v in data.items()}


def run(capsys, *args):
    rc = main(["render", *map(str, args)])
    return rc, capsys.readouterr().err


def test_exr_holds_the_linear_colour_and_every_render_output(tmp_path, capsys):
    rc, err = run(capsys, EDITS, "-o", tmp_path / "f.exr", "--frame", "3", "--aov", "depth,normal,surface,alpha",
                  "--view", "srgb", "--exposure", "2", "--quiet")
    assert rc == 0, err
    frame = render_frame(load(EDITS), 3)
    got = read_elsewhere(tmp_path / "f.exr")
    assert set(got) == {"R", "G", "B", "Z", "N.X", "N.Y", "N.Z", "surface", "A"}
    # c itself: before exposure and view, not clipped, float
    for i, k in enumerate("RGB"):
        assert "FLOAT" in got[k][0]
        assert np.array_equal(got[k][1], frame.image[..., i].astype(float))
    assert frame.image.max() > 0
    assert np.array_equal(got["Z"][1], frame.depth.astype(float))
    for i, k in enumerate(("N.X", "N.Y", "N.Z")):
        assert np.array_equal(got[k][1], frame.normal[..., i].astype(float))
    assert "UINT" in got["surface"][0]
    assert np.array_equal(got["surface"][1], frame.surface + 1.0)
    assert len(np.unique(got["surface"][1])) >= 2 and got["surface"][1].min() >= 0
    assert np.array_equal(got["A"][1], frame.alpha.astype(float))


def test_numbered_exrs_and_colour_only(tmp_path, capsys):
    rc, err = run(capsys, EDITS, "-o", tmp_path / "seq" / "f_####.exr", "--frames", "0:3", "--quiet")
    assert rc == 0, err
    names = sorted(p.name for p in (tmp_path / "seq").iterdir())
    assert names == ["f_0000.exr", "f_0001.exr", "f_0002.exr"]
    got = read_elsewhere(tmp_path / "seq" / "f_0002.exr")
    assert set(got) == {"R", "G", "B"}
    assert np.array_equal(got["G"][1], render_frame(load(EDITS), 2).image[..., 1].astype(float))


@pytest.mark.parametrize("args, message", [
    (["-o", "x.png", "--aov", "depth"], "--aov adds channels to OpenEXR output (-o out.exr), got -o"),
    (["-o", "x.exr", "--aov", "depth,colour"], "--aov must be a comma-separated list of depth, normal, surface, "
                                               "alpha, got 'depth,colour'"),
    (["-o", "x.exr", "--aov", "depth,depth"], "--aov names a render output twice"),
    (["-o", "x.exr", "--workers", "2"], "OpenEXR output is written by the render's own process"),
])
def test_bad_exr_options(tmp_path, capsys, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    rc, err = run(capsys, EDITS, *args)
    assert rc == 2 and message in err and not list(tmp_path.iterdir())


def _write_float_exr(path: Path, rgb: np.ndarray) -> None:
    """An EXR written straight with OpenEXR (half floats), not with the project's writer."""
    import OpenEXR

    channels = {k: np.ascontiguousarray(rgb[..., i], dtype=np.float16) for i, k in enumerate("RGB")}
    with OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}, channels) as f:
        f.write(str(path))


SCENE = """format = 2
[scene]
environment = {{ kind = "image", path = "sky.exr"{env} }}
[[surface]]
id = "ball"
kind = "sphere"
center = [0, 0, -5]
radius = 1
[surface.material.texture]
path = "wood.exr"
{tex}
"""


def test_exr_environments_and_textures_are_linear(tmp_path):
    rgb = np.array([[[0.25, 1.5, 3.0], [0.0, 0.125, 8.0]], [[2.0, 0.5, 0.75], [4.0, 1.0, 0.0625]]])
    _write_float_exr(tmp_path / "sky.exr", rgb)
    _write_float_exr(tmp_path / "wood.exr", rgb[::-1])
    scene = scene_from_dict(tomllib.loads(SCENE.format(env="", tex="")), "s.toml", tmp_path)
    # a float image's default is linear, even in format 2, and its values are taken as they are (HDR)
    assert scene.environment.colorspace == scene.surfaces[0].material.texture.colorspace == "linear"
    assert np.array_equal(load_image(str(tmp_path / "sky.exr"), "linear"), rgb.astype(np.float32))
    with pytest.raises(SceneError, match=r'^s.toml: scene: environment.colorspace must be "linear" for a float '
                                         r'image \(sky.exr holds linear values\), got "srgb"$'):
        scene_from_dict(tomllib.loads(SCENE.format(env=', colorspace = "srgb"', tex="")), "s.toml", tmp_path)
    with pytest.raises(SceneError, match=r'^s.toml: surface "ball": material.texture.colorspace must be "linear"'):
        scene_from_dict(tomllib.loads(SCENE.format(env="", tex='colorspace = "srgb"')), "s.toml", tmp_path)


def test_a_broken_exr_is_named(tmp_path):
    (tmp_path / "sky.exr").write_bytes(b"not an exr")
    _write_float_exr(tmp_path / "wood.exr", np.ones((2, 2, 3)))
    with pytest.raises(SceneError, match=r"environment.path must name an image file .*\"sky.exr\", which cannot "
                                         r"be decoded as one"):
        scene_from_dict(tomllib.loads(SCENE.format(env="", tex="")), "s.toml", tmp_path)


def _frame_of_noise(height: int, width: int):
    """A colour and every render output, of seeded noise (none where depth is +inf)."""
    rng = np.random.default_rng(29)
    image = rng.random((height, width, 3), dtype=np.float32) * 4
    surface = rng.integers(-1, 5, (height, width)).astype(np.int32)
    depth = np.where(surface < 0, np.inf, rng.random((height, width)) * 10).astype(np.float32)
    normal = rng.normal(size=(height, width, 3)).astype(np.float32)
    alpha = rng.random((height, width), dtype=np.float32)
    return image, {"depth": depth, "normal": normal, "surface": surface, "alpha": alpha}


def test_exr_bytes_do_not_depend_on_openexrs_thread_count(tmp_path):
    import OpenEXR

    from anim.outputs.exr import exr_channels, write_exr

    # 70 rows: two whole tiles and a part of one; 45 columns: a width of no round number
    image, aovs = _frame_of_noise(70, 45)
    before = OpenEXR.global_thread_count()
    try:
        files = []
        for threads in (0, 1, 3):
            OpenEXR.set_global_thread_count(threads)
            files.append(write_exr(tmp_path / f"g{threads}.exr", image, aovs).read_bytes())
        # the library itself, told to use threads, writes the same header and pixels into the same bytes
        with OpenEXR.File(str(tmp_path / "g0.exr")) as f:
            header = {k: f.header()[k] for k in ("compression", "type", "tiles")}
        assert header["type"] == OpenEXR.tiledimage and header["tiles"].xSize == 45
        with OpenEXR.File(header, exr_channels(image, aovs), num_threads=2) as f:
            f.write(str(tmp_path / "threads.exr"))
        files.append((tmp_path / "threads.exr").read_bytes())
    finally:
        OpenEXR.set_global_thread_count(before)
    assert all(b == files[0] for b in files[1:])
    # and those bytes hold the frame, as a reader in another process sees it
    got = read_elsewhere(tmp_path / "g3.exr")
    for i, k in enumerate("RGB"):
        assert np.array_equal(got[k][1], image[..., i].astype(float))
    assert np.array_equal(got["Z"][1], aovs["depth"].astype(float)) and np.isinf(got["Z"][1]).any()
    for i, k in enumerate(("N.X", "N.Y", "N.Z")):
        assert np.array_equal(got[k][1], aovs["normal"][..., i].astype(float))
    assert np.array_equal(got["surface"][1], aovs["surface"] + 1.0) and got["surface"][1].min() == 0
    assert np.array_equal(got["A"][1], aovs["alpha"].astype(float))
