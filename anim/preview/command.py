"""``discrete-refraction preview SCENE [--size WxH] [--port N]``: the sub-command."""

from __future__ import annotations

import argparse
import sys

from engine.render import DEFAULT_HIT_TEST, HIT_TESTS

__all__ = ["add_parser", "run"]


def add_parser(commands) -> argparse.ArgumentParser:
    """Add ``preview`` to the sub-commands of ``python -m anim`` (an argparse sub-parsers action)."""
    p = commands.add_parser("preview", help="a live preview in the browser: edit the scene file, "
                                            "see the frame change (docs/preview.md)")
    p.add_argument("scene", help="a .toml scene file or a .py scene module")
    p.add_argument("--size", help="WIDTHxHEIGHT, overrides the camera's")
    p.add_argument("--port", type=int, default=0, metavar="N",
                   help="port on 127.0.0.1 (default 0: a free one the system chooses)")
    p.add_argument("--hit-test", choices=sorted(HIT_TESTS), default=DEFAULT_HIT_TEST)
    return p


def run(args: argparse.Namespace) -> int:
    """Serve the preview until Ctrl-C; the exit status.

    Raises
    ------
    anim.request.UsageError, engine.scene.loader.SceneError
        A bad option or scene (the command line prints the line, exit 2).
    """
    from anim.preview.app import Preview
    from anim.request import UsageError, parse_size

    size = parse_size(args.size) if args.size is not None else None
    if not 0 <= args.port <= 65535:
        raise UsageError(f"--port must be in 0..65535, got {args.port}")
    try:
        preview = Preview(args.scene, size=size, port=args.port, hit_test=args.hit_test)
    except OSError as exc:
        raise UsageError(f"--port {args.port}: cannot listen on 127.0.0.1: {exc.strerror or exc}") from None
    preview.start()
    print(f"preview of {args.scene} at {preview.url}", flush=True)
    print("open that address in a browser (it holds the access token); Ctrl-C stops the preview",
          file=sys.stderr, flush=True)
    try:
        preview.wait()
    except KeyboardInterrupt:
        pass
    finally:
        preview.close(wait=False)  # a frame (or a first compile) in hand ends with the process
    return 0
