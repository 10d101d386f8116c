"""Robustness (issue 8): memory budget, degenerate geometry, nothing lost.

- The memory estimate (engine/store/budget.py) against real builds, and the
  command line's ``--max-memory`` refusal before any rendering.
- A pixel whose sequence overflows its capacity loses no point.
- Degenerate geometry (tests/data/degenerate/*.toml) renders finite images,
  the same twice, and incremental frames equal full rebuilds.
- Faults during a render (an exception, a full disk, no memory, folders that
  cannot be written) never replace a finished output by a broken one, and
  ``--resume`` re-renders only the frames that are missing or broken.

Ctrl-C is in tests/anim/test_cli.py; the fuzzing of scene files in tests/fuzz/.
"""

import errno
import json
import os
import warnings
from dataclasses import replace
from pathlib import Path

import imageio.v2 as iio2
import imageio.v3 as iio
import numpy as np
import pytest

import anim.outputs.sink as sink  # the frame sink writes the PNGs (anim.cli before)
from anim.cli import main
from anim.request import check_memory
from anim.driver import Driver
from anim.sceneio import load
from anim.timeline import Timeline
from anim.outputs.video import to_uint8
from engine.store import budget
from engine.store.budget import (estimate_memory, estimate_mesh_bytes, estimate_points,
                           estimate_store_bytes, format_size, parse_size)
from engine.scene.loader import load_scene, validate_scene
from engine.store.raster import mesh_arrays
from engine.render import Renderer, surface_points
from engine.scene import Camera, Light, Material, Scene, Surface
from engine.store.pointstore import Store
from engine.kinds.tessellate import tessellate

from conftest import glass_scene

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
DEGENERATE = DATA / "degenerate"
EDITS = DATA / "anim" / "edits.toml"  # 10 frames at 10 fps, 64 x 48
#: The estimate is within these factors of what a full build allocates.
LOW, HIGH = 0.5, 3.0


def cli_render(capsys, *args):
    """(exit status, stderr) of ``python -m anim render *args`` in this process."""
    rc = main(["render", *map(str, args)])
    captured = capsys.readouterr()
    assert captured.out == ""
    return rc, captured.err


def one_line_error(err, fragment=None):
    assert err.count("\n") == 1 and err.startswith("error: ") and "Traceback" not in err, err
    if fragment is not None:
        assert fragment in err, err


def read_video(path):
    with warnings.catch_warnings():
        # imageio-ffmpeg leaves ffmpeg's pipes to the garbage collector (see tests/anim/test_cli.py)
        warnings.filterwarnings("ignore", "unclosed file", ResourceWarning)
        with iio2.get_reader(path, format="FFMPEG") as reader:
            return [np.asarray(f) for f in reader]


def memory_frames(scene, start=0, stop=None):
    return [to_uint8(image) for _, image, _ in Driver(scene).frames(start, stop)]


# --------------------------------------------------------------------------
# the estimate against real builds


def nested_spheres(n=40, width=64, height=48, opacity=0.2):
    """``n`` concentric transparent spheres: 2n points on the central pixels."""
    return Scene(camera=Camera(eye=(0.0, 0.0, 5.0), look_at=(0.0, 0.0, 0.0), fov=40.0,
                               width=width, height=height),
                 surfaces=tuple(Surface(f"s{k}", "sphere", {"center": (0.0, 0.0, 0.0),
                                                            "radius": 0.1 + 0.035 * k}, (32, 16),
                                        material=Material(opacity=opacity))
                                for k in range(n)),
                 lights=(Light(),))


