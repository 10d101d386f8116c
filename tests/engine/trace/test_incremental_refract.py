"""Incremental refraction: re-tracing only the tiles whose reads changed
gives the image of a full trace, bit for bit; any thread count, same image."""

import os
import subprocess
import sys
from dataclasses import replace

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from engine.render import Renderer
from engine.scene import Material, Surface
from conftest import glass_scene

BASE = glass_scene(96, 72)
EXTRA = (
    Surface("blue", "sphere", {"center": (0.9, 0.25, 0.6), "radius": 0.25}, (24, 12),
            material=Material(color=(0.2, 0.3, 0.9))),
    Surface("pane", "box", {"center": (-0.9, 0.4, 0.9), "size": (0.5, 0.6, 0.1)}, (2, 2),
            material=Material(opacity=0.2, ior=1.4)),
)
SCENE = replace(BASE, surfaces=BASE.surfaces + EXTRA)

edit = st.tuples(st.integers(0, len(SCENE.surfaces) - 1),
                 st.floats(-0.4, 0.4), st.floats(-0.2, 0.2), st.booleans())


@settings(max_examples=25, deadline=None)
@given(st.lists(edit, min_size=1, max_size=6))
def test_random_edits_retrace_to_the_full_image(edits):
    scene = SCENE
    renderer = Renderer(scene)
    renderer.render()
    for index, dx, dz, visible in edits:
        s = scene.surfaces[index]
        moved = replace(s, translate=(dx, 0.0, dz), visible=visible or index == 0)
        scene = replace(scene, surfaces=scene.surfaces[:index] + (moved,) + scene.surfaces[index + 1:])
        renderer.update_surface(index, moved)
        image = renderer.render()
        fresh = Renderer(scene)
        assert renderer.store.digest() == fresh.store.digest()
        assert np.array_equal(image, fresh.render())
        assert np.array_equal(image, renderer.render(full=True))


def test_a_small_change_retraces_few_tiles():
    renderer = Renderer(SCENE)
    renderer.render()
    total = renderer.last_retraced_tiles
    k = [s.id for s in SCENE.surfaces].index("blue")
    renderer.update_surface(k, replace(SCENE.surfaces[k], translate=(0.05, 0.0, 0.0)))
    renderer.render()
    assert 0 < renderer.last_retraced_tiles < total / 2
    renderer.render()  # nothing changed since: nothing to trace
    assert renderer.last_retraced_tiles == 0


_SCRIPT = """
import sys, numpy as np
sys.path.insert(0, {root!r})
sys.path.insert(0, {tests!r})
from conftest import glass_scene
from engine.render import Renderer
np.save(sys.argv[1], Renderer(glass_scene(96, 72)).render())
"""


def test_images_are_identical_for_one_and_two_threads(tmp_path):
    tests = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    root = os.path.dirname(tests)
    images = []
    for threads in ("1", "2"):
        out = tmp_path / f"t{threads}.npy"
        env = dict(os.environ, NUMBA_NUM_THREADS=threads)
        subprocess.run([sys.executable, "-c", _SCRIPT.format(root=root, tests=tests), str(out)], env=env,
                       check=True, timeout=300)
        images.append(np.load(out))
    assert np.array_equal(images[0], images[1])
