"""Frame chunks on a Dask cluster, assembled in order (``--workers N`` / ``--scheduler ADDRESS``).

The frames ``start..stop-1`` are split into contiguous chunks.  Each chunk
is one task: it loads the scene itself from its path (scene modules may hold
lambdas, so the ``Scene`` is never pickled), builds a :class:`~anim.driver.Driver`,
renders its chunk incrementally after a full build at its first frame, and
returns the frames losslessly as uint8 (``to_uint8``: what video and GIF
take), or writes the numbered PNGs (``-o f_####.png``, ``--png-dir``, 8 or
16 bits) into folders every worker can reach and returns only their names.
Nothing travels that the client does not write: 8-bit PNGs are read back
from the folder for a video, a chunk of 16-bit PNGs sends its uint8
frames, a render to PNGs only sends none.
Incremental frames equal full rebuilds bit for bit, so where a chunk starts
does not change any pixel: the video equals the single-process render.

The client submits every chunk, then yields frames in index order as the
chunks complete, holding chunks that finish early until their turn.  A task
that raises is retried (``retries=2``); a task whose worker dies is re-run
elsewhere by the scheduler.

dask is optional (``pip install '.[distributed]'``): it is imported only
when a cluster is asked for.

:func:`render_cluster` is the command line's path (``--workers N`` /
``--scheduler ADDRESS``): it takes the checked
:class:`~anim.request.RenderRequest` and feeds the frames, in order, to the
same :class:`~anim.outputs.sink.FrameSink` as the local loop.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from anim.request import INSTALL_HINT, Overrides, UsageError, apply_overrides
from anim.outputs.sink import FrameSink
from anim.outputs.video import to_uint16, to_uint8
from engine.render import DEFAULT_HIT_TEST

__all__ = ["ChunkJob", "ChunkResult", "ClusterError", "INSTALL_HINT", "render_chunk",
           "render_cluster", "render_frames", "split_frames"]

CHUNKS_PER_WORKER = 3  # a few per worker, so a slow or restarted worker does not hold up the end
MIN_CHUNK = 4  # frames; each chunk pays one full build at its first frame
MAX_CHUNK = 48  # frames: a lost chunk costs little to redo, and the first frames arrive early
CHUNK_BYTES = 256 * 2**20  # at most this much uint8 frames per chunk, in a worker and in transit
RETRIES = 2


class ClusterError(RuntimeError):
    """The cluster could not finish the render (exit status 1)."""


@dataclass(frozen=True)
class ChunkJob:
    """What one task renders: everything a worker needs, nothing it cannot load itself.

    Parameters
    ----------
    scene : str
        Absolute path of the ``.toml`` or ``.py`` scene, the same on every worker.
    start, stop : int
        Frames ``start..stop-1``.
    size : (int, int) or None
        ``--size`` (width, height), overriding the camera's.
    guard_band : float or None
        ``--guard-band``, overriding the scene's.
    full : bool
        Rebuild the store every frame.
    hit_test : {"paper", "surfel"}
    png_dir : str or None
        Write the frames as ``png_dir/frame_0000.png``, ... instead of returning them.
    threads : int or None
        Threads for numba's parallel kernels in this task (``numba.set_num_threads``,
        at most what the worker started with); None leaves the worker's setting.
    pngs : tuple of str
        More numbered PNG outputs, each an absolute path whose file name is a
        ``str.format`` pattern of the frame index (``/data/frames/f_{:04d}.png``).
    bit_depth : {8, 16}
        Of the PNGs written.
    send : bool
        The client needs the frames' pixels (it writes a video or a GIF);
        False: return only the PNG names.
    samples : int or None
        ``--samples``, overriding the camera's.
    view : {"raw", "srgb"} or None
        ``--view``, overriding the scene's.
    exposure : float or None
        ``--exposure``, overriding the scene's.
    """

    scene: str
    start: int
    stop: int
    size: tuple[int, int] | None = None
    guard_band: float | None = None
    full: bool = False
    hit_test: str = DEFAULT_HIT_TEST
    png_dir: str | None = None
    threads: int | None = None
    pngs: tuple[str, ...] = ()
    bit_depth: int = 8
    send: bool = True
    samples: int | None = None
    view: str | None = None
    exposure: float | None = None

    @property
    def overrides(self) -> Overrides:
        """``size``, ``samples``, ``guard_band``, ``view`` and ``exposure``, as
        :func:`anim.request.apply_overrides` takes them."""
        return Overrides(self.size, self.samples, self.guard_band, self.view, self.exposure)

    @property
    def sequences(self) -> tuple[str, ...]:
        """Every numbered PNG output as a path pattern, ``png_dir``'s first."""
        alias = (str(Path(self.png_dir) / "frame_{:04d}.png"),) if self.png_dir else ()
        return alias + tuple(self.pngs)


