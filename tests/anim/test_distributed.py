"""anim.distributed: frame chunks on a local Dask cluster equal the single-process render.

The cluster tests need dask.distributed (``pip install '.[distributed]'``)
and are skipped without it; the install hint is checked either way.
"""

import os
import signal
import sys
from pathlib import Path

import imageio.v3 as iio
import imageio_ffmpeg
import numpy as np
import pytest

from anim.cli import main
from anim.distributed import ChunkJob, render_chunk, render_frames, split_frames
from anim.driver import Driver
from anim.sceneio import load
from anim.outputs.pngio import decode_png16
from anim.outputs.video import to_uint16, to_uint8

ROOT = Path(__file__).resolve().parents[2]
EDITS = ROOT / "tests" / "data" / "anim" / "edits.toml"  # 10 frames at 10 fps, 64 x 48, one edit per frame
SPIN = ROOT / "tests" / "data" / "anim" / "spin.py"  # a scene module with a lambda animator, 4 frames



def memory_frames(scene, start=0, stop=None):
    """The single-process reference: one driver, one full build at ``start``."""
    return [to_uint8(image, scene.view, scene.exposure) for _, image, _ in Driver(scene).frames(start, stop)]


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as c:
        yield c


@pytest.fixture
def client(cluster):
    from distributed import Client

    with Client(cluster) as c:
        yield c


# --------------------------------------------------------------------------
# Without a cluster


@pytest.mark.parametrize("start, stop, workers",
                         [(0, 72, 2), (0, 10, 2), (5, 8, 4), (0, 1, 3), (3, 100, 1), (0, 2400, 2)])
def test_split_frames_covers_the_range_in_order(start, stop, workers):
    bounds = split_frames(start, stop, workers)
    assert bounds[0][0] == start and bounds[-1][1] == stop
    assert all(b == c for (_, b), (c, _) in zip(bounds, bounds[1:]))
    sizes = [b - a for a, b in bounds]
    assert max(sizes) - min(sizes) <= 1 and min(sizes) >= 1
    assert max(sizes) <= 48 and (len(bounds) <= 3 * workers or min(sizes) >= 47)
    assert len(bounds) == 1 or min(sizes) >= 4


def test_split_frames():
    assert split_frames(0, 72, 2) == [(k, k + 12) for k in range(0, 72, 12)]
    assert split_frames(0, 2400, 2) == [(k, k + 48) for k in range(0, 2400, 48)]
    assert split_frames(0, 10, 1, min_chunk=2, max_chunk=3) == [(0, 3), (3, 6), (6, 8), (8, 10)]


def test_render_chunk_in_process_equals_driver():
    result = render_chunk(ChunkJob(str(EDITS), 3, 7))
    assert result.start == 3 and result.names is None
    assert result.frames.dtype == np.uint8 and result.frames.shape == (4, 48, 64, 3)
    assert np.array_equal(result.frames, np.stack(memory_frames(load(EDITS))[3:7]))
    assert [s["frame"] for s in result.stats] == [3, 4, 5, 6]
    assert result.stats[0]["rebuilt"]  # a chunk starts with a full build


def test_render_chunk_with_samples_equals_driver():
    result = render_chunk(ChunkJob(str(EDITS), 3, 5, samples=2))
    assert result.frames.shape == (2, 48, 64, 3)
    assert np.array_equal(result.frames, np.stack(memory_frames(load(EDITS).with_samples(2), 3, 5)))


def test_render_chunk_writes_numbered_pngs_and_sends_what_the_client_needs(tmp_path):
    images = [image for _, image, _ in Driver(load(EDITS)).frames(2, 5)]
    pattern = str(tmp_path / "deep" / "d_{:04d}.png")
    # 16-bit PNGs and a video: the 8-bit frames travel (the PNGs cannot give them back exactly)
    result = render_chunk(ChunkJob(str(EDITS), 2, 5, pngs=(pattern,), bit_depth=16))
    assert result.names == ["d_0002.png", "d_0003.png", "d_0004.png"]
    assert np.array_equal(result.frames, np.stack([to_uint8(i) for i in images]))
    for k, image in zip(range(2, 5), images):
        assert np.array_equal(decode_png16((tmp_path / "deep" / f"d_{k:04d}.png").read_bytes()),
                              to_uint16(image))
    # 8-bit PNGs: the client reads them back; PNGs only (send=False): nothing travels
    assert render_chunk(ChunkJob(str(EDITS), 2, 5, pngs=(pattern,))).frames is None
    assert render_chunk(ChunkJob(str(EDITS), 2, 5, png_dir=str(tmp_path / "f"), pngs=(pattern,),
                                 bit_depth=16, send=False)).frames is None
    assert sorted(p.name for p in (tmp_path / "f").iterdir()) == ["frame_0002.png", "frame_0003.png",
                                                                  "frame_0004.png"]


