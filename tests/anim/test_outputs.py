"""``-o`` named as people expect (issue 16): every output kind decoded by a reader.

MP4 and WebM by imageio's ffmpeg reader (frame count, size, fps), GIF by
imageio's Pillow reader (frames, per-frame durations, loop), PNGs by imageio
(8-bit) or by ffmpeg's rgb48 decoder through imageio-ffmpeg (16-bit: Pillow
reads 16-bit RGB as 8-bit).  Also ``--crf``, ``--bit-depth``, ``--threads``,
``--version`` and several ``-o`` in one render.
"""

import json
import os
import warnings
from pathlib import Path

import imageio.v3 as iio
import imageio_ffmpeg
import numba
import numpy as np
import pytest

from anim.cli import main
from anim.driver import Driver
from anim.sceneio import load
from anim.outputs.video import gif_delays, to_uint16, to_uint8
from conftest import read_video

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data"
EDITS = DATA / "anim" / "edits.toml"  # 10 frames at 10 fps, 64 x 48, something changes every frame
SPIN = DATA / "anim" / "spin.py"  # 4 frames at 8 fps, 48 x 36


def render(capsys, *args):
    """(exit status, stderr) of ``python -m anim render *args``, run in this process."""
    rc = main(["render", *map(str, args)])
    captured = capsys.readouterr()
    assert captured.out == ""
    return rc, captured.err


def images(scene, start=0, stop=None):
    """The driver's linear float frames, in memory."""
    return [image for _, image, _ in Driver(scene).frames(start, stop)]


def png_header(path):
    """(bit depth, colour type) from the IHDR chunk; colour type 2 is RGB."""
    head = Path(path).read_bytes()[:26]
    assert head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR"
    return head[24], head[25]


def read_png16(path):
    """A 16-bit RGB PNG as ffmpeg decodes it: ndarray (H, W, 3), uint16."""
    with warnings.catch_warnings():
        # imageio-ffmpeg leaves ffmpeg's pipes to the garbage collector (see conftest.read_video)
        warnings.filterwarnings("ignore", "unclosed file", ResourceWarning)
        gen = imageio_ffmpeg.read_frames(str(path), pix_fmt="rgb48le", bpp=6)
        meta = next(gen)
        w, h = meta["size"]
        data = next(gen)
        gen.close()
    return np.frombuffer(data, "<u2").reshape(h, w, 3)


def read_gif(path):
    """(frames (n, H, W, 3) uint8, delays in ms per frame, loop count) as imageio (Pillow) decodes them."""
    frames = iio.imread(path, index=None)
    delays = [iio.immeta(path, index=k)["duration"] for k in range(len(frames))]
    return frames, delays, iio.immeta(path, index=0).get("loop")


def assert_user_error(rc, err, folder, fragment):
    assert rc == 2
    assert err.count("\n") == 1 and err.startswith("error: ") and "Traceback" not in err, err
    assert fragment in err, err
    assert list(Path(folder).iterdir()) == [], "a refused render left output behind"


@pytest.fixture
def out_dir(tmp_path):
    d = tmp_path / "out"
    d.mkdir()
    return d


# --------------------------------------------------------------------------
# each kind


def test_webm_is_vp9_with_frame_count_size_and_fps(tmp_path, capsys):
    out = tmp_path / "spin.webm"
    rc, err = render(capsys, SPIN, "-o", out, "--quiet")
    assert rc == 0 and err == ""
    meta, decoded = read_video(out)
    assert meta["codec"] == "vp9"
    assert len(decoded) == 4 and meta["size"] == (48, 36) and meta["fps"] == 8.0
    for got, image in zip(decoded, images(load(SPIN))):
        assert np.abs(got.astype(int) - to_uint8(image)).mean() < 6  # lossy, close
    assert sorted(os.listdir(tmp_path)) == ["spin.webm"]


def test_webm_takes_odd_sides_without_padding(tmp_path, capsys):
    out = tmp_path / "odd.webm"
    rc, err = render(capsys, SPIN, "-o", out, "--size", "47x35")
    assert rc == 0 and "odd side" not in err
    meta, decoded = read_video(out)
    assert meta["size"] == (47, 35) and decoded[0].shape == (35, 47, 3) and len(decoded) == 4


