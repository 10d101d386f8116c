"""anim.driver: incremental frames equal a fresh full build, bit for bit (docs/how-it-works.md, "Incremental frames").

The reference for every frame is a new :class:`engine.render.Renderer` built
from the frame's static state: nothing is shared with the driver, so the
store digest and the image must match exactly (``np.array_equal``), with
refraction on.
"""

from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from anim.driver import REBUILD_SHARE, Driver
from anim.sceneio import load
from engine.render import Renderer

from strategies import frame_orders, timelines

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "data" / "anim"
EDITS = DATA / "edits.toml"
SIZE = (80, 60)  # the scenes of scenes/ are rendered this small
RUN = 3  # default run: consecutive frames at the start, middle and end of each scene


def scene_files():
    files = sorted(p for p in (ROOT / "scenes").glob("**/*.toml"))
    files += sorted(p for p in (ROOT / "scenes").glob("*.py") if not p.name.startswith("_"))
    return files


def animated_scenes():
    out = []
    for path in scene_files():
        scene = load(path)
        if scene.duration > 0 and scene.frame_count > 1:
            out.append(pytest.param(path, id=str(path.relative_to(ROOT / "scenes"))))
    return out


def runs(count: int, run: int = RUN) -> list[int]:
    """Three runs of consecutive frames, so the driver takes incremental steps in each."""
    mid = max(0, count // 2 - run // 2)
    return sorted(set(range(min(run, count))) | set(range(mid, min(mid + run, count)))
                  | set(range(max(0, count - run), count)))


def assert_matches_fresh(driver: Driver, k: int, image, hit_test: str):
    """Frame k of the driver equals a fresh Renderer's frame: store digest, points and image."""
    ref = Renderer(driver.state(k), hit_test)
    expected = ref.render()
    assert driver.renderer.store.digest() == ref.store.digest(), f"frame {k}: store differs"
    assert driver.renderer.store.npoints == ref.store.npoints
    assert image.dtype == np.float32 and image.shape == expected.shape
    assert np.array_equal(image, expected), (
        f"frame {k}: {np.count_nonzero((image != expected).any(axis=2))} pixels differ")
    return ref


def test_there_is_an_animated_scene():
    assert animated_scenes(), "scenes/ has no animated scene (duration > 0)"


def _check_scene(path, frames):
    scene = load(path).with_size(*SIZE)
    driver = Driver(scene)
    transparent = refracted = False
    for k in frames(scene.frame_count):
        image, stats = driver.render(k)
        ref = assert_matches_fresh(driver, k, image, driver.hit_test)
        transparent |= any(s.visible and s.material.opacity < 1 for s in ref.scene.surfaces)
        refracted |= bool((driver.renderer.last_depth > 1).any())
        assert stats.points == ref.store.npoints
    if transparent:  # refraction was on and actually traced
        assert refracted


@pytest.mark.parametrize("path", animated_scenes())
def test_scene_frames_equal_a_full_build(path):
    _check_scene(path, runs)


@pytest.mark.slow
@pytest.mark.parametrize("path", animated_scenes())
def test_every_scene_frame_equals_a_full_build(path):
    _check_scene(path, lambda count: range(count))


def test_runs():
    assert runs(72, 4) == [0, 1, 2, 3, 34, 35, 36, 37, 68, 69, 70, 71]
    assert runs(3, 4) == [0, 1, 2]


def test_full_driver_equals_incremental_driver():
    scene = load(EDITS)
    inc, full = Driver(scene), Driver(scene, full=True)
    for k in range(scene.frame_count):
        a, sa = inc.render(k)
        b, sb = full.render(k)
        assert sb.rebuilt
        assert inc.renderer.store.digest() == full.renderer.store.digest()
        assert np.array_equal(a, b)
        assert sa.points == sb.points


def test_frames_yields_the_range():
    scene = load(EDITS)
    got = [(k, stats.frame) for k, _, stats in Driver(scene).frames(3, 6)]
    assert got == [(3, 3), (4, 4), (5, 5)]
    assert len(list(Driver(scene).frames())) == scene.frame_count == 10


# --------------------------------------------------------------------------
# random timelines


def _check_timeline(scene, order, hit_test):
    driver = Driver(scene, hit_test=hit_test)
    prev = None
    for k in order:
        image, stats = driver.render(k)
        state = driver.state(k)
        assert_matches_fresh(driver, k, image, hit_test)
        if prev is not None and not stats.rebuilt:
            changed = [b.id for a, b in zip(prev.surfaces, state.surfaces)
                       if a.geometry_state() != b.geometry_state()]
            assert stats.retessellated == changed
            if changed:
                event("frame re-tessellates")
            if any(a.visible != b.visible for a, b in zip(prev.surfaces, state.surfaces)):
                event("frame inserts or deletes")
            if any(a.material != b.material for a, b in zip(prev.surfaces, state.surfaces)):
                event("frame changes a material")
        elif prev is not None:
            event("frame rebuilds")
        prev = state


_HIT = st.sampled_from(["surfel", "paper"])


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data(), hit_test=_HIT)
def test_random_timelines_equal_a_full_build(data, hit_test):
    scene = data.draw(timelines(), label="scene")
    order = data.draw(frame_orders(scene.frame_count), label="frames")
    _check_timeline(scene, order, hit_test)


