"""tools.accuracy: the accuracy report's command line and measure()."""

import json
from pathlib import Path

import imageio.v3 as iio
import numpy as np

from engine.scene.loader import load_scene
from tools import accuracy

SCENES = Path(__file__).resolve().parents[2] / "scenes" / "accuracy"


def test_cli_writes_table_png_and_json(tmp_path, capsys):
    out = tmp_path / "diff"
    rows_file = tmp_path / "rows.json"
    code = accuracy.main([str(SCENES / "sphere.toml"), "--size", "48x36", "--out", str(out),
                          "--hit-test", "surfel", "--json", str(rows_file)])
    assert code == 0
    text = capsys.readouterr().out
    assert "sphere" in text and "48x36" in text and "surfel" in text
    png = iio.imread(out / "sphere_surfel.png")
    assert png.shape == (36, 3 * 48 + 4, 3) and png.dtype == np.uint8
    rows = json.loads(rows_file.read_text())
    assert len(rows) == 1 and rows[0]["scene"] == "sphere" and rows[0]["hit_test"] == "surfel"
    assert 0.0 <= rows[0]["within_on_path"] <= 1.0 and rows[0]["nonfinite"] == 0


def test_cli_markdown_both_hit_tests(tmp_path, capsys):
    code = accuracy.main([str(SCENES / "slab.toml"), "--size", "32x24", "--out", str(tmp_path), "--markdown"])
    assert code == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 4 and all(line.startswith("|") for line in lines)
    assert {p.name for p in tmp_path.iterdir()} == {"slab_paper.png", "slab_surfel.png"}


def test_missing_scene_is_one_line_exit_2(tmp_path, capsys):
    code = accuracy.main([str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")])
    assert code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "nope.toml" in err
    assert not (tmp_path / "o").exists()  # nothing written


def test_bad_size_is_exit_2(tmp_path, capsys):
    assert accuracy.main([str(SCENES / "sphere.toml"), "--size", "big", "--out", str(tmp_path)]) == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_measure_agrees_with_itself_and_the_reference():
    scene = load_scene(SCENES / "sphere.toml").with_size(48, 36)
    row = accuracy.measure(scene, "surfel")
    assert row["size"] == "48x36" and row["pixels"] == 48 * 36
    assert 0.0 <= row["within"] <= 1.0 and 0.0 < row["on_path"] <= 1.0
    images = row["images"]
    assert images["ours"].shape == images["reference"].shape == (36, 48, 3)
    diff = np.abs(images["ours"].astype(int) - images["reference"].astype(int)).max(axis=-1)
    assert np.array_equal(diff, images["diff"])
    assert row["within"] == (diff <= accuracy.TOLERANCE).mean()
    assert row["mae"] == np.abs(images["ours"].astype(int) - images["reference"].astype(int)).mean()


SHADOW_SCENES = ("shadow_opaque", "shadow_glass", "shadow_pane", "shadow_point", "shadow_low_sun", "shadow_contact")


def test_shadow_scenes_are_packaged_and_the_reference_draws_their_shadows():
    from dataclasses import replace

    from engine.reference import render_reference

    assert {p.stem for p in accuracy.SCENE_DIR.glob("shadow_*.toml")} == set(SHADOW_SCENES)
    for name in SHADOW_SCENES:
        scene = load_scene(SCENES / f"{name}.toml")
        assert scene.shadows and (scene.camera.width, scene.camera.height) == (320, 240)
        small = scene.with_size(64, 48)
        on = accuracy.to8(render_reference(small).image)
        off = accuracy.to8(render_reference(replace(small, shadows=False)).image)
        darker = (on.max(axis=-1) < off.max(axis=-1) - 8).mean()
        assert 0.005 < darker < 0.5, name  # a visible shadow, not a dark image
        assert (on <= off).all(), name  # shadows only take light away


def test_rows_say_whether_the_scene_has_shadows(tmp_path):
    rows_file = tmp_path / "rows.json"
    code = accuracy.main([str(SCENES / "shadow_opaque.toml"), str(SCENES / "sphere.toml"), "--size", "32x24",
                          "--out", str(tmp_path), "--hit-test", "surfel", "--json", str(rows_file)])
    assert code == 0
    rows = json.loads(rows_file.read_text())
    assert [(r["scene"], r["shadows"]) for r in rows] == [("shadow_opaque", True), ("sphere", False)]


def test_cluster_count_counts_tiles_with_more_than_8_wrong_on_path_pixels():
    h, w = 20, 28  # 3 x 4 tiles, the last row and column of tiles partial
    ref = np.zeros((h, w, 3), np.int32)
    ours = ref.copy()
    on = np.ones((h, w), bool)
    assert accuracy.cluster_count(ours, ref, on) == 0
    ours[0:3, 0:3, 1] = 9  # tile (0, 0): 9 wrong pixels (9 > 8/255 in one channel): a cluster
    ours[0:2, 8:12, 0] = 200  # tile (0, 1): 8 wrong pixels: not one
    ours[8:11, 16:19, 2] = 8  # tile (1, 2): 9 pixels off by exactly 8: they agree
    ours[16:20, 24:27] = 255  # tile (2, 3), partial: 12 wrong pixels
    assert accuracy.cluster_count(ours, ref, on) == 2
    on[16:20, 24:26] = False  # 4 of them left on path
    assert accuracy.cluster_count(ours, ref, on) == 1
    ours[2:4, 6:11, 0] = 50  # 10 wrong pixels that straddle tiles (0, 0) and (0, 1)
    assert accuracy.cluster_count(ours, ref, on) == 2  # (0, 1) now has 14; (0, 0) already counted


def test_compare_reports_clusters(capsys, tmp_path):
    rows_file = tmp_path / "rows.json"
    assert accuracy.main([str(SCENES / "sphere.toml"), "--size", "48x36", "--out", str(tmp_path),
                          "--hit-test", "surfel", "--json", str(rows_file)]) == 0
    assert "clusters" in capsys.readouterr().out
    row = json.loads(rows_file.read_text())[0]
    assert isinstance(row["clusters"], int) and 0 <= row["clusters"] <= 6 * 5


def test_samples_override_every_scene(tmp_path, capsys):
    rows_file = tmp_path / "rows.json"
    code = accuracy.main([str(SCENES / "samples2.toml"), str(SCENES / "slab.toml"), "--size", "32x24",
                          "--samples", "3", "--out", str(tmp_path), "--hit-test", "surfel", "--json", str(rows_file)])
    assert code == 0
    assert "32x24 (3x3 samples)" in capsys.readouterr().out
    rows = json.loads(rows_file.read_text())
    assert [(r["scene"], r["samples"], r["width"]) for r in rows] == [("samples2", 3, 32), ("slab", 3, 32)]
    assert iio.imread(tmp_path / "slab_surfel.png").shape == (24, 3 * 32 + 4, 3)


def test_bad_samples_is_exit_2(tmp_path, capsys):
    assert accuracy.main([str(SCENES / "sphere.toml"), "--samples", "9", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err == "error: --samples must be in 1..8, got 9\n"
    assert not (tmp_path / "o").exists()