@dataclass
class ChunkResult:
    """A rendered chunk.

    Attributes
    ----------
    start : int
        Index of its first frame.
    frames : ndarray of shape (n, H, W, 3), uint8, or None
        The frames, or None when the client reads them back from the first
        numbered PNG folder (8-bit) or does not need them (``send=False``).
    names : list of str or None
        The file names in the first numbered PNG folder, in frame order.
    stats : list of dict
        ``FrameStats.as_dict()`` per frame.
    """

    start: int
    frames: np.ndarray | None
    names: list[str] | None
    stats: list[dict]


def render_chunk(job: ChunkJob) -> ChunkResult:
    """Render one chunk (runs on a worker)."""
    from anim.driver import Driver
    from anim.outputs.video import PngSequenceWriter

    if job.threads:
        import numba

        numba.set_num_threads(min(job.threads, numba.config.NUMBA_NUM_THREADS))
    scene = apply_overrides(job.scene, job.overrides)
    driver = Driver(scene, full=job.full, hit_test=job.hit_test)
    pngs = [PngSequenceWriter(Path(seq).parent, Path(seq).name, start=job.start, srgb=scene.view == "srgb")
            for seq in job.sequences]
    # 8-bit PNGs hold the frames exactly: the client reads them back instead
    send = job.send and not (pngs and job.bit_depth == 8)
    frames, names, stats = [], [], []
    for _, image, st in driver.frames(job.start, job.stop):
        frame = to_uint8(image, scene.view, scene.exposure)
        deep = to_uint16(image, scene.view, scene.exposure) if pngs and job.bit_depth == 16 else frame
        for i, seq in enumerate(pngs):
            written = seq.write(deep)
            if i == 0:
                names.append(written.name)
        if send:
            frames.append(frame)
        stats.append(st.as_dict())
    return ChunkResult(job.start, np.stack(frames) if send else None, names if pngs else None,
                       stats)


