"""anim.cli: ``python -m anim render``, checked by what a reader decodes.

Most tests call :func:`anim.cli.main` directly; the exit status of the real
process and Ctrl-C are checked in a subprocess.
"""

import json
import os
import re
import signal
import subprocess
import sys
import time
import tomllib
from dataclasses import replace
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from anim.cli import main
from anim.driver import Driver
from anim.sceneio import load
from anim.outputs.video import to_uint8
from conftest import read_video

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data"
EDITS = DATA / "anim" / "edits.toml"  # 10 frames at 10 fps, 64 x 48
SPIN = DATA / "anim" / "spin.py"  # a scene module: 4 frames at 8 fps, 48 x 36
LONG = DATA / "anim" / "long.toml"  # 2400 frames at 24 fps, 64 x 48
BAD = DATA / "bad"
EXPECTED = tomllib.loads((BAD / "expected.toml").read_text())


def render(capsys, *args):
    """(exit status, stderr) of ``python -m anim render *args``, run in this process."""
    rc = main(["render", *map(str, args)])
    captured = capsys.readouterr()
    assert captured.out == ""
    return rc, captured.err


def memory_frames(scene, start=0, stop=None):
    """The frames as the driver makes them in memory, as uint8."""
    return [to_uint8(image) for _, image, _ in Driver(scene).frames(start, stop)]


def pngs(folder):
    return sorted(p.name for p in Path(folder).iterdir())


def png_header(path):
    """(bit depth, colour type) from the IHDR chunk; colour type 2 is RGB."""
    head = Path(path).read_bytes()[:26]
    assert head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR"
    return head[24], head[25]


# --------------------------------------------------------------------------
# MP4


def test_mp4_frame_count_size_and_fps(tmp_path, capsys):
    out = tmp_path / "edits.mp4"
    rc, err = render(capsys, EDITS, "-o", out, "--quiet")
    assert rc == 0 and err == ""
    meta, decoded = read_video(out)
    assert len(decoded) == 10
    assert meta["size"] == (64, 48) and decoded[0].shape == (48, 64, 3)
    assert meta["fps"] == 10.0
    assert sorted(os.listdir(tmp_path)) == ["edits.mp4"]  # no partial files left


def test_mp4_says_what_it_wrote(tmp_path, capsys):
    out = tmp_path / "spin.mp4"
    rc, err = render(capsys, SPIN, "-o", out)
    assert rc == 0
    assert err.splitlines()[-1] == f"wrote {out} (4 frame(s))"


def test_png_dir_equals_in_memory_frames(tmp_path, capsys):
    out, folder = tmp_path / "edits.mp4", tmp_path / "frames"
    rc, _ = render(capsys, EDITS, "-o", out, "--png-dir", folder, "--quiet")
    assert rc == 0
    expected = memory_frames(load(EDITS))
    assert pngs(folder) == [f"frame_{k:04d}.png" for k in range(10)]
    for k, frame in enumerate(expected):
        got = iio.imread(folder / f"frame_{k:04d}.png")
        assert got.dtype == np.uint8 and got.shape == (48, 64, 3)
        assert np.array_equal(got, frame), f"frame {k}"
    # the video holds the same frames, up to H.264's loss
    _, decoded = read_video(out)
    assert len(decoded) == 10
    for k, frame in enumerate(expected):
        assert np.abs(decoded[k].astype(int) - frame).mean() < 6, f"frame {k}"


def test_scene_module(tmp_path, capsys):
    folder = tmp_path / "frames"
    rc, _ = render(capsys, SPIN, "-o", tmp_path / "spin.mp4", "--png-dir", folder, "--quiet")
    assert rc == 0
    expected = memory_frames(load(SPIN))
    assert len(expected) == 4 and pngs(folder) == [f"frame_{k:04d}.png" for k in range(4)]
    for k, frame in enumerate(expected):
        assert np.array_equal(iio.imread(folder / f"frame_{k:04d}.png"), frame)
    assert not np.array_equal(expected[0], expected[-1])  # the cube turns
    meta, decoded = read_video(tmp_path / "spin.mp4")
    assert len(decoded) == 4 and meta["size"] == (48, 36) and meta["fps"] == 8.0


