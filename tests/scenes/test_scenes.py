"""Every scene in scenes/ loads and renders; animated ones render incrementally exactly."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from anim.driver import Driver
from anim.sceneio import load

SCENES = Path(__file__).resolve().parents[2] / "scenes"
PATHS = sorted([p for p in SCENES.iterdir() if p.suffix in (".toml", ".py") and not p.name.startswith("_")]
               + sorted((SCENES / "gltf").glob("*.glb")))
SIZE = (64, 48)

#: Frames compared incrementally against a full rebuild, as a few short
#: consecutive runs; scenes not listed use the start, middle and end.
RUNS = {
    # around the visibility steps at frames 12, 24, 36, 48 and 60
    "editing": [(11, 14), (35, 38), (47, 50), (59, 62)],
    # every frame re-tessellates 800 strands (the slowest part of this file)
    "hair_sway": [(0, 3), (23, 26), (45, 48)],
}


def _ids(paths):
    return [p.name for p in paths]


def _animated(path) -> bool:
    return load(path).frame_count > 1


ANIMATED = [p for p in PATHS if _animated(p)]


def _runs(name: str, count: int) -> list[int]:
    runs = RUNS.get(name)
    if runs is None:
        mid = count // 2
        runs = [(0, 4), (mid - 1, mid + 3), (count - 4, count)]
    frames = [k for a, b in runs for k in range(a, b)]
    assert len(frames) <= 12 and all(0 <= k < count for k in frames)
    return frames


def test_the_scenes_are_there():
    names = {p.stem for p in PATHS}
    assert {"rolling_ball", "paper_cube", "paper_sphere", "paper_solids", "paper_hair",
            "rotating_cube", "editing", "orbit", "hair_sway"} <= names


@pytest.mark.parametrize("path", PATHS, ids=_ids(PATHS))
def test_scene_renders(path):
    scene = load(path).with_size(*SIZE)
    image, stats = Driver(scene).render(0)
    assert image.shape == (SIZE[1], SIZE[0], 3)
    assert np.isfinite(image).all()
    flat = image.reshape(-1, 3)
    assert not (flat == flat[0]).all(), "the image is one colour"
    if scene.environment is None:
        background = np.asarray(scene.background, np.float32)
        assert (np.abs(flat - background).max(axis=1) > 1e-3).mean() > 0.1, \
            "less than a tenth of the image is not background"
    assert stats.points > 0


@pytest.mark.parametrize("path", ANIMATED, ids=_ids(ANIMATED))
def test_incremental_equals_full(path):
    scene = load(path).with_size(*SIZE)
    incremental, full = Driver(scene), Driver(scene, full=True)
    for k in _runs(path.stem, scene.frame_count):
        a, _ = incremental.render(k)
        b, _ = full.render(k)
        assert incremental.renderer.store.digest() == full.renderer.store.digest(), f"frame {k}: store"
        assert np.array_equal(a, b), f"frame {k}: image"


def test_animated_scenes_change():
    """The demos really move: the incremental driver re-tessellates or rebuilds."""
    for path in ANIMATED:
        driver = Driver(load(path).with_size(16, 12))
        driver.render(0)
        _, stats = driver.render(driver.frame_count // 2)
        assert stats.rebuilt or stats.retessellated, path.name


def test_editing_inserts_and_deletes():
    driver = Driver(load(SCENES / "editing.toml").with_size(16, 12))
    visible = []
    for k in (0, 12, 24, 36, 48, 60):
        driver.render(k)
        visible.append(sorted(s.id for s in driver.state(k).surfaces if s.visible))
    assert visible[0] == ["floor", "glass_ball", "wall"]
    assert "box" in visible[1] and "torus" in visible[2] and "glass_cylinder" in visible[3]
    assert "box" not in visible[4] and "torus" not in visible[5]


def test_hair_is_deterministic():
    a = load(SCENES / "paper_hair.py").surface("hair").geometry["strands"]
    b = load(SCENES / "paper_hair.py").surface("hair").geometry["strands"]
    assert a == b
    assert len(a) >= 2000 and 5 <= len(a[0]) <= 8


def test_orbit_is_a_circle():
    scene = load(SCENES / "orbit.py")
    eye = scene.camera.animators["eye"]
    centre = np.array(scene.camera.look_at)
    radii = {round(float(np.hypot(*(np.array(eye(t)) - centre)[[0, 2]])), 9)
             for t in np.linspace(0.0, scene.duration, 13)}
    assert len(radii) == 1
