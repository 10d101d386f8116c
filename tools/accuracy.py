"""Accuracy report: ``python -m tools.accuracy [SCENES...] [--size WxH] [--samples N] [--out DIR]
[--hit-test paper|surfel|both] [--repeat N] [--json FILE] [--markdown]
[--guard-bands G0,G1,...] [--readme [PATH]]``.

Renders each scene with the discrete-point trace (:func:`engine.render.render`)
and with the exact analytic tracer (:func:`engine.reference.render_reference`),
and compares their 8-bit images of the displayed values e
(docs/scene-format.md "Colour management": round(clip(e, 0, 1) * 255) per
channel, e = c for a format 1 scene, the sRGB encoding of 2^exposure c for
a format 2 one, as its ``view`` and ``exposure`` say).  A pixel *agrees* when the largest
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
``clusters``
    the number of CLUSTER_TILE x CLUSTER_TILE (8 x 8) tiles of the image with
    more than :data:`CLUSTER_MIN` (8) on-path pixels that disagree
    (:func:`cluster_count`): speckle clusters, which a share of all pixels
    hides;
``seconds`` / ``reference_seconds``
    the render time of ours (``build_seconds``, the store, plus
    ``trace_seconds``, the refraction trace) and of the reference (tables and
    trace), each the best of ``--repeat`` runs after a warm-up, and their
    ratio ``speedup`` (reference / ours), all measured in this run.

Without SCENES it reports every packaged ``scenes/accuracy/*.toml``
(:data:`SCENE_DIR`, installed with the package).  The ``shadow_*`` scenes
set ``[scene] shadows = true`` (issue 17: the reference casts exact shadow
rays, :mod:`engine.reference`); their goal is ``within`` >= 99 % at the
default ``shadow_resolution``, and each row's ``shadows`` (in ``--json``)
says whether its scene has shadows.  The ``f2_*`` scenes are format 2
(issue 29): the sRGB view, sRGB textures, exposure with a point light's
fall-off, shadows and adaptive anti-aliasing (the reference applies the same
rule to its exact base samples); their goal is ``within_on_path`` >= 99.5 %.  Each scene and hit test
writes ``OUT/<scene>_<hit>.png`` (``--out``, default ``out/accuracy`` in the
current folder): ours | reference | mismatch mask.
In the mask, white is a pixel on path that disagrees, grey an off-path pixel
that disagrees, dark blue an off-path pixel that agrees, black an on-path
pixel that agrees.

With ``--guard-bands 0,0.1,0.25,0.5`` it sweeps the guard band instead
(:func:`sweep`, issue 10): each scene is rendered once per guard band G (the
scene's own ``guard_band`` replaced by G; the surfel hit test unless
``--hit-test`` says otherwise) and a row gives, beside ``within``,
``within_on_path`` and ``on_path`` (on path now means inside the *store's*
wider view), the cost of the band: ``store_size``, ``store_points`` and
``store_mb`` (:meth:`engine.store.pointstore.Store.stats`, 10^6 bytes), and
``build_seconds`` + ``trace_seconds`` = ``seconds``, each the median of
``--repeat`` runs (default 3, taken in rounds over the bands) after a
warm-up; ``gain`` is ``within`` minus that of the sweep's first guard band
(in percentage points) and ``cost`` the ratio of ``seconds`` to its.  The
reference image does not depend on the guard band (only its
``on_path`` does), so it is traced once per scene for the image and once per
band for ``on_path``.  The difference images are ``OUT/<scene>_<hit>_g<G>.png``.

``--readme [PATH]`` also writes the markdown table's accuracy columns (those
a rerun reproduces exactly: not the times) into PATH (default README.md in the current folder), between the
lines ``<!-- begin accuracy table -->`` and ``<!-- end accuracy table -->``
(:func:`tools._common.replace_section`).

``--samples N`` replaces every scene's ``[camera] samples`` (ours and the
reference alike average N x N sub-pixel samples; the size column then says
``320x240 (2x2 samples)``, the JSON rows hold ``samples``).

User mistakes (a missing scene, a bad ``--size``, ``--samples`` or ``--guard-bands``, a
README without the markers) print one line on stderr and exit with status 2.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from engine.color import display
from engine.scene.checks import MAX_SAMPLES
from engine.scene.loader import SceneError
from engine.reference import ReferenceResult, build_tables, render_reference
from engine.render import HIT_TESTS, Renderer
from engine.scene import Scene
from tools._common import (ToolError, add_readme_option, check_section, parse_size, replace_section,
                           scene_folder)

#: Largest per-channel 8-bit difference that still counts as agreement.
TOLERANCE = 8
#: Side in pixels of the image tiles a cluster count looks at.
CLUSTER_TILE = 8
#: A tile is a cluster when more than this many of its on-path pixels disagree.
CLUSTER_MIN = 8
#: The packaged accuracy scenes (package data of ``scenes``, not the repository's folder).
SCENE_DIR = scene_folder("accuracy")
#: Relative: in the current folder, wherever the package is installed.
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
    ("clusters", "clusters", "{}"),
    ("seconds", "ours s", "{:.3f}"),
    ("trace_seconds", "of it trace s", "{:.3f}"),
    ("reference_seconds", "reference s", "{:.3f}"),
    ("speedup", "reference / ours", "{:.1f}x"),
)
#: The README's columns: the accuracy alone, which a rerun reproduces exactly
#: (the times vary from run to run).
README_COLUMNS = COLUMNS[:8]
#: Columns of the guard-band sweep's tables.
SWEEP_COLUMNS = (
    ("scene", "scene", "{}"),
    ("size", "size", "{}"),
    ("hit_test", "hit test", "{}"),
    ("guard_band", "guard band", "{:g}"),
    ("store_size", "store", "{}"),
    ("within", "within 8/255", "{:.2%}"),
    ("gain", "gain", "{:+.2%}"),
    ("within_on_path", "on path within 8/255", "{:.2%}"),
    ("on_path", "on path", "{:.1%}"),
    ("store_points", "store points", "{:,}"),
    ("store_mb", "store MB", "{:.1f}"),
    ("build_seconds", "build s", "{:.3f}"),
    ("trace_seconds", "trace s", "{:.3f}"),
    ("seconds", "ours s", "{:.3f}"),
    ("cost", "cost", "{:.2f}x"),
)
#: Left-aligned (text) columns at the start of each table.
_TEXT_COLUMNS = 3
_SEP = 2  # grey pixels between the panels of a difference image


#: The section of the README that ``--readme`` rewrites.
README_SECTION = "accuracy table"


def to8(image) -> np.ndarray:
    """round(clip(c, 0, 1) * 255) as int32, (h, w, 3); NaN counts as 0."""
    x = np.clip(np.nan_to_num(np.asarray(image, dtype=np.float64), nan=0.0), 0.0, 1.0)
    return np.rint(x * 255.0).astype(np.int32)


def cluster_count(ours8, ref8, on_path, tolerance: int = TOLERANCE, tile: int = CLUSTER_TILE,
                  least: int = CLUSTER_MIN) -> int:
    """Tiles of ``tile`` x ``tile`` pixels with more than ``least`` wrong on-path pixels.

    Parameters
    ----------
    ours8, ref8 : ndarray of shape (h, w, 3), integer
        8-bit images (:func:`to8`).
    on_path : ndarray of shape (h, w), bool
        The reference's on-path mask.
    tolerance : int
        A pixel is wrong when some channel differs by more than this.

    Tiles at the right and bottom edges may be smaller; they count alike.
    """
    wrong = (np.abs(np.asarray(ours8, np.int32) - np.asarray(ref8, np.int32)).max(axis=-1) > tolerance)
    wrong &= np.asarray(on_path, dtype=bool)
    h, w = wrong.shape
    th, tw = -(-h // tile), -(-w // tile)
    padded = np.zeros((th * tile, tw * tile), np.int32)
    padded[:h, :w] = wrong
    per_tile = padded.reshape(th, tile, tw, tile).sum(axis=(1, 3))
    return int((per_tile > least).sum())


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
            repeat: int = 1, precision: str = "float32") -> dict:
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
    precision : {"float32", "float64"}
        Of the store's point attributes.

    Returns
    -------
    dict
        The row's numbers (see the module docstring): ``hit_test``, ``width``,
        ``height``, ``size``, ``pixels``, ``within``, ``within_on_path``,
        ``on_path``, ``mae``, ``clusters``, ``max_diff``, ``nonfinite`` (count of NaN / inf
        channels in ours), ``shadows`` (the scene's), ``seconds``, ``build_seconds``, ``trace_seconds``,
        ``reference_seconds``, ``speedup``;
        and ``images``: ``ours`` and ``reference`` (h, w, 3) uint8,
        ``diff`` (h, w) int32 (largest channel difference), ``on_path``
        (h, w) bool.
    """
    if hit_test not in HIT_TESTS:
        raise ValueError(f"hit test must be one of {sorted(HIT_TESTS)}, got {hit_test!r}")
    exact, ref_seconds = reference(scene, repeat) if ref is None else ref
    renderer, build_seconds = _best_time(lambda: Renderer(scene, hit_test, precision), repeat)
    # full: a second render() of an unchanged store re-traces nothing (incremental tiles)
    image, trace_seconds = _best_time(lambda: renderer.render(full=True), repeat)
    seconds = build_seconds + trace_seconds
    row = compare(scene, hit_test, image, exact.image, exact.on_path)
    images = row.pop("images")
    return {
        **row,
        "seconds": seconds,
        "build_seconds": build_seconds,
        "trace_seconds": trace_seconds,
        "reference_seconds": ref_seconds,
        "speedup": ref_seconds / seconds if seconds > 0 else float("inf"),
        "images": images,
    }