def test_gif_frames_durations_and_loop(tmp_path, capsys):
    out = tmp_path / "edits.gif"
    rc, err = render(capsys, EDITS, "-o", out)
    assert rc == 0 and err.splitlines()[-1] == f"wrote {out} (10 frame(s))"
    frames, delays, loop = read_gif(out)
    assert frames.shape == (10, 48, 64, 3)
    assert delays == [100] * 10 and loop == 0  # 1/fps at 10 fps, looping forever
    for k, (got, image) in enumerate(zip(frames, images(load(EDITS)))):
        want = to_uint8(image)
        if len(np.unique(want.reshape(-1, 3), axis=0)) <= 256:  # one colour table holds them all
            assert np.array_equal(got, want), f"frame {k}"
        else:
            assert np.abs(got.astype(int) - want).mean() < 4, f"frame {k}"
    assert sorted(os.listdir(tmp_path)) == ["edits.gif"]


def test_gif_delays_add_up_to_the_duration(tmp_path, capsys):
    """8 fps is 12.5 hundredths of a second: the delays alternate so the frames keep time
    (frame k ends at round(12.5 (k + 1)), rounded half to even: 12, 25, 38, 50)."""
    out = tmp_path / "spin.gif"
    rc, _ = render(capsys, SPIN, "-o", out, "--quiet")
    assert rc == 0
    frames, delays, _ = read_gif(out)
    assert len(frames) == 4 and frames.shape[1:] == (36, 48, 3)
    assert delays == [120, 130, 130, 120] and sum(delays) == 500  # 4 frames / 8 fps
    assert gif_delays(24, 6) == [4, 4, 4, 5, 4, 4] and sum(gif_delays(24, 24)) == 100


STATIC = """format = 1
[scene]
fps = 4
duration = 1.0
[camera]
width = 32
height = 24
[[surface]]
id = "ball"
kind = "sphere"
center = [0, 0, -5]
radius = 1
"""


def test_gif_keeps_equal_frames(tmp_path, capsys):
    """A static scene: every frame is in the GIF, none merged into its neighbour."""
    scene = tmp_path / "static.toml"
    scene.write_text(STATIC)
    rc, _ = render(capsys, scene, "-o", tmp_path / "s.gif", "--quiet")
    assert rc == 0
    frames, delays, _ = read_gif(tmp_path / "s.gif")
    assert frames.shape == (4, 24, 32, 3) and delays == [250] * 4
    assert all(np.array_equal(f, frames[0]) for f in frames)


def test_png_sequence_numbered_by_the_run_of_hashes(tmp_path, capsys):
    out = tmp_path / "frames" / "f_####.png"  # the folder is created, like --png-dir
    rc, err = render(capsys, SPIN, "-o", out)
    assert rc == 0 and err.splitlines()[-1] == f"wrote {out} (4 frame(s))"
    names = sorted(p.name for p in (tmp_path / "frames").iterdir())
    assert names == ["f_0000.png", "f_0001.png", "f_0002.png", "f_0003.png"]
    for k, image in enumerate(images(load(SPIN))):
        got = iio.imread(tmp_path / "frames" / f"f_{k:04d}.png")
        assert png_header(tmp_path / "frames" / f"f_{k:04d}.png") == (8, 2)
        assert got.shape == (36, 48, 3) and np.array_equal(got, to_uint8(image)), f"frame {k}"


@pytest.mark.parametrize("name, args, files", [
    ("x_##.png", ["--frames", "8:10"], ["x_08.png", "x_09.png"]),
    ("#.png", ["--frames", "8:10"], ["8.png", "9.png"]),
    ("take{1}_###_{b}.png", ["--frames", "0:2"], ["take{1}_000_{b}.png", "take{1}_001_{b}.png"]),
    ("f_####.png", ["--frame", "5"], ["f_0005.png"]),  # one frame of a sequence
], ids=["two", "one", "braces", "--frame"])
def test_png_sequence_padding(tmp_path, capsys, name, args, files):
    rc, _ = render(capsys, EDITS, "-o", tmp_path / "seq" / name, *args, "--quiet")
    assert rc == 0
    assert sorted(p.name for p in (tmp_path / "seq").iterdir()) == files