def split_frames(start: int, stop: int, workers: int, *, per_worker: int = CHUNKS_PER_WORKER,
                 min_chunk: int = MIN_CHUNK, max_chunk: int = MAX_CHUNK) -> list[tuple[int, int]]:
    """Contiguous half-open chunks covering ``start..stop-1``, in order.

    About ``per_worker`` chunks per worker, more if a chunk would exceed
    ``max_chunk`` frames, fewer if it would be under ``min_chunk``; sizes
    differ by at most one.
    """
    n = stop - start
    parts = max(workers * per_worker, -(-n // max_chunk))
    parts = max(1, min(parts, n // max(1, min_chunk)))
    size, extra = divmod(n, parts)
    bounds, a = [], start
    for i in range(parts):
        b = a + size + (i < extra)
        bounds.append((a, b))
        a = b
    return bounds


def render_frames(client, job: ChunkJob, *, workers: int | None = None, bounds=None,
                  task=render_chunk):
    """Yield ``(k, frame, stats)`` for frames ``job.start..job.stop-1`` in order.

    Parameters
    ----------
    client : distributed.Client
    job : ChunkJob
        The whole range; it is split with :func:`split_frames`.
    workers : int, optional
        Worker threads to plan the chunks for (default: the cluster's now).
    bounds : list of (int, int), optional
        The chunks, contiguous and in order (default :func:`split_frames`).
    task : callable
        ``ChunkJob -> ChunkResult``, run on the workers (tests wrap
        :func:`render_chunk` to kill a worker).

    Yields
    ------
    k : int
    frame : ndarray of shape (H, W, 3), uint8, or None
        Read back from the first numbered PNG folder when the workers wrote
        8-bit PNGs there; None when ``job.send`` is False.
    stats : dict

    Notes
    -----
    Closing the generator early cancels the chunks not yet received.
    """
    from distributed import as_completed

    if bounds is None:
        if workers is None:
            workers = max(1, sum(client.nthreads().values()))
        bounds = split_frames(job.start, job.stop, workers)
    pending = {a: client.submit(task, replace(job, start=a, stop=b), pure=False, retries=RETRIES)
               for a, b in bounds}
    done: dict[int, ChunkResult] = {}  # finished early, waiting for their turn
    try:
        arrivals = as_completed(list(pending.values()), with_results=True)
        for a, b in bounds:
            while a not in done:
                _, result = next(arrivals)
                pending.pop(result.start).release()  # its copy on the worker is no longer needed
                done[result.start] = result
            result = done.pop(a)
            for i, st in enumerate(result.stats):
                if result.frames is not None:
                    frame = result.frames[i]
                elif job.send:
                    frame = _read_png(Path(job.sequences[0]).parent / result.names[i])
                else:
                    frame = None
                yield a + i, frame, st
    finally:
        if pending:
            client.cancel(list(pending.values()))


def _read_png(path: Path) -> np.ndarray:
    import imageio.v3 as iio

    return np.asarray(iio.imread(path))


def _connect(cluster):
    """(client, local cluster or None, workers or None) for ``--workers N`` or ``--scheduler ADDRESS``."""
    from distributed import Client, LocalCluster

    if cluster.scheduler:
        try:
            client = Client(cluster.scheduler, timeout="10s")
        except (OSError, TimeoutError) as exc:
            raise UsageError(f"--scheduler {cluster.scheduler}: cannot connect ({exc})") from None
        return client, None, None
    # silence_logs: Dask's warnings (a task cancelled by Ctrl-C, a worker restarted)
    # would interleave with the progress bar; the render handles them.
    local = LocalCluster(n_workers=cluster.workers, threads_per_worker=1, processes=True,
                         dashboard_address=":0", silence_logs=logging.ERROR)
    return Client(local), local, cluster.workers


def render_cluster(request) -> int:
    """Render ``request`` (video, GIF or numbered PNGs, its ``cluster`` set) in chunks on Dask.

    Parameters
    ----------
    request : anim.request.RenderRequest
        Checked: its scene loaded, its outputs writable, its memory estimated.

    Returns
    -------
    int
        The exit status: 0, or 130 after Ctrl-C (the frames so far are kept).

    Raises
    ------
    UsageError
        ``--scheduler``: the cluster cannot be reached.
    ClusterError
        Every worker that ran one of the chunks died; no video is written.
    """
    out = request.outputs
    png_dir = str(Path(out.png_dir).resolve()) if out.png_dir else None
    pngs = tuple(str(t.path.parent.resolve() / t.pattern) for t in out.targets if t.kind == "pngs")
    send = any(t.kind in ("mp4", "webm", "gif") for t in out.targets)
    job = ChunkJob(request.scene_path, request.start, request.stop, request.size,
                   request.guard_band, request.full, request.hit_test, png_dir,
                   request.threads or request.cluster.threads, pngs, out.bit_depth, send,
                   request.samples, request.view, request.exposure)
    client, local, workers = _connect(request.cluster)
    try:
        if workers is None:
            workers = max(1, sum(client.nthreads().values()))
        camera = request.scene.camera
        frame_bytes = 3 * camera.width * camera.height
        max_chunk = max(MIN_CHUNK, min(MAX_CHUNK, CHUNK_BYTES // frame_bytes))
        bounds = split_frames(job.start, job.stop, workers, max_chunk=max_chunk)
        sink = FrameSink(request, source_writes_pngs=True)
        frames = _cluster_frames(render_frames(client, job, bounds=bounds), request.cluster.flag)
        # the client only waits for the chunks: Ctrl-C stops the wait at once
        return sink.run(frames, stop_waiting=True)
    finally:
        client.close()
        if local is not None:
            local.close()


def _cluster_frames(frames, flag: str):
    """``frames`` (from :func:`render_frames`) with dask's KilledWorker as a ClusterError."""
    from distributed import KilledWorker

    try:
        yield from frames
    except KilledWorker:  # the scheduler gave up on a chunk
        raise ClusterError(f"{flag}: every worker that ran one of the chunks died "
                           f"(dask's KilledWorker); no video written") from None