def every_kind(width=320, height=240, guard_band=0.0):
    surfaces = (
        Surface("ball", "sphere", {"center": (-1.6, 0.5, 0.0), "radius": 0.5}, (32, 16)),
        Surface("crate", "box", {"center": (-0.5, 0.4, 0.0), "size": (0.5, 0.8, 0.5)}, (2, 2),
                rotate=(0.0, 30.0, 0.0), pivot=(-0.5, 0.4, 0.0)),
        Surface("plate", "disk", {"center": (0.5, 0.5, 0.0), "normal": (0.0, 0.3, 1.0), "radius": 0.4}),
        Surface("can", "cylinder", {"base": (1.4, 0.0, 0.0), "axis": (0.0, 1.0, 0.0), "radius": 0.3,
                                    "caps": True}),
        Surface("ring", "torus", {"center": (0.0, 1.5, -1.0), "axis": (0.0, 1.0, 0.4), "major": 0.6,
                                  "minor": 0.15}, (48, 16)),
        Surface("patch", "bezier", {"control": tuple(tuple((i * 0.4 - 0.6, 0.1 * ((i + j) % 3), j * 0.4 + 0.6)
                                                           for j in range(4)) for i in range(4))},
                (8, 8)),
        Surface("fur", "hair", {"strands": tuple(((x, 0.0, 1.2), (x + 0.1, 0.5, 1.3), (x, 1.0, 1.2))
                                                 for x in np.linspace(-1.5, 1.5, 12)),
                                "radius": 0.02}, (6, 8)),
        Surface("floor", "rectangle", {"corner": (-4.0, 0.0, 4.0), "edge_u": (8.0, 0.0, 0.0),
                                       "edge_v": (0.0, 0.0, -8.0)}, (4, 4)),
    )
    return Scene(camera=Camera(eye=(0.0, 1.2, 4.5), look_at=(0.0, 0.5, 0.0), fov=55.0,
                               width=width, height=height),
                 surfaces=surfaces, lights=(Light(),), guard_band=guard_band)


ESTIMATE_SCENES = {
    "glass": lambda: glass_scene(320, 240),
    "glass-guard-band": lambda: glass_scene(320, 240, guard_band=0.25),
    "nested-40": lambda: nested_spheres(40, 320, 240),
    "every-kind": lambda: every_kind(),
    "every-kind-guard-band": lambda: every_kind(guard_band=0.5),
    "eye-inside-glass": lambda: load_scene(DEGENERATE / "eye_inside_glass.toml").with_size(320, 240),
    "floor-through-near-plane":
        lambda: load_scene(DEGENERATE / "floor_through_near_plane.toml").with_size(320, 240),
    "paper-cube": lambda: load_scene(ROOT / "scenes" / "paper_cube.toml").with_size(320, 240),
    "tiny-64x48": lambda: glass_scene(64, 48),
}


@pytest.mark.parametrize("make", ESTIMATE_SCENES.values(), ids=ESTIMATE_SCENES.keys())
def test_estimate_is_within_a_factor_of_the_real_store(make):
    scene = validate_scene(make())
    estimate = estimate_memory(scene)
    store = Renderer(scene).store
    real = store.stats()
    assert LOW * real["bytes"] <= estimate_store_bytes(scene) == estimate.store <= HIGH * real["bytes"]
    if real["points"] > 10_000:  # tiny stores are the 2^16-slot minimum, whatever the points
        assert LOW * real["points"] <= estimate.points <= HIGH * real["points"]
    assert (estimate.store_width, estimate.store_height) == (store.width, store.height)


def test_estimate_of_surfaces_behind_the_eye_is_the_empty_store():
    scene = load_scene(DEGENERATE / "behind_camera.toml")
    assert estimate_points(scene) == (0, 0)
    assert estimate_store_bytes(scene) == Renderer(scene).store.stats()["bytes"]


def test_mesh_estimate_covers_the_meshes():
    scene = validate_scene(every_kind())
    real = sum(sum(a.nbytes for a in mesh_arrays(tessellate(s))) for s in scene.surfaces)
    assert real <= estimate_mesh_bytes(scene) <= 6 * real


def test_estimate_of_a_huge_store_is_fast_and_large():
    scene = replace(validate_scene(every_kind()), camera=replace(every_kind().camera, width=16384,
                                                                 height=16384))
    estimate = estimate_memory(scene)
    # about 2 points of 57 bytes per pixel over most of 2.7e8 pixels
    assert 10 << 30 < estimate.store < 60 << 30
    assert estimate.total > estimate.store


@pytest.mark.parametrize("text, size", [("2G", 2 << 30), ("500M", 500 << 20), ("1.5GiB", 3 << 29),
                                        ("64k", 64 << 10), ("4096", 4096), ("10 MB", 10 << 20),
                                        ("1t", 1 << 40)])
def test_parse_size(text, size):
    assert parse_size(text) == size