@pytest.mark.parametrize("flag", [["--workers", "2"], ["--scheduler", "tcp://127.0.0.1:8786"]])
def test_without_dask_the_flags_say_how_to_install_it(monkeypatch, capsys, tmp_path, flag):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    rc = main(["render", str(EDITS), "-o", str(tmp_path / "out.mp4"),
               "--png-dir", str(tmp_path / "frames"), *flag])
    err = capsys.readouterr().err
    assert rc == 2
    assert len(err.splitlines()) == 1
    assert flag[0] in err and "pip install '.[distributed]'" in err and "dask[distributed]" in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("args, fragment", [
    (["-o", "{d}/out.png", "--workers", "2"], "output must be a .mp4"),
    (["-o", "{d}/out.mp4", "--workers", "0"], "--workers must be >= 1"),
    (["-o", "{d}/out.mp4", "--workers", "2", "--scheduler", "x:1"], "not allowed with argument"),
    (["-o", "{d}/out.mp4", "--workers", "2", "--frames", "4:2"], "--frames 4:2"),
    (["-o", "{d}/out.mp4", "--workers", "2", "--png-dir", "{d}/f", "--resume"], "--resume is not supported"),
    (["-o", "{d}/out.mp4", "--scheduler", "x:1", "--max-memory", "1K"], "more than --max-memory"),
])
def test_command_line_mistakes(capsys, tmp_path, args, fragment):
    pytest.importorskip("distributed")  # without it, every one gets the install hint first
    rc = main(["render", str(EDITS), *(a.format(d=tmp_path) for a in args)])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.splitlines()) == 1 and fragment in err, err
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------
# On a local cluster of two worker processes


def test_chunks_equal_the_single_process_render_bit_for_bit(client):
    expected = memory_frames(load(EDITS))
    # chunk starts around the edits: a full build lands on a move, a camera change, a deletion
    bounds = [(0, 2), (2, 6), (6, 7), (7, 10)]
    got = list(render_frames(client, ChunkJob(str(EDITS), 0, 10), bounds=bounds))
    assert [k for k, _, _ in got] == list(range(10))
    assert [st["frame"] for _, _, st in got] == list(range(10))
    for k, frame, _ in got:
        assert frame.dtype == np.uint8 and np.array_equal(frame, expected[k]), f"frame {k}"


def test_scene_module_with_a_lambda_loads_on_the_workers(client):
    expected = memory_frames(load(SPIN))
    got = list(render_frames(client, ChunkJob(str(SPIN), 0, 4), bounds=[(0, 1), (1, 4)]))
    assert len(got) == 4
    for k, frame, _ in got:
        assert np.array_equal(frame, expected[k]), f"frame {k}"


def test_gltf_scene_loads_on_the_workers(client):
    """Each worker reads the glTF file itself (its animators are functions, never pickled)."""
    path = ROOT / "scenes" / "gltf" / "turntable.glb"
    expected = memory_frames(load(path).with_size(64, 48), 0, 6)
    got = list(render_frames(client, ChunkJob(str(path), 0, 6, size=(64, 48)), bounds=[(0, 3), (3, 6)]))
    assert len(got) == 6
    for k, frame, _ in got:
        assert np.array_equal(frame, expected[k]), f"frame {k}"


def test_png_dir_written_by_the_workers(client, tmp_path):
    folder = tmp_path / "frames"
    expected = memory_frames(load(EDITS), 2, 9)
    job = ChunkJob(str(EDITS), 2, 9, png_dir=str(folder))
    got = list(render_frames(client, job, bounds=[(2, 5), (5, 9)]))
    assert sorted(p.name for p in folder.iterdir()) == [f"frame_{k:04d}.png" for k in range(2, 9)]
    for (k, frame, _), want in zip(got, expected):
        assert np.array_equal(frame, want), f"frame {k}"
        assert np.array_equal(iio.imread(folder / f"frame_{k:04d}.png"), want), f"frame {k}"


def test_a_worker_killed_mid_chunk_is_replaced(client, tmp_path):
    marker = tmp_path / "killed"
    pids = set(client.run(os.getpid).values())

    def dying_chunk(job):
        """Render one frame of chunk 5:10, then die, on the first attempt only."""
        if job.start == 5:
            try:
                fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
            except FileExistsError:
                pass
            else:
                os.write(fd, str(os.getpid()).encode())
                os.close(fd)
                render_chunk(ChunkJob(job.scene, job.start, job.start + 1))
                os.kill(os.getpid(), signal.SIGKILL)
        return render_chunk(job)

    expected = memory_frames(load(EDITS))
    got = list(render_frames(client, ChunkJob(str(EDITS), 0, 10), bounds=[(0, 5), (5, 10)],
                             task=dying_chunk))
    assert int(marker.read_text()) in pids  # a worker did die
    assert [k for k, _, _ in got] == list(range(10))
    for k, frame, _ in got:
        assert np.array_equal(frame, expected[k]), f"frame {k}"


