"""Command line: ``python -m anim render SCENE -o OUT [-o OUT ...] [options]``,
and ``python -m anim warm [SCENE ...]``.

``python -m anim preview SCENE`` serves a live preview in the browser instead
(:mod:`anim.preview`, docs/preview.md).

OUT is named as people expect: ``.mp4`` (H.264) and ``.webm`` (VP9) write
the animation (``--frames A:B``, half-open frame indices; ``--crf``
quality), so do ``.gif`` and ``frames/f_####.png`` (numbered PNGs, the run
of ``#`` the zero-padded frame index); ``out.png`` writes one frame
(``--frame N``); ``.exr`` and ``f_####.exr`` write OpenEXR (linear float,
with ``--aov`` the render outputs).  ``--view`` and ``--exposure`` set what
the 8- and 16-bit outputs store of the linear image.  ``-o`` may be given more than once: one render, every
output.  ``--bit-depth 16`` makes the PNGs 16-bit; ``--threads N`` sets
numba's threads.  User mistakes print one line on stderr and exit with
status 2; nothing is written.  So does a
render whose estimated memory exceeds ``--max-memory`` (engine/store/budget.py).
A full disk or exhausted memory mid-render prints one line and exits with
status 1; a finished output is never replaced by a partial one.

The pipeline: :class:`anim.request.RenderRequest` (argv parsed and checked
once), a source of frames (:func:`local_frames` here, or the Dask chunks of
:mod:`anim.distributed`), and :class:`anim.outputs.sink.FrameSink` (the files, the
statistics, Ctrl-C and the messages).

``warm`` (:func:`warm`) compiles the kernels into numba's cache ahead of any
render, for container images and CI.
"""

from __future__ import annotations

import argparse
import sys
import time
from contextlib import contextmanager
from pathlib import Path

from anim.compiling import CompileNotice
from anim.distributed import ClusterError, render_cluster
from anim.driver import Driver
from anim.preview import command as preview_command
from anim.request import (RenderRequest, UsageError, check_memory, parse_size)
from anim.request import build_parser as _build_parser
from anim.outputs.sink import FrameSink, finished_png
from anim.outputs.video import OutputPathError
from engine.jit import warmup
from engine.scene.loader import SceneError

# names other modules and tests import from here
__all__ = ["UsageError", "build_parser", "check_memory", "finished_png", "local_frames", "main",
           "numba_threads", "parse_size", "render", "warm"]


def build_parser() -> argparse.ArgumentParser:
    p = _build_parser(description=__doc__.splitlines()[0])
    # the sub-commands' action (argparse keeps it with the parser's actions)
    commands = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    preview_command.add_parser(commands)  # discrete-refraction preview SCENE (docs/preview.md)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse already printed its message
        return 2 if exc.code else 0
    try:
        with _scene_warnings():
            if args.command == "preview":
                return preview_command.run(args)
            if args.command == "warm":
                return warm(args.scene)
            return render(RenderRequest.from_args(args))
    except (SceneError, UsageError, OutputPathError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except ClusterError as exc:  # the cluster gave up on a chunk: no video written
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except MemoryError:  # the estimate (--max-memory) was too low for this scene
        print("error: out of memory while rendering; render smaller (--size) or lower the "
              "surfaces' resolution (finished outputs were not replaced)", file=sys.stderr)
        return 1
    except OSError as exc:  # a full disk, a folder that went away: the partial outputs are gone
        print(f"error: {exc} (finished outputs were not replaced)", file=sys.stderr)
        return 1


@contextmanager
def _scene_warnings():
    """A scene's warnings (engine.kinds.meshfile.MeshWarning: a transparent mesh that
    is open; engine.scene.gltf.GltfWarning: a glTF feature ignored) as one
    ``warning: ...`` line on stderr each, like the errors."""
    import warnings

    from engine.kinds.meshfile import MeshWarning
    from engine.scene.gltf import GltfWarning

    shown = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, (MeshWarning, GltfWarning)):
            print(f"warning: {message}", file=sys.stderr)
        else:
            shown(message, category, filename, lineno, file, line)

    warnings.showwarning = show
    try:
        yield
    finally:
        warnings.showwarning = shown


def render(request: RenderRequest) -> int:
    """Render ``request`` in this process or on its cluster; the exit status (0, or 130 after Ctrl-C)."""
    if request.cluster is not None:
        return render_cluster(request)  # --threads goes to each task
    sink = FrameSink(request)
    with numba_threads(request.threads), CompileNotice(quiet=request.outputs.quiet):
        # with an empty numba cache, the trace kernels compile in a second
        # process while this one compiles back-projection (engine/jit/warmup.py)
        # and, for an animation, the incremental frames' kernels while it waits for them
        warmup.start(hit_test=request.hit_test, animated=len(request.frames) > 1)
        try:
            return sink.run(local_frames(request, sink.kept))
        finally:
            warmup.cancel()


