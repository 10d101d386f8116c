"""The render request: ``python -m anim render ...`` parsed and checked once.

:meth:`RenderRequest.from_args` turns the command line into one immutable
:class:`RenderRequest`: the scene loaded (with ``--size`` and
``--guard-band`` applied), the frame range, the outputs, the memory
estimate checked, the cluster settings.  Every user mistake is found here,
before any frame is rendered, and raised as :class:`UsageError`,
:class:`anim.video.OutputPathError` or :class:`engine.loader.SceneError`
(one line each; the command line prints it and exits with status 2).  Both
render paths take the request: the local frame loop (:mod:`anim.cli`) and
the Dask chunks (:mod:`anim.distributed`); their outputs go through
:class:`anim.sink.FrameSink`.

The checks run in a fixed order, so that of several mistakes the same one
is reported as before: ``--frame`` with an MP4, the cluster flags, the
output path, ``--guard-band``, ``--size``, the scene, the frame range,
``--resume``, the memory, ``--stats``, and last the PNG folder, which is
created (creating it is the only sure test that it can be written).
"""

from __future__ import annotations

import argparse
import os
import re
from dataclasses import dataclass, replace
from pathlib import Path

from anim.video import PngSequenceWriter, check_writable
from engine.render import DEFAULT_HIT_TEST, HIT_TESTS
from engine.scene import Scene

__all__ = ["Cluster", "INSTALL_HINT", "Outputs", "RenderRequest", "UsageError", "build_parser",
           "check_memory", "parse_frames", "parse_size"]

INSTALL_HINT = ("needs dask.distributed, which is not installed: "
                "pip install '.[distributed]' (or pip install 'dask[distributed]')")
STATS_SUFFIXES = (".jsonl", ".json", ".txt")


class UsageError(ValueError):
    """A command-line mistake (exit status 2)."""


def parse_size(text: str, option: str = "--size", error: type[Exception] = None,
               limit: int = 16384) -> tuple[int, int]:
    """``"WxH"`` -> (w, h), each in 1..limit; else ``error`` (default
    :class:`UsageError`) with a one-line message naming ``option``.  The one
    parser of sizes for every command-line tool of the project
    (``tools._common.parse_size`` raises the tools' error with it)."""
    error = UsageError if error is None else error
    m = re.fullmatch(r"([0-9]+)[xX]([0-9]+)", text)
    if m is None:
        raise error(f"{option} must look like WIDTHxHEIGHT (for example 640x480), got {text!r}")
    w, h = int(m.group(1)), int(m.group(2))
    if not (1 <= w <= limit and 1 <= h <= limit):
        raise error(f"{option} sides must be in 1..{limit}, got {text!r}")
    return w, h


def parse_frames(text: str, count: int) -> tuple[int, int]:
    """``--frames A:B`` (either end may be empty) -> (a, b) with 0 <= a < b <= count."""
    try:
        a, b = text.split(":")
        a = int(a) if a.strip() else 0
        b = int(b) if b.strip() else count
    except ValueError:
        raise UsageError(f"--frames must look like A:B (frame indices, half-open), got {text!r}") from None
    if not (0 <= a < b <= count):
        raise UsageError(f"--frames {text}: need 0 <= A < B <= {count} (the scene has {count} frames)")
    return a, b