def test_command_line_on_a_scheduler(cluster, tmp_path, capsys):
    out, folder, stats = tmp_path / "edits.mp4", tmp_path / "frames", tmp_path / "stats.jsonl"
    rc = main(["render", str(EDITS), "-o", str(out), "--scheduler", cluster.scheduler_address,
               "--png-dir", str(folder), "--stats", str(stats), "--frames", "1:10", "--quiet"])
    assert rc == 0, capsys.readouterr().err
    assert capsys.readouterr().err == ""
    expected = memory_frames(load(EDITS), 1, 10)
    for k, want in enumerate(expected, start=1):
        assert np.array_equal(iio.imread(folder / f"frame_{k:04d}.png"), want), f"frame {k}"
    assert imageio_ffmpeg.count_frames_and_secs(str(out))[0] == 9
    assert len(stats.read_text().splitlines()) == 9


def test_command_line_samples_on_a_scheduler(cluster, tmp_path, capsys):
    """--samples reaches the workers: their frames are the single-process ones."""
    folder = tmp_path / "frames"
    rc = main(["render", str(EDITS), "-o", str(tmp_path / "aa.mp4"), "--samples", "2",
               "--scheduler", cluster.scheduler_address, "--png-dir", str(folder), "--frames", "0:4", "--quiet"])
    assert rc == 0, capsys.readouterr().err
    for k, want in enumerate(memory_frames(load(EDITS).with_samples(2), 0, 4)):
        assert np.array_equal(iio.imread(folder / f"frame_{k:04d}.png"), want), f"frame {k}"


def test_command_line_gif_and_16_bit_pngs_on_a_scheduler(cluster, tmp_path, capsys):
    """Other outputs than an MP4 on the cluster: the workers write the numbered PNGs."""
    gif, seq = tmp_path / "e.gif", tmp_path / "deep" / "d_####.png"
    rc = main(["render", str(EDITS), "-o", str(gif), "-o", str(seq), "--bit-depth", "16",
               "--scheduler", cluster.scheduler_address, "--frames", "3:8", "--quiet"])
    assert rc == 0, capsys.readouterr().err
    images = [image for _, image, _ in Driver(load(EDITS)).frames(3, 8)]
    decoded = iio.imread(gif, index=None)
    assert decoded.shape == (5, 48, 64, 3)
    for k, image in zip(range(3, 8), images):
        png = decode_png16((tmp_path / "deep" / f"d_{k:04d}.png").read_bytes())
        assert np.array_equal(png, to_uint16(image)), f"frame {k}"
        if len(np.unique(to_uint8(image).reshape(-1, 3), axis=0)) <= 256:
            assert np.array_equal(decoded[k - 3], to_uint8(image)), f"frame {k}"


def test_command_line_starts_a_local_cluster(tmp_path, capsys):
    pytest.importorskip("distributed")
    out = tmp_path / "edits.mp4"
    rc = main(["render", str(EDITS), "-o", str(out), "--workers", "2"])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert err.splitlines()[-1] == f"wrote {out} (10 frame(s))"
    assert imageio_ffmpeg.count_frames_and_secs(str(out))[0] == 10
    assert sorted(p.name for p in tmp_path.iterdir()) == ["edits.mp4"]


def test_when_the_cluster_gives_up_nothing_is_replaced(monkeypatch, capsys, tmp_path):
    """dask's KilledWorker: one line, exit status 1, no video, the previous statistics kept."""
    distributed = pytest.importorskip("distributed")
    import anim.distributed as d

    class Client:
        def close(self):
            pass

    def frames(client, job, bounds=None):
        yield 0, np.zeros((48, 64, 3), np.uint8), {"frame": 0}
        raise distributed.KilledWorker("render_chunk", "tcp://worker", 2)

    monkeypatch.setattr(d, "_connect", lambda cluster: (Client(), None, 2))
    monkeypatch.setattr(d, "render_frames", frames)
    (tmp_path / "s.jsonl").write_text("previous\n")
    rc = main(["render", str(EDITS), "-o", str(tmp_path / "x.mp4"), "--workers", "2",
               "--stats", str(tmp_path / "s.jsonl"), "--quiet"])
    assert rc == 1
    assert capsys.readouterr().err == ("error: --workers: every worker that ran one of the chunks died "
                                       "(dask's KilledWorker); no video written\n")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.jsonl"]
    assert (tmp_path / "s.jsonl").read_text() == "previous\n"
