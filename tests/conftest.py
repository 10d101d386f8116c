import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from engine.scene import Camera, Checker, Light, Material, Scene, Surface

# pyvista/VTK: no display on CI machines
os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")


def glass_scene(width=96, height=72, opacity=0.0, ior=1.5, shading="phong", **scene_kw):
    """A glass sphere over a checker floor in front of a checker wall.

    No guard band unless ``guard_band`` is given: the tests' expected numbers
    were made without one (Scene's own default gives a glass scene 0.25).
    """
    scene_kw.setdefault("guard_band", 0.0)
    return Scene(
        camera=Camera(eye=(0.0, 1.0, 4.0), look_at=(0.0, 0.4, 0.0), fov=50.0, width=width, height=height),
        surfaces=(
            Surface("ball", "sphere", {"center": (0.0, 0.6, 0.0), "radius": 0.6}, (64, 32),
                    material=Material(opacity=opacity, ior=ior, shading=shading)),
            Surface("floor", "rectangle", {"corner": (-4.0, 0.0, 4.0), "edge_u": (8.0, 0.0, 0.0),
                                           "edge_v": (0.0, 0.0, -8.0)}, (4, 4),
                    material=Material(shading="lambert", checker=Checker((16, 16), (0.1, 0.1, 0.1)))),
            Surface("wall", "rectangle", {"corner": (-4.0, 0.0, -4.0), "edge_u": (8.0, 0.0, 0.0),
                                          "edge_v": (0.0, 6.0, 0.0)}, (4, 4),
                    material=Material(color=(0.8, 0.3, 0.2), shading="lambert",
                                      checker=Checker((12, 9), (0.9, 0.9, 0.3)))),
        ),
        lights=(Light(direction=(-1.0, -2.0, -1.0)),),
        background=(0.2, 0.3, 0.5),
        **scene_kw,
    )


@pytest.fixture(scope="session", autouse=True)
def warm_kernels():
    """Compile (or load from cache) the kernels once, on a tiny scene."""
    from engine.render import Renderer

    for hit in ("paper", "surfel"):
        Renderer(glass_scene(16, 12), hit).render()


def to8(image):
    return np.rint(np.clip(image, 0.0, 1.0) * 255.0).astype(np.int32)


def read_video(path):
    """(meta, frames) as imageio's ffmpeg plugin decodes them."""
    import warnings

    import imageio.v2 as iio2

    with warnings.catch_warnings():
        # imageio-ffmpeg's read_frames does not close ffmpeg's stdin/stdout pipes
        # when ffmpeg has already exited at the end of the file, so they are
        # garbage-collected with a ResourceWarning (the -W error setting turns
        # it into an unraisable exception).  Harmless for these tests.
        warnings.filterwarnings("ignore", "unclosed file", ResourceWarning)
        with iio2.get_reader(path, format="FFMPEG") as reader:
            meta = reader.get_meta_data()
            decoded = [np.asarray(f) for f in reader]
    return meta, decoded


def edited_states(scene, edits):
    """``(index, state)`` after each edit ``(index, dx, dz, visible)`` of
    ``scene``: surface ``index`` moved by (dx, 0, dz) and shown or hidden
    (surface 0 stays visible), each edit on top of the last."""
    for index, dx, dz, visible in edits:
        s = scene.surfaces[index]
        moved = replace(s, translate=(dx, 0.0, dz), visible=visible or index == 0)
        scene = replace(scene, surfaces=scene.surfaces[:index] + (moved,) + scene.surfaces[index + 1:])
        yield index, scene


def images_per_thread_count(tmp_path, code: str, folder) -> list:
    """The images fresh processes render with 1 and 2 numba threads.

    ``code`` runs with this tree, the tests' folder and ``folder`` on
    ``sys.path`` and saves its image (``np.save``) to ``sys.argv[1]``.
    """
    here = Path(__file__).resolve()
    paths = [str(here.parents[1]), str(here.parent), str(folder)]
    prelude = f"import sys\nsys.path[:0] = {paths!r}\n"
    images = []
    for threads in ("1", "2"):
        out = tmp_path / f"t{threads}.npy"
        subprocess.run([sys.executable, "-c", prelude + code, str(out)], env=dict(os.environ, NUMBA_NUM_THREADS=threads),
                       check=True, timeout=300)
        images.append(np.load(out))
    return images
