"""Benchmarks: ``python -m tools.bench [--sizes 640x480,...] [--repeat N] [--json FILE] [--plot FILE] [--readme [PATH]]``.

``--meshes`` instead measures the mesh kind's goals (issue 19): reading a
100k-triangle binary PLY, re-placing it in a frame (no file reads), and the
back-projection of a sphere against the same triangles from a mesh file.

``--gltf`` instead measures the glTF import's goals (issue 30): loading a
100k-triangle ``.glb`` (warm: the caches cleared, the interpreter and its
imports warm), a frame in which one animated node moves against the same
move of a TOML surface, and the files read after the first frame (none).

``--compile`` instead measures the cold start: the compile seconds of each
numba kernel the still needs (numba's compile events, in a fresh process
with an empty ``NUMBA_CACHE_DIR``, every kernel compiled in that process:
no compile helper), and the wall seconds of the still and of the README's
demo in fresh processes as users run them (with the helper of
engine/jit/warmup.py), with an empty and a filled cache.

Every number is the median of ``--repeat`` runs after a warm-up, and every
ratio is computed from numbers measured in the same run (these machines are
shared and noisy; compare ratios, not seconds, across runs).  ``--readme [PATH]``
also writes the markdown table into PATH (default README.md in the current
folder), between the lines ``<!-- begin performance table -->`` and
``<!-- end performance table -->``.  User mistakes print one line on stderr
and exit with status 2.

Scenes (built here, so the benchmark does not drift with the demo files):

``glass``
    docs/how-it-works.md's glass sphere over a checker floor in front of a wall, plus a
    small opaque ball that moves for the incremental frame.
``many``
    20 surfaces (spheres, boxes, a torus, floor and wall): the cost of
    replacing one small sphere against a full build.
``dense``
    nested spheres and slabs for about a million points at 640 x 480: the
    store build rate.
``shadows``
    ``glass`` with ``[scene] shadows = true`` (one directional light, the
    default ``shadow_resolution``).

``--adaptive 2,3`` measures adaptive anti-aliasing (issue 29): the
``glass`` scene and the demo with ``view = "srgb"``, at each ``samples``
value with ``aa = "full"`` and ``"adaptive"``, alternating in one run; each
row gives the share of refined pixels and the adaptive / full ratios of the
full frame (a rebuild of a scene rendered before: the pixels refined last frame
are traced with the base samples), the trace and the incremental frame, and
of a new renderer's first frame (nothing to guess from) (goals: at most 0.5
at 2, 0.35 at 3, full frame at 640 x 480).  ``--exr`` measures writing a
1920 x 1080 OpenEXR frame with every render output (goal: 100 ms),
alternating with numpy writing the same pixel bytes, and the load average.

``--fresnel`` measures the glass scene with Fresnel reflection on its ball
against without, alternating in one run.

``--scaling [PNG]`` instead measures frames against the number of surfaces
(issue 32): one small sphere moves among N static surfaces holding about the
same points, for each N of ``SCALING_COUNTS``; the incremental frame, the
full frame and a cold build, with ratios to the first N from the same run.
``--loading [N]`` times loading and validating a scene file of N surfaces,
stage by stage.
``--mitsuba`` measures the glass scene's full frame (the store rebuilt, as
in every frame of a camera orbit) against Mitsuba 3's ``llvm_ad_rgb``
variant rendering the same scene at 1 sample per pixel, alternating in one
run, and their ratio (issue 33's goal: at most 1.0x, stretch 0.5x).  Mitsuba
is an optional extra (``pip install mitsuba``, plus the system's libLLVM for
the LLVM variant); without it the reason is printed instead.

``--shadows`` instead measures what shadows cost: the ``glass`` scene with
and without them, alternating in one run (full frame, trace, and the
incremental frame in which the small opaque ball moves), for each
``--shadow-resolutions`` entry.

``--preview`` instead measures the live preview in a real browser (issue 31,
:mod:`tools.preview_bench`): the median of 20 edits moving one small surface
at 640 x 480, from the scene file written to the new frame decoded in the
page, against the renderer's incremental frame time; and scrubbing the demo,
frames per second in the page against the renderer alone.

``--samples 1,2,3`` instead measures what anti-aliasing costs: the ``glass``
scene (format 1: ``aa = "full"``) at each ``[camera] samples`` value, alternating in one run (full
frame, trace, and the incremental frame in which the small opaque ball
moves), and each one's ratio to the first value's (issue 18's goal:
``samples = 2`` at most 4.4x the frame without it, at 640 x 480).
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import shlex
import statistics
import sys
import time
from dataclasses import replace

import numpy as np

from engine.scene.checks import MAX_SAMPLES
from engine.render import Renderer, surface_points
from engine.scene import Camera, Checker, Key, Light, Material, Scene, Surface
from tools._common import ToolError, add_readme_option, check_section, replace_section, scene_folder

#: The section of the README that ``--readme`` rewrites.
README_SECTION = "performance table"


def _floor_and_wall():
    return (
        Surface("floor", "rectangle", {"corner": (-5.0, 0.0, 5.0), "edge_u": (10.0, 0.0, 0.0),
                                       "edge_v": (0.0, 0.0, -10.0)}, (4, 4),
                material=Material(shading="lambert", checker=Checker((20, 20), (0.1, 0.1, 0.1)))),
        Surface("wall", "rectangle", {"corner": (-5.0, 0.0, -3.0), "edge_u": (10.0, 0.0, 0.0),
                                      "edge_v": (0.0, 6.0, 0.0)}, (4, 4),
                material=Material(color=(0.8, 0.3, 0.2), shading="lambert",
                                  checker=Checker((14, 8), (0.9, 0.9, 0.3)))),
    )


def glass_scene(width=640, height=480) -> Scene:
    return Scene(
        camera=Camera(eye=(0.0, 1.2, 4.0), look_at=(0.0, 0.6, 0.0), fov=45.0, width=width, height=height),
        surfaces=(Surface("ball", "sphere", {"center": (0.0, 0.8, 0.0), "radius": 0.8}, (64, 32),
                          material=Material(opacity=0.0, ior=1.5)),)
        + _floor_and_wall()
        + (Surface("mover", "sphere", {"center": (0.9, 0.2, 1.0), "radius": 0.2}, (24, 12),
                   material=Material(color=(0.2, 0.4, 0.9))),),
        lights=(Light(direction=(-1.0, -2.0, -1.0)),),
        background=(0.2, 0.3, 0.5),
        guard_band=0.0,  # no band (the automatic one is 0.25), so the numbers compare with earlier runs
    )


def many_scene(width=640, height=480) -> Scene:
    rng = np.random.default_rng(7)
    surfaces = list(_floor_and_wall())
    for k in range(18):
        x, z = rng.uniform(-2.5, 2.5), rng.uniform(-2.0, 1.5)
        if k % 3 == 2:
            surfaces.append(Surface(f"box{k}", "box", {"center": (x, 0.25, z), "size": (0.5, 0.5, 0.5)},
                                    (4, 4), material=Material(color=tuple(rng.uniform(0.2, 1.0, 3)))))
        else:
            surfaces.append(Surface(f"s{k}", "sphere", {"center": (x, 0.3, z), "radius": 0.3}, (32, 16),
                                    material=Material(color=tuple(rng.uniform(0.2, 1.0, 3)),
                                                      opacity=0.2 if k % 4 == 0 else 1.0)))
    return replace(glass_scene(width, height), surfaces=tuple(surfaces))


def dense_scene(width=640, height=480) -> Scene:
    surfaces = list(_floor_and_wall())
    for k in range(4):
        surfaces.append(Surface(f"shell{k}", "sphere", {"center": (0.0, 1.0, 0.0), "radius": 1.6 - 0.3 * k},
                                (96, 48), material=Material(opacity=0.3)))
    return replace(glass_scene(width, height), surfaces=tuple(surfaces))


def shadow_scene(width=640, height=480, resolution=None) -> Scene:
    scene = replace(glass_scene(width, height), shadows=True)
    return scene if resolution is None else replace(scene, shadow_resolution=int(resolution))


def _alternating(scenes: dict, repeat: int, moving: str = "mover", raw: bool = False) -> dict:
    """Median ms of the full frame, the trace and the incremental frame (the
    surface ``moving`` moves) of each scene, measured alternating in one run
    (with ``raw``, also each repetition's seconds under ``"raw"``)."""
    index = [s.id for s in next(iter(scenes.values())).surfaces].index(moving)
    renderers = {k: Renderer(s) for k, s in scenes.items()}
    for r in renderers.values():
        r.render()
    times = {(k, m): [] for k in scenes for m in ("full", "trace", "incremental")}
    for rep in range(repeat):
        for k, scene in scenes.items():
            r = renderers[k]
            t = time.perf_counter()
            r.rebuild(scene)
            r.render()
            times[k, "full"].append(time.perf_counter() - t)
            t = time.perf_counter()
            r.render(full=True)
            times[k, "trace"].append(time.perf_counter() - t)
            moved = replace(scene.surfaces[index], translate=(0.0, 0.0, 0.05 * (rep % 4 + 1)))
            t = time.perf_counter()
            r.update_surface(index, moved)
            r.render()
            times[k, "incremental"].append(time.perf_counter() - t)
    out = {key: 1e3 * statistics.median(v) for key, v in times.items()}
    out["renderers"] = renderers
    if raw:
        out["raw"] = times  # seconds, one a repetition: (scene, measurement) -> list
    return out


def shadow_rows(width: int, height: int, resolutions, repeat: int) -> list[dict]:
    """Shadows off and on, alternating in one run: the medians of each
    measurement and their ratios (see the module notes)."""
    rows = []
    for res in resolutions:
        ms = _alternating({"off": glass_scene(width, height), "on": shadow_scene(width, height, res)}, repeat)
        st = ms.pop("renderers")["on"].shadows.stats()
        rows.append({"size": f"{width}x{height}", "shadow_resolution": st["resolution"], "light_points": st["points"],
                     **{f"{k}_{m}_ms": v for (k, m), v in ms.items()},
                     "on_over_off_full": ms["on", "full"] / ms["off", "full"],
                     "on_over_off_trace": ms["on", "trace"] / ms["off", "trace"],
                     "incremental_over_full_on": ms["on", "incremental"] / ms["on", "full"]})
    return rows


def fresnel_scene(width=640, height=480) -> Scene:
    """``glass`` with Fresnel reflection on its glass ball."""
    scene = glass_scene(width, height)
    ball = scene.surfaces[0]
    return replace(scene, surfaces=(replace(ball, material=replace(ball.material, fresnel=True)),) + scene.surfaces[1:])


def fresnel_markdown(width: int, height: int, repeat: int) -> str:
    """Fresnel off and on (the glass ball), alternating in one run."""
    ms = _alternating({"off": glass_scene(width, height), "on": fresnel_scene(width, height)}, repeat)
    ms.pop("renderers")
    lines = ["| size | full ms off / on | on/off | trace ms off / on | on/off |", "|---|---:|---:|---:|---:|",
             f"| {width}x{height} | {ms['off', 'full']:.1f} / {ms['on', 'full']:.1f} | "
             f"{ms['on', 'full'] / ms['off', 'full']:.2f} | {ms['off', 'trace']:.1f} / {ms['on', 'trace']:.1f} | "
             f"{ms['on', 'trace'] / ms['off', 'trace']:.2f} |"]
    return "\n".join(lines)


def mitsuba_rows(width: int, height: int, repeat: int, spp: int = 1) -> dict:
    """The glass scene's full frame (store rebuilt, as every frame of a
    camera orbit) against Mitsuba's ``llvm_ad_rgb`` render of the same scene
    at ``spp`` samples per pixel (:mod:`tools._mitsuba`), alternating in one
    run; ``{"reason": ...}`` when Mitsuba cannot be had."""
    from tools._mitsuba import VARIANT, load_mitsuba, mitsuba_dict, render_ms
    mi, reason = load_mitsuba()
    if mi is None:
        return {"reason": reason}
    import tempfile
    scene = glass_scene(width, height)
    with tempfile.TemporaryDirectory() as folder:
        loaded = mi.load_dict(mitsuba_dict(scene, folder))
    r = Renderer(scene)

    def full_frame():
        t = time.perf_counter()
        r.rebuild(scene)
        r.render()
        return 1e3 * (time.perf_counter() - t)

    for _ in range(2):  # warm-up: numba's and DrJit's kernels compiled or loaded
        full_frame()
        render_ms(mi, loaded, spp)
    ours, theirs = [], []
    for _ in range(repeat):
        ours.append(full_frame())
        theirs.append(render_ms(mi, loaded, spp))
    ms, mits = statistics.median(ours), statistics.median(theirs)
    return {"size": f"{width}x{height}", "variant": VARIANT, "spp": spp, "full_frame_ms": ms, "mitsuba_ms": mits,
            "ratio": ms / mits, "ratios_of_pairs": statistics.median(a / b for a, b in zip(ours, theirs))}


def mitsuba_markdown(res: dict) -> str:
    if "reason" in res:
        return f"Mitsuba not measured: {res['reason']}"
    return ("| size | full frame ms (store rebuilt) | Mitsuba " + res["variant"] + f" {res['spp']} spp ms | "
            "ratio | median ratio of pairs |\n|---|---:|---:|---:|---:|\n"
            f"| {res['size']} | {res['full_frame_ms']:.1f} | {res['mitsuba_ms']:.1f} | {res['ratio']:.2f} | "
            f"{res['ratios_of_pairs']:.2f} |")


def shadow_markdown(rows) -> str:
    head = ("| size | shadow_resolution | light points | full ms off / on | on/off | trace ms off / on | on/off "
            "| incremental ms on | incr./full (on) |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    lines = [head] + [
        f"| {r['size']} | {r['shadow_resolution']} | {r['light_points']:,} | {r['off_full_ms']:.1f} / "
        f"{r['on_full_ms']:.1f} | {r['on_over_off_full']:.2f} | {r['off_trace_ms']:.1f} / {r['on_trace_ms']:.1f} "
        f"| {r['on_over_off_trace']:.2f} | {r['on_incremental_ms']:.1f} | {r['incremental_over_full_on']:.3f} |"
        for r in rows]
    return "\n".join(lines)


def sample_rows(width: int, height: int, samples, repeat: int) -> list[dict]:
    """The glass scene at each ``samples`` value, alternating in one run: the
    medians of each measurement and their ratios to the first value's (see
    the module notes)."""
    base = glass_scene(width, height)
    scenes = {n: base.with_samples(n) for n in samples}
    ms = _alternating(scenes, repeat)
    renderers = ms.pop("renderers")
    first = samples[0]
    rows = []
    for n in scenes:
        st = renderers[n].store.stats()
        v = renderers[n].view
        rows.append({"size": f"{width}x{height}", "samples": n, "grid": f"{v.width}x{v.height}",
                     "points": st["points"], "store_mb": st["bytes"] / 2 ** 20,
                     **{f"{m}_ms": ms[n, m] for m in ("full", "trace", "incremental")},
                     **{f"{m}_ratio": ms[n, m] / ms[first, m] for m in ("full", "trace", "incremental")}})
    return rows


def sample_markdown(rows) -> str:
    first = rows[0]["samples"]
    head = (f"| size | samples | sample grid | points | store MB | full ms | full / {first} | trace ms | "
            f"trace / {first} | incremental ms | incr. / {first} |\n"
            "|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    lines = [head] + [
        f"| {r['size']} | {r['samples']} | {r['grid']} | {r['points']:,} | {r['store_mb']:.1f} | "
        f"{r['full_ms']:.1f} | {r['full_ratio']:.2f} | {r['trace_ms']:.1f} | {r['trace_ratio']:.2f} | "
        f"{r['incremental_ms']:.1f} | {r['incremental_ratio']:.2f} |"
        for r in rows]
    return "\n".join(lines)


def adaptive_rows(width: int, height: int, samples, repeat: int) -> list[dict]:
    """Adaptive anti-aliasing against the full N x N mean (issue 29's goals):
    the ``glass`` scene and the demo (``scenes/rolling_ball.toml`` at its
    gallery frame), each with ``view = "srgb"``, at each N of ``samples``
    with ``aa = "full"`` and ``aa = "adaptive"``, alternating in one run (full
    frame, trace, incremental frame); per N the ratio adaptive / full and
    the share of refined pixels."""
    from anim.sceneio import load
    from anim.timeline import evaluate

    demo = evaluate(load(scene_folder() / "rolling_ball.toml"), 36 / 24).with_size(width, height)
    rows = []
    for name, base, moving in (("glass", glass_scene(width, height), "mover"), ("demo", demo, "ball")):
        base = replace(base, view="srgb")
        scenes = {(aa, n): replace(base, camera=replace(base.camera, samples=n, aa=aa))
                  for n in samples for aa in ("full", "adaptive")}
        ms = _alternating(scenes, repeat, moving, raw=True)
        renderers = ms.pop("renderers")
        raw = ms.pop("raw")
        first = _first_frames(scenes, repeat)  # no earlier frame to guess the refined pixels from
        for n in samples:
            refined = renderers["adaptive", n].last_refined
            rows.append({"scene": name, "size": f"{width}x{height}", "samples": n,
                         "refined": float(refined.mean()) if refined is not None else 1.0,
                         **{f"{aa}_{m}_ms": ms[(aa, n), m] for aa in ("full", "adaptive")
                            for m in ("full", "trace", "incremental")},
                         **{f"{m}_ratio": ms[("adaptive", n), m] / ms[("full", n), m]
                            for m in ("full", "trace", "incremental")},
                         # the two frames of a repetition were measured a moment apart: their ratio
                         # drifts less with the machine's load than the medians' ratio does
                         "full_pair_ratio": statistics.median(
                             a / f for a, f in zip(raw[("adaptive", n), "full"], raw[("full", n), "full"])),
                         "full_first_ms": first["full", n], "adaptive_first_ms": first["adaptive", n],
                         "first_ratio": first["adaptive", n] / first["full", n]})
    return rows


def _first_frames(scenes: dict, repeat: int) -> dict:
    """Median ms of a new renderer's first frame (build and render) of each
    scene, alternating: what a still costs, with nothing rendered before."""
    times = {k: [] for k in scenes}
    for _ in range(repeat):
        for k, scene in scenes.items():
            t = time.perf_counter()
            Renderer(scene).render()
            times[k].append(time.perf_counter() - t)
    return {k: 1e3 * statistics.median(v) for k, v in times.items()}


def adaptive_markdown(rows) -> str:
    head = ("| scene | size | samples | refined | first frame ms full / adaptive | adaptive/full "
            "| full frame ms full / adaptive | adaptive/full | median of pairs | trace ms full / "
            "adaptive | adaptive/full | incr. ms full / adaptive | adaptive/full |\n"
            "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    lines = [head] + [
        f"| {r['scene']} | {r['size']} | {r['samples']} | {r['refined']:.1%} | {r['full_first_ms']:.1f} / "
        f"{r['adaptive_first_ms']:.1f} | {r['first_ratio']:.2f} | {r['full_full_ms']:.1f} / "
        f"{r['adaptive_full_ms']:.1f} | {r['full_ratio']:.2f} | {r['full_pair_ratio']:.2f} | {r['full_trace_ms']:.1f} / "
        f"{r['adaptive_trace_ms']:.1f} "
        f"| {r['trace_ratio']:.2f} | {r['full_incremental_ms']:.1f} / {r['adaptive_incremental_ms']:.1f} "
        f"| {r['incremental_ratio']:.2f} |"
        for r in rows]
    return "\n".join(lines)


def exr_ms(width: int, height: int, repeat: int) -> dict:
    """Median ms to write a width x height OpenEXR frame with every render
    output (:func:`anim.outputs.exr.write_exr`), from a render of the glass
    scene, to new files in a temporary folder (as ``-o f_####.exr`` writes them),
    alternating with numpy writing the same pixel bytes to a new file (what
    the disk and the kernel cost, so a busy machine shows in both), and the
    1-minute load average before and after."""
    import tempfile

    from anim.outputs.exr import exr_channels, write_exr

    r = Renderer(glass_scene(width, height))
    image = r.render()
    aovs = r.aovs()
    planes = [np.ascontiguousarray(c) for c in exr_channels(image, aovs).values()]
    load = [os.getloadavg()[0]]
    exr, raw = [], []
    with tempfile.TemporaryDirectory() as folder:
        def write_raw(name):
            with open(name, "wb") as f:
                for plane in planes:
                    plane.tofile(f)

        # new files, as a numbered sequence writes them (replacing a file also frees the old one's pages);
        # the numpy copy is removed at once, so the page cache holds what the EXR files alone would
        for k in range(repeat + 1):  # the first of each is a warm-up
            name = os.path.join(folder, f"frame_{k:04d}.exr")
            t = time.perf_counter()
            write_exr(name, image, aovs)
            exr.append(time.perf_counter() - t)
            t = time.perf_counter()
            write_raw(os.path.join(folder, "raw"))
            raw.append(time.perf_counter() - t)
            os.unlink(os.path.join(folder, "raw"))
        size = os.path.getsize(os.path.join(folder, "frame_0000.exr"))
    load.append(os.getloadavg()[0])
    return {"size": f"{width}x{height}", "exr_ms": 1e3 * statistics.median(exr[1:]),
            "raw_ms": 1e3 * statistics.median(raw[1:]), "bytes": size, "load": load}


def _median_ms(fn, repeat):
    fn()  # warm-up (and compile)
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1e3 * statistics.median(times)


def bench_scene(name, scene, repeat, moving=None, reference=True):
    r = Renderer(scene)
    v = r.store_view
    batches = {k: surface_points(v, s) for k, s in enumerate(scene.surfaces)}
    row = {"scene": name, "size": f"{v.width}x{v.height}"}
    row["tessellate_backproject_ms"] = _median_ms(
        lambda: [surface_points(v, s) for s in scene.surfaces], repeat)
    row["build_ms"] = _median_ms(lambda: r.store.build(batches), repeat)
    st = r.store.stats()
    row["points"] = st["points"]
    row["store_mb"] = st["bytes"] / 2 ** 20
    row["bytes_per_point"] = st["bytes_per_point"]
    row["build_points_per_s"] = st["points"] / (row["build_ms"] / 1e3)
    row["refraction_ms"] = _median_ms(lambda: r.render(full=True), repeat)

    def full_frame():  # what a rebuilt frame costs: tessellate, back-project, build, trace
        r.rebuild(scene)
        r.render()

    row["full_frame_ms"] = _median_ms(full_frame, repeat)
    if moving is not None:
        index = [s.id for s in scene.surfaces].index(moving)
        small = scene.surfaces[index]
        positions = [replace(small, translate=(0.0, 0.0, 0.05 * k)) for k in range(repeat + 1)]
        counter = iter(range(10 ** 9))

        def replace_one():
            r.update_surface(index, positions[next(counter) % len(positions)])

        row["replace_one_ms"] = _median_ms(replace_one, repeat)
        row["replace_over_build"] = row["replace_one_ms"] / (row["tessellate_backproject_ms"] + row["build_ms"])

        def incremental_frame():
            r.update_surface(index, positions[next(counter) % len(positions)])
            r.render()

        row["incremental_frame_ms"] = _median_ms(incremental_frame, repeat)
        row["incremental_over_full"] = row["incremental_frame_ms"] / row["full_frame_ms"]
    if reference:
        from engine.reference import render_reference
        row["reference_ms"] = _median_ms(lambda: render_reference(scene), max(1, repeat // 2))
        row["refraction_over_reference"] = row["refraction_ms"] / row["reference_ms"]
    return row


COLUMNS = [("scene", "scene", "{}"), ("size", "size", "{}"), ("points", "points", "{:,}"),
           ("store_mb", "store MB", "{:.1f}"), ("bytes_per_point", "B/point", "{}"),
           ("build_ms", "build ms", "{:.1f}"), ("build_points_per_s", "build Mpts/s", None),
           ("refraction_ms", "refraction ms", "{:.1f}"), ("full_frame_ms", "full frame ms", "{:.1f}"),
           ("replace_one_ms", "replace one ms", "{:.2f}"), ("replace_over_build", "replace/full build", "{:.3f}"),
           ("incremental_frame_ms", "incr. frame ms", "{:.1f}"),
           ("incremental_over_full", "incr./full", "{:.2f}"),
           ("reference_ms", "reference ms", "{:.1f}"), ("refraction_over_reference", "refraction/ref", "{:.2f}")]


def incremental_curve(repeat, width=640, height=480):
    """Incremental frame time against the points of the one surface that moves,
    in the glass scene and in the 20-surface scene (same moving spheres)."""
    points = []
    for name, make in (("glass", glass_scene), ("many", many_scene)):
        base = make(width, height)
        for radius in (0.05, 0.1, 0.2, 0.35, 0.5):
            mover = Surface("probe", "sphere", {"center": (1.2, radius, 1.0), "radius": radius}, (32, 16),
                            material=Material(color=(0.9, 0.6, 0.2)))
            scene = replace(base, surfaces=base.surfaces + (mover,))
            r = Renderer(scene)
            r.render()
            index = len(scene.surfaces) - 1
            steps = [replace(mover, translate=(0.02 * k, 0.0, 0.0)) for k in range(repeat + 2)]
            counter = iter(range(10 ** 9))

            def frame():
                r.update_surface(index, steps[next(counter) % len(steps)])
                r.render()

            ms = _median_ms(frame, repeat)
            points.append({"scene": name, "scene_points": r.store.npoints,
                           "changed_points": int(r.store.surfaces[index].size), "incremental_ms": ms})
    return points


def plot_curve(points, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4), dpi=100)
    for name in sorted({p["scene"] for p in points}):
        pts = [p for p in points if p["scene"] == name]
        total = pts[0]["scene_points"]
        ax.plot([p["changed_points"] for p in pts], [p["incremental_ms"] for p in pts], "o-",
                label=f"{name} ({total / 1e3:.0f}k points in the store)")
    ax.set_xlabel("points of the moving surface (removed + inserted each frame: x2)")
    ax.set_ylabel("incremental frame, ms (store + refraction)")
    ax.set_title("640 x 480: incremental frame time against the change")
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    tmp = f"{path}.partial.png"
    fig.savefig(tmp)
    plt.close(fig)
    import os

    os.replace(tmp, path)


def scene_file_rows(width, height, frames=12):
    """Per scene of ``scenes/``: store points, sequence lengths, and ms per
    frame of full rebuilds against incremental frames (medians over
    ``frames`` frames after a warm-up frame; the two runs alternate)."""
    from anim.driver import Driver
    from anim.sceneio import load

    rows = []
    root = scene_folder()
    for path in sorted(list(root.glob("*.toml")) + [p for p in root.glob("*.py") if p.name != "__init__.py"]):
        scene = load(path).with_size(width, height)
        n = min(scene.frame_count, frames + 1)
        drivers = {"full": Driver(scene, full=True), "incremental": Driver(scene)}
        times = {"full": [], "incremental": []}
        for k in range(n):
            for name, d in drivers.items():
                t = time.perf_counter()
                d.render(k)
                if k:
                    times[name].append(time.perf_counter() - t)
        st = drivers["incremental"].renderer.store.stats()
        row = {"scene": path.name, "size": f"{width}x{height}", "frames": scene.frame_count,
               "points": st["points"], "mean_sequence": st["mean_sequence"],
               "max_sequence": st["max_sequence"]}
        if n > 1:
            row["full_ms"] = 1e3 * statistics.median(times["full"])
            row["incremental_ms"] = 1e3 * statistics.median(times["incremental"])
        else:
            t = time.perf_counter()
            Driver(scene).render(0)
            row["full_ms"] = 1e3 * (time.perf_counter() - t)
        rows.append(row)
        print(f"  {path.name} done", file=sys.stderr)
    return rows


def scene_markdown(rows) -> str:
    out = ["| scene | frames | points | mean seq | max seq | full ms/frame | incremental ms/frame |",
           "|---|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        inc = f"{r['incremental_ms']:.1f}" if "incremental_ms" in r else "(still)"
        out.append(f"| {r['scene']} | {r['frames']} | {r['points']:,} | {r['mean_sequence']:.2f} | "
                   f"{r['max_sequence']} | {r['full_ms']:.1f} | {inc} |")
    return "\n".join(out)


#: Static surfaces of the scaling benchmark (``--scaling``).
SCALING_COUNTS = (20, 80, 320, 1280)


def _ball(sid: str, x: float, z: float, size: float, material: Material) -> Surface:
    """A sphere of radius ``size`` resting on the floor at (x, z)."""
    return Surface(sid, "sphere", {"center": (x, size, z), "radius": size}, (24, 12), material=material)


def _cube(sid: str, x: float, z: float, size: float, material: Material) -> Surface:
    """A cube of half side ``size`` resting on the floor at (x, z)."""
    return Surface(sid, "box", {"center": (x, size, z), "size": (2 * size,) * 3}, (2, 2), material=material)


#: The mover's neighbours in the scaling scene, the same for every ``n``:
#: (shape, centre x, z, size, opacity); size is a radius or half a side.
SCALING_NEIGHBOURS = ((_ball, -0.8, 1.0, 0.25, 0.2), (_ball, 0.9, 1.3, 0.2, 1.0),
                      (_cube, 0.3, 0.6, 0.15, 1.0), (_ball, 0.25, 1.9, 0.2, 0.2),
                      (_ball, -0.45, 1.75, 0.15, 1.0), (_cube, -0.35, 0.45, 0.17, 1.0))


def scaling_scene(n: int, width: int = 640, height: int = 480, frames: int = 24) -> Scene:
    """A small opaque sphere that moves among ``n`` static surfaces.

    The static surfaces are a checker floor, the mover's six neighbours
    (:data:`SCALING_NEIGHBOURS`, two of them glass) and ``n - 7`` small
    objects on a grid behind them (opaque spheres, every fifth one glass,
    every fourth one a box), each smaller as ``n`` grows so that together
    they cover about as much of the image for every ``n``.  So what grows
    with ``n`` is the number of surfaces (and their triangles), while the
    store's points and what the moving sphere changes stay about the same.
    The mover (``"mover"``, a sphere of radius 0.12) crosses the front,
    0.02 units a frame, for ``frames`` frames at 24 fps.
    """
    rng = np.random.default_rng(11)
    surfaces = [_floor_and_wall()[0]]
    for k, (shape, x, z, size, opacity) in enumerate(SCALING_NEIGHBOURS):
        surfaces.append(shape(f"near{k}", x, z, size, Material(color=(0.3, 0.8, 0.4), opacity=opacity, ior=1.4)))
    far = n - 1 - len(SCALING_NEIGHBOURS)
    cols = math.ceil(math.sqrt(far * 1.6))
    rows = math.ceil(far / cols)
    dx, dz = 5.6 / cols, 3.4 / rows
    size = 0.3 * min(dx, dz)
    for k in range(far):
        x = -2.8 + (k % cols + 0.5) * dx
        z = -3.6 + (k // cols + 0.5) * dz
        color = tuple(float(c) for c in rng.uniform(0.2, 1.0, 3))
        if k % 4 == 3:
            surfaces.append(Surface(f"box{k}", "box", {"center": (x, size, z), "size": (2 * size,) * 3},
                                    (2, 2), material=Material(color=color)))
        else:
            glass = k % 5 == 1
            surfaces.append(Surface(f"ball{k}", "sphere", {"center": (x, size, z), "radius": size}, (24, 12),
                                    material=Material(color=color, opacity=0.2 if glass else 1.0,
                                                      ior=1.4)))
    duration = frames / 24.0
    start, end = (-0.3, 0.12, 1.2), (-0.3 + 0.02 * frames, 0.12, 1.2)
    surfaces.append(Surface("mover", "sphere", {"center": (0.0, 0.0, 0.0), "radius": 0.12}, (24, 12),
                            translate=start, material=Material(color=(0.95, 0.6, 0.2)),
                            keys=(Key(duration, {"translate": end}),)))
    return Scene(
        camera=Camera(eye=(0.0, 1.6, 3.6), look_at=(0.0, 0.0, -0.6), fov=50.0, width=width, height=height),
        surfaces=tuple(surfaces), lights=(Light(direction=(-1.0, -2.0, -1.0)),),
        background=(0.2, 0.3, 0.5), fps=24.0, duration=duration, guard_band=0.25,
        name=f"scaling {n}")


def scaling_rows(width: int = 640, height: int = 480, frames: int = 7, counts=SCALING_COUNTS):
    """Per ``n`` of ``counts``: ms per incremental frame (frame k after k - 1,
    one sphere moved) against ms per full frame (rebuilt), through
    :class:`anim.driver.Driver`, medians over ``frames`` frames after the
    first (every count's two drivers alternate frame by frame), each with
    its store and trace parts; and ms per cold build (a new
    :class:`engine.render.Renderer`: every surface tessellated too), medians
    of ``min(frames, 3)``, the counts alternating.

    A full frame rebuilds the store, the back-projection, the light stores
    and the trace; it tessellates only the surfaces that are not the very
    objects the renderer's mesh pool holds (here the moving sphere), as a
    camera move does.
    """
    from anim.driver import Driver

    warm = Driver(scaling_scene(counts[0], 64, 48, 3))  # load the kernels of both paths
    for k in range(3):
        warm.render(k)
    drivers = {n: {"full": Driver(scaling_scene(n, width, height, frames + 1), full=True),
                   "incremental": Driver(scaling_scene(n, width, height, frames + 1))} for n in counts}
    times = {n: {"full": [], "incremental": [], "cold": []} for n in counts}
    parts = {n: {name: {"ms_evaluate": [], "ms_store": [], "ms_trace": []} for name in drivers[n]} for n in counts}
    tiles = {n: [] for n in counts}
    # every count's frames alternate, so that a change of the machine's speed
    # (it is shared) falls on all of them alike
    for k in range(frames + 1):
        for n in counts:
            for name, d in drivers[n].items():
                t = time.perf_counter()
                _, stats = d.render(k)
                if k:
                    times[n][name].append(time.perf_counter() - t)
                    for key in parts[n][name]:
                        parts[n][name][key].append(getattr(stats, key))
                    if name == "incremental":
                        tiles[n].append(getattr(d.renderer, "last_retraced_tiles", 0))
    for _ in range(min(frames, 3)):
        for n in counts:
            state = drivers[n]["full"].state(0)
            t = time.perf_counter()
            Renderer(state)
            times[n]["cold"].append(time.perf_counter() - t)
    rows = []
    for n in counts:
        inc = drivers[n]["incremental"]
        row = {"surfaces": n, "size": f"{width}x{height}", "points": inc.renderer.store.npoints,
               "triangles": int(inc.renderer.mesh_tables().t.shape[0]),
               **{f"{name}_ms": 1e3 * statistics.median(times[n][name]) for name in ("incremental", "full", "cold")}}
        row["incremental_over_full"] = row["incremental_ms"] / row["full_ms"]
        row.update({key: statistics.median(v) for key, v in parts[n]["incremental"].items()})
        row.update({f"full_{key}": statistics.median(v) for key, v in parts[n]["full"].items()})
        row["retraced_tiles"] = statistics.median(tiles[n])
        rows.append(row)
    first = rows[0]
    for row in rows:  # the goals' ratios, within this run
        row["full_vs_first"] = row["full_ms"] / first["full_ms"]
        row["incremental_vs_first"] = row["incremental_ms"] / first["incremental_ms"]
    return rows


def scaling_markdown(rows) -> str:
    out = ["| static surfaces | points | triangles | incremental ms/frame | of which store ms | of which trace ms "
           "| full ms/frame | of which store ms | of which trace ms | full vs first | incremental vs first "
           "| cold build ms |",
           "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for r in rows:
        out.append(f"| {r['surfaces']} | {r['points']:,} | {r['triangles']:,} | {r['incremental_ms']:.1f} | "
                   f"{r['ms_store']:.1f} | {r['ms_trace']:.1f} | {r['full_ms']:.1f} | {r['full_ms_store']:.1f} | "
                   f"{r['full_ms_trace']:.1f} | {r['full_vs_first']:.2f} | {r['incremental_vs_first']:.2f} | "
                   f"{r['cold_ms']:.0f} |")
    return "\n".join(out)


def plot_scaling(rows, path, before=None) -> bool:
    """Plot ms per full and per incremental frame against the static
    surfaces to the PNG ``path`` (``before``: rows of another version, drawn
    dashed); False (and nothing written) if matplotlib is not installed."""
    try:
        import matplotlib
    except ImportError:
        return False
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(9.5, 4), dpi=100)
    for data, style, label in ((before, "--", " (before)"), (rows, "-", "")):
        if not data:
            continue
        n = [r["surfaces"] for r in data]
        left.plot(n, [r["full_ms"] for r in data], "o" + style, color="C3", label="full frame" + label)
        left.plot(n, [r["incremental_ms"] for r in data], "s" + style, color="C0", label="incremental frame" + label)
        right.plot(n, [r["full_ms"] / data[0]["full_ms"] for r in data], "o" + style, color="C3",
                   label="full frame" + label)
        right.plot(n, [r["incremental_ms"] / data[0]["incremental_ms"] for r in data], "s" + style, color="C0",
                   label="incremental frame" + label)
    n = [r["surfaces"] for r in rows]
    left.set_yscale("log")
    left.set_ylabel("ms per frame")
    left.set_title("frame time")
    right.set_ylim(bottom=0)
    right.set_ylabel(f"time / time at {n[0]} surfaces")
    right.set_title("against the first count (same run)")
    for ax in (left, right):
        ax.set_xscale("log")
        ax.set_xticks(n, [str(k) for k in n])
        ax.minorticks_off()
        ax.set_xlabel("static surfaces (about the same points)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{rows[0]['size']}: one small sphere moves among N static surfaces")
    fig.tight_layout()
    tmp = f"{path}.partial.png"
    fig.savefig(tmp)
    plt.close(fig)
    import os

    os.replace(tmp, path)
    return True


#: Surfaces of the loading benchmark (``--loading``).
LOADING_SURFACES = 1000


def loading_scene_text(n: int) -> str:
    """A scene file of ``n`` surfaces: spheres, boxes, cylinders and tori
    with materials, every fifth one glass, every tenth one keyed, and shadows."""
    rng = np.random.default_rng(5)
    lines = ["format = 1", "[scene]", "fps = 24", "duration = 1.0", "shadows = true",
             "[camera]", "eye = [0.0, 2.0, 8.0]", "look_at = [0.0, 0.0, 0.0]", "fov = 50.0",
             "[[light]]", 'kind = "directional"', "direction = [-1.0, -2.0, -1.0]"]
    shapes = (("sphere", "center = [{x}, 0.3, {z}]", "radius = 0.2", "resolution = [24, 12]"),
              ("box", "center = [{x}, 0.3, {z}]", "size = [0.3, 0.3, 0.3]", "rotate = [0.0, 30.0, 0.0]",
               "resolution = [2, 2]"),
              ("cylinder", "base = [{x}, 0.0, {z}]", "axis = [0.0, 0.6, 0.0]", "radius = 0.15",
               "resolution = [16, 2]"),
              ("torus", "center = [{x}, 0.3, {z}]", "axis = [0.0, 1.0, 0.0]", "major = 0.2", "minor = 0.06",
               "resolution = [16, 8]"))
    for k in range(n):
        x, z = rng.uniform(-5.0, 5.0, 2)
        kind, *fields = shapes[k % len(shapes)]
        lines += ["[[surface]]", f'id = "s{k}"', f'kind = "{kind}"']
        lines += [f.format(x=f"{x:.3f}", z=f"{z:.3f}") for f in fields]
        lines += ["[surface.material]", f"color = [{rng.uniform():.3f}, 0.5, 0.5]",
                  f"opacity = {0.3 if k % 5 == 1 else 1.0}", "ior = 1.4"]
        if k % 10 == 0:
            lines += ["[[surface.keys]]", "time = 1.0", "translate = [0.0, 0.5, 0.0]"]
    return "\n".join(lines) + "\n"


def loading_rows(n: int, repeat: int) -> dict:
    """ms to load and validate a scene file of ``n`` surfaces
    (:func:`loading_scene_text`), per stage, medians of ``repeat``: reading and
    parsing the TOML, building the model, the format's checks, compiling
    its timeline, and the command line's memory estimate (anim.request)."""
    import tempfile
    import tomllib

    from anim.request import check_memory
    from anim.timeline import Timeline
    from engine.scene import loader

    stages = ("parse", "build", "check", "timeline", "memory estimate")
    times = {k: [] for k in (*stages, "total")}
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, f"surfaces_{n}.toml")
        with open(path, "w", encoding="utf-8") as f:
            f.write(loading_scene_text(n))
        check = loader.check_scene
        for _ in range(repeat + 1):
            marks = {}

            def timed_check(scene, base=None):
                marks["built"] = time.perf_counter()
                return check(scene, base)

            t0 = time.perf_counter()
            with open(path, "rb") as f:
                doc = tomllib.loads(f.read().decode("utf-8-sig"))
            t1 = time.perf_counter()
            loader.check_scene = timed_check  # the one seam between building and checking
            try:
                scene = loader.scene_from_dict(doc, source=path, base_dir=folder)
            finally:
                loader.check_scene = check
            t2 = time.perf_counter()
            Timeline(scene)
            t3 = time.perf_counter()
            check_memory(scene, 0, scene.frame_count, "1T")
            t4 = time.perf_counter()
            for key, dt in zip(stages, (t1 - t0, marks["built"] - t1, t2 - marks["built"], t3 - t2, t4 - t3)):
                times[key].append(dt)
            times["total"].append(t4 - t0)
    return {"surfaces": n, **{k: 1e3 * statistics.median(v[1:]) for k, v in times.items()}}


def loading_markdown(row: dict) -> str:
    keys = [k for k in row if k != "surfaces"]
    return "\n".join([f"| surfaces | {' | '.join(f'{k} ms' for k in keys)} |",
                      "|---:|" + "---:|" * len(keys),
                      f"| {row['surfaces']:,} | {' | '.join(f'{row[k]:.0f}' for k in keys)} |"])


def markdown(rows) -> str:
    cols = [c for c in COLUMNS if any(c[0] in r for r in rows)]
    out = ["| " + " | ".join(c[1] for c in cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        cells = []
        for key, _, fmt in cols:
            v = r.get(key)
            if v is None:
                cells.append("")
            elif key == "build_points_per_s":
                cells.append(f"{v / 1e6:.1f}")
            else:
                cells.append(fmt.format(v))
        out.append("| " + " | ".join(cells) + " |")
    return "\n".join(out)


#: What ``--compile`` times with an empty numba cache: (label, ``python -m anim`` arguments).
COLD_RUNS = (("still: paper_sphere.toml, 160x120 PNG", ("render", "{scenes}/paper_sphere.toml", "-o", "{out}/still.png",
                                                        "--size", "160x120", "--quiet")),
             ("demo: rolling_ball.toml, 640x480, 72 frames MP4",
              ("render", "{scenes}/rolling_ball.toml", "-o", "{out}/rolling_ball.mp4", "--quiet")))

#: Run in a fresh interpreter by ``compile_rows``: numba's compile events per
#: dispatcher (exclusive of the compiles they trigger), printed as JSON.  The
#: compile helper (engine/jit/warmup.py) is not started, so that every kernel
#: compiles in this process, where the events are seen.
_PROFILE_SNIPPET = """
import json, sys, time
from engine.jit import events as event
import engine.jit.warmup
engine.jit.warmup.start = lambda *args, **kwargs: False
stack, rows = [], []
class Listener(event.Listener):
    def on_start(self, e):
        f = e.data["dispatcher"].py_func
        stack.append((f.__module__ + "." + f.__qualname__, time.perf_counter(), []))
    def on_end(self, e):
        name, t0, kids = stack.pop()
        dt = time.perf_counter() - t0
        rows.append((name, dt - sum(kids), dt))
        if stack:
            stack[-1][2].append(dt)
event.register(event.COMPILE, Listener())
from anim.cli import main
t = time.perf_counter()
rc = main(sys.argv[1:])
print(json.dumps({"rc": rc, "total": time.perf_counter() - t, "rows": rows}))
"""


def _fresh_env(cache: str) -> dict:
    """The environment of a fresh subprocess: this tree's packages, an own numba cache."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    env["PYTHONPATH"] = os.pathsep.join([root] + [p for p in [os.environ.get("PYTHONPATH")] if p])
    return env


def compile_rows(repeat: int = 1) -> dict:
    """Per-kernel compile seconds of the still (numba's event API, empty
    cache), and the wall seconds of each of :data:`COLD_RUNS` in a fresh
    subprocess with an empty cache, then again with the cache it filled
    (medians of ``repeat`` runs)."""
    import subprocess
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        fill = {"scenes": str(scene_folder()), "out": tmp}

        def argv(run):
            return [a.format(**fill) for a in run[1]]

        cache = tempfile.mkdtemp(dir=tmp)
        done = subprocess.run([sys.executable, "-c", _PROFILE_SNIPPET] + argv(COLD_RUNS[0]), env=_fresh_env(cache),
                              capture_output=True, text=True, cwd=tmp)
        if done.returncode != 0:
            raise ToolError(f"profiling the still failed: {done.stderr.strip().splitlines()[-1:]}")
        prof = json.loads(done.stdout.strip().splitlines()[-1])
        walls = []
        for run in COLD_RUNS:
            cold, cached = [], []
            for _ in range(repeat):
                cache = tempfile.mkdtemp(dir=tmp)
                for times in (cold, cached):
                    t = time.perf_counter()
                    subprocess.run([sys.executable, "-m", "anim"] + argv(run), env=_fresh_env(cache), check=True,
                                   capture_output=True, cwd=tmp)
                    times.append(time.perf_counter() - t)
            walls.append({"run": run[0], "cold_s": statistics.median(cold), "cached_s": statistics.median(cached)})
    kernels = {}
    for name, excl, incl in prof["rows"]:
        k = kernels.setdefault(name, {"kernel": name, "compiles": 0, "exclusive_s": 0.0})
        k["compiles"] += 1
        k["exclusive_s"] += excl
    ranked = sorted(kernels.values(), key=lambda k: -k["exclusive_s"])
    return {"kernels": ranked, "compile_total_s": sum(k["exclusive_s"] for k in ranked),
            "still_in_process_s": prof["total"], "cold_starts": walls}


def compile_markdown(res: dict, top: float = 0.1) -> str:
    """The per-kernel table (kernels above ``top`` seconds, the rest summed) and the wall times."""
    lines = ["| kernel (still, empty cache) | compiles | seconds |", "|---|---:|---:|"]
    rest = [k for k in res["kernels"] if k["exclusive_s"] < top]
    for k in res["kernels"]:
        if k["exclusive_s"] >= top:
            name = k["kernel"].replace("engine.", "", 1)
            lines.append(f"| `{name}` | {k['compiles']} | {k['exclusive_s']:.2f} |")
    lines.append(f"| {len(rest)} others below {top} s | {sum(k['compiles'] for k in rest)} | "
                 f"{sum(k['exclusive_s'] for k in rest):.2f} |")
    lines.append(f"| **all compiling** | {sum(k['compiles'] for k in res['kernels'])} | "
                 f"**{res['compile_total_s']:.1f}** |")
    lines += ["", "| run (fresh process) | empty cache s | cached s |", "|---|---:|---:|"]
    for w in res["cold_starts"]:
        lines.append(f"| {w['run']} | {w['cold_s']:.1f} | {w['cached_s']:.1f} |")
    return "\n".join(lines)


# ---------------------------------------------------------------- meshes (issue 19)

#: Quads per side of the displaced grid whose 2 n^2 triangles the load is timed on (224: 100,352).
MESH_GRID = 224


def _write_binary_ply(path, pos, tris, nrm=None, uv=None):
    import meshio  # noqa: PLC0415  (a dependency of the mesh kind)

    data = {}
    if nrm is not None:
        data.update(nx=nrm[:, 0], ny=nrm[:, 1], nz=nrm[:, 2])
    if uv is not None:
        data.update(u=uv[:, 0], v=uv[:, 1])
    meshio.write_points_cells(str(path), pos, [("triangle", np.asarray(tris, np.int32))], point_data=data,
                              binary=True)


def _displaced_grid(n):
    """A wavy (n+1) x (n+1) height field over [-1, 1]^2: (positions, triangles) with 2 n^2 triangles."""
    from engine.store.raster import _grid_triangles  # noqa: PLC0415

    x, z = np.meshgrid(np.linspace(-1.0, 1.0, n + 1), np.linspace(-1.0, 1.0, n + 1), indexing="ij")
    y = 0.1 * np.sin(7.0 * x) * np.cos(5.0 * z)
    return np.stack([x, y, z], axis=-1).reshape(-1, 3), _grid_triangles(n, n, 0)


def mesh_rows(width, height, repeat):
    """The mesh kind's goals (issue 19), each ratio from numbers of this run.

    - load: a 100k-triangle binary PLY read, triangulated and checked
      (:func:`engine.kinds.meshfile.read_mesh`, cache cleared each time), then its
      first placement (smooth normals computed), and the file reads that
      the frames after it cost (meshio's reader counted: none);
    - re-place: one frame of the mesh moved, from the cache;
    - back-projection: the parametric sphere against the same sphere's
      tessellation exported as a mesh file (the same triangles, so the same
      points): ms of back-projection alone, and of geometry plus
      back-projection (tessellate + ``mesh_arrays`` against the mesh kind's
      ``triangles``).
    """
    import tempfile  # noqa: PLC0415

    import meshio.ply  # noqa: PLC0415

    from engine.kinds import mesh as mesh_kind  # noqa: PLC0415
    from engine.kinds import meshfile  # noqa: PLC0415
    from engine.store.raster import backproject, mesh_arrays, surface_mesh  # noqa: PLC0415
    from engine.kinds.tessellate import tessellate  # noqa: PLC0415

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        pos, tris = _displaced_grid(MESH_GRID)
        big = os.path.join(tmp, "grid.ply")
        _write_binary_ply(big, pos, tris)
        surface = Surface("grid", "mesh", {"path": big, "smooth": True})

        def cold():
            meshfile._read_cached.cache_clear()
            meshfile._object_cached.cache_clear()
            return meshfile.read_mesh(big)

        read_ms = _median_ms(cold, repeat)
        def cold_and_placed():
            cold()
            mesh_kind.triangles(surface)
        load_ms = _median_ms(cold_and_placed, repeat)
        reads = []
        real = meshio.ply.read
        meshio.ply.read = lambda p: reads.append(p) or real(p)
        try:
            moved = [replace(surface, translate=(0.01 * k, 0.0, 0.0), rotate=(0.0, float(k), 0.0))
                     for k in range(repeat + 1)]
            frames = iter(moved * 2)
            place_ms = _median_ms(lambda: mesh_kind.triangles(next(frames)), repeat)
        finally:
            meshio.ply.read = real
        rows.append({"what": f"load a {tris.shape[0]:,}-triangle binary PLY", "size": "",
                     "read_ms": read_ms, "load_and_place_ms": load_ms, "replace_ms": place_ms,
                     "file_reads_in_frames": len(reads), "triangles": int(tris.shape[0])})

        scene = glass_scene(width, height)
        view = Renderer(replace(scene, surfaces=scene.surfaces[1:3])).view
        sphere = replace(scene.surfaces[0], resolution=(128, 64), material=Material())
        p_, n_, uv_, t_ = mesh_arrays(tessellate(sphere))[:4]
        sph = os.path.join(tmp, "sphere.ply")
        _write_binary_ply(sph, p_, t_, n_, uv_)
        mesh = Surface("ball", "mesh", {"path": sph}, material=Material())
        a, b = mesh_arrays(tessellate(sphere)), surface_mesh(mesh)
        same = all(np.array_equal(x, y) for x, y in zip(a[:4], b[:4]))  # the mesh's triangles are flat
        points = len(backproject(view, None, a))
        t_param, t_mesh, g_param, g_mesh = [], [], [], []
        for _ in range(repeat + 1):  # alternate, so both see the same machine
            for fn, out in ((lambda: backproject(view, None, a), t_param), (lambda: backproject(view, None, b), t_mesh),
                            (lambda: backproject(view, None, mesh_arrays(tessellate(sphere))), g_param),
                            (lambda: backproject(view, None, surface_mesh(mesh)), g_mesh)):
                t = time.perf_counter()
                fn()
                out.append(time.perf_counter() - t)
        med = lambda v: 1e3 * statistics.median(v[1:])  # noqa: E731  (the first is the warm-up)
        rows.append({"what": "back-projection: sphere (128 x 64) against its mesh file", "size": f"{width}x{height}",
                     "points": points, "same_triangles": same,
                     "param_backproject_ms": med(t_param), "mesh_backproject_ms": med(t_mesh),
                     "mesh_over_param": med(t_mesh) / med(t_param),
                     "param_geometry_backproject_ms": med(g_param), "mesh_geometry_backproject_ms": med(g_mesh),
                     "mesh_over_param_with_geometry": med(g_mesh) / med(g_param)})
    return rows


def mesh_markdown(rows) -> str:
    load, bp = rows
    return "\n".join([
        "| mesh benchmark | measured |", "|---|---|",
        f"| {load['what']}: read and check (goal <= 500 ms) | {load['read_ms']:.0f} ms |",
        f"| ... and its first placement (smooth normals) | {load['load_and_place_ms']:.0f} ms |",
        f"| re-place it in a frame (moved, from the cache) | {load['replace_ms']:.1f} ms, "
        f"{load['file_reads_in_frames']} file reads |",
        f"| {bp['what']} at {bp['size']}: {bp['points']:,} points each, same triangles: {bp['same_triangles']} | |",
        f"| back-projection ms, parametric / mesh (goal: mesh <= 1.2x) | {bp['param_backproject_ms']:.2f} / "
        f"{bp['mesh_backproject_ms']:.2f} = {bp['mesh_over_param']:.2f}x |",
        f"| geometry + back-projection ms (tessellate / place) | {bp['param_geometry_backproject_ms']:.2f} / "
        f"{bp['mesh_geometry_backproject_ms']:.2f} = {bp['mesh_over_param_with_geometry']:.2f}x |"])


def _gltf_files(tmp: str) -> tuple[str, str, str]:
    """(a 100k-triangle .glb, a .glb with one animated node, the TOML + PLY scene of the same move)."""
    from engine.kinds import meshfile  # noqa: PLC0415
    from scenes.gltf.make_gltf import Builder, quad, quat  # noqa: PLC0415

    pos, tris = _displaced_grid(MESH_GRID)
    big = Builder("100k triangles")
    big.add_node("grid", mesh=big.add_mesh([big.primitive(pos, tris)]))
    big_path = big.save(os.path.join(tmp, "grid.glb"))
    # the moving node: an icosphere (1280 triangles) over a floor, beside a glass one
    from scenes.meshes.make_meshes import icosphere  # noqa: PLC0415

    bp, bt = icosphere(3)
    bp, bn, bt = 0.3 * bp, bp, np.asarray(bt)
    b = Builder("one moving node")
    floor = b.add_material("floor", roughness=1.0)
    fp, fn, fuv, ft = quad((-4.0, 0.0, 4.0), (8.0, 0.0, 0.0), (0.0, 0.0, -8.0))
    b.add_node("floor", mesh=b.add_mesh([b.primitive(fp, ft, normals=fn, uv=fuv, material=floor)]))
    glass = b.add_material("glass", extensions={"KHR_materials_transmission": {"transmissionFactor": 1.0}})
    b.add_node("glass", mesh=b.add_mesh([b.primitive(bp * 2.5, bt, normals=bn, material=glass)]),
               translation=(0.0, 0.8, 0.0))
    mover = b.add_node("mover", mesh=b.add_mesh([b.primitive(bp, bt, normals=bn, material=floor)]),
                       translation=(-1.0, 0.3, 1.0))
    times = [0.0, 1.0, 2.0]
    b.add_animation([(mover, "translation", times, [(-1.0, 0.3, 1.0), (0.0, 0.3, 1.4), (1.0, 0.3, 1.0)], "LINEAR"),
                     (mover, "rotation", times, [quat((0, 1, 0), 0.0), quat((0, 1, 0), 90.0),
                                                 quat((0, 1, 0), 180.0)], "LINEAR")])
    b.add_node("cam", camera=b.add_camera(0.8, 4.0 / 3.0), translation=(0.0, 1.5, 5.0))
    b.add_node("sun", light=b.add_light("directional", intensity=683.0), rotation=quat((1, 0, 0), -50.0))
    moving = str(b.save(os.path.join(tmp, "moving.glb")))
    # the same scene as TOML + PLY, the mover keyed at every frame time with the values the glTF gives
    from anim.sceneio import load  # noqa: PLC0415
    from anim.timeline import Timeline  # noqa: PLC0415

    scene = load(moving)
    timeline = Timeline(scene)
    lines = ["format = 1", "[scene]", f"duration = {scene.duration!r}", "[camera]"]
    lines += [f"{k} = {list(getattr(scene.camera, k))!r}" for k in ("eye", "look_at", "up")]
    lines += [f"fov = {scene.camera.fov!r}", "[[light]]", 'kind = "directional"',
              f"direction = {list(scene.lights[0].direction)!r}", f"intensity = {scene.lights[0].intensity!r}"]
    for k, s in enumerate(scene.surfaces):
        ply = os.path.join(tmp, f"part{k}.ply")
        m = meshfile.read_mesh(s.geometry["path"], s.geometry["primitive"])
        _write_binary_ply(ply, m.positions, m.faces, m.normals)
        lines += ["[[surface]]", f'id = "{s.id}"', 'kind = "mesh"', f'path = "{os.path.basename(ply)}"',
                  f"translate = {list(s.translate)!r}", f"quaternion = {list(s.quaternion)!r}",
                  "[surface.material]", f"opacity = {s.material.opacity!r}", f"fresnel = {str(s.material.fresnel).lower()}",
                  f'shading = "{s.material.shading}"']
        if s.animators:
            for f in range(1, scene.frame_count):
                state = timeline.at(scene.frame_time(f)).surfaces[k]
                lines += ["[[surface.keys]]", f"time = {scene.frame_time(f)!r}",
                          f"translate = {list(state.translate)!r}", f"quaternion = {list(state.quaternion)!r}"]
    toml = os.path.join(tmp, "moving.toml")
    with open(toml, "w") as f:
        f.write("\n".join(lines) + "\n")
    return str(big_path), moving, toml


def gltf_rows(width, height, repeat):
    """The glTF import's goals (issue 30), each ratio from numbers of this run.

    - load: ``anim.load`` of a 100k-triangle ``.glb`` (parse, decode, check,
      open edges) with the asset and mesh caches cleared each time, after a
      warm-up (goal <= 500 ms), and its first placement;
    - moving node: frames 1.. of a scene in which one animated glTF node moves
      (translation and rotation keys) against the same scene as TOML + PLY
      whose surface is keyed to the same values at every frame, alternating
      frame by frame (goal: glTF <= 1.2x TOML);
    - file reads: the files opened (``open`` audit events) while the glTF
      scene's frames after the first render (goal: 0).
    """
    import tempfile  # noqa: PLC0415

    from anim.driver import Driver  # noqa: PLC0415
    from anim.sceneio import load  # noqa: PLC0415
    from engine.kinds import mesh as mesh_kind  # noqa: PLC0415
    from engine.kinds import meshfile  # noqa: PLC0415
    from engine.scene import gltf  # noqa: PLC0415

    with tempfile.TemporaryDirectory() as tmp:
        big, moving, toml = _gltf_files(tmp)

        def cold():
            gltf.clear_cache()
            meshfile._gltf_cached.cache_clear()
            meshfile._object_cached.cache_clear()
            return load(big)

        load_ms = _median_ms(cold, repeat)
        load_place_ms = _median_ms(lambda: mesh_kind.triangles(cold().surfaces[0]), repeat)
        opened = []
        counting = [False]

        def audit(event, args):
            if counting[0] and event == "open":
                opened.append(args[0])

        sys.addaudithook(audit)  # cannot be removed: counting[0] switches it
        counting[0] = True
        cold()  # the counter's own check: loading opens the file
        counting[0] = False
        opened_by_load = len(opened)
        opened.clear()
        scenes = {"gltf": load(moving).with_size(width, height), "toml": load(toml).with_size(width, height)}
        count = scenes["gltf"].frame_count
        for scene in scenes.values():  # warm-up: every kernel an incremental frame uses
            warm = Driver(scene)
            for k in range(3):
                warm.render(k)
        drivers = {name: Driver(scene) for name, scene in scenes.items()}
        times = {name: [] for name in drivers}
        same = True
        for name, d in drivers.items():
            d.render(0)
        frames = list(range(1, count))[: max(repeat, 1) * 4]
        for k in frames:
            images = {}
            for name, d in drivers.items():
                counting[0] = name == "gltf"
                t = time.perf_counter()
                images[name], _ = d.render(k)
                times[name].append(time.perf_counter() - t)
                counting[0] = False
            same = same and np.array_equal(images["gltf"], images["toml"])
        gl, tm = (1e3 * statistics.median(times[n]) for n in ("gltf", "toml"))
    return {"triangles": 2 * MESH_GRID * MESH_GRID, "load_ms": load_ms, "load_and_place_ms": load_place_ms,
            "size": f"{width}x{height}", "frames": len(frames), "gltf_frame_ms": gl, "toml_frame_ms": tm,
            "gltf_over_toml": gl / tm, "same_images": bool(same), "files_opened_after_first_frame": len(opened),
            "files_opened_by_a_load": opened_by_load}


def gltf_markdown(row) -> str:
    return "\n".join([
        "| glTF benchmark | measured |", "|---|---|",
        f"| load a {row['triangles']:,}-triangle .glb, warm (goal <= 500 ms) | {row['load_ms']:.0f} ms |",
        f"| ... and its first placement (smooth normals) | {row['load_and_place_ms']:.0f} ms |",
        f"| a frame in which one animated node moves, glTF / TOML + PLY at {row['size']} "
        f"(goal <= 1.2x; images equal: {row['same_images']}) | {row['gltf_frame_ms']:.1f} / "
        f"{row['toml_frame_ms']:.1f} ms = {row['gltf_over_toml']:.2f}x over {row['frames']} frames |",
        f"| files opened after the first frame (goal 0; a load opens {row['files_opened_by_a_load']}) | "
        f"{row['files_opened_after_first_frame']} |"])


def preview_bench(json_path: str | None) -> int:
    """``--preview``: the live preview's goals (:mod:`tools.preview_bench`), printed as markdown."""
    from tools.preview_bench import preview_markdown, preview_rows

    res = preview_rows()
    print(preview_markdown(res))
    if json_path:
        with open(json_path, "w") as f:
            json.dump(res, f, indent=1)
    return 0


def main(argv: list[str] | None = None) -> int:
    try:
        return _main(argv)
    except ToolError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _main(argv: list[str] | None) -> int:
    p = argparse.ArgumentParser(prog="python -m tools.bench", description=__doc__.splitlines()[0])
    p.add_argument("--sizes", default="320x240,640x480",
                   help="comma-separated WxH list (all: 320x240,640x480,1280x720,1920x1080)")
    p.add_argument("--scenes", default="glass,many,dense")
    p.add_argument("--repeat", type=int, default=7)
    p.add_argument("--no-reference", action="store_true", help="skip the exact reference tracer")
    p.add_argument("--json", help="write the rows as JSON to this file")
    p.add_argument("--scene-files", action="store_true",
                   help="instead: every scene of scenes/ at the first --sizes entry "
                        "(points, sequence lengths, full against incremental ms per frame)")
    p.add_argument("--plot", help="also measure incremental frame time against changed points "
                                  "and plot it to this PNG")
    add_readme_option(p, README_SECTION)
    p.add_argument("--scaling", nargs="?", const="", metavar="PNG",
                   help="instead: ms per incremental frame (one small sphere moves), per full "
                        f"frame and per cold build among {', '.join(map(str, SCALING_COUNTS))} static "
                        "surfaces, at 640x480 or the first --sizes entry given; PNG: also plot it there")
    p.add_argument("--scaling-before", metavar="JSON",
                   help="with --scaling PNG: also plot these rows (another version's --json) dashed")
    p.add_argument("--loading", nargs="?", const=LOADING_SURFACES, type=int, metavar="N",
                   help=f"instead: ms to load and validate a scene file of N (default {LOADING_SURFACES}) "
                        "surfaces, per stage")
    p.add_argument("--shadows", action="store_true",
                   help="instead: the glass scene with and without shadows, alternating (full frame, "
                        "trace, incremental frame), at the first --sizes entry given or 640x480")
    p.add_argument("--fresnel", action="store_true",
                   help="instead: the glass scene with and without Fresnel reflection on its ball, alternating")
    p.add_argument("--mitsuba", action="store_true",
                   help="instead: the glass scene's full frame (store rebuilt, as in a camera orbit) against "
                        "Mitsuba llvm_ad_rgb at 1 sample per pixel, alternating, at the first --sizes entry "
                        "given or 640x480 (needs the optional mitsuba package; says why when it is absent)")
    p.add_argument("--shadow-resolutions", default="",
                   help="comma-separated shadow_resolution values for --shadows (default: the engine's)")
    p.add_argument("--meshes", action="store_true",
                   help="instead: the mesh kind's goals: loading a 100k-triangle binary PLY, re-placing it in "
                        "a frame, and back-projection of a sphere against its mesh file (at the first --sizes "
                        "entry given or 640x480)")
    p.add_argument("--gltf", action="store_true",
                   help="instead: the glTF import's goals: loading a 100k-triangle .glb, a frame in which one "
                        "animated node moves against the same move of a TOML surface, and the files read after "
                        "the first frame (at the first --sizes entry given or 640x480)")
    p.add_argument("--samples", metavar="N1,N2,...",
                   help="instead: the glass scene at each [camera] samples value, alternating (full frame, "
                        "trace, incremental frame; ratios to the first), at the first --sizes entry given "
                        "or 640x480")
    p.add_argument("--adaptive", metavar="N1,N2,...", nargs="?", const="2,3",
                   help="instead: adaptive anti-aliasing against aa = \"full\" at each samples value (default 2,3) "
                        "on the glass scene and the demo, alternating; ratios and refined share, at the first "
                        "--sizes entry given or 640x480")
    p.add_argument("--exr", action="store_true",
                   help="instead: ms to write an OpenEXR frame with every render output (default 1920x1080)")
    p.add_argument("--compile", action="store_true",
                   help="instead: compile seconds per kernel with an empty numba cache (the still), and "
                        "the wall seconds of the still and the README demo in fresh processes, with an "
                        "empty cache and cached (medians of --repeat, default 1 here)")
    p.add_argument("--preview", action="store_true",
                   help="instead: the live preview in headless Chromium: edit-to-frame latency (median of "
                        "20 edits at 640x480) and scrubbing the demo, against the renderer alone")
    args = p.parse_args(argv)
    try:
        sizes = [tuple(int(x) for x in s.lower().split("x")) for s in args.sizes.split(",")]
        if any(len(s) != 2 or min(s) < 1 for s in sizes):
            raise ValueError
    except ValueError:
        raise ToolError(f"--sizes must be a comma-separated list of WxH, got {args.sizes!r}") from None
    if args.readme is not None:
        if args.scene_files or args.scaling is not None or args.loading is not None:
            raise ToolError("--readme writes the performance table, not the --scene-files or --scaling one")
        check_section(args.readme, README_SECTION)
    if args.preview:
        return preview_bench(args.json)
    if args.compile:
        res = compile_rows(args.repeat if "--repeat" in (sys.argv if argv is None else argv) else 1)
        print(compile_markdown(res))
        if args.json:
            with open(args.json, "w") as f:
                json.dump(res, f, indent=1)
        return 0
    if args.adaptive is not None:
        size = sizes[0] if args.sizes != p.get_default("sizes") else (640, 480)
        try:
            counts = [int(x) for x in args.adaptive.split(",")]
        except ValueError:
            raise ToolError(f"--adaptive must be comma-separated integers, got {args.adaptive!r}") from None
        if not counts or any(not 2 <= n <= MAX_SAMPLES for n in counts):
            raise ToolError(f"--adaptive must be integers in 2..{MAX_SAMPLES}, got {args.adaptive!r}")
        rows = adaptive_rows(*size, counts, args.repeat)
        print(adaptive_markdown(rows))
        if args.json:
            with open(args.json, "w") as f:
                json.dump(rows, f, indent=1)
        return 0
    if args.exr:
        size = sizes[0] if args.sizes != p.get_default("sizes") else (1920, 1080)
        row = exr_ms(*size, args.repeat)
        print(f"| size | EXR write ms (RGB + Z, N, surface, A) | numpy, same bytes, ms | file MB | load |\n"
              f"|---|---:|---:|---:|---|\n| {row['size']} | {row['exr_ms']:.1f} | {row['raw_ms']:.1f} "
              f"| {row['bytes'] / 1e6:.1f} | {row['load'][0]:.1f} - {row['load'][1]:.1f} |")
        return 0
    if args.fresnel:
        size = sizes[0] if args.sizes != p.get_default("sizes") else (640, 480)
        print(fresnel_markdown(*size, args.repeat))
        return 0
    if args.mitsuba:
        size = sizes[0] if args.sizes != p.get_default("sizes") else (640, 480)
        res = mitsuba_rows(*size, args.repeat)
        print(mitsuba_markdown(res))
        if args.json:
            with open(args.json, "w") as f:
                json.dump(res, f, indent=1)
        return 0
    if args.meshes:
        size = sizes[0] if args.sizes != p.get_default("sizes") else (640, 480)
        rows = mesh_rows(*size, args.repeat)
        print(mesh_markdown(rows))
        if args.json:
            with open(args.json, "w") as f:
                json.dump(rows, f, indent=1)
        return 0
    if args.gltf:
        size = sizes[0] if args.sizes != p.get_default("sizes") else (640, 480)
        row = gltf_rows(*size, args.repeat)
        print(gltf_markdown(row))
        if args.json:
            with open(args.json, "w") as f:
                json.dump(row, f, indent=1)
        return 0
    if args.shadows:
        size = sizes[0] if args.sizes != p.get_default("sizes") else (640, 480)
        try:
            res = [int(x) for x in args.shadow_resolutions.split(",")] if args.shadow_resolutions else [None]
        except ValueError:
            raise ToolError(f"--shadow-resolutions must be integers, got {args.shadow_resolutions!r}") from None
        rows = shadow_rows(*size, res, args.repeat)
        print(shadow_markdown(rows))
        if args.json:
            with open(args.json, "w") as f:
                json.dump(rows, f, indent=1)
        return 0
    if args.samples is not None:
        size = sizes[0] if args.sizes != p.get_default("sizes") else (640, 480)
        try:
            counts = [int(x) for x in args.samples.split(",")]
        except ValueError:
            raise ToolError(f"--samples must be comma-separated integers, got {args.samples!r}") from None
        if not counts or any(not 1 <= n <= MAX_SAMPLES for n in counts) or len(set(counts)) != len(counts):
            raise ToolError(f"--samples must be distinct integers in 1..{MAX_SAMPLES}, got {args.samples!r}")
        rows = sample_rows(*size, counts, args.repeat)
        print(sample_markdown(rows))
        if args.json:
            with open(args.json, "w") as f:
                json.dump(rows, f, indent=1)
        return 0
    if args.loading is not None:
        if args.loading < 1:
            raise ToolError(f"--loading must be at least 1 surface, got {args.loading}")
        row = loading_rows(args.loading, args.repeat)
        print(loading_markdown(row))
        if args.json:
            with open(args.json, "w") as f:
                json.dump(row, f, indent=1)
        return 0
    if args.scaling is not None:
        size = sizes[0] if args.sizes != p.get_default("sizes") else (640, 480)
        before = None
        if args.scaling_before:
            try:
                with open(args.scaling_before) as f:
                    before = json.load(f)
            except (OSError, ValueError) as exc:
                raise ToolError(f"--scaling-before {args.scaling_before}: cannot read its rows: {exc}") from None
        rows = scaling_rows(*size, frames=args.repeat)
        print(scaling_markdown(rows))
        if args.scaling and not plot_scaling(rows, args.scaling, before):
            print("note: matplotlib is not installed: no plot written", file=sys.stderr)
        if args.json:
            with open(args.json, "w") as f:
                json.dump(rows, f, indent=1)
        return 0
    if args.scene_files:
        rows = scene_file_rows(*sizes[0])
        print(scene_markdown(rows))
        if args.json:
            with open(args.json, "w") as f:
                json.dump(rows, f, indent=1)
        return 0
    makers = {"glass": (glass_scene, "mover"), "shadows": (shadow_scene, "mover"), "many": (many_scene, "s0"),
              "dense": (dense_scene, None)}
    names = args.scenes.split(",")
    for n in names:
        if n not in makers:
            raise ToolError(f"unknown scene {n!r} (known: {', '.join(makers)})")
    rows = []
    for w, h in sizes:
        for n in names:
            make, moving = makers[n]
            rows.append(bench_scene(n, make(w, h), args.repeat, moving, not args.no_reference))
            print(f"  {n} {w}x{h} done", file=sys.stderr)
    table = markdown(rows)
    print(table)
    curve = None
    if args.plot:
        curve = incremental_curve(args.repeat)
        plot_curve(curve, args.plot)
        for c in curve:
            print(f"  {c['scene']}: {c['changed_points']} changed points -> {c['incremental_ms']:.2f} ms",
                  file=sys.stderr)
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"rows": rows, "incremental_curve": curve}, f, indent=1)
    if args.readme is not None:
        shown = " ".join(shlex.quote(a) for a in (sys.argv[1:] if argv is None else argv))
        caption = (f"Measured {datetime.date.today().isoformat()} on {os.cpu_count()} cores: "
                   f"`python -m tools.bench {shown}`.")
        replace_section(args.readme, README_SECTION, f"{caption}\n\n{table}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