@contextmanager
def numba_threads(threads: int | None):
    """numba's parallel kernels run on ``threads`` threads inside the block (None: unchanged);
    the previous number is restored after, for callers that render again in this process."""
    if threads is None:
        yield
        return
    import numba

    previous = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        yield
    finally:
        numba.set_num_threads(previous)


def local_frames(request: RenderRequest, kept=None):
    """Yield ``(k, frame, stats)`` for ``request.frames``, rendered by one incremental driver.

    Parameters
    ----------
    request : RenderRequest
    kept : callable, optional
        ``k -> frame or None`` (:meth:`FrameSink.kept`): a frame it returns
        is yielded with ``stats=None`` and not rendered (``--resume``).

    Yields
    ------
    k : int
    frame : ndarray of shape (H, W, 3)
        The linear image, float32 (the sink quantises it for each output),
        or, kept by ``--resume``, the PNG's pixels (uint8 or uint16).
    stats : dict or None
        ``FrameStats.as_dict()``; None for a kept frame.
    """
    driver = Driver(request.scene, full=request.full, hit_test=request.hit_test)
    for k in request.frames:
        frame = kept(k) if kept is not None else None
        if frame is not None:
            yield k, frame, None
            continue
        image, stats = driver.render(k)
        if request.outputs.exrs:  # the EXRs take the render outputs too
            from anim.frame import Frame

            scene = request.scene
            image = Frame(image, k, stats.time, scene.view, float(scene.exposure),
                          driver.aovs() if request.outputs.aovs else None)
        yield k, image, stats.as_dict()


#: (width, height) of the renders :func:`warm` compiles the kernels on: the
#: kernels' types do not depend on the size, and small renders are quick.
WARM_SIZE = (48, 36)


def _scene_package() -> Path:
    from importlib import resources

    return Path(resources.files("scenes"))


def shipped_scenes() -> list[Path]:
    """The scene files the package ships: its gallery's (``.toml`` and
    ``.py`` modules), the accuracy scenes and the mesh scenes."""
    root = _scene_package()
    modules = [p for p in sorted(root.glob("*.py")) if p.name != "__init__.py"]
    return sorted(root.rglob("*.toml")) + modules


def warm(scenes: list[str] | None = None, stream=None) -> int:
    """Compile every kernel a render uses into numba's cache, so that no
    later run compiles (a container image, a CI cache); the exit status.

    Renders each scene (default :func:`shipped_scenes`, which use every
    surface kind, shadows, textures, environments, mirrors and Fresnel
    interfaces, and several samples per pixel) at :data:`WARM_SIZE`: frame 0
    and, if animated, frame 1 (an incremental frame), with each hit test;
    and with the exact reference tracer (``tools.accuracy``) each scene
    given, or by default the accuracy scenes (``scenes/accuracy``: the
    reference's tables of the hair scenes take half a minute to build, and
    its kernels are the same for every scene).  Every scene is loaded and
    checked before anything compiles (a bad one: SceneError).  Progress,
    one line per scene, goes to ``stream`` (default stderr).  With a warm cache it takes
    seconds; from an empty one, minutes.  (The command line's stores are
    float32; a float64 store's kernels, ``tools.accuracy --precision
    float64``, compile on their first use.)
    """
    from anim.sceneio import load
    from engine.reference import render_reference
    from engine.trace.refract import HIT_TESTS

    stream = sys.stderr if stream is None else stream
    if scenes:
        paths = names = [Path(p) for p in scenes]
        reference = [True] * len(paths)
    else:
        paths = shipped_scenes()
        names = [p.relative_to(_scene_package().parent) for p in paths]  # scenes/...
        reference = [p.parent == _scene_package() / "accuracy" for p in paths]
    loaded = [(name, load(path).with_size(*WARM_SIZE), ref) for name, path, ref in zip(names, paths, reference)]
    print(f"warm: compiling the kernels into numba's cache on {len(loaded)} scene(s) (from an empty cache: "
          f"minutes)", file=stream, flush=True)
    t0 = time.perf_counter()
    for n, (name, scene, ref) in enumerate(loaded, 1):
        t = time.perf_counter()
        for hit_test in sorted(HIT_TESTS):
            driver = Driver(scene, hit_test=hit_test)
            for k in range(min(2, driver.frame_count)):
                driver.render(k)
        if ref:
            render_reference(driver.state(0))
        print(f"warm: {n}/{len(loaded)} {name} {time.perf_counter() - t:.1f} s", file=stream, flush=True)
    print(f"warm: done in {time.perf_counter() - t0:.0f} s", file=stream, flush=True)
    return 0