CHECKER_KEYS = """format = 1
[scene]
fps = 2
duration = 1.5
background = [1, 1, 1]
[camera]
eye = [0, 0, 3]
look_at = [0, 0, 0]
width = 64
height = 48
[[surface]]
id = "panel"
kind = "rectangle"
corner = [-1, -1, 0]
edge_u = [2, 0, 0]
edge_v = [0, 2, 0]
resolution = [2, 2]
[surface.material]
color = [1, 0, 0]
shading = "unlit"
checker = { checks = [2, 2], color = [0, 0, 0] }
[[surface.keys]]
time = 1
material.checker.color = [0, 1, 1]
material.checker.checks = [4, 4]
"""


def test_keyed_checker_animates(tmp_path, capsys):
    scene, folder = tmp_path / "checker.toml", tmp_path / "frames"
    scene.write_text(CHECKER_KEYS)
    rc, _ = render(capsys, scene, "-o", tmp_path / "c.mp4", "--png-dir", folder, "--quiet")
    assert rc == 0
    frames = [iio.imread(folder / f"frame_{k:04d}.png") for k in range(3)]
    assert all(np.array_equal(f, m) for f, m in zip(frames, memory_frames(load(scene))))
    colours = [{tuple(c) for c in f.reshape(-1, 3).tolist()} for f in frames]
    # the checker colour goes from black to cyan (halfway at t = 0.5); the checks step at t = 1
    assert colours == [{(255, 255, 255), (255, 0, 0), (0, 0, 0)},
                       {(255, 255, 255), (255, 0, 0), (0, 128, 128)},
                       {(255, 255, 255), (255, 0, 0), (0, 255, 255)}]
    runs = [1 + int(np.count_nonzero(np.any(np.diff(f[12].astype(int), axis=0) != 0, axis=1)))
            for f in frames]
    assert runs == [4, 4, 6]  # background, then 2 cells, then 4 cells, then background


def test_frames_range(tmp_path, capsys):
    out, folder = tmp_path / "part.mp4", tmp_path / "frames"
    rc, _ = render(capsys, EDITS, "-o", out, "--frames", "3:7", "--png-dir", folder, "--quiet")
    assert rc == 0
    _, decoded = read_video(out)
    assert len(decoded) == 4
    assert pngs(folder) == ["frame_0003.png", "frame_0004.png", "frame_0005.png", "frame_0006.png"]
    full = memory_frames(load(EDITS))
    for k in range(3, 7):
        assert np.array_equal(iio.imread(folder / f"frame_{k:04d}.png"), full[k])


@pytest.mark.parametrize("spec, count", [(":4", 4), ("8:", 2), ("9:10", 1)])
def test_frames_open_ends(tmp_path, capsys, spec, count):
    out = tmp_path / "part.mp4"
    rc, _ = render(capsys, EDITS, "-o", out, f"--frames={spec}", "--quiet")
    assert rc == 0
    assert len(read_video(out)[1]) == count


def test_size(tmp_path, capsys):
    out, folder = tmp_path / "big.mp4", tmp_path / "frames"
    rc, _ = render(capsys, EDITS, "-o", out, "--size", "96x72", "--frames", "0:3",
                   "--png-dir", folder, "--quiet")
    assert rc == 0
    meta, decoded = read_video(out)
    assert len(decoded) == 3 and meta["size"] == (96, 72)
    expected = memory_frames(load(EDITS).with_size(96, 72), 0, 3)
    for k in range(3):
        assert np.array_equal(iio.imread(folder / f"frame_{k:04d}.png"), expected[k])