def compare(scene: Scene, hit_test: str, image, exact_image, on_path) -> dict:
    """The accuracy numbers of :func:`measure` for a rendered ``image``.

    Returns ``hit_test``, ``width``, ``height``, ``size``, ``pixels``,
    ``within``, ``within_on_path``, ``on_path``, ``mae``, ``clusters``,
    ``max_diff``, ``nonfinite``, ``shadows`` and ``images`` (as in :func:`measure`).
    """
    # in displayed values e (docs/scene-format.md "Colour management"): format 1's raw view is c itself
    view, exposure = getattr(scene, "view", "raw"), float(getattr(scene, "exposure", 0.0))
    ours8, ref8 = to8(display(image, view, exposure)), to8(display(exact_image, view, exposure))
    diff = np.abs(ours8 - ref8).max(axis=-1)
    ok = diff <= TOLERANCE
    on = np.asarray(on_path, dtype=bool)
    w, h, n = scene.camera.width, scene.camera.height, scene.camera.samples
    return {
        "hit_test": hit_test,
        "width": int(w),
        "height": int(h),
        "samples": int(n),
        "size": f"{w}x{h}" if n == 1 else f"{w}x{h} ({n}x{n} samples)",
        "pixels": int(w * h),
        "within": float(ok.mean()),
        "within_on_path": float(ok[on].mean()) if on.any() else float("nan"),
        "on_path": float(on.mean()),
        "mae": float(np.abs(ours8 - ref8).mean()),
        "clusters": cluster_count(ours8, ref8, on),
        "max_diff": int(diff.max()),
        "nonfinite": int((~np.isfinite(image)).sum()),
        "shadows": bool(scene.shadows),
        "images": {"ours": ours8.astype(np.uint8), "reference": ref8.astype(np.uint8),
                   "diff": diff, "on_path": on},
    }


