"""anim.load / anim.render_frame / anim.Frame: frames in Python and in notebooks."""

from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

import anim
from anim.cli import main
from anim.driver import Driver
from anim.outputs.video import to_uint16, to_uint8

ROOT = Path(__file__).resolve().parents[2]
EDITS = ROOT / "tests" / "data" / "anim" / "edits.toml"  # 10 frames at 10 fps, 64 x 48
SPIN = ROOT / "tests" / "data" / "anim" / "spin.py"  # a scene module, 4 frames, 48 x 36


def test_render_frame_is_the_drivers_frame():
    scene = anim.load(EDITS)
    frame = anim.render_frame(scene, 7)
    image, stats = Driver(scene).render(7)
    assert isinstance(frame, anim.Frame) and frame.index == 7 and frame.time == stats.time
    assert (frame.width, frame.height, frame.shape) == (64, 48, (48, 64, 3))
    assert np.asarray(frame).dtype == np.float32 and np.array_equal(np.asarray(frame), image)
    assert np.array_equal(frame.to_uint8(), to_uint8(image))
    assert np.array_equal(frame.to_uint16(), to_uint16(image))
    assert np.asarray(frame, dtype=np.float64).dtype == np.float64
    assert repr(frame) == "<Frame 7 64x48>"


def test_repr_png_decodes_to_the_uint8_frame():
    frame = anim.render_frame(SPIN, 2)  # a path works too, a .py scene module here
    data = frame._repr_png_()
    assert isinstance(data, bytes) and data.startswith(b"\x89PNG\r\n\x1a\n")
    decoded = iio.imread(data, extension=".png")
    assert decoded.dtype == np.uint8 and decoded.shape == (36, 48, 3)
    assert np.array_equal(decoded, frame.to_uint8())


def test_render_frame_equals_the_command_line(tmp_path, capsys):
    assert main(["render", str(EDITS), "-o", str(tmp_path / "f.png"), "--frame", "9", "--size", "40x30",
                 "--guard-band", "0.1", "--quiet"]) == 0
    frame = anim.render_frame(EDITS, 9, size=(40, 30), guard_band=0.1)
    assert np.array_equal(iio.imread(tmp_path / "f.png"), frame.to_uint8())
    frame.save(tmp_path / "again.png")
    assert (tmp_path / "again.png").read_bytes() == (tmp_path / "f.png").read_bytes()
    frame.save(tmp_path / "deep.png", bit_depth=16)
    assert (tmp_path / "deep.png").read_bytes()[24] == 16  # IHDR bit depth


def test_render_frame_with_samples_equals_the_command_line(tmp_path, capsys):
    assert main(["render", str(EDITS), "-o", str(tmp_path / "f.png"), "--frame", "4", "--samples", "2",
                 "--quiet"]) == 0
    frame = anim.render_frame(EDITS, 4, samples=2)
    assert frame.shape == (48, 64, 3)
    assert np.array_equal(iio.imread(tmp_path / "f.png"), frame.to_uint8())
    assert np.array_equal(np.asarray(frame), Driver(anim.load(EDITS).with_samples(2)).render(4)[0])


def test_render_frame_view_and_exposure_equal_the_command_line(tmp_path, capsys):
    assert main(["render", str(EDITS), "-o", str(tmp_path / "f.png"), "--frame", "3", "--view", "srgb",
                 "--exposure", "1.5", "--quiet"]) == 0
    frame = anim.render_frame(EDITS, 3, view="srgb", exposure=1.5)
    assert (frame.view, frame.exposure) == ("srgb", 1.5)
    assert np.array_equal(iio.imread(tmp_path / "f.png"), frame.to_uint8())
    # the overrides change what is stored, not the linear image
    assert np.array_equal(np.asarray(frame), np.asarray(anim.render_frame(EDITS, 3)))


def test_render_frame_mistakes():
    with pytest.raises(ValueError, match=r"frame 10: the scene has frames 0\.\.9"):
        anim.render_frame(EDITS, 10)
    with pytest.raises(ValueError, match="bit_depth must be 8 or 16"):
        anim.render_frame(EDITS, 0).save("x.png", bit_depth=12)
    for bad in (0, 9, 2.0, True):
        with pytest.raises(ValueError, match=r"samples must be an integer in 1\.\.8, got "):
            anim.render_frame(EDITS, 0, samples=bad)


@pytest.mark.parametrize("overrides, message", [
    ({"guard_band": 1.5}, r"^guard_band must be a number in \[0, 1\], got 1\.5$"),
    ({"guard_band": True}, r"^guard_band must be a number in \[0, 1\], got True$"),
    ({"size": (0, 30)}, r"^size must be two integers in 1\.\.16384, got \(0, 30\)$"),
    ({"size": (40, 16385)}, r"^size must be two integers in 1\.\.16384, got \(40, 16385\)$"),
    ({"size": (40.0, 30)}, r"^size must be two integers in 1\.\.16384"),
    ({"size": 40}, r"^size must be two integers in 1\.\.16384, got 40$"),
    ({"view": "log"}, r"^view must be one of 'raw', 'srgb', got 'log'$"),
    ({"exposure": 65.0}, r"^exposure must be a number in \[-64, 64\], got 65\.0$"),
    ({"exposure": float("nan")}, r"^exposure must be a number in \[-64, 64\], got nan$"),
])
def test_render_frame_checks_every_override_as_the_scene_format_bounds_them(tmp_path, overrides, message):
    """The bounds of docs/scene-format.md ([camera] width and height, [scene]
    guard_band), checked before the scene is even read: a missing file is not
    what the message names."""
    with pytest.raises(ValueError, match=message):
        anim.render_frame(EDITS, 0, **overrides)
    with pytest.raises(ValueError, match=message):
        anim.render_frame(tmp_path / "missing.toml", 0, **overrides)