def test_samples(tmp_path, capsys):
    """--samples N: the frames are W x H, the mean of the N x N samples, as
    the driver makes them; incremental frames equal --full ones."""
    out, folder = tmp_path / "aa.mp4", tmp_path / "frames"
    rc, _ = render(capsys, EDITS, "-o", out, "--samples", "2", "--frames", "0:3", "--png-dir", folder,
                   "--quiet")
    assert rc == 0
    meta, decoded = read_video(out)
    assert len(decoded) == 3 and meta["size"] == (64, 48)
    scene = load(EDITS).with_samples(2)
    expected = memory_frames(scene, 0, 3)
    plain = memory_frames(load(EDITS), 0, 3)
    for k in range(3):
        got = iio.imread(folder / f"frame_{k:04d}.png")
        assert got.shape == (48, 64, 3)
        assert np.array_equal(got, expected[k])
    assert not np.array_equal(expected[0], plain[0])  # the edges are smoothed
    full = [to_uint8(image) for _, image, _ in Driver(scene, full=True).frames(0, 3)]
    assert all(np.array_equal(a, b) for a, b in zip(expected, full))
    rc, _ = render(capsys, EDITS, "-o", tmp_path / "one.png", "--frame", 1, "--samples", 3, "--size", "32x24")
    assert rc == 0
    image, _ = Driver(load(EDITS).with_size(32, 24).with_samples(3)).render(1)
    assert np.array_equal(iio.imread(tmp_path / "one.png"), to_uint8(image))


def test_odd_size(tmp_path, capsys):
    out, folder = tmp_path / "odd.mp4", tmp_path / "frames"
    rc, err = render(capsys, EDITS, "-o", out, "--size", "65x49", "--frames", "0:3",
                     "--png-dir", folder)
    assert rc == 0
    assert "65x49 has an odd side" in err and "66x50" in err
    meta, decoded = read_video(out)
    assert len(decoded) == 3 and meta["size"] == (66, 50) and meta["fps"] == 10.0
    expected = memory_frames(load(EDITS).with_size(65, 49), 0, 3)
    for k in range(3):
        got = iio.imread(folder / f"frame_{k:04d}.png")
        assert got.shape == (49, 65, 3)
        assert np.array_equal(got, expected[k])


def test_full_and_hit_test_and_guard_band(tmp_path, capsys):
    """--full gives the incremental frames exactly; --hit-test and --guard-band reach the driver."""
    for name, extra in [("inc", []), ("full", ["--full"])]:
        rc, _ = render(capsys, EDITS, "-o", tmp_path / f"{name}.mp4", "--png-dir", tmp_path / name,
                       "--quiet", *extra)
        assert rc == 0
    for k in range(10):
        f = f"frame_{k:04d}.png"
        assert np.array_equal(iio.imread(tmp_path / "inc" / f), iio.imread(tmp_path / "full" / f))
    scene = load(EDITS)
    for hit in ("paper", "surfel"):
        rc, _ = render(capsys, EDITS, "-o", tmp_path / f"{hit}.png", "--frame", 4, "--hit-test", hit)
        assert rc == 0
        image, _ = Driver(scene, hit_test=hit).render(4)
        assert np.array_equal(iio.imread(tmp_path / f"{hit}.png"), to_uint8(image))
    rc, _ = render(capsys, EDITS, "-o", tmp_path / "gb.png", "--frame", 2, "--guard-band", 0.25)
    assert rc == 0
    image, _ = Driver(replace(scene, guard_band=0.25)).render(2)
    assert np.array_equal(iio.imread(tmp_path / "gb.png"), to_uint8(image))


# --------------------------------------------------------------------------
# PNG


def test_png_is_8_bit_rgb_of_the_frame(tmp_path, capsys):
    out = tmp_path / "f.png"
    rc, err = render(capsys, EDITS, "-o", out, "--frame", 9, "--quiet")
    assert rc == 0 and err == ""
    assert png_header(out) == (8, 2)
    image, _ = Driver(load(EDITS)).render(9)
    expected = np.rint(np.clip(image.astype(np.float64), 0.0, 1.0) * 255.0)  # round half to even
    got = iio.imread(out)
    assert got.dtype == np.uint8 and got.shape == (48, 64, 3)
    assert np.array_equal(got.astype(np.float64), expected)
    assert sorted(os.listdir(tmp_path)) == ["f.png"]