def measure_guard_band(scene: Scene, guard_band: float, hit_test: str = "surfel",
                       exact_image: np.ndarray | None = None, repeat: int = 3) -> dict:
    """Accuracy and cost of one scene at one guard band.

    Parameters
    ----------
    scene : Scene
        Static; its own ``guard_band`` is replaced by ``guard_band``.
    guard_band : float
        In [0, 1] (docs/scene-format.md ``guard_band``).
    hit_test : {"paper", "surfel"}
    exact_image : ndarray of shape (h, w, 3), optional
        The reference image (it does not depend on the guard band); traced
        here if not given.  The reference's ``on_path`` is always traced at
        ``guard_band``.
    repeat : int
        Timed runs (build + trace); the times are their medians.

    Returns
    -------
    dict
        :func:`compare`'s numbers plus ``guard_band``, ``store_size``
        ("WxH"), ``store_width``, ``store_height``, ``store_points``,
        ``store_bytes``, ``store_mb``, ``build_seconds``, ``trace_seconds``
        and ``seconds`` (median of the per-run sums).
    """
    if hit_test not in HIT_TESTS:
        raise ValueError(f"hit test must be one of {sorted(HIT_TESTS)}, got {hit_test!r}")
    scene = replace(scene, guard_band=float(guard_band))
    exact = render_reference(scene, build_tables(scene))
    renderer, image, times = None, None, []
    for _ in range(max(1, repeat)):
        renderer, image, build, trace = _timed_render(scene, hit_test)
        times.append((build, trace))
    return _guard_row(scene, hit_test, renderer, image, exact.image if exact_image is None else exact_image,
                      exact.on_path, times)


