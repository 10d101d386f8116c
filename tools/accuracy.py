"""Accuracy report: ``python -m tools.accuracy [SCENES...] [--size WxH] [--out DIR]
[--hit-test paper|surfel|both] [--repeat N] [--json FILE] [--markdown]``.

Renders each scene with the discrete-point trace (:func:`engine.render.render`)
and with the exact analytic tracer (:func:`engine.reference.render_reference`),
and compares their 8-bit images (DESIGN.md "Conventions":
round(clip(c, 0, 1) * 255) per channel).  A pixel *agrees* when the largest
channel difference is at most :data:`TOLERANCE` (8 of 255).  Per scene and hit
test a row gives

``within``
    the fraction of all pixels that agree;
``within_on_path``
    the same over the pixels whose exact chain stays inside the camera's view
    (the reference's ``on_path``): the only pixels the store can get right,
    since a ray that leaves the view finds nothing in it;
``on_path``
    the fraction of pixels that are on path;
``mae``
    the mean absolute difference over all pixels and channels, 8-bit units;
``seconds`` / ``reference_seconds``
    the render time of ours (``build_seconds``, the store, plus
    ``trace_seconds``, the refraction trace) and of the reference (tables and
    trace), each the best of ``--repeat`` runs after a warm-up, and their
    ratio ``speedup`` (reference / ours), all measured in this run.

Without SCENES it reports every ``scenes/accuracy/*.toml``.  Each scene and
hit test writes ``OUT/<scene>_<hit>.png``: ours | reference | mismatch mask.
In the mask, white is a pixel on path that disagrees, grey an off-path pixel
that disagrees, dark blue an off-path pixel that agrees, black an on-path
pixel that agrees.

User mistakes (a missing scene, a bad ``--size``) print one line on stderr
and exit with status 2.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from engine.loader import SceneError
from engine.reference import ReferenceResult, build_tables, render_reference
from engine.render import HIT_TESTS, Renderer
from engine.scene import Scene

#: Largest per-channel 8-bit difference that still counts as agreement.
TOLERANCE = 8
SCENE_DIR = Path(__file__).resolve().parent.parent / "scenes" / "accuracy"
DEFAULT_OUT = Path("out") / "accuracy"
#: Columns of the text and markdown tables: (key, heading, format).
COLUMNS = (
    ("scene", "scene", "{}"),
    ("size", "size", "{}"),
    ("hit_test", "hit test", "{}"),
    ("within", "within 8/255", "{:.2%}"),
    ("within_on_path", "on path within 8/255", "{:.2%}"),
    ("on_path", "on path", "{:.1%}"),
    ("mae", "MAE (8-bit)", "{:.2f}"),
    ("seconds", "ours s", "{:.3f}"),
    ("trace_seconds", "of it trace s", "{:.3f}"),
    ("reference_seconds", "reference s", "{:.3f}"),
    ("speedup", "reference / ours", "{:.1f}x"),
)
_SEP = 2  # grey pixels between the panels of a difference image


class UsageError(ValueError):
    """A command-line mistake (exit status 2)."""


def to8(image) -> np.ndarray:
    """round(clip(c, 0, 1) * 255) as int32, (h, w, 3); NaN counts as 0."""
    x = np.clip(np.nan_to_num(np.asarray(image, dtype=np.float64), nan=0.0), 0.0, 1.0)
    return np.rint(x * 255.0).astype(np.int32)


def _best_time(fn, repeat: int):
    best, result = float("inf"), None
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        result = fn()
        best = min(best, time.perf_counter() - t0)
    return result, best


def reference(scene: Scene, repeat: int = 1) -> tuple[ReferenceResult, float]:
    """The exact result of ``scene`` and its best time in seconds (tables + trace)."""
    return _best_time(lambda: render_reference(scene, build_tables(scene)), repeat)


def measure(scene: Scene, hit_test: str, ref: tuple[ReferenceResult, float] | None = None,
            repeat: int = 1) -> dict:
    """Compare one static scene's discrete render with the exact one.

    Parameters
    ----------
    scene : Scene
        Static (timeline evaluated); its camera decides the size.
    hit_test : {"paper", "surfel"}
    ref : (ReferenceResult, float), optional
        :func:`reference` of the same scene, to share between hit tests.
    repeat : int
        Best of this many timed runs (kernels are assumed compiled).

    Returns
    -------
    dict
        The row's numbers (see the module docstring): ``hit_test``, ``width``,
        ``height``, ``size``, ``pixels``, ``within``, ``within_on_path``,
        ``on_path``, ``mae``, ``max_diff``, ``nonfinite`` (count of NaN / inf
        channels in ours), ``seconds``, ``build_seconds``, ``trace_seconds``,
        ``reference_seconds``, ``speedup``;
        and ``images``: ``ours`` and ``reference`` (h, w, 3) uint8,
        ``diff`` (h, w) int32 (largest channel difference), ``on_path``
        (h, w) bool.
    """
    if hit_test not in HIT_TESTS:
        raise ValueError(f"hit test must be one of {sorted(HIT_TESTS)}, got {hit_test!r}")
    exact, ref_seconds = reference(scene, repeat) if ref is None else ref
    renderer, build_seconds = _best_time(lambda: Renderer(scene, hit_test), repeat)
    image, trace_seconds = _best_time(renderer.render, repeat)
    seconds = build_seconds + trace_seconds
    ours8, ref8 = to8(image), to8(exact.image)
    diff = np.abs(ours8 - ref8).max(axis=-1)
    ok = diff <= TOLERANCE
    on = exact.on_path
    w, h = scene.camera.width, scene.camera.height
    return {
        "hit_test": hit_test,
        "width": int(w),
        "height": int(h),
        "size": f"{w}x{h}",
        "pixels": int(w * h),
        "within": float(ok.mean()),
        "within_on_path": float(ok[on].mean()) if on.any() else float("nan"),
        "on_path": float(on.mean()),
        "mae": float(np.abs(ours8 - ref8).mean()),
        "max_diff": int(diff.max()),
        "nonfinite": int((~np.isfinite(image)).sum()),
        "seconds": seconds,
        "build_seconds": build_seconds,
        "trace_seconds": trace_seconds,
        "reference_seconds": ref_seconds,
        "speedup": ref_seconds / seconds if seconds > 0 else float("inf"),
        "images": {"ours": ours8.astype(np.uint8), "reference": ref8.astype(np.uint8),
                   "diff": diff, "on_path": on},
    }


def difference_image(images: dict) -> np.ndarray:
    """ours | reference | mismatch mask, side by side, (h, 3 w + 2 sep, 3) uint8."""
    ours, ref, diff, on = images["ours"], images["reference"], images["diff"], images["on_path"]
    h, w = diff.shape
    bad = diff > TOLERANCE
    mask = np.zeros((h, w, 3), np.uint8)
    mask[~on & ~bad] = (0, 0, 90)
    mask[~on & bad] = (128, 128, 128)
    mask[on & bad] = (255, 255, 255)
    sep = np.full((h, _SEP, 3), 160, np.uint8)
    return np.concatenate([ours, sep, ref, sep, mask], axis=1)


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise UsageError(f"--size must look like WIDTHxHEIGHT (for example 320x240), got {text!r}") from None
    if not (1 <= w <= 16384 and 1 <= h <= 16384):
        raise UsageError(f"--size sides must be in 1..16384, got {text!r}")
    return w, h


def _table(rows: list[dict], markdown: bool) -> str:
    cells = [[fmt.format(r[key]) for key, _, fmt in COLUMNS] for r in rows]
    heads = [head for _, head, _ in COLUMNS]
    if markdown:
        lines = ["| " + " | ".join(heads) + " |",
                 "|" + "|".join("---" if k < 3 else "---:" for k in range(len(heads))) + "|"]
        lines += ["| " + " | ".join(c) + " |" for c in cells]
        return "\n".join(lines)
    widths = [max(len(x) for x in col) for col in zip(heads, *cells)]
    line = lambda c: "  ".join(x.ljust(n) if k < 3 else x.rjust(n)  # noqa: E731
                               for k, (x, n) in enumerate(zip(c, widths)))
    return "\n".join([line(heads), line(["-" * n for n in widths])] + [line(c) for c in cells])


def _warm(scene: Scene, hit_tests) -> None:
    """Compile (or load) the kernels on a tiny copy, so timings exclude it."""
    tiny = scene.with_size(8, 6)
    render_reference(tiny)
    for hit in hit_tests:
        Renderer(tiny, hit).render()


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m tools.accuracy", description=__doc__.splitlines()[0])
    p.add_argument("scenes", nargs="*", help="scene files (.toml or .py); default scenes/accuracy/*.toml")
    p.add_argument("--size", help="WIDTHxHEIGHT, overrides each scene's camera")
    p.add_argument("--out", default=str(DEFAULT_OUT), help="folder for the difference PNGs (default out/accuracy)")
    p.add_argument("--hit-test", choices=sorted(HIT_TESTS) + ["both"], default="both")
    p.add_argument("--repeat", type=int, default=1, help="best of N timed runs (default 1)")
    p.add_argument("--json", help="also write the rows as JSON to this file")
    p.add_argument("--markdown", action="store_true", help="print a markdown table (for the README)")
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse already printed its message
        return 2 if exc.code else 0
    try:
        return _report(args)
    except (SceneError, UsageError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _report(args) -> int:
    from anim.sceneio import load
    from anim.timeline import evaluate
    from anim.video import write_png

    size = _size(args.size) if args.size else None
    if args.repeat < 1:
        raise UsageError(f"--repeat must be >= 1, got {args.repeat}")
    paths = [Path(p) for p in args.scenes] or sorted(SCENE_DIR.glob("*.toml"))
    if not paths:
        raise UsageError(f"no scenes given and none in {SCENE_DIR}")
    scenes = []
    for path in paths:  # every scene is checked before anything is rendered
        scene = evaluate(load(path), 0.0)
        scenes.append((path.stem, scene.with_size(*size) if size else scene))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    hit_tests = sorted(HIT_TESTS) if args.hit_test == "both" else [args.hit_test]
    _warm(scenes[0][1], hit_tests)
    rows = []
    for name, scene in scenes:
        ref = reference(scene, args.repeat)
        for hit in hit_tests:
            row = measure(scene, hit, ref, args.repeat)
            images = row.pop("images")
            png = out / f"{name}_{hit}.png"
            write_png(png, difference_image(images))
            rows.append({"scene": name, **row, "diff_image": str(png)})
    print(_table(rows, args.markdown))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
