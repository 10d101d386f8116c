"""The preview's small parts: the orbit's geometry, the PNG encoder, the file watcher."""

from __future__ import annotations

import math
import threading
import time

import imageio.v3 as iio
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from anim.preview.orbit import MAX_ELEVATION, Orbit, OrbitTimeline
from anim.preview.png import encode_png
from anim.preview.watch import CONTENT_BYTES, Watcher
from engine.scene import Camera, Scene

CAMERA = Camera(eye=(0.5, 1.6, 5.0), look_at=(0.0, 0.5, 0.0), up=(0.0, 1.0, 0.0))
finite = st.floats(-720.0, 720.0, allow_nan=False)


def elevation(camera) -> float:
    """Degrees of the eye above look_at's plane normal to up (analytic, for a y-up camera)."""
    d = np.subtract(camera.eye, camera.look_at)
    return math.degrees(math.atan2(d[1], math.hypot(d[0], d[2])))


def test_the_identity_orbit_gives_the_camera_itself():
    assert Orbit().apply(CAMERA) is CAMERA
    scene = Scene(camera=CAMERA)
    assert OrbitTimeline(scene).at(0.0).camera == scene.camera  # the camera with its format's defaults


@settings(max_examples=60, deadline=None)
@given(yaw=finite, pitch=st.floats(-80.0, 80.0), dolly=st.floats(0.1, 10.0))
def test_an_orbit_keeps_look_at_and_up_and_scales_the_distance(yaw, pitch, dolly):
    moved = Orbit(yaw, pitch, dolly).apply(CAMERA)
    assert moved.look_at == CAMERA.look_at and moved.up == CAMERA.up and moved.fov == CAMERA.fov
    r0 = math.dist(CAMERA.eye, CAMERA.look_at)
    assert math.dist(moved.eye, moved.look_at) == pytest.approx(r0 * dolly, rel=1e-9)
    expected = min(max(elevation(CAMERA) + pitch, -MAX_ELEVATION), MAX_ELEVATION)
    assert elevation(moved) == pytest.approx(expected, abs=1e-7)


def test_yaw_turns_about_up_through_look_at():
    quarter = Orbit(yaw=90.0).apply(CAMERA)
    d0, d1 = np.subtract(CAMERA.eye, CAMERA.look_at), np.subtract(quarter.eye, quarter.look_at)
    assert d1[1] == pytest.approx(d0[1])  # height along up unchanged
    assert d1[0] * d0[0] + d1[2] * d0[2] == pytest.approx(0.0, abs=1e-12)  # a right angle across up
    full = Orbit(yaw=360.0).apply(CAMERA)
    assert np.allclose(full.eye, CAMERA.eye, atol=1e-12)


def test_pitch_stops_short_of_up():
    top = Orbit(pitch=180.0).apply(CAMERA)
    assert elevation(top) == pytest.approx(MAX_ELEVATION)
    straight_down = Camera(eye=(0.0, 5.0, 0.0), look_at=(0.0, 0.0, 0.0))  # eye along up
    turned = Orbit(yaw=30.0, pitch=-10.0).apply(straight_down)
    assert all(math.isfinite(c) for c in turned.eye)
    assert math.dist(turned.eye, turned.look_at) == pytest.approx(5.0)


@pytest.mark.parametrize("shape", [(1, 1, 3), (7, 5, 3), (72, 96, 3)])
def test_the_png_decodes_to_the_pixels(shape):
    rgb = np.random.default_rng(len(shape) + shape[0]).integers(0, 256, shape, dtype=np.uint8)
    png = encode_png(rgb)
    assert np.array_equal(iio.imread(png, extension=".png"), rgb)  # Pillow reads it back


def test_the_png_refuses_other_shapes():
    with pytest.raises(ValueError, match="expected an"):
        encode_png(np.zeros((4, 4), np.uint8))


def test_the_watcher_sees_content_changes_of_the_scene_and_stamps_of_named_files(tmp_path):
    scene, mesh = tmp_path / "s.toml", tmp_path / "m.off"
    scene.write_text("a")
    mesh.write_text("m")
    seen, changed = [], threading.Event()
    w = Watcher(str(scene), lambda paths: (seen.append(paths), changed.set()), poll=0.005)
    w.watch([str(mesh)])
    assert w.changes() == set()
    scene.write_text("b")  # same size, possibly the same mtime tick: the content tells
    assert w.changes() == {str(scene)}
    mesh.write_text("mm")
    assert w.changes() == {str(mesh)}
    mesh.unlink()
    assert w.changes() == {str(mesh)}
    assert w.changes() == set()
    w.start()
    try:
        scene.write_text("c")
        assert changed.wait(5.0)
        assert seen[0] == {str(scene)}
    finally:
        w.close()
    time.sleep(0.02)
    count = len(seen)
    big = tmp_path / "big.glb"  # a large scene file is compared by its stamp, not read at every look
    big.write_bytes(b"x" * (CONTENT_BYTES + 10))
    w = Watcher(str(big), lambda paths: None)
    assert w.changes() == set()
    big.write_bytes(b"y" * (CONTENT_BYTES + 20))
    assert w.changes() == {str(big)}
    scene.write_text("d")
    time.sleep(0.05)
    assert len(seen) == count  # closed: no more calls
