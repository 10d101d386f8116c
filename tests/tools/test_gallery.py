"""tools.gallery: the committed gallery images are what the scenes render."""

from __future__ import annotations

from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from tools import gallery

#: the committed gallery (the README's `python -m tools.gallery --out docs/gallery`) and its size
OUT = Path(__file__).resolve().parents[2] / "docs" / "gallery"
SIZE = "x".join(map(str, gallery.DEFAULT_SIZE))


def test_every_scene_has_a_committed_image():
    names = {p.stem for p in gallery.scene_paths()}
    assert names == {p.stem for p in OUT.glob("*.png")}
    for path in OUT.glob("*.png"):
        assert iio.imread(path).shape == (gallery.DEFAULT_SIZE[1], gallery.DEFAULT_SIZE[0], 3)


def test_one_scene_regenerates_exactly(capsys):
    assert gallery.main(["--out", str(OUT), "--check", "--scene", "paper_cube"]) == 0
    assert "matches" in capsys.readouterr().out


@pytest.mark.slow
def test_gallery_regenerates_exactly(capsys):
    assert gallery.main(["--out", str(OUT), "--check"]) == 0


def test_check_names_the_scene_that_differs(tmp_path, capsys):
    image, _ = gallery.render_still(gallery.SCENES / "paper_cube.toml", (32, 24))
    iio.imwrite(tmp_path / "paper_cube.png", image)
    changed = image.copy()
    changed[0, 0] ^= 1
    iio.imwrite(tmp_path / "paper_sphere.png", changed)  # wrong picture
    args = ["--out", str(tmp_path), "--size", "32x24", "--check"]
    assert gallery.main(args + ["--scene", "paper_cube"]) == 0
    assert gallery.main(args + ["--scene", "paper_cube", "--scene", "paper_sphere",
                                "--scene", "orbit"]) == 1
    err = capsys.readouterr().err
    assert "paper_sphere" in err and "orbit" in err and "missing" in err
    assert "paper_cube" not in err


def test_writes_images_and_prints_the_table(tmp_path, capsys):
    assert gallery.main(["--out", str(tmp_path), "--size", "32x24", "--scene", "rolling_ball"]) == 0
    image = iio.imread(tmp_path / "rolling_ball.png")
    assert image.shape == (24, 32, 3) and image.dtype == np.uint8
    out = capsys.readouterr().out
    assert "| `rolling_ball.toml`: rolling glass ball<br>" in out  # the file and its [scene] name
    assert '<img src="' in out and 'width="480"' in out
    assert "python -m anim render scenes/rolling_ball.toml -o rolling_ball.mp4" in out


@pytest.mark.parametrize("argv, message", [
    (["--size", "big"], "--size"),
    (["--size", "0x10"], "--size"),
    (["--scene", "nope"], "no scene named 'nope'"),
])
def test_user_mistakes_exit_2(argv, message, tmp_path, capsys):
    assert gallery.main(argv + ["--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1


def test_check_without_a_gallery_folder(tmp_path, capsys):
    assert gallery.main(["--out", str(tmp_path / "none"), "--check", "--scene", "paper_cube"]) == 2
    assert "no gallery folder" in capsys.readouterr().err