def check_memory(scene: Scene, a: int, b: int, max_memory: str | None) -> None:
    """Refuse (UsageError) when frames a..b-1 of ``scene`` are estimated to need
    more memory than ``max_memory`` ("2G", "500M", "none"; None: half the
    physical memory).  See engine/budget.py for the estimate."""
    from anim.timeline import Timeline
    from engine.budget import estimate_memory, format_size, physical_memory
    from engine.budget import parse_size as parse_bytes

    if max_memory is not None and max_memory.strip().lower() in ("none", "off"):
        return
    if max_memory is None:
        limit, what = physical_memory(), "half the physical memory"
        if limit is None:
            return
        limit //= 2
    else:
        try:
            limit, what = parse_bytes(max_memory), "--max-memory"
        except ValueError as exc:
            raise UsageError(f"--max-memory must be a size like 2G or 500M, {exc}") from None
    timeline = Timeline(scene)
    # a few frames across the range and those at key times (where eased fields peak)
    ks = {a, b - 1, *(a + (b - 1 - a) * i // 8 for i in range(9))}
    for keyed in (scene.camera, *scene.surfaces, *scene.lights):
        ks.update(min(max(round(key.time * scene.fps), a), b - 1) for key in keyed.keys)
    ks = sorted(ks)
    ks = ks[:: max(1, len(ks) // 32)]
    worst = max((estimate_memory(timeline.at(scene.frame_time(k))) for k in ks),
                key=lambda e: e.total)
    if worst.total > limit:
        sid, mesh = worst.largest_mesh
        largest = f', most of it surface "{sid}"' if mesh > worst.meshes / 2 and mesh > worst.store else ""
        raise UsageError(
            f"the render needs about {format_size(worst.total)} (store of "
            f"{worst.store_width}x{worst.store_height} pixels, {worst.points} points: "
            f"{format_size(worst.store)}; meshes {format_size(worst.meshes)}{largest}), more than "
            f"{what} ({format_size(limit)}); render smaller with --size, lower the surfaces' "
            f"resolution or raise --max-memory")


class _Parser(argparse.ArgumentParser):
    """argparse, with its mistakes on one line like every other error here (no usage block)."""

    def error(self, message):
        self.exit(2, f"error: {self.prog}: {message} (see {self.prog} --help)\n")


def build_parser(description: str | None = None) -> argparse.ArgumentParser:
    """The parser of ``python -m anim``: one sub-command, ``render``."""
    p = _Parser(prog="python -m anim", description=description)
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("render", help="render a scene to PNG or MP4")
    r.add_argument("scene", help="a .toml scene file or a .py scene module")
    r.add_argument("-o", "--output", required=True, help="out.png (one frame) or out.mp4")
    r.add_argument("--frame", type=int, help="frame index for a PNG (default 0), PNG only")
    r.add_argument("--frames", help="A:B, frame indices to render (half-open), MP4 only")
    r.add_argument("--size", help="WIDTHxHEIGHT, overrides the camera's")
    r.add_argument("--full", action="store_true", help="rebuild the store every frame (reference path)")
    r.add_argument("--hit-test", choices=sorted(HIT_TESTS), default=DEFAULT_HIT_TEST)
    r.add_argument("--guard-band", type=float, help="fraction of the image beyond each side, in [0, 1]")
    r.add_argument("--png-dir", help="also write every frame as DIR/frame_0000.png, ...")
    r.add_argument("--stats", help="write per-frame statistics as JSON lines to this file")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--max-memory", metavar="SIZE",
                   help="refuse to render when the estimated memory exceeds SIZE (2G, 500M, "
                        "or none; default half the physical memory)")
    r.add_argument("--resume", action="store_true",
                   help="with --png-dir: keep the frames already there (those that decode at the "
                        "right size) and render only the rest; resumed frames get no --stats row")
    cluster = r.add_mutually_exclusive_group()  # MP4 frame chunks on Dask (docs/distributed.md)
    cluster.add_argument("--workers", type=int, metavar="N",
                         help="render on a local Dask cluster of N worker processes")
    cluster.add_argument("--scheduler", metavar="ADDRESS",
                         help="render on the Dask cluster at this address (host:port)")
    return p


@dataclass(frozen=True)
class Outputs:
    """Where the frames go.

    Attributes
    ----------
    path : Path
        ``.png`` (one frame) or ``.mp4``, checked writable.
    png_dir : str or None
        ``--png-dir`` as given (messages name it so); the folder exists.
    stats : Path or None
        ``--stats``: JSON lines, one per rendered frame; its folder is writable.
    resume : bool
        Keep the frames already in ``png_dir`` that decode at the right size.
    quiet : bool
        No progress bar, no closing message, no odd-size note.
    """

    path: Path
    png_dir: str | None = None
    stats: Path | None = None
    resume: bool = False
    quiet: bool = False

    @property
    def is_png(self) -> bool:
        return self.path.suffix.lower() == ".png"


@dataclass(frozen=True)
class Cluster:
    """``--workers N`` (a local Dask cluster) or ``--scheduler ADDRESS``: exactly one is set."""

    workers: int | None = None
    scheduler: str | None = None

    @property
    def flag(self) -> str:
        """The option that asked for the cluster, for messages."""
        return "--workers" if self.workers is not None else "--scheduler"

    @property
    def threads(self) -> int | None:
        """numba threads per task: on a local cluster, N workers share the
        machine's cores instead of each using all of them; None on a remote one."""
        return max(1, (os.cpu_count() or 1) // self.workers) if self.workers else None


@dataclass(frozen=True)
class RenderRequest:
    """One render, as the command line asked for it, checked.

    Attributes
    ----------
    scene_path : str
        Absolute path of the scene file (workers load it themselves).
    scene : Scene
        The loaded scene, ``size`` and ``guard_band`` applied.
    frames : range
        The frame indices to render, in order.
    outputs : Outputs
    size : (int, int) or None
        ``--size`` (width, height).
    guard_band : float or None
        ``--guard-band``.
    full : bool
        Rebuild the store every frame.
    hit_test : {"paper", "surfel"}
    max_memory : str or None
        ``--max-memory`` as given; the estimate was checked against it.
    cluster : Cluster or None
        Render the chunks on Dask; None renders in this process.
    """

    scene_path: str
    scene: Scene
    frames: range
    outputs: Outputs
    size: tuple[int, int] | None = None
    guard_band: float | None = None
    full: bool = False
    hit_test: str = DEFAULT_HIT_TEST
    max_memory: str | None = None
    cluster: Cluster | None = None

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> "RenderRequest":
        """The request for ``args`` (from :func:`build_parser`), every mistake found.

        Raises
        ------
        UsageError, anim.video.OutputPathError, engine.loader.SceneError
            One line each; nothing is written (the PNG folder is created
            only when every other check has passed).
        """
        from anim.sceneio import load

        out = Path(args.output)
        if args.frame is not None and out.suffix.lower() == ".mp4":
            raise UsageError("--frame is for PNG output; use --frames A:B for an MP4")
        cluster = None
        if args.workers is not None or args.scheduler:
            cluster = _cluster(args, out)
        else:
            check_writable(out, suffixes=(".png", ".mp4"))
        if args.guard_band is not None and not (0.0 <= args.guard_band <= 1.0):
            raise UsageError(f"--guard-band must be in [0, 1], got {args.guard_band}")
        size = parse_size(args.size) if args.size is not None else None
        scene = load(args.scene)
        if size:
            scene = scene.with_size(*size)
        if args.guard_band is not None:
            scene = replace(scene, guard_band=args.guard_band)
        a, b = _frame_range(args, out, scene.frame_count)
        if args.resume and not args.png_dir:
            raise UsageError("--resume needs --png-dir (the folder of the frames to keep)")
        check_memory(scene, a, b, args.max_memory)
        if args.stats:  # before the PNG folder is created: an error leaves nothing behind
            check_writable(args.stats, suffixes=STATS_SUFFIXES)
        if args.png_dir:
            PngSequenceWriter(args.png_dir, start=a)  # creates the folder, checks it takes files
        outputs = Outputs(out, args.png_dir, Path(args.stats) if args.stats else None,
                          args.resume, args.quiet)
        return cls(os.path.abspath(args.scene), scene, range(a, b), outputs, size, args.guard_band,
                   args.full, args.hit_test, args.max_memory, cluster)

    @classmethod
    def from_argv(cls, argv: list[str]) -> "RenderRequest":
        """``from_args(build_parser().parse_args(argv))``; argparse's mistakes exit (SystemExit)."""
        return cls.from_args(build_parser().parse_args(argv))

    @property
    def start(self) -> int:
        return self.frames.start

    @property
    def stop(self) -> int:
        return self.frames.stop


def _cluster(args, out: Path) -> Cluster:
    cluster = Cluster(args.workers, args.scheduler)
    flag = cluster.flag
    try:
        import distributed  # noqa: F401  (only to know it is there)
    except ImportError:
        raise UsageError(f"{flag} {INSTALL_HINT}") from None
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {args.workers}")
    check_writable(out, suffixes=(".mp4",))
    if args.resume:
        raise UsageError(f"--resume is not supported with {flag}")
    return cluster


def _frame_range(args, out: Path, count: int) -> tuple[int, int]:
    if out.suffix.lower() != ".png":
        return parse_frames(args.frames, count) if args.frames else (0, count)
    if args.frames:
        raise UsageError("--frames is for MP4 output; use --frame N for a PNG")
    frame = 0 if args.frame is None else args.frame
    if not (0 <= frame < count):
        raise UsageError(f"--frame {frame}: the scene has frames 0..{count - 1}")
    return frame, frame + 1