def test_png_of_a_static_scene(tmp_path, capsys):
    out = tmp_path / "still.png"
    rc, _ = render(capsys, DATA / "good" / "minimal.toml", "-o", out, "--size", "33x17", "--quiet")
    assert rc == 0
    assert iio.imread(out).shape == (17, 33, 3) and png_header(out) == (8, 2)


# --------------------------------------------------------------------------
# statistics


def test_stats_jsonl(tmp_path, capsys):
    stats = tmp_path / "stats.jsonl"
    rc, _ = render(capsys, EDITS, "-o", tmp_path / "e.mp4", "--stats", stats, "--quiet")
    assert rc == 0
    lines = stats.read_text().splitlines()
    assert len(lines) == 10
    rows = [json.loads(line) for line in lines]
    expected = [s.as_dict() for _, _, s in Driver(load(EDITS)).frames()]
    timing = {"ms_evaluate", "ms_store", "ms_trace"}
    for row, exp in zip(rows, expected):
        assert set(row) == set(exp)
        assert {k: v for k, v in row.items() if k not in timing} == \
            {k: v for k, v in exp.items() if k not in timing}
        assert all(row[k] >= 0 for k in timing)
    assert [r["frame"] for r in rows] == list(range(10))
    assert [r["retessellated"] for r in rows[1:]] == \
        [[], ["cube"], [], [], [], ["floor", "wall", "cube", "ball"], ["cube"], ["cube"], ["ball"]]
    assert [r["rebuilt"] for r in rows] == [True] + [False] * 5 + [True] + [False] * 3
    assert sorted(os.listdir(tmp_path)) == ["e.mp4", "stats.jsonl"]


def test_stats_for_a_frame_range(tmp_path, capsys):
    stats = tmp_path / "stats.jsonl"
    rc, _ = render(capsys, EDITS, "-o", tmp_path / "e.mp4", "--frames", "6:9", "--stats", stats,
                   "--quiet")
    assert rc == 0
    rows = [json.loads(line) for line in stats.read_text().splitlines()]
    assert [r["frame"] for r in rows] == [6, 7, 8]
    assert rows[0]["rebuilt"] and rows[1]["retessellated"] == ["cube"]


# --------------------------------------------------------------------------
# mistakes: exit status 2, one line on stderr, nothing written


def assert_user_error(rc, err, folder, fragment=None):
    assert rc == 2
    assert "Traceback" not in err
    assert err.count("\n") == 1 and err.endswith("\n"), err
    assert err.startswith("error: ")
    if fragment is not None:
        assert fragment in err
    assert list(Path(folder).iterdir()) == [], "a failed render left output behind"


@pytest.fixture
def out_dir(tmp_path):
    d = tmp_path / "out"
    d.mkdir()
    return d


