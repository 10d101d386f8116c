"""The march's pixel records (``Pyramid.cells``) hold what the store's
sequences hold: read back from the store itself, after a full build and
after incremental edits; a float64 store's depths only bound its own."""

from dataclasses import replace

import numpy as np
import pytest

from conftest import glass_scene
from engine.render import Renderer
from engine.scene import Material, Surface
from engine.trace import _refract_kernels as RK

SCENE = replace(glass_scene(40, 30), surfaces=glass_scene(40, 30).surfaces + (
    Surface("blue", "sphere", {"center": (0.5, 0.25, 0.6), "radius": 0.25}, (24, 12),
            material=Material(color=(0.2, 0.3, 0.9))),))


def _check_records(renderer):
    store, pyramid = renderer.store, renderer.tracer._pyramid
    tw = pyramid.tiles.shape[1]
    exact = store.z.dtype == np.float32
    assert pyramid.exact == exact
    f32 = np.float32
    for j in range(store.height):
        for i in range(store.width):
            seq = store.sequence(i, j)
            c = RK.cell_index.py_func(tw, i, j)
            rec, rz = pyramid.cells[c], pyramid.cell_z[c]
            n = len(seq)
            assert rec[RK.R_LEN] == n, (i, j)
            k = min(n, RK.CELL_ENTRIES)
            assert list(rec[RK.R_H:RK.R_H + k]) == list(seq[:k]), (i, j)
            if n == 0:
                continue
            z = store.z[seq]
            if exact:
                assert list(rz[RK.R_Z:RK.R_Z + k]) == list(z[:k]) and rz[RK.R_LAST] == z[-1], (i, j)
            else:  # rounded outwards to float32, by at most one float32 step
                assert np.all(rz[RK.R_Z:RK.R_Z + k] <= z[:k]) and rz[RK.R_LAST] >= z[-1], (i, j)
                assert np.all(np.nextafter(rz[RK.R_Z:RK.R_Z + k], f32(np.inf)) >= z[:k].astype(f32)), (i, j)
                assert np.nextafter(rz[RK.R_LAST], f32(-np.inf)) <= f32(z[-1]), (i, j)


@pytest.mark.parametrize("precision", [np.float32, np.float64])
def test_records_hold_the_sequences_after_builds_and_edits(precision):
    renderer = Renderer(SCENE, precision=precision)
    renderer.render()
    _check_records(renderer)
    ball = SCENE.surfaces[-1]
    for dx in (0.3, -0.6):  # the small ball moves (its old and new pixels change), then hides
        renderer.update_surface(len(SCENE.surfaces) - 1, replace(ball, translate=(dx, 0.0, 0.0)))
        renderer.render()
        _check_records(renderer)
    renderer.update_surface(len(SCENE.surfaces) - 1, replace(ball, visible=False))
    renderer.render()
    _check_records(renderer)


def test_a_float64_store_traces_as_closely_as_a_float32_one():
    # the float64 store's march reads its own depths (the records only bound them): its image is its
    # own, and agrees with the float32 store's to within what the depths' rounding can move
    a = Renderer(SCENE, precision=np.float32).render()
    b = Renderer(SCENE, precision=np.float64).render()
    assert np.mean(np.abs(a - b) > 1 / 255) < 0.01