@pytest.mark.parametrize("text", ["", "G", "abc", "-1G", "0", "1X", "nan", "inf", "2GG"])
def test_parse_size_rejects(text):
    with pytest.raises(ValueError, match=repr(text).replace("\\", "\\\\").replace("[", "\\[")
                       if text else None):
        parse_size(text)


def test_format_size():
    assert [format_size(n) for n in (12, 2048, 5 << 20, 3 << 29, 12 << 30)] == \
        ["12 B", "2.0 KiB", "5.0 MiB", "1.5 GiB", "12 GiB"]
    assert budget.physical_memory() is None or budget.physical_memory() > 1 << 20


# --------------------------------------------------------------------------
# --max-memory: a full store is refused before any rendering


@pytest.fixture
def out_dir(tmp_path):
    d = tmp_path / "out"
    d.mkdir()
    return d


@pytest.fixture
def no_rendering(monkeypatch):
    def fail(*args, **kwargs):
        raise AssertionError("rendering started")

    monkeypatch.setattr(Driver, "render", fail)


def test_max_memory_refuses_before_rendering(capsys, out_dir, no_rendering):
    rc, err = cli_render(capsys, EDITS, "-o", out_dir / "x.mp4", "--png-dir", out_dir / "frames",
                         "--stats", out_dir / "s.jsonl", "--max-memory", "1M")
    assert rc == 2
    one_line_error(err, "more than --max-memory (1.0 MiB); render smaller with --size")
    assert "the render needs about " in err and "store of 96x72 pixels" in err  # 64 x 48 and a guard band
    assert os.listdir(out_dir) == []


def test_max_memory_default_is_half_the_physical_memory(capsys, out_dir, monkeypatch, no_rendering):
    monkeypatch.setattr(budget, "physical_memory", lambda: 4 << 20)
    rc, err = cli_render(capsys, EDITS, "-o", out_dir / "x.png")
    assert rc == 2
    one_line_error(err, "more than half the physical memory (2.0 MiB)")
    assert os.listdir(out_dir) == []


def test_max_memory_for_a_huge_size(capsys, out_dir, no_rendering):
    rc, err = cli_render(capsys, EDITS, "-o", out_dir / "x.mp4", "--size", "16384x16384",
                         "--max-memory", "8G")
    assert rc == 2
    one_line_error(err, "store of 24576x24576 pixels")  # with the scene's guard band
    assert os.listdir(out_dir) == []


def test_max_memory_knows_the_samples(capsys, out_dir, no_rendering):
    """--samples 8 makes the store 64 times larger: refused where one sample fits."""
    one = estimate_memory(load_scene(EDITS)).total
    limit = f"{(4 * one) >> 10}K"
    rc, err = cli_render(capsys, EDITS, "-o", out_dir / "x.png", "--samples", "8", "--max-memory", limit)
    assert rc == 2
    one_line_error(err, "store of 768x576 pixels")  # 64 x 48 at 8 x 8 samples and a guard band
    assert "render smaller with --size or fewer --samples (now 8)" in err
    assert os.listdir(out_dir) == []
    scene = load(EDITS)
    check_memory(scene, 0, scene.frame_count, limit)  # one sample fits


def test_max_memory_names_the_surface_whose_mesh_is_too_large(capsys, out_dir, no_rendering):
    path = out_dir.parent / "fine.toml"
    path.write_text("format = 1\n[camera]\nwidth = 32\nheight = 24\n[[surface]]\nid = \"ball\"\n"
                    "kind = \"sphere\"\ncenter = [0, 0, -4]\nradius = 1.0\nresolution = [30000, 30000]\n"
                    "[[surface]]\nid = \"pebble\"\nkind = \"sphere\"\ncenter = [2, 0, -4]\nradius = 0.1\n")
    rc, err = cli_render(capsys, path, "-o", out_dir / "x.png", "--max-memory", "8G")
    assert rc == 2
    one_line_error(err, 'GiB, most of it surface "ball"), more than --max-memory (8.0 GiB)')
    assert os.listdir(out_dir) == []


def test_max_memory_none_and_enough(capsys, out_dir, monkeypatch):
    monkeypatch.setattr(budget, "physical_memory", lambda: 4 << 20)
    assert cli_render(capsys, EDITS, "-o", out_dir / "a.png", "--max-memory", "none")[0] == 0
    assert cli_render(capsys, EDITS, "-o", out_dir / "b.png", "--max-memory", "64M")[0] == 0