@pytest.mark.parametrize("args, fragment", [
    (["--size", "0x0"], "--size sides must be in 1..16384, got '0x0'"),
    (["--size", "abc"], "--size must look like WIDTHxHEIGHT"),
    (["--size", "64x"], "--size must look like WIDTHxHEIGHT"),
    (["--size=-4x3"], "--size must look like WIDTHxHEIGHT"),
    (["--size="], "--size must look like WIDTHxHEIGHT (for example 640x480), got ''"),
    (["--size", "1_6x1_2"], "--size must look like WIDTHxHEIGHT"),
    (["--size", "+16x+12"], "--size must look like WIDTHxHEIGHT"),
    (["--size", " 16 x 12 "], "--size must look like WIDTHxHEIGHT"),
    (["--frames", "5:2"], "--frames 5:2: need 0 <= A < B <= 10 (the scene has 10 frames)"),
    (["--frames", "0:11"], "--frames 0:11: need 0 <= A < B <= 10"),
    (["--frames", "10:12"], "need 0 <= A < B <= 10"),
    (["--frames", "3:3"], "need 0 <= A < B <= 10"),
    (["--frames", "a:b"], "--frames must look like A:B"),
    (["--frames", "7"], "--frames must look like A:B"),
    (["--guard-band", "2"], "--guard-band must be in [0, 1], got 2.0"),
    (["--guard-band", "-0.1"], "--guard-band must be in [0, 1]"),
    (["--guard-band", "x"], "invalid float value: 'x'"),
    (["--hit-test", "exact"], "invalid choice: 'exact'"),
    (["--samples", "0"], "--samples must be in 1..8, got 0"),
    (["--samples", "9"], "--samples must be in 1..8, got 9"),
    (["--samples", "2.5"], "argument --samples: invalid int value: '2.5'"),
    (["--frame", "3"], "--frame is for PNG output; use --frames A:B for an MP4"),
    (["--frame", "0", "--workers", "2"], "--frame is for PNG output"),
], ids=lambda v: " ".join(v) if isinstance(v, list) else None)
def test_bad_options(capsys, out_dir, args, fragment):
    rc, err = render(capsys, EDITS, "-o", out_dir / "x.mp4", "--png-dir", out_dir / "frames",
                     "--stats", out_dir / "s.jsonl", *args)
    assert_user_error(rc, err, out_dir, fragment)


@pytest.mark.parametrize("args, fragment", [
    (["--frame", "10"], "--frame 10: the scene has frames 0..9"),
    (["--frame", "-1"], "--frame -1"),
    (["--frames", "0:2"], "--frames is for MP4 output"),
])
def test_bad_png_options(capsys, out_dir, args, fragment):
    rc, err = render(capsys, EDITS, "-o", out_dir / "x.png", *args)
    assert_user_error(rc, err, out_dir, fragment)


def test_missing_scene_file(capsys, out_dir):
    rc, err = render(capsys, out_dir / "nope.toml", "-o", out_dir / "x.mp4")
    assert_user_error(rc, err, out_dir, "scene file not found")


def test_a_folder_is_no_scene_file(capsys, tmp_path, out_dir):
    folder = tmp_path / "scene.toml"
    folder.mkdir()
    rc, err = render(capsys, folder, "-o", out_dir / "x.png")
    assert_user_error(rc, err, out_dir, f"{folder}: is a folder, not a scene file")


def test_scene_of_another_kind(capsys, tmp_path, out_dir):
    (tmp_path / "scene.json").write_text("{}")
    rc, err = render(capsys, tmp_path / "scene.json", "-o", out_dir / "x.mp4")
    assert_user_error(rc, err, out_dir, "a scene is a .toml file, a glTF file (.gltf, .glb) or a .py scene module")


@pytest.mark.parametrize("body, fragment", [
    ("def scene():\n    raise RuntimeError('boom')\n", "broken.py: scene() failed: RuntimeError: boom"),
    ("def scene(size):\n    pass\n",
     "broken.py: scene() failed: TypeError: scene() missing 1 required positional argument: 'size'"),
    ("def scene():\n    raise ValueError('two\\nlines')\n", "scene() failed: ValueError: two\\nlines"),
    ("raise ImportError('no numpy here')\n",
     "broken.py: the scene module failed to import: ImportError: no numpy here"),
], ids=["raises", "needs an argument", "two lines", "import fails"])
def test_scene_module_that_fails(capsys, tmp_path, out_dir, body, fragment):
    (tmp_path / "broken.py").write_text(body)
    rc, err = render(capsys, tmp_path / "broken.py", "-o", out_dir / "x.png")
    assert_user_error(rc, err, out_dir, fragment)


ANIMATED = """from engine.scene import Camera, Light, Scene, Surface
def scene():
    ball = Surface("ball", "sphere", {{"center": (0.0, 0.0, -4.0), "radius": 1.0}},
                   animators={{{field!r}: lambda t: {value}}})
    return Scene(camera=Camera(width=32, height=24), surfaces=(ball,), lights=(Light(),), duration=2.0, fps=12)
"""


