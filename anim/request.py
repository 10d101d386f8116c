"""The render request: ``python -m anim render ...`` parsed and checked once.

:meth:`RenderRequest.from_args` turns the command line into one immutable
:class:`RenderRequest`: the scene loaded (with ``--size``,
``--samples`` and ``--guard-band`` applied), the frame range, the outputs, the memory
estimate checked, the cluster settings.  Every user mistake is found here,
before any frame is rendered, and raised as :class:`UsageError`,
:class:`anim.outputs.video.OutputPathError` or :class:`engine.scene.loader.SceneError`
(one line each; the command line prints it and exits with status 2).  Both
render paths take the request: the local frame loop (:mod:`anim.cli`) and
the Dask chunks (:mod:`anim.distributed`); their outputs go through
:class:`anim.outputs.sink.FrameSink`.

The checks run in a fixed order, so that of several mistakes the same one
is reported as before: the outputs' names (:func:`parse_output`),
``--frame`` with a video, a still mixed with an animation, the cluster
flags, the output paths, ``--crf``, ``--bit-depth``, ``--threads``,
``--size``'s text, the overrides (``--guard-band``, ``--size``, ``--samples``:
:func:`apply_overrides`), the scene, the frame range, ``--resume``, the
memory, ``--stats``, and last the PNG folders, which are created (creating
one is the only sure test that it can be written).
"""

from __future__ import annotations

import argparse
import math
import numbers
import os
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import NamedTuple

from anim.outputs.video import CRF, OutputPathError, PngSequenceWriter, check_writable, sequence_pattern
from engine.color import VIEWS
from engine.samples import AOVS
from engine.scene.checks import MAX_EXPOSURE, MAX_SAMPLES, MAX_SIDE, is_number
from engine.render import DEFAULT_HIT_TEST, HIT_TESTS
from engine.scene import Scene

__all__ = ["Cluster", "INSTALL_HINT", "Output", "Outputs", "Overrides", "RenderRequest", "UsageError",
           "apply_overrides", "build_parser", "check_memory", "package_version", "parse_frames",
           "parse_output", "parse_size"]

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


class Overrides(NamedTuple):
    """The command line's changes to a scene (None: the scene's own value):
    ``--size`` (width, height), ``--samples``, ``--guard-band``, ``--view``
    and ``--exposure``, which :func:`anim.render_frame` takes as ``size``,
    ``samples``, ``guard_band``, ``view`` and ``exposure``."""

    size: tuple[int, int] | None = None
    samples: int | None = None
    guard_band: float | None = None
    view: str | None = None
    exposure: float | None = None


def _is_integer(v) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def _check_overrides(overrides: Overrides, options: bool) -> None:
    """Raise on the first override outside the scene format's bounds
    (docs/scene-format.md: ``[camera] width``, ``height`` and ``samples``,
    ``[scene] guard_band``, ``view`` and ``exposure``); see :func:`apply_overrides`
    for ``options``."""
    size, samples, guard_band, view, exposure = overrides

    def bad(option, keyword, kind, bounds, value):
        # argparse has typed the command line's values: its messages give the bounds only
        text = f"{option} must be {bounds}" if options else f"{keyword} must be {kind} {bounds}"
        return (UsageError if options else ValueError)(f"{text}, got {value!r}")

    if guard_band is not None and not (is_number(guard_band) and 0.0 <= guard_band <= 1.0):
        raise bad("--guard-band", "guard_band", "a number", "in [0, 1]", guard_band)
    if size is not None and not (isinstance(size, (tuple, list)) and len(size) == 2
                                 and all(_is_integer(v) and 1 <= v <= MAX_SIDE for v in size)):
        raise bad("--size", "size", "two integers", f"in 1..{MAX_SIDE}", size)
    if samples is not None and not (_is_integer(samples) and 1 <= samples <= MAX_SAMPLES):
        raise bad("--samples", "samples", "an integer", f"in 1..{MAX_SAMPLES}", samples)
    if view is not None and view not in VIEWS:
        raise bad("--view", "view", "one of", ", ".join(map(repr, VIEWS)), view)
    if exposure is not None and not (is_number(exposure) and math.isfinite(exposure)
                                     and abs(exposure) <= MAX_EXPOSURE):
        raise bad("--exposure", "exposure", "a number", f"in [-{MAX_EXPOSURE}, {MAX_EXPOSURE}]", exposure)


