"""Command line: ``python -m anim render SCENE -o OUT [options]``.

OUT ending in ``.png`` writes one frame (``--frame N``); ``.mp4`` writes the
animation (``--frames A:B``, half-open frame indices).  User mistakes print
one line on stderr and exit with status 2; nothing is written.  So does a
render whose estimated memory exceeds ``--max-memory`` (engine/budget.py).
A full disk or exhausted memory mid-render prints one line and exits with
status 1; a finished output is never replaced by a partial one.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import sys
from dataclasses import replace
from pathlib import Path

from anim.video import OutputPathError, PngSequenceWriter, VideoWriter, check_writable, to_uint8, write_png
from engine.loader import SceneError
from engine.render import HIT_TESTS, DEFAULT_HIT_TEST


class UsageError(ValueError):
    """A command-line mistake (exit status 2)."""


def parse_size(text: str, option: str = "--size", error: type[Exception] = None,
               limit: int = 16384) -> tuple[int, int]:
    """``"WxH"`` -> (w, h), each in 1..limit; else ``error`` (default
    :class:`UsageError`) with a one-line message naming ``option``.  Shared
    by every command-line tool of the project."""
    error = UsageError if error is None else error
    m = re.fullmatch(r"([0-9]+)[xX]([0-9]+)", text)
    if m is None:
        raise error(f"{option} must look like WIDTHxHEIGHT (for example 640x480), got {text!r}")
    w, h = int(m.group(1)), int(m.group(2))
    if not (1 <= w <= limit and 1 <= h <= limit):
        raise error(f"{option} sides must be in 1..{limit}, got {text!r}")
    return w, h


def _frames(text: str, count: int) -> tuple[int, int]:
    try:
        a, b = text.split(":")
        a = int(a) if a.strip() else 0
        b = int(b) if b.strip() else count
    except ValueError:
        raise UsageError(f"--frames must look like A:B (frame indices, half-open), got {text!r}") from None
    if not (0 <= a < b <= count):
        raise UsageError(f"--frames {text}: need 0 <= A < B <= {count} (the scene has {count} frames)")
    return a, b


def check_memory(scene, a: int, b: int, max_memory: str | None) -> None:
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


def finished_png(path, width: int, height: int):
    """The frame in ``path`` if it is a PNG that decodes to height x width RGB, else None."""
    import imageio.v3 as iio

    try:
        frame = iio.imread(path, extension=".png")
    except Exception:  # missing, truncated, not a PNG: render it again
        return None
    if frame.dtype != "uint8" or frame.shape != (height, width, 3):
        return None
    return frame


class _Parser(argparse.ArgumentParser):
    """argparse, with its mistakes on one line like every other error here (no usage block)."""

    def error(self, message):
        self.exit(2, f"error: {self.prog}: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python -m anim", description=__doc__.splitlines()[0])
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


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse already printed its message
        return 2 if exc.code else 0
    try:
        return _render(args)
    except (SceneError, UsageError, OutputPathError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except MemoryError:  # the estimate (--max-memory) was too low for this scene
        print("error: out of memory while rendering; render smaller (--size) or lower the "
              "surfaces' resolution (finished outputs were not replaced)", file=sys.stderr)
        return 1
    except OSError as exc:  # a full disk, a folder that went away: the partial outputs are gone
        print(f"error: {exc} (finished outputs were not replaced)", file=sys.stderr)
        return 1


def _render(args) -> int:
    if args.frame is not None and Path(args.output).suffix.lower() == ".mp4":
        raise UsageError("--frame is for PNG output; use --frames A:B for an MP4")
    if args.workers is not None or args.scheduler:
        from anim.distributed import render_cli

        return render_cli(args)
    from anim.driver import Driver
    from anim.progress import Progress
    from anim.sceneio import load

    out = Path(args.output)
    is_png = out.suffix.lower() == ".png"
    check_writable(out, suffixes=(".png", ".mp4"))
    if args.guard_band is not None and not (0.0 <= args.guard_band <= 1.0):
        raise UsageError(f"--guard-band must be in [0, 1], got {args.guard_band}")
    size = parse_size(args.size) if args.size is not None else None
    scene = load(args.scene)
    if size:
        scene = scene.with_size(*size)
    if args.guard_band is not None:
        scene = replace(scene, guard_band=args.guard_band)
    count = scene.frame_count
    if is_png:
        if args.frames:
            raise UsageError("--frames is for MP4 output; use --frame N for a PNG")
        frame = 0 if args.frame is None else args.frame
        if not (0 <= frame < count):
            raise UsageError(f"--frame {frame}: the scene has frames 0..{count - 1}")
        a, b = frame, frame + 1
    else:
        a, b = _frames(args.frames, count) if args.frames else (0, count)
    if args.resume and not args.png_dir:
        raise UsageError("--resume needs --png-dir (the folder of the frames to keep)")
    check_memory(scene, a, b, args.max_memory)
    if args.stats:  # before the PNG folder is created: an error leaves nothing behind
        check_writable(args.stats, suffixes=(".jsonl", ".json", ".txt"))
    if args.png_dir:
        png_dir = PngSequenceWriter(args.png_dir, start=a)
    else:
        png_dir = None
    stats_file = None
    if args.stats:
        stats_tmp = Path(args.stats).with_name(f".{Path(args.stats).name}.partial")
        stats_file = open(stats_tmp, "w")

    driver = Driver(scene, full=args.full, hit_test=args.hit_test)
    interrupted = {"flag": False}

    def on_sigint(signum, frame):
        interrupted["flag"] = True

    old_handler = signal.signal(signal.SIGINT, on_sigint)
    video = None if is_png else VideoWriter(out, scene.fps, scene.camera.width, scene.camera.height,
                                            quiet=args.quiet)
    done = resumed = 0
    failed = False
    try:
        with Progress(b - a, quiet=args.quiet, label=out.name) as bar:
            for k in range(a, b):
                frame = finished_png(png_dir.path_of(k), scene.camera.width,
                                     scene.camera.height) if args.resume else None
                if frame is not None:
                    resumed += 1
                else:
                    image, stats = driver.render(k)
                    frame = to_uint8(image)
                    if png_dir:
                        write_png(png_dir.path_of(k), frame)
                    if stats_file:
                        stats_file.write(json.dumps(stats.as_dict()) + "\n")
                if is_png:
                    write_png(out, frame)
                else:
                    video.write(frame)
                done += 1
                bar.update()
                if interrupted["flag"]:
                    break
    except BaseException:
        failed = True
        if video is not None:
            video.abort()
        raise
    finally:
        signal.signal(signal.SIGINT, old_handler)
        if stats_file:
            stats_file.close()
            if failed:  # like the video: a failed render keeps the previous file
                stats_tmp.unlink(missing_ok=True)
            else:
                os.replace(stats_tmp, args.stats)
    if video is not None:
        video.close(keep=True)
    if interrupted["flag"]:
        print(f"interrupted: kept {done} finished frame(s) of {b - a} in {out}", file=sys.stderr)
        return 130
    if not args.quiet:
        note = f", {resumed} kept from {args.png_dir}" if resumed else ""
        print(f"wrote {out} ({done} frame(s){note})", file=sys.stderr)
    return 0
