"""Small scene files for the preview's tests, written where the test says.

A glass ball rolls over a checker floor in front of a wall, beside an
opaque "marker" box (the small surface the edits move), and, in
:func:`write_mesh_scene`, a mesh from an OFF file and a textured panel.
"""

from __future__ import annotations

import queue
import time
from pathlib import Path

import numpy as np

W, H = 96, 72
FRAMES = 8  # duration 1 s at 8 fps

HEAD = f"""format = 1

[scene]
name = "preview test"
fps = 8
duration = 1.0
background = [0.2, 0.3, 0.5]
ambient = 0.15
guard_band = 0.1

[camera]
eye = [0.0, 1.0, 4.0]
look_at = [0.0, 0.4, 0.0]
fov = 50.0
width = {W}
height = {H}

[[light]]
kind = "directional"
direction = [-1.0, -2.0, -1.0]

[[surface]]
id = "floor"
kind = "rectangle"
corner = [-4.0, 0.0, 4.0]
edge_u = [8.0, 0.0, 0.0]
edge_v = [0.0, 0.0, -8.0]
resolution = [4, 4]
[surface.material]
shading = "lambert"
checker = {{ checks = [16, 16], color = [0.1, 0.1, 0.1] }}

[[surface]]
id = "wall"
kind = "rectangle"
corner = [-4.0, 0.0, -4.0]
edge_u = [8.0, 0.0, 0.0]
edge_v = [0.0, 6.0, 0.0]
resolution = [4, 4]
[surface.material]
color = [0.8, 0.3, 0.2]
shading = "lambert"
checker = {{ checks = [12, 9], color = [0.9, 0.9, 0.3] }}

[[surface]]
id = "ball"
kind = "sphere"
center = [-0.5, 0.6, 0.0]
radius = 0.6
resolution = [32, 16]
[surface.material]
color = [0.95, 0.98, 1.0]
opacity = 0.2
ior = 1.5
[[surface.keys]]
time = 1.0
translate = [1.0, 0.0, 0.0]
"""


def marker(x: float = 1.2, size: float = 0.3) -> str:
    """The marker box's table: the surface the edits move."""
    return f"""
[[surface]]
id = "marker"
kind = "box"
center = [{x!r}, {size / 2!r}, 0.8]
size = [{size!r}, {size!r}, {size!r}]
resolution = [2, 2]
[surface.material]
color = [0.2, 0.8, 0.3]
"""


def write_scene(path: Path, x: float = 1.2, extra: str = "") -> Path:
    """The test scene with the marker at ``x`` (atomically: a reader never sees half a file)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(HEAD + marker(x) + extra, encoding="utf-8")
    tmp.replace(path)
    return path


def write_off(path: Path, scale: float = 1.0) -> Path:
    """A closed octahedron of radius ``scale`` as an OFF file."""
    v = scale * np.array([(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)], float)
    faces = [(0, 2, 4), (2, 1, 4), (1, 3, 4), (3, 0, 4), (2, 0, 5), (1, 2, 5), (3, 1, 5), (0, 3, 5)]
    text = f"OFF\n{len(v)} {len(faces)} 0\n" + "".join(f"{a} {b} {c}\n" for a, b, c in v) \
        + "".join(f"3 {a} {b} {c}\n" for a, b, c in faces)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(path)
    return path


def write_texture(path: Path, seed: int) -> Path:
    import imageio.v3 as iio

    rgb = np.random.default_rng(seed).integers(0, 256, (8, 8, 3), dtype=np.uint8)
    tmp = path.with_name("tmp_" + path.name)
    iio.imwrite(tmp, rgb)
    tmp.replace(path)
    return path


def mesh_tables(mesh: str = "gem.off", texture: str = "tex.png") -> str:
    """A mesh surface from ``mesh`` and a panel textured with ``texture`` (files beside the scene)."""
    return f"""
[[surface]]
id = "gem"
kind = "mesh"
path = "{mesh}"
smooth = false
scale = 0.3
translate = [-1.3, 0.5, 0.6]
[surface.material]
color = [0.3, 0.4, 0.9]

[[surface]]
id = "panel"
kind = "rectangle"
corner = [0.6, 0.6, -1.0]
edge_u = [1.2, 0.0, 0.0]
edge_v = [0.0, 1.2, 0.0]
resolution = [2, 2]
[surface.material]
shading = "lambert"
texture = {{ path = "{texture}" }}
"""


def wait_event(events: queue.Queue, kind: str, timeout: float = 120.0, where=None) -> dict:
    """The next published ``(kind, data)`` of ``events`` with this kind (and ``where(data)``)."""
    end = time.monotonic() + timeout
    while True:
        left = end - time.monotonic()
        if left <= 0:
            raise TimeoutError(f"no {kind!r} event within {timeout} s")
        try:
            got, data = events.get(timeout=left)
        except queue.Empty:
            continue
        if got == kind and (where is None or where(data)):
            return data