def apply_overrides(scene, overrides: Overrides, *, options: bool = False) -> Scene:
    """The request's scene: ``scene`` with the command line's overrides applied.

    The one place they are checked and applied, for the local frames
    (:meth:`RenderRequest.from_args`), the Dask chunks
    (:func:`anim.distributed.render_chunk`) and :func:`anim.render_frame`
    alike.  They are checked before the scene is loaded.

    Parameters
    ----------
    scene : engine.scene.Scene or str or PathLike
        A scene, or the path of a scene file (loaded with :func:`anim.sceneio.load`).
    overrides : Overrides
    options : bool
        Whether a mistake is the command line's: a :class:`UsageError`
        naming the option (``--samples``); else a ValueError naming the
        keyword argument (``samples``).

    Returns
    -------
    engine.scene.Scene
    """
    _check_overrides(overrides, options)
    if isinstance(scene, (str, os.PathLike)):
        from anim.sceneio import load

        scene = load(scene)
    size, samples, guard_band, view, exposure = overrides
    if view is not None:
        scene = replace(scene, view=view)
    if exposure is not None:
        scene = replace(scene, exposure=float(exposure))
    if size is not None:
        scene = scene.with_size(*size)
    if samples is not None:
        scene = scene.with_samples(samples)
    if guard_band is not None:
        scene = replace(scene, guard_band=guard_band)
    return scene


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
    physical memory).  See engine/store/budget.py for the estimate."""
    from anim.timeline import Timeline
    from engine.store.budget import estimate_memory, format_size, physical_memory
    from engine.store.budget import parse_size as parse_bytes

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
    cache = {}  # the surfaces the states share are estimated once
    worst = max((estimate_memory(timeline.at(scene.frame_time(k)), cache) for k in ks),
                key=lambda e: e.total)
    if worst.total > limit:
        sid, mesh = worst.largest_mesh
        largest = f', most of it surface "{sid}"' if mesh > worst.meshes / 2 and mesh > worst.store else ""
        raise UsageError(
            f"the render needs about {format_size(worst.total)} (store of "
            f"{worst.store_width}x{worst.store_height} pixels, {worst.points} points: "
            f"{format_size(worst.store)}; meshes {format_size(worst.meshes)}{largest}"
            f"{f'; light stores {format_size(worst.lights)}' if worst.lights else ''}), more than "
            f"{what} ({format_size(limit)}); render smaller with --size"
            f"{f' or fewer --samples (now {scene.camera.samples})' if scene.camera.samples > 1 else ''}, "
            f"lower the surfaces' resolution or raise --max-memory")


def package_version() -> str:
    """The installed version of the project (``engine.__version__`` when it has one)."""
    import engine

    version = getattr(engine, "__version__", None)
    if version:
        return version
    from importlib.metadata import PackageNotFoundError, version as installed

    try:
        return installed("discrete-refraction")
    except PackageNotFoundError:  # run from a source tree that was never installed
        return "unknown"


class _Parser(argparse.ArgumentParser):
    """argparse, with its mistakes on one line like every other error here (no usage block)."""

    def error(self, message):
        self.exit(2, f"error: {self.prog}: {message} (see {self.prog} --help)\n")


def build_parser(description: str | None = None) -> argparse.ArgumentParser:
    """The parser of ``python -m anim``: the sub-commands ``render`` and ``warm``."""
    p = _Parser(prog="python -m anim", description=description)
    p.add_argument("--version", action="version", version=f"discrete-refraction {package_version()}")
    sub = p.add_subparsers(dest="command", required=True)
    r = sub.add_parser("render", help="render a scene to MP4, WebM, GIF or PNG")
    r.add_argument("scene", help="a .toml scene file, a glTF 2.0 file (.gltf, .glb) or a .py scene module")
    r.add_argument("-o", "--output", required=True, action="append", metavar="OUT",
                   help="out.mp4 (H.264), out.webm (VP9), out.gif, out.png (one frame) or "
                        "frames/f_####.png (every frame, numbered: f_0000.png, ...); "
                        "may be given more than once")
    r.add_argument("--frame", type=int, help="frame index for a still PNG (default 0)")
    r.add_argument("--frames", help="A:B, frame indices to render (half-open), for an animation")
    r.add_argument("--size", help="WIDTHxHEIGHT, overrides the camera's")
    r.add_argument("--samples", type=int, metavar="N",
                   help=f"N x N samples per pixel (anti-aliasing), 1..{MAX_SAMPLES}; "
                        "overrides the camera's samples")
    r.add_argument("--view", choices=VIEWS,
                   help="what PNGs, videos and GIFs store of the linear colours: raw (the values "
                        "themselves) or srgb (sRGB-encoded); overrides the scene's view")
    r.add_argument("--exposure", type=float, metavar="EV",
                   help=f"scale the linear image by 2^EV before the view (in [-{MAX_EXPOSURE}, "
                        f"{MAX_EXPOSURE}]); overrides the scene's exposure")
    r.add_argument("--aov", metavar="NAME,...",
                   help=f"render outputs the OpenEXR files carry besides the colour: a comma-separated "
                        f"list of {', '.join(AOVS)} (channels Z; N.X, N.Y, N.Z; surface; A)")
    r.add_argument("--full", action="store_true", help="rebuild the store every frame (reference path)")
    r.add_argument("--hit-test", choices=sorted(HIT_TESTS), default=DEFAULT_HIT_TEST)
    r.add_argument("--guard-band", type=float, help="fraction of the image beyond each side, in [0, 1]")
    r.add_argument("--png-dir", metavar="DIR",
                   help="also write every frame as DIR/frame_0000.png, ... "
                        "(the same as -o DIR/frame_####.png)")
    r.add_argument("--crf", type=int, metavar="N",
                   help="video quality, lower is better: H.264 0..51 (default 18), "
                        "VP9 0..63 (default 24)")
    r.add_argument("--bit-depth", type=int, choices=(8, 16), default=8,
                   help="bits per channel of the PNGs (default 8); video and GIF are 8-bit")
    r.add_argument("--threads", type=int, metavar="N",
                   help="numba threads for the render (default: every core)")
    r.add_argument("--stats", help="write per-frame statistics as JSON lines to this file")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--max-memory", metavar="SIZE",
                   help="refuse to render when the estimated memory exceeds SIZE (2G, 500M, "
                        "or none; default half the physical memory)")
    r.add_argument("--resume", action="store_true",
                   help="with --png-dir or -o f_####.png: keep the frames already there (those "
                        "that decode at the right size and bit depth) and render only the rest; "
                        "resumed frames get no --stats row")
    cluster = r.add_mutually_exclusive_group()  # frame chunks on Dask (docs/distributed.md)
    cluster.add_argument("--workers", type=int, metavar="N",
                         help="render on a local Dask cluster of N worker processes")
    cluster.add_argument("--scheduler", metavar="ADDRESS",
                         help="render on the Dask cluster at this address (host:port)")
    w = sub.add_parser("warm", help="compile every kernel into numba's cache (container images, CI)")
    w.add_argument("scene", nargs="*", help="scenes to render on (default: every scene the package ships)")
    return p


#: Output kinds by suffix; ``.png`` is a still or, with ``#`` in its name, a sequence.
KINDS = {".mp4": "mp4", ".webm": "webm", ".gif": "gif", ".png": "png", ".exr": "exr"}
#: What messages call the animations.
_NOUNS = {"mp4": "an MP4", "webm": "a WebM", "gif": "a GIF", "pngs": "a PNG sequence", "exrs": "an EXR sequence"}
#: The kinds that are one frame, and their numbered sequences.
STILLS = {"png": "pngs", "exr": "exrs"}


@dataclass(frozen=True)
class Output:
    """One output file, or one numbered sequence of PNG files.

    Attributes
    ----------
    path : Path
        As given (``-o``), or ``DIR/frame_####.png`` for ``--png-dir DIR``.
    kind : {"mp4", "webm", "gif", "png", "pngs", "exr", "exrs"}
        Video, GIF, a still PNG, numbered PNGs (``pngs``), a still OpenEXR
        file or numbered ones (``exrs``).
    pattern : str or None
        ``pngs``, ``exrs``: the file name as a ``str.format`` pattern of the frame
        index (``f_{:04d}.png``).
    label : str
        How messages name it: the path as given (``--png-dir``: the folder).
    """

    path: Path
    kind: str
    pattern: str | None = None
    label: str = ""

    @property
    def is_video(self) -> bool:
        """An MP4 or a WebM (``--crf`` applies)."""
        return self.kind in ("mp4", "webm")

    @property
    def is_still(self) -> bool:
        """One frame: a PNG or an OpenEXR file (``--frame``)."""
        return self.kind in STILLS

    def path_of(self, k: int) -> Path:
        """``pngs``: the file of frame ``k``."""
        return self.path.parent / self.pattern.format(k)


def parse_output(text: str) -> Output:
    """``-o TEXT`` -> its :class:`Output`, by the name alone (nothing is checked on disk).

    Raises
    ------
    anim.outputs.video.OutputPathError
        An extension that is not ``.mp4``, ``.webm``, ``.gif`` or ``.png``
        (any case), or a PNG name with more than one run of ``#``.
    """
    path = Path(text)
    kind = KINDS.get(path.suffix.lower())
    if kind is None:
        raise OutputPathError(f"{path}: output must be a .mp4, .webm, .gif, .png or .exr file "
                              f"(numbered PNG frames: name_####.png), got extension "
                              f"{path.suffix or '(none)'!r}")
    pattern = sequence_pattern(path.name) if kind in STILLS else None
    return Output(path, STILLS[kind] if pattern else kind, pattern, str(path))


@dataclass(frozen=True)
class Outputs:
    """Where the frames go.

    Attributes
    ----------
    targets : tuple of Output
        Every ``-o``, in order; checked writable (the folders of numbered
        PNGs exist).
    png_dir : str or None
        ``--png-dir`` as given (messages name it so); the folder exists.
    stats : Path or None
        ``--stats``: JSON lines, one per rendered frame; its folder is writable.
    resume : bool
        Keep the numbered PNGs already there that decode at the right size
        and bit depth.
    quiet : bool
        No progress bar, no closing message, no odd-size note.
    crf : int or None
        ``--crf`` for the videos (None: each codec's default).
    bit_depth : {8, 16}
        Of the PNGs; video and GIF are 8-bit.
    aovs : tuple of str
        ``--aov``: the render outputs the OpenEXR files carry besides the colour.
    """

    targets: tuple[Output, ...]
    png_dir: str | None = None
    stats: Path | None = None
    resume: bool = False
    quiet: bool = False
    crf: int | None = None
    bit_depth: int = 8
    aovs: tuple[str, ...] = ()

    @property
    def path(self) -> Path:
        """The first ``-o``."""
        return self.targets[0].path

    @property
    def label(self) -> str:
        """The ``-o`` outputs as messages name them: ``a.mp4, frames/f_####.png``."""
        return ", ".join(t.label for t in self.targets)

    @property
    def is_png(self) -> bool:
        """The render is one still PNG frame (``--frame``)."""
        return any(t.kind == "png" for t in self.targets)

    @property
    def exrs(self) -> tuple[Output, ...]:
        """The OpenEXR outputs, stills and numbered."""
        return tuple(t for t in self.targets if t.kind in ("exr", "exrs"))

    @property
    def sequences(self) -> tuple[Output, ...]:
        """Every numbered PNG output: the ``-o`` ones, then ``--png-dir``'s."""
        alias = ()
        if self.png_dir:
            alias = (Output(Path(self.png_dir) / "frame_####.png", "pngs", "frame_{:04d}.png",
                            self.png_dir),)
        return tuple(t for t in self.targets if t.kind == "pngs") + alias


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
        The loaded scene, ``size``, ``samples`` and ``guard_band`` applied.
    frames : range
        The frame indices to render, in order.
    outputs : Outputs
    size : (int, int) or None
        ``--size`` (width, height).
    guard_band : float or None
        ``--guard-band``.
    samples : int or None
        ``--samples``.
    view : {"raw", "srgb"} or None
        ``--view``.
    exposure : float or None
        ``--exposure`` (EV).
    full : bool
        Rebuild the store every frame.
    hit_test : {"paper", "surfel"}
    max_memory : str or None
        ``--max-memory`` as given; the estimate was checked against it.
    cluster : Cluster or None
        Render the chunks on Dask; None renders in this process.
    threads : int or None
        ``--threads``: numba threads for the render (on a cluster: per task).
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
    threads: int | None = None
    samples: int | None = None
    view: str | None = None
    exposure: float | None = None

    @classmethod
    def from_args(cls, args: argparse.Namespace) -> "RenderRequest":
        """The request for ``args`` (from :func:`build_parser`), every mistake found.

        Raises
        ------
        UsageError, anim.outputs.video.OutputPathError, engine.scene.loader.SceneError
            One line each; nothing is written (the PNG folder is created
            only when every other check has passed).
        """
        targets = tuple(parse_output(text) for text in args.output)
        _check_frame_option(args, targets)
        cluster = _cluster(args, targets) if args.workers is not None or args.scheduler else None
        _check_targets(targets, args.png_dir)
        _check_crf(args.crf, targets)
        if args.bit_depth != 8 and not (args.png_dir or any(t.kind in ("png", "pngs")
                                                            for t in targets)):
            raise UsageError(f"--bit-depth {args.bit_depth} is for PNG output; video and GIF are 8-bit")
        _check_threads(args.threads)
        size = parse_size(args.size) if args.size is not None else None
        view, exposure = getattr(args, "view", None), getattr(args, "exposure", None)
        scene = apply_overrides(args.scene, Overrides(size, args.samples, args.guard_band, view, exposure),
                                options=True)
        a, b = _frame_range(args, targets, scene.frame_count)
        outputs = Outputs(targets, args.png_dir, Path(args.stats) if args.stats else None,
                          args.resume, args.quiet, args.crf, args.bit_depth,
                          _aovs(getattr(args, "aov", None), targets))
        if args.resume and not outputs.sequences:
            raise UsageError("--resume needs --png-dir or numbered PNG output (-o frames/f_####.png): "
                             "the frames to keep")
        check_memory(scene, a, b, args.max_memory)
        if args.stats:  # before the PNG folders are created: an error leaves nothing behind
            check_writable(args.stats, suffixes=STATS_SUFFIXES)
        for seq in outputs.sequences:  # creates each folder, checks it takes files
            PngSequenceWriter(seq.path.parent, seq.pattern, start=a)
        for t in outputs.exrs:
            if t.kind == "exrs":
                _exr_folder(t, a)
        return cls(os.path.abspath(args.scene), scene, range(a, b), outputs, size, args.guard_band,
                   args.full, args.hit_test, args.max_memory, cluster, args.threads, args.samples,
                   view, exposure)

    @classmethod
    def from_argv(cls, argv: list[str]) -> "RenderRequest":
        """``from_args(build_parser().parse_args(argv))``; argparse's mistakes exit (SystemExit)."""
        return cls.from_args(build_parser().parse_args(argv))

    @property
    def overrides(self) -> Overrides:
        """``--size``, ``--samples``, ``--guard-band``, ``--view`` and ``--exposure``, as
        :func:`apply_overrides` takes them."""
        return Overrides(self.size, self.samples, self.guard_band, self.view, self.exposure)

    @property
    def start(self) -> int:
        return self.frames.start

    @property
    def stop(self) -> int:
        return self.frames.stop


def _check_frame_option(args, targets: tuple[Output, ...]) -> None:
    """``--frame`` takes a still; a still does not go with a video or a GIF."""
    still = next((t for t in targets if t.is_still), None)
    moving = next((t for t in targets if t.kind in ("mp4", "webm", "gif")), None)
    if args.frame is not None and still is None and moving is not None:
        noun = _NOUNS[moving.kind]
        raise UsageError(f"--frame is for PNG output; use --frames A:B for {noun}")
    if still is not None and moving is not None:
        stem = still.path.with_name(f"{still.path.stem}_####{still.path.suffix}")
        raise UsageError(f"-o {still.label} is one frame and -o {moving.label} an animation: "
                         f"render them with two commands, or write the frames as -o {stem}")


def _check_targets(targets: tuple[Output, ...], png_dir: str | None) -> None:
    """Each file's folder exists and takes files; no output is named twice."""
    seen = {}
    for t in targets:
        if t.kind not in ("pngs", "exrs"):
            check_writable(t.path, suffixes=(t.path.suffix.lower(),))
        key = os.path.abspath(t.path)
        if key in seen:
            raise UsageError(f"-o {t.label}: named twice (as -o {seen[key]})")
        seen[key] = t.label
    if png_dir and os.path.abspath(Path(png_dir) / "frame_####.png") in seen:
        raise UsageError(f"--png-dir {png_dir}: the same files as -o "
                         f"{seen[os.path.abspath(Path(png_dir) / 'frame_####.png')]}")


def _aovs(text: str | None, targets: tuple[Output, ...]) -> tuple[str, ...]:
    """``--aov a,b`` -> ("a", "b"): known render outputs, each once, for OpenEXR output."""
    if text is None:
        return ()
    names = tuple(x.strip() for x in text.split(","))
    bad = [x for x in names if x not in AOVS]
    if bad or not names:
        raise UsageError(f"--aov must be a comma-separated list of {', '.join(AOVS)}, got {text!r}")
    if len(set(names)) != len(names):
        raise UsageError(f"--aov names a render output twice: {text!r}")
    if not any(t.kind in ("exr", "exrs") for t in targets):
        raise UsageError(f"--aov adds channels to OpenEXR output (-o out.exr), got -o "
                         f"{', '.join(t.label for t in targets)}")
    return names


def _exr_folder(t: Output, start: int) -> None:
    """The folder of numbered EXRs exists (created) and takes files."""
    folder = t.path.parent
    if folder.exists() and not folder.is_dir():
        raise OutputPathError(f"{folder}: exists and is not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputPathError(f"{folder}: cannot create folder ({err.strerror})") from None
    check_writable(folder / t.pattern.format(start), suffixes=(".exr",))


def _check_crf(crf: int | None, targets: tuple[Output, ...]) -> None:
    if crf is None:
        return
    videos = [t for t in targets if t.is_video]
    if not videos:
        raise UsageError(f"--crf is for video output (.mp4, .webm), got -o "
                         f"{', '.join(t.label for t in targets)}")
    for t in videos:
        _, name, (low, high), _ = CRF[t.path.suffix.lower()]
        if not low <= crf <= high:
            raise UsageError(f"--crf must be in {low}..{high} for {name} ({t.path.suffix}), got {crf}")


def _check_threads(threads: int | None) -> None:
    if threads is None:
        return
    import numba

    most = numba.config.NUMBA_NUM_THREADS
    if not 1 <= threads <= most:
        raise UsageError(f"--threads must be in 1..{most} (numba's NUMBA_NUM_THREADS), got {threads}")


def _cluster(args, targets: tuple[Output, ...]) -> Cluster:
    cluster = Cluster(args.workers, args.scheduler)
    flag = cluster.flag
    try:
        import distributed  # noqa: F401  (only to know it is there)
    except ImportError:
        raise UsageError(f"{flag} {INSTALL_HINT}") from None
    if args.workers is not None and args.workers < 1:
        raise UsageError(f"--workers must be >= 1, got {args.workers}")
    for t in targets:
        if t.kind == "png":
            raise OutputPathError(f"{t.path}: output must be a .mp4, .webm, .gif or numbered PNGs "
                                  f"(name_####.png) with {flag}; one frame is not worth a cluster")
        if t.kind in ("exr", "exrs"):
            raise OutputPathError(f"{t.path}: OpenEXR output is written by the render's own process; "
                                  f"render it without {flag}")
    if args.resume:
        raise UsageError(f"--resume is not supported with {flag}")
    return cluster


def _frame_range(args, targets: tuple[Output, ...], count: int) -> tuple[int, int]:
    still = any(t.is_still for t in targets)
    if not still and args.frame is None:
        return parse_frames(args.frames, count) if args.frames else (0, count)
    if args.frames and still:
        raise UsageError("--frames is for MP4 output; use --frame N for a PNG")
    if args.frames:
        raise UsageError("give --frame N (one frame) or --frames A:B, not both")
    frame = 0 if args.frame is None else args.frame
    if not (0 <= frame < count):
        raise UsageError(f"--frame {frame}: the scene has frames 0..{count - 1}")
    return frame, frame + 1