@pytest.mark.parametrize("field, value, fragment", [
    ("center", "(0.0, 0.0) if t > 1 else (0.0, 0.0, -4.0)",
     'bad.py: surface "ball": at time 1.08333 (frame 13): center (from its animator) must be 3 numbers, '
     "got [0.0, 0.0]"),
    ("radius", "1.0 - t", 'surface "ball": at time 1 (frame 12): radius (from its animator) must be > 0'),
    ("radius", "1.0 + 1.0 / (t - 0.5) ** 2", 'surface "ball": at time 0.5 (frame 6): the animator of radius raised '
                                  "ZeroDivisionError: float division by zero"),
], ids=["wrong shape", "negative radius", "raises"])
def test_animators_are_checked_at_every_frame_before_rendering(capsys, tmp_path, out_dir, field, value, fragment):
    """A scene module's animator that fails, or returns a value its field's
    check rejects, at any frame: one line naming the time and frame, status
    2, nothing written."""
    (tmp_path / "bad.py").write_text(ANIMATED.format(field=field, value=value))
    rc, err = render(capsys, tmp_path / "bad.py", "-o", out_dir / "x.mp4")
    assert_user_error(rc, err, out_dir, fragment)


def test_upper_case_suffixes(tmp_path):
    (tmp_path / "EDITS.TOML").write_bytes(EDITS.read_bytes())
    (tmp_path / "Spin.PY").write_bytes(SPIN.read_bytes())
    assert replace(load(tmp_path / "EDITS.TOML"), source="") == replace(load(EDITS), source="")
    spin = load(tmp_path / "Spin.PY")
    assert spin.source == "Spin.PY" and [s.id for s in spin.surfaces] == ["floor", "cube", "ball"]


def test_keyed_value_invalid_between_keys_renders_nothing(capsys, tmp_path, out_dir):
    # the cylinder's axis passes through zero at frame 2 (t = 1), between the keys
    (tmp_path / "flip.toml").write_text(
        'format = 1\n[scene]\nfps = 2\nduration = 2.0\n[camera]\neye = [0, 0, 5]\nlook_at = [0, 0, 0]\n'
        'width = 64\nheight = 48\n[[surface]]\nid = "can"\nkind = "cylinder"\nbase = [0, 0, 0]\n'
        'axis = [0, 1, 0]\nradius = 0.5\n[[surface.keys]]\ntime = 2\naxis = [0, -1, 0]\n')
    rc, err = render(capsys, tmp_path / "flip.toml", "-o", out_dir / "x.mp4", "--png-dir", out_dir / "frames")
    assert_user_error(rc, err, out_dir)
    assert err == ('error: flip.toml: surface "can": at time 1 (frame 2): axis must be non-zero, '
                   'got [0.0, 0.0, 0.0]\n')


@pytest.mark.parametrize("name", [".avi", ".jpg", ""])
def test_unsupported_output_extension(capsys, out_dir, name):
    # .gif was refused here until GIF output came (issue 16), .exr until OpenEXR (issue 29); the message lists the kinds
    rc, err = render(capsys, EDITS, "-o", out_dir / f"x{name}")
    assert_user_error(rc, err, out_dir, "output must be a .mp4, .webm, .gif, .png or .exr file")


def test_missing_output_folder(capsys, out_dir):
    rc, err = render(capsys, EDITS, "-o", out_dir / "missing" / "x.mp4")
    assert_user_error(rc, err, out_dir, "does not exist")


def test_output_folder_is_a_file(capsys, tmp_path, out_dir):
    (tmp_path / "file").write_text("")
    rc, err = render(capsys, EDITS, "-o", tmp_path / "file" / "x.png")
    assert_user_error(rc, err, out_dir, "is not a folder")


def test_output_is_a_folder(capsys, out_dir):
    (out_dir / "x.mp4").mkdir()
    rc, err = render(capsys, EDITS, "-o", out_dir / "x.mp4")
    assert rc == 2 and err.count("\n") == 1 and "is a folder" in err
    assert os.listdir(out_dir) == ["x.mp4"] and os.listdir(out_dir / "x.mp4") == []


