"""Colour management on the way out (docs/scene-format.md "Colour management"):
``--view`` and ``--exposure``, PNGs with the sRGB chunk, videos tagged BT.709
with the sRGB transfer (read back by ffprobe), and the Python Frame."""

import json
import shutil
import subprocess
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from anim.cli import main
from anim.driver import Driver
from anim.frame import render_frame
from anim.outputs.pngio import has_srgb_chunk
from anim.outputs.video import VideoWriter
from anim.sceneio import load

ROOT = Path(__file__).resolve().parents[2]
EDITS = ROOT / "tests" / "data" / "anim" / "edits.toml"  # format 1, 64 x 48


def standard_encode(c):
    c = np.clip(np.asarray(c, np.float64), 0.0, 1.0)
    return np.where(c <= 0.0031308, 12.92 * c, 1.055 * c ** (1 / 2.4) - 0.055)


def run(capsys, *args):
    rc = main(["render", *map(str, args)])
    return rc, capsys.readouterr().err


def test_view_and_exposure_on_the_command_line(tmp_path, capsys):
    image, _ = Driver(load(EDITS)).render(0)
    rc, err = run(capsys, EDITS, "-o", tmp_path / "s.png", "--view", "srgb", "--exposure", "1", "--quiet")
    assert rc == 0, err
    data = (tmp_path / "s.png").read_bytes()
    assert has_srgb_chunk(data)
    with Image.open(tmp_path / "s.png") as im:  # another reader: Pillow sees the chunk and the values
        assert im.info.get("srgb") == 0
        got = np.asarray(im.convert("RGB"))
    expected = np.rint(standard_encode(image.astype(np.float64) * 2.0) * 255).astype(np.uint8)
    assert np.abs(got.astype(int) - expected).max() <= 1  # rounding at a half may differ
    assert (got == expected).mean() > 0.99
    # the format 1 default: raw, no chunk, the values themselves
    rc, err = run(capsys, EDITS, "-o", tmp_path / "r.png", "--quiet")
    assert rc == 0 and not has_srgb_chunk((tmp_path / "r.png").read_bytes())
    with Image.open(tmp_path / "r.png") as im:
        assert "srgb" not in im.info
        assert np.array_equal(np.asarray(im), np.rint(np.clip(image, 0, 1) * 255).astype(np.uint8))


@pytest.mark.parametrize("args, message", [
    (["--view", "log"], "invalid choice: 'log'"),
    (["--exposure", "65"], "--exposure must be in [-64, 64], got 65.0"),
    (["--exposure", "nan"], "--exposure must be in [-64, 64], got nan"),
])
def test_bad_view_and_exposure(tmp_path, capsys, args, message):
    rc, err = run(capsys, EDITS, "-o", tmp_path / "x.png", *args)
    assert rc == 2 and message in err and not (tmp_path / "x.png").exists()


def test_sixteen_bit_pngs_carry_the_chunk_too(tmp_path, capsys):
    rc, err = run(capsys, EDITS, "-o", tmp_path / "f_##.png", "--frames", "0:2", "--view", "srgb",
                  "--bit-depth", "16", "--quiet")
    assert rc == 0, err
    for name in ("f_00.png", "f_01.png"):
        assert has_srgb_chunk((tmp_path / name).read_bytes())


def _probe(path: Path) -> dict:
    """The first video stream's colour tags, by ffprobe (the machine's, else
    the ffmpeg imageio-ffmpeg ships reads them from ``-i``)."""
    if shutil.which("ffprobe"):
        out = subprocess.run(["ffprobe", "-v", "error", "-select_streams", "v:0", "-show_entries",
                              "stream=color_primaries,color_transfer,color_space", "-of", "json", str(path)],
                             capture_output=True, text=True, check=True).stdout
        return json.loads(out)["streams"][0]
    import re

    import imageio_ffmpeg

    err = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(path)],
                         capture_output=True, text=True).stderr
    space, primaries, transfer = re.search(r"yuv420p\(tv, (\w+)/(\w+)/([\w-]+)", err).groups()
    return {"color_primaries": primaries, "color_transfer": transfer, "color_space": space}


@pytest.mark.parametrize("suffix", [".mp4", ".webm"])
def test_srgb_videos_are_tagged(tmp_path, suffix):
    frames = [np.full((48, 64, 3), 60 * k, np.uint8) for k in range(3)]
    for srgb in (True, False):
        path = tmp_path / f"v{int(srgb)}{suffix}"
        with VideoWriter(path, 12, 64, 48, srgb=srgb, quiet=True) as w:
            for f in frames:
                w.write(f)
        tags = _probe(path)
        if srgb:
            assert tags == {"color_primaries": "bt709", "color_transfer": "iec61966-2-1", "color_space": "bt709"}
        else:
            assert tags.get("color_transfer", "unknown") in ("unknown", None)


def test_the_cli_tags_a_video_when_the_view_is_srgb(tmp_path, capsys):
    rc, err = run(capsys, EDITS, "-o", tmp_path / "a.mp4", "--frames", "0:3", "--view", "srgb", "--quiet")
    assert rc == 0, err
    assert _probe(tmp_path / "a.mp4")["color_transfer"] == "iec61966-2-1"


def test_frame_displays_with_the_scene_s_view():
    scene = replace(load(EDITS), view="srgb", exposure=-1.0)
    frame = render_frame(scene, 0)
    assert (frame.view, frame.exposure) == ("srgb", -1.0)
    np.testing.assert_allclose(frame.display(), standard_encode(frame.image.astype(np.float64) / 2), atol=1e-12)
    assert np.array_equal(frame.to_uint8(), np.rint(frame.display() * 255).astype(np.uint8))
    assert has_srgb_chunk(frame._repr_png_())
