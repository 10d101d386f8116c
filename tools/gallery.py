"""The scene gallery: ``python -m tools.gallery [--out DIR] [--size WxH] [--check] [--scene NAME ...] [--readme [PATH]]``.

Renders one still of every packaged scene in ``scenes/`` (``.toml`` files and
``.py`` scene modules; :data:`SCENES`) and of the glTF scenes in
``scenes/gltf/`` to ``DIR/<name>.png`` (640 x 480 by default), and prints a
markdown table for the README.  Every still has 2 x 2 samples with adaptive
anti-aliasing and the scene's own view (sRGB for the format 2 scenes and
the glTF files, with the PNG's sRGB chunk).  ``DIR`` defaults to
``out/gallery`` in the current folder; the repository's committed gallery is
``docs/gallery`` (``python -m tools.gallery --out docs/gallery``, from the
repository's root).  The still of an animated
scene is the representative frame in :data:`FRAMES` (frame 0 otherwise).
Renders are deterministic, so ``--check`` re-renders and compares with the
PNGs already in ``DIR`` exactly: it exits with 1 and names every scene whose
image differs or is missing.  ``--readme [PATH]`` also writes the table into
PATH (default README.md in the current folder), between the lines
``<!-- begin gallery table -->`` and ``<!-- end gallery table -->``.  User
mistakes print one line on stderr and exit with 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from engine.scene import Scene
from tools._common import (ToolError, add_readme_option, check_section, parse_size, replace_section,
                           scene_folder)

#: The packaged scenes (the ``scenes`` package's folder, not the repository's layout).
SCENES = scene_folder()
#: Relative: in the current folder, never beside the code (which may be in site-packages).
DEFAULT_OUT = Path("out") / "gallery"
DEFAULT_SIZE = (640, 480)
#: Every still is rendered with 2 x 2 samples and adaptive anti-aliasing
#: (docs/scene-format.md "Adaptive anti-aliasing"), whatever its scene says.
SAMPLES = 2
#: The width the README shows each still at (pixels): readable, two stills side by side on none.
SHOWN_WIDTH = 480

#: Representative frame of each animated scene (scene name -> frame index);
#: scenes not listed show frame 0.
FRAMES: dict[str, int] = {
    "rolling_ball": 36,  # the ball in the middle of the floor
    "rotating_cube": 10,
    "editing": 40,  # ball, box, torus and cylinder all present (1.5 s to 2.0 s)
    "orbit": 20,
    "hair_sway": 12,  # the swing at its widest
    "planet": 48,  # turned by 45 degrees
    "turntable": 48,  # glTF: turned by 180 degrees, the camera on its way
}


#: The section of the README that ``--readme`` rewrites.
README_SECTION = "gallery table"


def scene_paths(folder: Path = SCENES) -> list[Path]:
    """The scene files in ``folder`` and the glTF files in its ``gltf`` folder, sorted by
    name (``__init__.py`` is not a scene)."""
    paths = [p for p in folder.iterdir()
             if p.suffix in (".toml", ".py") and not p.name.startswith("_")]
    if (folder / "gltf").is_dir():
        paths += [p for p in (folder / "gltf").iterdir() if p.suffix in (".glb", ".gltf")]
    return sorted(paths, key=lambda p: (p.stem, p.suffix))


def render_still(path: Path, size: tuple[int, int]) -> tuple[np.ndarray, Scene]:
    """The gallery frame of the scene in ``path`` at ``size``, and the scene.

    The still has :data:`SAMPLES` x :data:`SAMPLES` samples with adaptive
    anti-aliasing, and stores the scene's displayed values (its ``view`` and
    ``exposure``).

    Returns
    -------
    image : ndarray of shape (H, W, 3), uint8
    scene : Scene

    Raises
    ------
    ToolError
        The representative frame is not a frame of the scene.
    engine.scene.loader.SceneError
        The scene does not load.
    """
    from anim.driver import Driver
    from anim.sceneio import load
    from anim.outputs.video import to_uint8

    from dataclasses import replace

    scene = load(path).with_size(*size).with_samples(SAMPLES)
    scene = replace(scene, camera=replace(scene.camera, aa="adaptive"))
    frame = FRAMES.get(path.stem, 0)
    if not 0 <= frame < scene.frame_count:
        raise ToolError(f"{path.name}: gallery frame {frame} is not in 0..{scene.frame_count - 1}")
    image, _ = Driver(scene).render(frame)
    return to_uint8(image, scene.view, scene.exposure), scene


def animation_command(path: Path, animated: bool) -> str:
    """The README's render command of the scene in ``path`` (``scenes/NAME`` for a packaged scene)."""
    rel = path.relative_to(SCENES.parent) if path.is_relative_to(SCENES) else path
    out = f"{path.stem}.mp4" if animated else f"{path.stem}.png"
    return f"python -m anim render {rel.as_posix()} -o {out}"