def test_png_still_and_png_dir_alias(tmp_path, capsys):
    """A .png without # is one frame; --png-dir DIR is -o DIR/frame_####.png."""
    rc, _ = render(capsys, EDITS, "-o", tmp_path / "still.png", "--frame", 3, "--quiet")
    assert rc == 0
    assert np.array_equal(iio.imread(tmp_path / "still.png"), to_uint8(images(load(EDITS), 3, 4)[0]))
    rc, _ = render(capsys, EDITS, "-o", tmp_path / "a" / "frame_####.png", "--frames", "2:4", "--quiet")
    assert rc == 0
    rc, _ = render(capsys, EDITS, "-o", tmp_path / "b.mp4", "--png-dir", tmp_path / "b", "--frames", "2:4",
                   "--quiet")
    assert rc == 0
    assert sorted(os.listdir(tmp_path / "a")) == sorted(os.listdir(tmp_path / "b")) == \
        ["frame_0002.png", "frame_0003.png"]
    for name in os.listdir(tmp_path / "a"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()


# --------------------------------------------------------------------------
# several outputs of one render


def test_mp4_and_png_frames_in_one_pass(tmp_path, capsys, monkeypatch):
    calls = []
    real = Driver.render
    monkeypatch.setattr(Driver, "render", lambda self, k: calls.append(k) or real(self, k))
    out, seq = tmp_path / "e.mp4", tmp_path / "frames" / "f_####.png"
    stats = tmp_path / "s.jsonl"
    rc, err = render(capsys, EDITS, "-o", out, "-o", seq, "--stats", stats)
    assert rc == 0
    assert err.splitlines()[-1] == f"wrote {out}, {seq} (10 frame(s))"
    assert calls == list(range(10))  # each frame rendered once for both outputs
    assert len(stats.read_text().splitlines()) == 10
    meta, decoded = read_video(out)
    assert len(decoded) == 10 and meta["size"] == (64, 48) and meta["fps"] == 10.0
    for k, image in enumerate(images(load(EDITS))):
        png = iio.imread(tmp_path / "frames" / f"f_{k:04d}.png")
        assert np.array_equal(png, to_uint8(image)), f"frame {k}"
        assert np.abs(decoded[k].astype(int) - png).mean() < 6, f"frame {k}"


def test_every_kind_at_once(tmp_path, capsys):
    outs = [tmp_path / "s.mp4", tmp_path / "s.webm", tmp_path / "s.gif", tmp_path / "f" / "s_###.png"]
    rc, err = render(capsys, SPIN, *[a for o in outs for a in ("-o", o)], "--png-dir", tmp_path / "alias")
    assert rc == 0, err
    assert err.splitlines()[-1] == f"wrote {', '.join(map(str, outs))} (4 frame(s))"
    for video in outs[:2]:
        meta, decoded = read_video(video)
        assert len(decoded) == 4 and meta["size"] == (48, 36) and meta["fps"] == 8.0
    frames, _, _ = read_gif(outs[2])
    assert frames.shape == (4, 36, 48, 3)
    assert sorted(os.listdir(tmp_path / "f")) == [f"s_{k:03d}.png" for k in range(4)]
    assert sorted(os.listdir(tmp_path / "alias")) == [f"frame_{k:04d}.png" for k in range(4)]
    assert sorted(os.listdir(tmp_path)) == ["alias", "f", "s.gif", "s.mp4", "s.webm"]


# --------------------------------------------------------------------------
# mistakes in the outputs: exit status 2, one line, nothing written


@pytest.mark.parametrize("names, fragment", [
    (["x.avi"], "x.avi: output must be a .mp4, .webm, .gif, .png or .exr file (numbered PNG frames: "
                "name_####.png), got extension '.avi'"),
    (["good.mp4", "frames/f_####.png", "bad.tiff"], "bad.tiff: output must be a .mp4, .webm, .gif, .png or .exr"),
    (["x"], "got extension '(none)'"),
    (["f_##_##.png"], "f_##_##.png: a numbered PNG name holds one run of # (the frame number), got 2"),
    (["a.mp4", "a.mp4"], "a.mp4: named twice"),
    (["still.png", "anim.mp4"], "is one frame and -o"),
    (["anim.gif", "still.png"], "still_####.png"),
], ids=["avi", "one bad of three", "none", "two runs", "twice", "still and video", "gif and still"])
def test_bad_outputs(capsys, out_dir, names, fragment):
    rc, err = render(capsys, EDITS, *[a for n in names for a in ("-o", out_dir / n)])
    assert_user_error(rc, err, out_dir, fragment)


@pytest.mark.parametrize("args, fragment", [
    (["-o", "x.mp4", "--crf", "52"], "--crf must be in 0..51 for H.264 (.mp4), got 52"),
    (["-o", "x.mp4", "--crf", "-1"], "--crf must be in 0..51 for H.264 (.mp4), got -1"),
    (["-o", "x.webm", "--crf", "64"], "--crf must be in 0..63 for VP9 (.webm), got 64"),
    (["-o", "x.webm", "-o", "x.mp4", "--crf", "55"], "--crf must be in 0..51 for H.264 (.mp4)"),
    (["-o", "x.gif", "--crf", "20"], "--crf is for video output (.mp4, .webm)"),
    (["-o", "x.mp4", "--crf", "high"], "argument --crf: invalid int value: 'high'"),
    (["-o", "x.mp4", "--bit-depth", "16"], "--bit-depth 16 is for PNG output; video and GIF are 8-bit"),
    (["-o", "x.png", "--bit-depth", "12"], "argument --bit-depth: invalid choice: 12"),
    (["-o", "x.mp4", "--threads", "0"], "--threads must be in 1..{most} (numba's NUMBA_NUM_THREADS), got 0"),
    (["-o", "x.mp4", "--threads", "{over}"], "--threads must be in 1..{most}"),
    (["-o", "x.webm", "--frame", "2"], "--frame is for PNG output; use --frames A:B for a WebM"),
    (["-o", "x.gif", "--frame", "2"], "--frame is for PNG output; use --frames A:B for a GIF"),
    (["-o", "f_####.png", "--frame", "2", "--frames", "1:3"], "give --frame N (one frame) or --frames A:B"),
    (["-o", "x.mp4", "--resume"], "--resume needs --png-dir or numbered PNG output"),
    (["-o", "frames/frame_####.png", "--png-dir", "frames"], "--png-dir {d}/frames: the same files as -o"),
])
def test_bad_output_options(capsys, out_dir, args, fragment):
    most = numba.config.NUMBA_NUM_THREADS
    subst = {"d": out_dir, "most": most, "over": most + 1}
    args = [str(out_dir / a) if a.startswith(("x.", "f_", "frames")) else a.format(**subst) for a in args]
    rc, err = render(capsys, EDITS, *args, "--stats", out_dir / "s.jsonl")
    assert_user_error(rc, err, out_dir, fragment.format(**subst))


def test_a_numbered_folder_is_created_only_when_everything_else_is_right(capsys, out_dir):
    rc, err = render(capsys, EDITS, "-o", out_dir / "frames" / "f_####.png", "--frames", "4:2")
    assert_user_error(rc, err, out_dir, "--frames 4:2")


# --------------------------------------------------------------------------
# --crf, --bit-depth, --threads, --version


def test_crf_sets_the_quality(tmp_path, capsys):
    want = [to_uint8(image) for image in images(load(SPIN))]
    error, size = {}, {}
    for suffix in (".mp4", ".webm"):
        for crf in (4, 50):
            out = tmp_path / f"q{crf}{suffix}"
            rc, _ = render(capsys, SPIN, "-o", out, "--crf", crf, "--quiet")
            assert rc == 0
            _, decoded = read_video(out)
            assert len(decoded) == 4
            error[suffix, crf] = np.mean([np.abs(d.astype(int) - w).mean() for d, w in zip(decoded, want)])
            size[suffix, crf] = out.stat().st_size
    for suffix in (".mp4", ".webm"):
        assert error[suffix, 4] < error[suffix, 50] and size[suffix, 4] > size[suffix, 50], (error, size)
        assert error[suffix, 4] < 3  # yuv420p halves the colour resolution even at a low crf


def test_16_bit_png_still_holds_round_clip_times_65535(tmp_path, capsys):
    out = tmp_path / "deep.png"
    rc, err = render(capsys, EDITS, "-o", out, "--frame", 6, "--bit-depth", 16, "--quiet")
    assert rc == 0 and err == ""
    assert png_header(out) == (16, 2)
    image, _ = Driver(load(EDITS)).render(6)
    expected = np.rint(np.clip(image.astype(np.float64), 0.0, 1.0) * 65535.0)  # half to even
    got = read_png16(out)
    assert got.dtype == np.uint16 and got.shape == (48, 64, 3)
    assert np.array_equal(got.astype(np.float64), expected)
    assert np.array_equal(to_uint16(image), got)
    # the 8 bits are the top of the 16: the 8-bit still of the same frame is close to it
    assert np.abs(got / 257.0 - to_uint8(image)).max() <= 0.5 + 1e-9


def test_16_bit_sequence_beside_an_8_bit_video(tmp_path, capsys):
    out, seq = tmp_path / "e.mp4", tmp_path / "deep" / "d_####.png"
    rc, _ = render(capsys, EDITS, "-o", out, "-o", seq, "--png-dir", tmp_path / "alias", "--bit-depth", 16,
                   "--frames", "0:3", "--quiet")
    assert rc == 0
    _, decoded = read_video(out)
    assert len(decoded) == 3 and decoded[0].dtype == np.uint8
    for k, image in enumerate(images(load(EDITS), 0, 3)):
        for path in (tmp_path / "deep" / f"d_{k:04d}.png", tmp_path / "alias" / f"frame_{k:04d}.png"):
            assert png_header(path) == (16, 2)
            assert np.array_equal(read_png16(path), to_uint16(image)), path
        assert np.abs(decoded[k].astype(int) - to_uint8(image)).mean() < 6


def test_threads_render_the_same_pixels_and_are_restored(tmp_path, capsys):
    before = numba.get_num_threads()
    rc, _ = render(capsys, EDITS, "-o", tmp_path / "one.png", "--frame", 5, "--threads", 1, "--quiet")
    assert rc == 0
    assert numba.get_num_threads() == before
    rc, _ = render(capsys, EDITS, "-o", tmp_path / "all.png", "--frame", 5, "--quiet")
    assert rc == 0
    assert (tmp_path / "one.png").read_bytes() == (tmp_path / "all.png").read_bytes()


def test_threads_reach_numba(tmp_path, capsys, monkeypatch):
    import anim.cli

    seen = []
    real = anim.cli.local_frames

    def frames(request, kept=None):
        seen.append(numba.get_num_threads())
        yield from real(request, kept)

    monkeypatch.setattr(anim.cli, "local_frames", frames)
    rc, _ = render(capsys, EDITS, "-o", tmp_path / "x.png", "--threads", 1, "--quiet")
    assert rc == 0 and seen == [1]


def test_version(capsys):
    from importlib.metadata import version

    assert main(["--version"]) == 0
    captured = capsys.readouterr()
    assert captured.out == f"discrete-refraction {version('discrete-refraction')}\n"
    assert captured.err == ""


# --------------------------------------------------------------------------
# --resume with numbered PNGs


def test_resume_a_numbered_sequence(tmp_path, capsys):
    seq, stats = tmp_path / "f" / "f_####.png", tmp_path / "s.jsonl"
    rc, _ = render(capsys, EDITS, "-o", seq, "--bit-depth", 16, "--quiet")
    assert rc == 0
    folder = tmp_path / "f"
    (folder / "f_0002.png").unlink()
    (folder / "f_0004.png").write_bytes((folder / "f_0004.png").read_bytes()[:200])  # truncated
    iio.imwrite(folder / "f_0006.png", np.zeros((48, 64, 3), np.uint8))  # 8 bits, not 16
    rc, err = render(capsys, EDITS, "-o", seq, "--bit-depth", 16, "--resume", "--stats", stats,
                     "-o", tmp_path / "e.gif")
    assert rc == 0, err
    assert err.splitlines()[-1] == f"wrote {seq}, {tmp_path / 'e.gif'} (10 frame(s), 7 kept from {seq})"
    assert [json.loads(r)["frame"] for r in stats.read_text().splitlines()] == [2, 4, 6]
    everything = images(load(EDITS))
    for k, image in enumerate(everything):
        assert np.array_equal(read_png16(folder / f"f_{k:04d}.png"), to_uint16(image)), k
    frames, _, _ = read_gif(tmp_path / "e.gif")
    assert len(frames) == 10