def test_max_memory_sees_the_largest_frame(capsys, out_dir, no_rendering):
    # a ball that grows to fill the view at the end only
    scene = ("format = 1\n[scene]\nfps = 10\nduration = 1.0\n[camera]\nwidth = 640\nheight = 480\n"
             "[[surface]]\nid = \"ball\"\nkind = \"sphere\"\ncenter = [0, 0, -50]\nradius = 0.1\n"
             "[[surface.keys]]\ntime = 1.0\nradius = 40.0\n")
    path = out_dir.parent / "grow.toml"
    path.write_text(scene)
    first = estimate_memory(Timeline(load(path)).at(0.0)).total
    last = estimate_memory(Timeline(load(path)).at(0.9)).total
    assert last > 2 * first
    rc, err = cli_render(capsys, path, "-o", out_dir / "x.mp4", "--max-memory", str((first + last) // 2))
    assert rc == 2
    one_line_error(err, "more than --max-memory")


@pytest.mark.parametrize("value, fragment", [("lots", "'lots' is not a size"), ("0", "must be > 0"),
                                             ("2Q", "unknown unit in '2Q'")])
def test_bad_max_memory(capsys, out_dir, value, fragment):
    rc, err = cli_render(capsys, EDITS, "-o", out_dir / "x.mp4", "--max-memory", value)
    assert rc == 2
    one_line_error(err, "--max-memory must be a size like 2G or 500M, ")
    assert fragment in err
    assert os.listdir(out_dir) == []


# --------------------------------------------------------------------------
# sequences that overflow their capacity lose no point


def test_nested_spheres_lose_no_point():
    scene = validate_scene(nested_spheres(40))
    renderer = Renderer(scene)
    store = renderer.store
    batches = {k: surface_points(renderer.view, s) for k, s in enumerate(scene.surfaces)}
    assert store.npoints == sum(len(b) for b in batches.values())
    assert store.stats()["max_sequence"] == 80  # 40 spheres, a front and a back point each
    want = np.bincount(np.concatenate([b.pix for b in batches.values()]),
                       minlength=store.seq_len.size)
    assert np.array_equal(store.seq_len, want)

    # the same points inserted one surface at a time: every central pixel
    # outgrows its capacity again and again
    grown = Store(store.width, store.height, capacity=16)
    for k in range(len(batches)):
        grown.insert(k, batches[k])
    assert grown.npoints == store.npoints and grown.digest() == store.digest()
    # remove every other sphere and put them back: same content again
    for k in range(0, len(batches), 2):
        grown.remove(k)
    assert grown.npoints == sum(len(batches[k]) for k in range(1, len(batches), 2))
    for k in range(0, len(batches), 2):
        grown.insert(k, batches[k])
    assert grown.digest() == store.digest()
    image = renderer.render()
    assert np.isfinite(image).all()


# --------------------------------------------------------------------------
# degenerate geometry


DEGENERATE_FILES = sorted(p.name for p in DEGENERATE.glob("*.toml"))


def test_degenerate_cases_are_there():
    assert len(DEGENERATE_FILES) >= 14


@pytest.mark.parametrize("name", DEGENERATE_FILES)
def test_degenerate_scene_renders_finite_and_deterministic(name):
    scene = load_scene(DEGENERATE / name)
    driver = Driver(scene)
    count = scene.frame_count
    incremental = [image for _, image, _ in driver.frames()]
    full = [image for _, image, _ in Driver(scene, full=True).frames()]
    for image in incremental:
        assert image.shape == (scene.camera.height, scene.camera.width, 3)
        assert np.isfinite(image).all()
    again = Renderer(Timeline(scene).at(0.0)).render()
    assert np.array_equal(again, incremental[0]), "two renders of one scene differ"
    for k in range(count):
        assert np.array_equal(incremental[k], full[k]), f"frame {k}: incremental != full"
    est = estimate_memory(Timeline(scene).at(0.0))
    assert est.total > 0


def test_degenerate_scenes_show_something():
    """The degenerate parts render as nothing, not as garbage: the rest is there."""
    bg = np.array([0.2, 0.3, 0.5], np.float32)
    for name in ("sphere_3x2.toml", "tiny_sphere.toml", "thin_box.toml", "eye_inside_glass.toml",
                 "grazing_slab.toml", "floor_through_near_plane.toml", "huge_coordinates.toml"):
        image = Renderer(load_scene(DEGENERATE / name)).render()
        assert not np.all(image == bg), name
    empty = Renderer(load_scene(DEGENERATE / "behind_camera.toml"))
    assert empty.store.npoints == 0
    assert np.all(empty.render() == bg)


def test_max_depth_changes_nested_glass():
    shallow = Renderer(load_scene(DEGENERATE / "max_depth_1.toml"))
    deep = Renderer(load_scene(DEGENERATE / "max_depth_64.toml"))
    a, b = shallow.render(), deep.render()
    # chain points: one refraction, then what it finds; up to 64 refractions
    assert shallow.last_depth.max() <= 2 < deep.last_depth.max() <= 65
    assert not np.array_equal(a, b)


def test_degenerate_scene_through_the_command_line(capsys, out_dir):
    rc, err = cli_render(capsys, DEGENERATE / "coplanar.toml", "-o", out_dir / "c.mp4", "--quiet",
                         "--png-dir", out_dir / "frames")
    assert rc == 0, err
    frames = read_video(out_dir / "c.mp4")
    assert len(frames) == 4 and frames[0].shape == (48, 64, 3)


# --------------------------------------------------------------------------
# nothing lost: faults during a render


@pytest.fixture
def finished(capsys, out_dir):
    """A finished render of EDITS: out.mp4, stats.jsonl, frames/; returns their contents."""
    rc, err = cli_render(capsys, EDITS, "-o", out_dir / "out.mp4", "--png-dir", out_dir / "frames",
                         "--stats", out_dir / "stats.jsonl", "--quiet")
    assert rc == 0, err
    return {"video": read_video(out_dir / "out.mp4"),
            "stats": (out_dir / "stats.jsonl").read_text(),
            "frames": sorted(os.listdir(out_dir / "frames"))}


def assert_previous_outputs_intact(out_dir, finished):
    assert sorted(os.listdir(out_dir)) == ["frames", "out.mp4", "stats.jsonl"], "partial files left"
    assert (out_dir / "stats.jsonl").read_text() == finished["stats"]
    video = read_video(out_dir / "out.mp4")
    assert len(video) == len(finished["video"]) == 10
    assert all(np.array_equal(a, b) for a, b in zip(video, finished["video"]))
    assert not [p for p in os.listdir(out_dir / "frames") if p.startswith(".")]


def fail_at(monkeypatch, frame, exc):
    real = Driver.render

    def render(self, k):
        if k == frame:
            raise exc
        return real(self, k)

    monkeypatch.setattr(Driver, "render", render)


RERUN = ["-o", "out.mp4", "--png-dir", "frames", "--stats", "stats.jsonl", "--quiet"]


def rerun(capsys, out_dir, *extra):
    args = [out_dir / a if a in ("out.mp4", "frames", "stats.jsonl") else a for a in RERUN]
    return cli_render(capsys, EDITS, *args, *extra)


def test_an_exception_mid_render_keeps_the_previous_outputs(capsys, out_dir, finished, monkeypatch):
    fail_at(monkeypatch, 4, RuntimeError("a bug in frame 4"))
    with pytest.raises(RuntimeError, match="a bug in frame 4"):
        rerun(capsys, out_dir)
    assert_previous_outputs_intact(out_dir, finished)


def test_out_of_memory_mid_render(capsys, out_dir, finished, monkeypatch):
    fail_at(monkeypatch, 6, MemoryError())
    rc, err = rerun(capsys, out_dir)
    assert rc == 1
    one_line_error(err, "out of memory while rendering")
    assert_previous_outputs_intact(out_dir, finished)


def test_disk_full_mid_render(capsys, out_dir, finished, monkeypatch):
    real = sink.write_png
    calls = {"n": 0}

    def write_png(path, frame, srgb=False):
        calls["n"] += 1
        if calls["n"] == 3:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path))
        return real(path, frame, srgb)

    monkeypatch.setattr(sink, "write_png", write_png)
    rc, err = rerun(capsys, out_dir)
    assert rc == 1
    one_line_error(err, "No space left on device")
    assert_previous_outputs_intact(out_dir, finished)