@pytest.mark.slow
@settings(max_examples=1000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data(), hit_test=_HIT)
def test_random_timelines_equal_a_full_build_long(data, hit_test):
    scene = data.draw(timelines(max_frames=12, max_edits=24), label="scene")
    order = data.draw(frame_orders(scene.frame_count), label="frames")
    _check_timeline(scene, order, hit_test)


# --------------------------------------------------------------------------
# statistics (tests/data/anim/edits.toml: one kind of edit per frame)


@pytest.fixture(scope="module")
def edits_run():
    """[(stats, image, {surface id: its point count in the store after the frame})] per frame."""
    scene = load(EDITS)
    driver = Driver(scene)
    out = []
    for k in range(scene.frame_count):
        image, stats = driver.render(k)
        store = driver.renderer.store
        counts = {s.id: int(store.surfaces[i].size) if i in store.surfaces else 0
                  for i, s in enumerate(scene.surfaces)}
        out.append((stats, image, counts))
    return out


def test_first_frame_is_a_full_build(edits_run):
    stats, _, counts = edits_run[0]
    assert stats.rebuilt and stats.frame == 0 and stats.time == 0.0
    assert stats.retessellated == ["floor", "wall", "cube", "ball"]
    assert stats.points_removed == 0
    assert stats.points_inserted == stats.points == sum(counts.values())


@pytest.mark.parametrize("k", [1, 3])
def test_nothing_changes_nothing_retessellated(edits_run, k):
    stats, image, counts = edits_run[k]
    _, prev_image, prev_counts = edits_run[k - 1]
    assert not stats.rebuilt
    assert stats.retessellated == []
    assert stats.points_removed == stats.points_inserted == 0
    assert counts == prev_counts
    assert np.array_equal(image, prev_image)


@pytest.mark.parametrize("k, sid", [(2, "cube"), (9, "ball")])
def test_one_surface_moves_retessellates_exactly_it(edits_run, k, sid):
    stats, image, counts = edits_run[k]
    _, prev_image, prev_counts = edits_run[k - 1]
    assert not stats.rebuilt
    assert stats.retessellated == [sid]
    assert stats.points_removed == prev_counts[sid] > 0
    assert stats.points_inserted == counts[sid] > 0
    assert stats.points == sum(counts.values())
    assert {i: c for i, c in counts.items() if i != sid} == \
        {i: c for i, c in prev_counts.items() if i != sid}
    assert not np.array_equal(image, prev_image)


@pytest.mark.parametrize("k", [4, 5], ids=["material", "light"])
def test_material_or_light_change_retessellates_nothing_but_changes_the_image(edits_run, k):
    stats, image, counts = edits_run[k]
    _, prev_image, prev_counts = edits_run[k - 1]
    assert not stats.rebuilt
    assert stats.retessellated == []
    assert stats.points_removed == stats.points_inserted == 0
    assert counts == prev_counts
    assert not np.array_equal(image, prev_image)


def test_camera_change_rebuilds(edits_run):
    stats, _, counts = edits_run[6]
    prev_stats = edits_run[5][0]
    assert stats.rebuilt
    assert stats.retessellated == ["floor", "wall", "cube", "ball"]
    assert stats.points_removed == prev_stats.points
    assert stats.points_inserted == stats.points == sum(counts.values())


def test_deletion_and_insertion(edits_run):
    gone, _, counts7 = edits_run[7]
    back, _, counts8 = edits_run[8]
    before = edits_run[6][2]["cube"]
    assert not gone.rebuilt and gone.retessellated == ["cube"]
    assert gone.points_removed == before > 0 and gone.points_inserted == 0
    assert counts7["cube"] == 0 and gone.points == edits_run[6][0].points - before
    assert not back.rebuilt and back.retessellated == ["cube"]
    assert back.points_removed == 0 and back.points_inserted == counts8["cube"] == before


def test_stats_as_dict(edits_run):
    d = edits_run[2][0].as_dict()
    assert d["frame"] == 2 and d["time"] == pytest.approx(0.2)
    assert d["retessellated"] == ["cube"] and d["surfaces_retessellated"] == 1
    assert {"rebuilt", "points_removed", "points_inserted", "points",
            "ms_evaluate", "ms_store", "ms_trace"} <= set(d)


def test_a_change_of_most_of_the_store_rebuilds():
    """hair_sway: the swaying hair holds more than half of the store's points,
    so its frames are rebuilt (REBUILD_SHARE), not replaced, and still equal a
    fresh build (small surfaces are replaced: the tests above)."""
    scene = load(ROOT / "scenes" / "hair_sway.py").with_size(*SIZE)
    driver = Driver(scene)
    driver.render(0)
    hair = [k for k, s in enumerate(scene.surfaces) if s.kind == "hair"]
    assert hair and sum(driver.renderer.store.surfaces[k].size for k in hair) \
        > REBUILD_SHARE * driver.renderer.store.npoints
    image, stats = driver.render(1)
    assert stats.rebuilt
    assert stats.retessellated == [s.id for s in scene.surfaces if s.visible]
    assert_matches_fresh(driver, 1, image, driver.hit_test)
