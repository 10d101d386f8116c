"""Command line: ``python -m anim render SCENE -o OUT [options]``.

OUT ending in ``.png`` writes one frame (``--frame N``); ``.mp4`` writes the
animation (``--frames A:B``, half-open frame indices).  User mistakes print
one line on stderr and exit with status 2; nothing is written.  So does a
render whose estimated memory exceeds ``--max-memory`` (engine/budget.py).
A full disk or exhausted memory mid-render prints one line and exits with
status 1; a finished output is never replaced by a partial one.

The pipeline: :class:`anim.request.RenderRequest` (argv parsed and checked
once), a source of frames (:func:`local_frames` here, or the Dask chunks of
:mod:`anim.distributed`), and :class:`anim.sink.FrameSink` (the files, the
statistics, Ctrl-C and the messages).
"""

from __future__ import annotations

import argparse
import sys

from anim.distributed import ClusterError, render_cluster
from anim.driver import Driver
from anim.request import (RenderRequest, UsageError, check_memory, parse_frames, parse_size)
from anim.request import build_parser as _build_parser
from anim.sink import FrameSink, finished_png
from anim.video import OutputPathError, to_uint8
from engine.loader import SceneError

# names other modules and tests import from here
__all__ = ["UsageError", "build_parser", "check_memory", "finished_png", "local_frames", "main",
           "parse_size", "render"]
_frames = parse_frames


def build_parser() -> argparse.ArgumentParser:
    return _build_parser(description=__doc__.splitlines()[0])


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse already printed its message
        return 2 if exc.code else 0
    try:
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


def render(request: RenderRequest) -> int:
    """Render ``request`` in this process or on its cluster; the exit status (0, or 130 after Ctrl-C)."""
    if request.cluster is not None:
        return render_cluster(request)
    sink = FrameSink(request)
    return sink.run(local_frames(request, sink.kept))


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
    frame : ndarray of shape (H, W, 3), uint8
    stats : dict or None
        ``FrameStats.as_dict()``.
    """
    driver = Driver(request.scene, full=request.full, hit_test=request.hit_test)
    for k in request.frames:
        frame = kept(k) if kept is not None else None
        if frame is not None:
            yield k, frame, None
            continue
        image, stats = driver.render(k)
        yield k, to_uint8(image), stats.as_dict()