def markdown_table(rows: list[tuple[Path, Scene]], out: Path) -> str:
    """The README snippet: one row per scene, its file, name and how to render
    it beside its still, shown :data:`SHOWN_WIDTH` pixels wide."""
    # links relative to the current folder, where the README that --readme rewrites usually is
    here = Path.cwd()
    link_dir = (out.relative_to(here) if out.is_absolute() and out.is_relative_to(here) else out).as_posix()
    lines = ["| scene | still |", "|---|---|"]
    for path, scene in rows:
        title = f"`{path.name}`: {scene.name}" if scene.name else f"`{path.name}`"
        lines.append(f"| {title}<br><br>`{animation_command(path, scene.frame_count > 1)}` "
                     f'| <img src="{link_dir}/{path.stem}.png" alt="{path.stem}" width="{SHOWN_WIDTH}"> |')
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m tools.gallery", description=__doc__.splitlines()[0])
    p.add_argument("--out", default=str(DEFAULT_OUT),
                   help="folder of the PNGs (default out/gallery in the current folder)")
    p.add_argument("--size", default="x".join(map(str, DEFAULT_SIZE)), help="WIDTHxHEIGHT (default 640x480)")
    p.add_argument("--check", action="store_true",
                   help="re-render and compare with the PNGs in --out exactly; exit 1 if any differs")
    p.add_argument("--scene", action="append", metavar="NAME",
                   help="only this scene (file name without extension); may be repeated")
    add_readme_option(p, README_SECTION)
    return p


def main(argv: list[str] | None = None) -> int:
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # argparse already printed its message
        return 2 if exc.code else 0
    from engine.scene.loader import SceneError

    try:
        return _run(args)
    except (ToolError, SceneError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def _run(args) -> int:
    from anim.outputs.video import write_png

    size = parse_size(args.size, limit=4096)
    out = Path(args.out)
    paths = scene_paths()
    if args.scene:
        by_name = {p.stem: p for p in paths}
        unknown = [n for n in args.scene if n not in by_name]
        if unknown:
            raise ToolError(f"no scene named {unknown[0]!r} in {SCENES} "
                               f"(have: {', '.join(sorted(by_name))})")
        paths = [by_name[n] for n in args.scene]
    if args.check and not out.is_dir():
        raise ToolError(f"--check: no gallery folder {out}")
    if args.readme is not None:
        if args.check:
            raise ToolError("--readme writes the gallery table; --check writes nothing")
        check_section(args.readme, README_SECTION)
    if not args.check:
        out.mkdir(parents=True, exist_ok=True)

    rows, bad = [], []
    for path in paths:
        image, scene = render_still(path, size)
        target = out / f"{path.stem}.png"
        if args.check:
            problem = _compare(target, image)
            if problem:
                bad.append(f"{path.stem}: {problem}")
        else:
            write_png(target, image, scene.view == "srgb")
        rows.append((path, scene))
    if args.check:
        if bad:
            for line in bad:
                print(f"differs: {line}", file=sys.stderr)
            return 1
        print(f"gallery matches: {len(paths)} image(s) in {out}")
        return 0
    table = markdown_table(rows, out)
    print(table)
    if args.readme is not None:
        replace_section(args.readme, README_SECTION, table)
    return 0


def _compare(target: Path, image: np.ndarray) -> str | None:
    """Why ``image`` is not the PNG at ``target`` (None when they are equal)."""
    import imageio.v3 as iio

    if not target.is_file():
        return f"{target} is missing"
    committed = np.asarray(iio.imread(target))
    if committed.shape != image.shape:
        return f"size {committed.shape[1]}x{committed.shape[0]} in {target}, rendered {image.shape[1]}x{image.shape[0]}"
    if not np.array_equal(committed, image):
        n = int(np.any(committed != image, axis=-1).sum())
        return f"{n} pixel(s) differ from {target}"
    return None


if __name__ == "__main__":
    sys.exit(main())