def test_unwritable_output_folder(capsys, tmp_path, out_dir):
    if os.name == "posix" and os.geteuid() != 0:
        folder = tmp_path / "ro"
        folder.mkdir()
        folder.chmod(0o555)
    elif os.path.isdir("/proc"):
        folder = Path("/proc")  # root may write anywhere, but nobody creates files here
    else:
        pytest.skip("no folder this user cannot write")
    try:
        rc, err = render(capsys, EDITS, "-o", folder / "x.mp4")
        assert_user_error(rc, err, out_dir, "is not writable")
    finally:
        if folder != Path("/proc"):
            folder.chmod(0o755)
    assert not (folder / "x.mp4").exists()


def test_stats_folder_missing_creates_no_png_folder(capsys, out_dir):
    rc, err = render(capsys, EDITS, "-o", out_dir / "x.mp4", "--png-dir", out_dir / "frames",
                     "--stats", out_dir / "missing" / "s.jsonl")
    assert_user_error(rc, err, out_dir, "does not exist")


def test_stats_bad_extension(capsys, out_dir):
    rc, err = render(capsys, EDITS, "-o", out_dir / "x.mp4", "--stats", out_dir / "s.csv")
    assert_user_error(rc, err, out_dir, "s.csv: output must be a .jsonl or .json or .txt file")


@pytest.mark.parametrize("argv, fragment", [
    (["render", str(EDITS)], "the following arguments are required: -o/--output"),
    ([], "the following arguments are required: command"),
    (["draw", str(EDITS)], "invalid choice: 'draw'"),
    (["render", str(EDITS), "-o", "x.mp4", "--bogus"], "unrecognized arguments: --bogus"),
], ids=["no-output", "no-command", "bad-command", "unknown-option"])
def test_command_line_mistakes(capsys, argv, fragment):
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and err.startswith("error: ") and fragment in err


def test_help(capsys):
    assert main(["render", "--help"]) == 0
    assert "--frames" in capsys.readouterr().out


def _bad_scenes():
    for name, message in EXPECTED["exact"].items():
        yield pytest.param(name, message, True, id=name)
    for name, message in EXPECTED["contains"].items():
        yield pytest.param(name, message, False, id=name)


@pytest.mark.parametrize("name, message, exact", list(_bad_scenes()))
def test_bad_scene_file(capsys, out_dir, name, message, exact):
    rc, err = render(capsys, BAD / name, "-o", out_dir / "x.mp4", "--png-dir", out_dir / "frames",
                     "--stats", out_dir / "s.jsonl")
    assert_user_error(rc, err, out_dir)
    if exact:
        assert err == f"error: {message}\n"
    else:
        assert err.startswith(f"error: {message}")


def test_exit_status_of_the_process(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "anim", "render", str(tmp_path / "nope.toml"),
                           "-o", str(tmp_path / "x.mp4")],
                          capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 2
    assert proc.stderr == f"error: scene file not found: {tmp_path / 'nope.toml'}\n"
    assert proc.stdout == "" and os.listdir(tmp_path) == []


# --------------------------------------------------------------------------
# Ctrl-C