def _timed_render(scene: Scene, hit_test: str):
    t0 = time.perf_counter()
    renderer = Renderer(scene, hit_test)
    t1 = time.perf_counter()
    image = renderer.render(full=True)
    t2 = time.perf_counter()
    return renderer, image, t1 - t0, t2 - t1


def _guard_row(scene, hit_test, renderer, image, exact_image, on_path, times) -> dict:
    stats = renderer.store.stats()
    v = renderer.store_view
    return {
        **compare(scene, hit_test, image, exact_image, on_path),
        "guard_band": float(scene.guard_band),
        "store_width": int(v.store_width),
        "store_height": int(v.store_height),
        "store_size": f"{v.store_width}x{v.store_height}",
        "store_points": int(stats["points"]),
        "store_bytes": int(stats["bytes"]),
        "store_mb": stats["bytes"] / 1e6,
        "build_seconds": statistics.median(b for b, _ in times),
        "trace_seconds": statistics.median(t for _, t in times),
        "seconds": statistics.median(b + t for b, t in times),
    }


def sweep(scene: Scene, guard_bands, hit_test: str = "surfel", repeat: int = 3) -> list[dict]:
    """:func:`measure_guard_band` at each guard band, with ``gain`` and ``cost``.

    The timed runs go round the guard bands ``repeat`` times (band after band
    in each round), so a slow spell of a shared machine touches every band
    alike.  ``gain`` is the row's ``within`` minus the first row's, ``cost``
    its ``seconds`` over the first row's.  The reference image is traced once
    (it does not depend on the band), its ``on_path`` once per band.
    """
    if hit_test not in HIT_TESTS:
        raise ValueError(f"hit test must be one of {sorted(HIT_TESTS)}, got {hit_test!r}")
    exact_image = render_reference(scene, build_tables(scene)).image
    states = [replace(scene, guard_band=float(g)) for g in guard_bands]
    on_paths = [render_reference(s, build_tables(s)).on_path for s in states]
    last = [None] * len(states)
    times = [[] for _ in states]
    for _ in range(max(1, repeat)):
        for k, s in enumerate(states):
            renderer, image, build, trace = _timed_render(s, hit_test)
            last[k] = (renderer, image)
            times[k].append((build, trace))
    rows = [_guard_row(s, hit_test, *last[k], exact_image, on_paths[k], times[k])
            for k, s in enumerate(states)]
    for row in rows:
        row["gain"] = row["within"] - rows[0]["within"]
        row["cost"] = row["seconds"] / rows[0]["seconds"] if rows[0]["seconds"] > 0 else float("inf")
    return rows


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


def _guard_bands(text: str) -> list[float]:
    try:
        bands = [float(x) for x in text.split(",")]
    except ValueError:
        raise ToolError(f"--guard-bands must be comma-separated numbers (for example 0,0.1,0.25), "
                         f"got {text!r}") from None
    bad = [g for g in bands if not 0.0 <= g <= 1.0]
    if bad:
        raise ToolError(f"--guard-bands values must be in [0, 1], got {bad[0]:g}")
    return bands