def test_png_dir_under_a_regular_file(capsys, tmp_path, out_dir):
    (tmp_path / "file").write_text("")
    rc, err = cli_render(capsys, EDITS, "-o", out_dir / "x.mp4", "--png-dir", tmp_path / "file" / "frames")
    assert rc == 2
    one_line_error(err, "cannot create folder")
    assert os.listdir(out_dir) == []


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="needs /proc, where nobody creates files")
def test_stats_and_png_dir_in_proc(capsys, out_dir):
    rc, err = cli_render(capsys, EDITS, "-o", out_dir / "x.mp4", "--stats", "/proc/stats.jsonl")
    assert rc == 2
    one_line_error(err, "is not writable")
    rc, err = cli_render(capsys, EDITS, "-o", out_dir / "x.mp4", "--png-dir", "/proc/frames")
    assert rc == 2
    one_line_error(err, "/proc/frames")
    assert os.listdir(out_dir) == []


# --------------------------------------------------------------------------
# --resume


def test_resume_renders_only_missing_and_broken_frames(capsys, out_dir, finished):
    frames = out_dir / "frames"
    (frames / "frame_0003.png").unlink()
    data = (frames / "frame_0005.png").read_bytes()
    (frames / "frame_0005.png").write_bytes(data[: len(data) // 2])  # truncated
    iio.imwrite(frames / "frame_0007.png", np.zeros((24, 32, 3), np.uint8))  # the wrong size
    (frames / "frame_0008.png").write_text("not a png")
    rc, err = rerun(capsys, out_dir, "--resume")
    assert rc == 0, err
    rows = [json.loads(line) for line in (out_dir / "stats.jsonl").read_text().splitlines()]
    assert [r["frame"] for r in rows] == [3, 5, 7, 8]  # only these were rendered
    expected = memory_frames(load(EDITS))
    assert sorted(os.listdir(frames)) == finished["frames"]
    for k in range(10):
        assert np.array_equal(iio.imread(frames / f"frame_{k:04d}.png"), expected[k]), k
    video = read_video(out_dir / "out.mp4")
    assert len(video) == 10
    assert all(np.array_equal(a, b) for a, b in zip(video, finished["video"]))


def test_resume_with_everything_done_renders_nothing(capsys, out_dir, finished, monkeypatch):
    monkeypatch.setattr(Driver, "render", lambda self, k: pytest.fail("rendered a finished frame"))
    rc, err = cli_render(capsys, EDITS, "-o", out_dir / "again.mp4", "--png-dir", out_dir / "frames",
                         "--resume")
    assert rc == 0
    last = err.splitlines()[-1]  # after the progress bar
    assert last == f"wrote {out_dir / 'again.mp4'} (10 frame(s), 10 kept from {out_dir / 'frames'})"
    assert len(read_video(out_dir / "again.mp4")) == 10


def test_resume_of_a_png_frame(capsys, out_dir, finished, monkeypatch):
    monkeypatch.setattr(Driver, "render", lambda self, k: pytest.fail("rendered a finished frame"))
    rc, _ = cli_render(capsys, EDITS, "-o", out_dir / "f4.png", "--frame", "4", "--png-dir",
                       out_dir / "frames", "--resume", "--quiet")
    assert rc == 0
    assert np.array_equal(iio.imread(out_dir / "f4.png"), iio.imread(out_dir / "frames" / "frame_0004.png"))


def test_resume_needs_png_dir(capsys, out_dir):
    rc, err = cli_render(capsys, EDITS, "-o", out_dir / "x.mp4", "--resume")
    assert rc == 2
    one_line_error(err, "--resume needs --png-dir")
    assert os.listdir(out_dir) == []


@pytest.mark.parametrize("name", ["shadow_opaque", "shadow_point", "shadow_low_sun", "shadow_pane"])
def test_light_store_estimate_covers_the_real_light_stores(name):
    """The memory estimate counts the light stores (shadows): not below the
    real build, and not more than 4x above it."""
    scene = validate_scene(load_scene(ROOT / "scenes" / "accuracy" / f"{name}.toml"))
    shadows = Renderer(scene).shadows
    real = shadows.store.stats()["bytes"]
    estimate = estimate_memory(scene)
    assert real <= estimate.lights <= 4 * real
    assert estimate.total == estimate.store + estimate.meshes + estimate.other + estimate.lights
    assert estimate_memory(replace(scene, shadows=False)).lights == 0