def test_sigint_keeps_the_finished_frames(tmp_path):
    out, folder, stats = tmp_path / "long.mp4", tmp_path / "frames", tmp_path / "stats.jsonl"
    proc = subprocess.Popen(
        [sys.executable, "-m", "anim", "render", str(LONG), "-o", str(out), "--png-dir", str(folder),
         "--stats", str(stats), "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        # PNG frames are written whole (renamed into place): the third one is a sure sign
        deadline = time.monotonic() + 120
        while not (folder / "frame_0002.png").exists():
            assert proc.poll() is None, f"the render ended early: {proc.communicate()}"
            assert time.monotonic() < deadline, "no frames after 120 s"
            time.sleep(0.02)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    m = re.fullmatch(rf"interrupted: kept (\d+) finished frame\(s\) of 2400 in {re.escape(str(out))}\n",
                     err)
    assert m, err
    done = int(m.group(1))
    assert 3 <= done < 2400
    meta, decoded = read_video(out)
    assert len(decoded) == done
    assert meta["size"] == (64, 48) and meta["fps"] == 24.0
    assert pngs(folder) == [f"frame_{k:04d}.png" for k in range(done)]
    rows = [json.loads(line) for line in stats.read_text().splitlines()]
    assert [r["frame"] for r in rows] == list(range(done))
    assert sorted(os.listdir(tmp_path)) == ["frames", "long.mp4", "stats.jsonl"]
    # the kept frames are the frames
    expected = memory_frames(load(LONG), 0, 3)
    for k in range(3):
        assert np.array_equal(iio.imread(folder / f"frame_{k:04d}.png"), expected[k])


# --------------------------------------------------------------------------
# the parsed request and the frame sink, on their own


def test_the_request_is_made_once_and_immutable(tmp_path):
    import dataclasses

    from anim.request import RenderRequest

    folder = tmp_path / "frames"
    request = RenderRequest.from_argv(["render", str(EDITS), "-o", str(tmp_path / "e.mp4"), "--frames",
                                       "2:5", "--size", "32x24", "--png-dir", str(folder),
                                       "--stats", str(tmp_path / "s.jsonl"), "--quiet"])
    assert request.frames == range(2, 5) and (request.start, request.stop) == (2, 5)
    assert (request.scene.camera.width, request.scene.camera.height) == (32, 24)
    assert request.scene_path == str(EDITS) and request.cluster is None
    assert request.outputs.png_dir == str(folder) and request.outputs.quiet
    assert not request.outputs.is_png
    with pytest.raises(dataclasses.FrozenInstanceError):
        request.full = True
    assert sorted(os.listdir(tmp_path)) == ["frames"] and os.listdir(folder) == []  # only the folder


def test_the_sink_takes_any_iterator_of_frames(tmp_path, capsys):
    from anim.request import RenderRequest
    from anim.outputs.sink import FrameSink

    request = RenderRequest.from_argv(["render", str(EDITS), "-o", str(tmp_path / "e.mp4"), "--frames",
                                       "1:4", "--png-dir", str(tmp_path / "frames"),
                                       "--stats", str(tmp_path / "s.jsonl")])
    frames = [np.full((48, 64, 3), 60 * k, np.uint8) for k in range(3)]
    rc = FrameSink(request).run([(1 + i, f, {"frame": 1 + i}) for i, f in enumerate(frames)])
    assert rc == 0
    assert capsys.readouterr().err.splitlines()[-1] == f"wrote {tmp_path / 'e.mp4'} (3 frame(s))"
    assert len(read_video(tmp_path / "e.mp4")[1]) == 3
    assert pngs(tmp_path / "frames") == ["frame_0001.png", "frame_0002.png", "frame_0003.png"]
    assert all(np.array_equal(iio.imread(tmp_path / "frames" / f"frame_{1 + i:04d}.png"), f)
               for i, f in enumerate(frames))
    assert [json.loads(r) for r in (tmp_path / "s.jsonl").read_text().splitlines()] == \
        [{"frame": 1}, {"frame": 2}, {"frame": 3}]


def test_the_sink_discards_partial_outputs_when_the_source_fails(tmp_path):
    from anim.request import RenderRequest
    from anim.outputs.sink import FrameSink

    (tmp_path / "s.jsonl").write_text("previous\n")
    request = RenderRequest.from_argv(["render", str(EDITS), "-o", str(tmp_path / "e.mp4"),
                                       "--stats", str(tmp_path / "s.jsonl"), "--quiet"])

    def source():
        yield 0, np.zeros((48, 64, 3), np.uint8), {"frame": 0}
        raise RuntimeError("the source broke")

    with pytest.raises(RuntimeError, match="the source broke"):
        FrameSink(request).run(source())
    assert sorted(os.listdir(tmp_path)) == ["s.jsonl"]
    assert (tmp_path / "s.jsonl").read_text() == "previous\n"