def _table(rows: list[dict], markdown: bool, columns=COLUMNS) -> str:
    cells = [[fmt.format(r[key]) for key, _, fmt in columns] for r in rows]
    heads = [head for _, head, _ in columns]
    if markdown:
        lines = ["| " + " | ".join(heads) + " |",
                 "|" + "|".join("---" if k < _TEXT_COLUMNS else "---:" for k in range(len(heads))) + "|"]
        lines += ["| " + " | ".join(c) + " |" for c in cells]
        return "\n".join(lines)
    widths = [max(len(x) for x in col) for col in zip(heads, *cells)]
    line = lambda c: "  ".join(x.ljust(n) if k < _TEXT_COLUMNS else x.rjust(n)  # noqa: E731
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
    p.add_argument("scenes", nargs="*", help="scene files (.toml or .py); default the packaged scenes/accuracy/*.toml")
    p.add_argument("--size", help="WIDTHxHEIGHT, overrides each scene's camera")
    p.add_argument("--samples", type=int, metavar="N",
                   help="N x N samples per pixel, overrides each scene's camera (ours and the reference)")
    p.add_argument("--out", default=str(DEFAULT_OUT), help="folder for the difference PNGs (default out/accuracy in the current folder)")
    p.add_argument("--hit-test", choices=sorted(HIT_TESTS) + ["both"],
                   help="default both; surfel with --guard-bands")
    p.add_argument("--repeat", type=int,
                   help="best of N timed runs (default 1); with --guard-bands the median of N (default 3)")
    p.add_argument("--guard-bands", metavar="G0,G1,...",
                   help="sweep these guard bands (each in [0, 1]) instead of the plain report")
    p.add_argument("--precision", choices=("float32", "float64"), default="float32",
                   help="of the stored points (default float32)")
    p.add_argument("--json", help="also write the rows as JSON to this file")
    p.add_argument("--markdown", action="store_true", help="print a markdown table (for the README)")
    add_readme_option(p, README_SECTION)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse already printed its message
        return 2 if exc.code else 0
    try:
        return _report(args)
    except (SceneError, ToolError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _report(args) -> int:
    from anim.sceneio import load
    from anim.timeline import evaluate
    from anim.outputs.video import write_png

    size = parse_size(args.size) if args.size else None
    bands = _guard_bands(args.guard_bands) if args.guard_bands is not None else None
    if args.repeat is None:
        args.repeat = 1 if bands is None else 3
    if args.repeat < 1:
        raise ToolError(f"--repeat must be >= 1, got {args.repeat}")
    if args.hit_test is None:
        args.hit_test = "both" if bands is None else "surfel"
    paths = [Path(p) for p in args.scenes] or sorted(SCENE_DIR.glob("*.toml"))
    if not paths:
        raise ToolError(f"no scenes given and none in {SCENE_DIR}")
    if args.readme is not None:
        if bands is not None:
            raise ToolError("--readme writes the accuracy table, not a --guard-bands sweep")
        check_section(args.readme, README_SECTION)
    if args.samples is not None and not 1 <= args.samples <= MAX_SAMPLES:
        raise ToolError(f"--samples must be in 1..{MAX_SAMPLES}, got {args.samples}")
    scenes = []
    for path in paths:  # every scene is checked before anything is rendered
        scene = evaluate(load(path), 0.0)
        scene = scene.with_size(*size) if size else scene
        scenes.append((path.stem, scene.with_samples(args.samples) if args.samples else scene))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
    hit_tests = sorted(HIT_TESTS) if args.hit_test == "both" else [args.hit_test]
    _warm(scenes[0][1], hit_tests)
    if bands is not None:
        return _report_sweep(args, scenes, bands, hit_tests, out, write_png)
    rows = []
    for name, scene in scenes:
        ref = reference(scene, args.repeat)
        for hit in hit_tests:
            row = measure(scene, hit, ref, args.repeat, args.precision)
            images = row.pop("images")
            png = out / f"{name}_{hit}.png"
            write_png(png, difference_image(images))
            rows.append({"scene": name, **row, "diff_image": str(png)})
    print(_table(rows, args.markdown))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2) + "\n")
    if args.readme is not None:
        replace_section(args.readme, README_SECTION, _table(rows, True, README_COLUMNS))
    return 0


def _report_sweep(args, scenes, bands, hit_tests, out, write_png) -> int:
    rows = []
    for name, scene in scenes:
        for hit in hit_tests:
            for row in sweep(scene, bands, hit, args.repeat):
                images = row.pop("images")
                png = out / f"{name}_{hit}_g{row['guard_band']:g}.png"
                write_png(png, difference_image(images))
                rows.append({"scene": name, **row, "diff_image": str(png)})
    print(_table(rows, args.markdown, SWEEP_COLUMNS))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
