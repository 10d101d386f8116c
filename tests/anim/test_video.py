"""anim.outputs.video: MP4 and PNG output, checked by what a reader decodes."""

import os

import imageio.v3 as iio
import numpy as np
import pytest

from anim.outputs.pngio import decode_png16, encode_png16
from anim.outputs.video import (GifWriter, OutputPathError, PngSequenceWriter, VideoWriter, check_writable,
                        even_size, sequence_pattern, to_uint16, to_uint8, write_png)
from conftest import read_video

W, H = 64, 48


def frames(n, width=W, height=H):
    """Flat grey frames 0, 20, 40, ... with a white right half, so padding is visible."""
    out = []
    for k in range(n):
        f = np.full((height, width, 3), 20 * k, np.uint8)
        f[:, width // 2:] = 255
        out.append(f)
    return out


def leftovers(folder):
    return sorted(n for n in os.listdir(folder) if ".partial-" in n or ".probe-" in n)


def test_mp4_frame_count_size_and_fps(tmp_path):
    out = tmp_path / "clip.mp4"
    with VideoWriter(out, 24, W, H) as writer:
        for f in frames(5):
            writer.write(f)
    assert writer.note is None
    meta, decoded = read_video(out)
    assert len(decoded) == 5
    assert meta["size"] == (W, H) and decoded[0].shape == (H, W, 3)
    assert meta["fps"] == 24.0
    # yuv420p H.264 is lossy: compare flat regions loosely.
    for k, f in enumerate(decoded):
        assert abs(float(f[:, : W // 2 - 4].mean()) - 20 * k) < 3
    assert leftovers(tmp_path) == []


def test_fractional_fps(tmp_path):
    out = tmp_path / "ntsc.mp4"
    with VideoWriter(out, 30000 / 1001, W, H) as writer:
        for f in frames(3):
            writer.write(f)
    meta, decoded = read_video(out)
    assert len(decoded) == 3 and meta["fps"] == pytest.approx(29.97, abs=0.01)


def test_odd_size_is_padded_with_edge_pixels(tmp_path, capsys):
    out = tmp_path / "odd.mp4"
    w, h = 63, 47
    assert even_size(w, h)[:2] == (64, 48)
    with VideoWriter(out, 12, w, h) as writer:
        for f in frames(3, w, h):
            writer.write(f)
    assert "63x47" in writer.note and "64x48" in writer.note
    assert "odd side" in capsys.readouterr().err
    meta, decoded = read_video(out)
    assert len(decoded) == 3 and meta["size"] == (64, 48) and meta["fps"] == 12.0
    last = decoded[0]
    assert last[:, 63].mean() > 250  # the replicated white right edge, not black or scaled
    assert abs(float(last[47, :20].mean()) - 0) < 3  # the replicated bottom row of the dark half


def test_quiet_prints_no_note(tmp_path, capsys):
    VideoWriter(tmp_path / "odd.mp4", 12, 63, 48, quiet=True).close()
    assert capsys.readouterr().err == ""


def test_exception_leaves_no_file(tmp_path):
    out = tmp_path / "broken.mp4"
    with pytest.raises(RuntimeError, match="render failed"):
        with VideoWriter(out, 24, W, H) as writer:
            for f in frames(2):
                writer.write(f)
            raise RuntimeError("render failed")
    assert not out.exists()
    assert leftovers(tmp_path) == []


def test_keep_finalises_frames_written_so_far(tmp_path):
    out = tmp_path / "interrupted.mp4"
    with pytest.raises(KeyboardInterrupt):
        with VideoWriter(out, 24, W, H) as writer:
            try:
                for k, f in enumerate(frames(10)):
                    writer.write(f)
                    if k == 2:
                        raise KeyboardInterrupt  # what Ctrl-C looks like to the driver
            except KeyboardInterrupt:
                assert writer.close(keep=True) == out
                raise
    meta, decoded = read_video(out)
    assert len(decoded) == 3 and meta["size"] == (W, H)
    assert leftovers(tmp_path) == []


def test_no_frames_no_file(tmp_path):
    out = tmp_path / "empty.mp4"
    writer = VideoWriter(out, 24, W, H)
    assert writer.close() is None
    assert os.listdir(tmp_path) == []


def test_existing_target_replaced_only_on_success(tmp_path):
    out = tmp_path / "clip.mp4"
    out.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with VideoWriter(out, 24, W, H) as writer:
            writer.write(frames(1)[0])
            raise RuntimeError
    assert out.read_bytes() == b"old"
    with VideoWriter(out, 24, W, H) as writer:
        writer.write(frames(1)[0])
    assert len(read_video(out)[1]) == 1


@pytest.mark.parametrize("frame, message", [
    (np.zeros((H, W, 3), np.float32), "uint8"),
    (np.zeros((W, H, 3), np.uint8), "shape"),
])
def test_bad_frames_are_rejected(tmp_path, frame, message):
    with pytest.raises(ValueError, match=message):
        with VideoWriter(tmp_path / "x.mp4", 24, W, H) as writer:
            writer.write(frame)
    assert os.listdir(tmp_path) == []


def test_check_writable(tmp_path):
    assert check_writable(tmp_path / "ok.mp4") == tmp_path / "ok.mp4"
    assert check_writable(tmp_path / "ok.MP4")
    with pytest.raises(OutputPathError, match=r"out\.avi: output must be a \.mp4 file"):
        check_writable(tmp_path / "out.avi")
    with pytest.raises(OutputPathError, match="does not exist"):
        check_writable(tmp_path / "missing" / "out.mp4")
    (tmp_path / "file").write_text("")
    with pytest.raises(OutputPathError, match="is not a folder"):
        check_writable(tmp_path / "file" / "out.mp4")
    (tmp_path / "dir.mp4").mkdir()
    with pytest.raises(OutputPathError, match="is a folder"):
        check_writable(tmp_path / "dir.mp4")
    with pytest.raises(OutputPathError, match="does not exist"):
        VideoWriter(tmp_path / "missing" / "out.mp4", 24, W, H)
    assert leftovers(tmp_path) == []
    assert isinstance(OutputPathError("x"), ValueError)


@pytest.mark.skipif(os.name != "posix" or os.geteuid() == 0,
                    reason="root can write to read-only folders")
def test_check_writable_read_only_folder(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o555)
    try:
        with pytest.raises(OutputPathError, match="not writable"):
            check_writable(ro / "out.mp4")
    finally:
        ro.chmod(0o755)


def test_to_uint8_rounds_exactly():
    c = np.array([-0.5, 0.0, 0.5 / 255, 1.5 / 255, 0.5, 1.0 / 3.0, 254.5 / 255, 1.0, 7.0, np.nan])
    got = to_uint8(c)
    assert got.dtype == np.uint8
    expected = [round(min(max(x, 0.0), 1.0) * 255) if x == x else 0 for x in c.tolist()]
    assert got.tolist() == expected
    # float32 input: the product is exact in float64, so the same rule holds
    c32 = np.random.default_rng(1).random((48, 64, 3), dtype=np.float32)
    ref = np.array([round(float(x) * 255) for x in c32.ravel()], np.uint8).reshape(c32.shape)
    assert np.array_equal(to_uint8(c32), ref)


def test_a_tall_image_converts_as_each_value_does():
    """Images taller than a conversion chunk: each value by the format's rule
    (docs/scene-format.md "Colour management"), written out one by one."""
    import math

    c = np.random.default_rng(2).normal(0.4, 0.6, (150, 9, 3)).astype(np.float32)
    c[3, 4, 1] = np.nan

    def srgb(x):
        x = min(max(x * 2.0, 0.0), 1.0)  # exposure 1 EV
        return 12.92 * x if x <= 0.0031308 else 1.055 * math.pow(x, 1 / 2.4) - 0.055

    e = [srgb(float(x)) if x == x else math.nan for x in c.ravel()]
    ref8 = [round(min(max(v, 0.0), 1.0) * 255) if v == v else 0 for v in e]
    ref16 = [round(min(max(v, 0.0), 1.0) * 65535) if v == v else 0 for v in e]
    assert to_uint8(c, "srgb", 1.0).ravel().tolist() == ref8
    assert to_uint16(c, "srgb", 1.0).ravel().tolist() == ref16


def test_write_png_roundtrip_and_atomic(tmp_path):
    img = np.random.default_rng(0).integers(0, 256, (H, W, 3), dtype=np.uint8)
    out = write_png(tmp_path / "f.png", img)
    assert np.array_equal(iio.imread(out), img)
    assert leftovers(tmp_path) == []
    with pytest.raises(ValueError, match="uint8"):
        write_png(tmp_path / "g.png", img.astype(np.float64))
    assert sorted(os.listdir(tmp_path)) == ["f.png"]


def test_png_sequence(tmp_path):
    folder = tmp_path / "seq"
    with PngSequenceWriter(folder) as writer:
        for f in frames(3):
            writer.write(f)
    assert sorted(os.listdir(folder)) == ["frame_0000.png", "frame_0001.png", "frame_0002.png"]
    assert np.array_equal(iio.imread(folder / "frame_0002.png"), frames(3)[2])


# --------------------------------------------------------------------------
# WebM, GIF, 16-bit PNG (issue 16)


def test_webm_frame_count_size_fps_and_odd_sides(tmp_path, capsys):
    out = tmp_path / "clip.webm"
    with VideoWriter(out, 12, 63, 47, crf=10) as writer:
        for f in frames(4, 63, 47):
            writer.write(f)
    assert writer.codec == "libvpx-vp9" and writer.note is None and capsys.readouterr().err == ""
    meta, decoded = read_video(out)
    assert meta["codec"] == "vp9" and len(decoded) == 4 and meta["size"] == (63, 47)
    assert meta["fps"] == 12.0
    for k, f in enumerate(decoded):
        assert abs(float(f[:, :20].mean()) - 20 * k) < 3
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("name, crf, message", [("x.mp4", 52, r"crf for H\.264 must be in 0\.\.51"),
                                                ("x.webm", -1, r"crf for VP9 must be in 0\.\.63")])
def test_video_crf_range(tmp_path, name, crf, message):
    with pytest.raises(ValueError, match=message):
        VideoWriter(tmp_path / name, 24, W, H, crf=crf)


def test_gif_writer(tmp_path):
    out = tmp_path / "clip.gif"
    with GifWriter(out, 10, W, H) as writer:
        for f in frames(3):
            writer.write(f)
    decoded = iio.imread(out, index=None)
    assert decoded.shape == (3, H, W, 3)
    assert all(np.array_equal(d, f) for d, f in zip(decoded, frames(3)))  # two colours: exact
    assert [iio.immeta(out, index=k)["duration"] for k in range(3)] == [100, 100, 100]
    assert leftovers(tmp_path) == []


def test_gif_of_many_colours_is_quantised(tmp_path):
    rng = np.random.default_rng(3)
    f = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
    with GifWriter(tmp_path / "noise.gif", 5, W, H) as writer:
        writer.write(f)
    decoded = iio.imread(tmp_path / "noise.gif", index=None)
    assert decoded.shape == (1, H, W, 3) and np.abs(decoded[0].astype(int) - f).mean() < 24


def test_gif_exception_leaves_no_file(tmp_path):
    (tmp_path / "keep.gif").write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with GifWriter(tmp_path / "keep.gif", 10, W, H) as writer:
            writer.write(frames(1)[0])
            raise RuntimeError
    assert (tmp_path / "keep.gif").read_bytes() == b"old" and leftovers(tmp_path) == []
    assert GifWriter(tmp_path / "empty.gif", 10, W, H).close() is None
    assert sorted(os.listdir(tmp_path)) == ["keep.gif"]


def test_to_uint16_rounds_exactly():
    c = np.array([-0.5, 0.0, 0.5 / 65535, 1.5 / 65535, 0.5, 1.0 / 3.0, 1.0, 7.0, np.nan])
    expected = [round(min(max(x, 0.0), 1.0) * 65535) if x == x else 0 for x in c.tolist()]
    assert to_uint16(c).dtype == np.uint16 and to_uint16(c).tolist() == expected


def test_png16_roundtrip(tmp_path):
    img = np.random.default_rng(0).integers(0, 65536, (H, W, 3), dtype=np.uint16)
    out = write_png(tmp_path / "deep.png", img)
    data = out.read_bytes()
    assert data[24:26] == bytes([16, 2])  # IHDR: 16 bits, RGB
    assert np.array_equal(decode_png16(data), img)
    assert iio.imread(out).shape == (H, W, 3)  # Pillow reads it too (as 8 bits)
    assert decode_png16(data[: len(data) // 2]) is None  # truncated
    assert decode_png16(b"not a png") is None
    assert decode_png16(iio.imwrite("<bytes>", img.astype(np.uint8), extension=".png")) is None  # 8-bit
    assert leftovers(tmp_path) == []


def test_png16_reads_rows_filtered_none_and_up():
    import struct
    import zlib

    img = np.random.default_rng(1).integers(0, 65536, (3, 4, 3), dtype=np.uint16)
    raw = img.astype(">u2").view(np.uint8).reshape(3, 24)
    up = raw.copy()
    up[1:] -= raw[:-1]
    rows = np.concatenate([np.array([[0], [2], [2]], np.uint8), np.vstack([raw[0], up[1:]])], axis=1)
    data = encode_png16(img)
    ihdr_end = 8 + 25
    idat = zlib.compress(rows.tobytes())
    chunk = struct.pack(">I", len(idat)) + b"IDAT" + idat + struct.pack(">I", zlib.crc32(b"IDAT" + idat))
    other = data[:ihdr_end] + chunk + data[-12:]
    assert np.array_equal(decode_png16(other), img)


@pytest.mark.parametrize("name, pattern", [
    ("f_####.png", "f_{:04d}.png"), ("#.png", "{:01d}.png"), ("still.png", None),
    ("a{b}_##.png", "a{{b}}_{:02d}.png"),
])
def test_sequence_pattern(name, pattern):
    assert sequence_pattern(name) == pattern
    if pattern:
        assert pattern.format(7) == name.replace("#" * name.count("#"), f"{7:0{name.count('#')}d}")


def test_sequence_pattern_one_run():
    with pytest.raises(OutputPathError, match="one run of #"):
        sequence_pattern("f_##_##.png")


def test_png_sequence_with_a_pattern(tmp_path):
    with PngSequenceWriter(tmp_path / "seq", sequence_pattern("x_##.png"), start=98) as writer:
        for f in frames(3):
            writer.write(f)
    assert sorted(os.listdir(tmp_path / "seq")) == ["x_100.png", "x_98.png", "x_99.png"]
