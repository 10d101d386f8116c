"""Anti-aliasing, ``[camera] samples = N`` (docs/scene-format.md): each pixel is
the mean of the N x N samples of the N-times-larger image, bit for bit, for
the renderer and the exact tracer; incremental frames equal full ones; any
thread count gives the same bits; the memory estimate grows about N^2."""

import os
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from conftest import edited_states, glass_scene, images_per_thread_count
from engine.store.budget import estimate_memory
from engine.camera import block_mean, sample_view_of, view_of
import tomllib

from engine.scene.loader import SceneError, scene_from_dict, validate_scene
from engine.reference import render_reference
from engine.render import HIT_TESTS, Renderer
from engine.scene import Camera, Light, Material, Surface

W, H = 48, 36
#: The glass scene with a guard band and shadows, so that both scale with N too.
SCENE = glass_scene(W, H, guard_band=0.25, shadows=True, shadow_resolution=64)


def box_filter(big: np.ndarray, n: int) -> np.ndarray:
    """The n x n block means of ``big``, independently of engine.camera:
    float64 sums over each block, divided by n^2, rounded once to float32."""
    h, w = big.shape[0] // n, big.shape[1] // n
    return (big.astype(np.float64).reshape(h, n, w, n, 3).sum(axis=(1, 3)) / (n * n)).astype(np.float32)


@pytest.mark.parametrize("hit_test", sorted(HIT_TESTS))
@pytest.mark.parametrize("n", [2, 3])
def test_supersampled_image_is_the_box_filtered_larger_image(n, hit_test):
    small = Renderer(SCENE.with_samples(n), hit_test)
    image = small.render()
    big = Renderer(SCENE.with_size(n * W, n * H), hit_test).render()
    assert image.shape == (H, W, 3) and image.dtype == np.float32
    assert np.array_equal(image, box_filter(big, n))
    # the trace ran on the sample grid: its view, depths and store are the big one's
    assert (small.view.width, small.view.height) == (n * W, n * H)
    assert small.last_depth.shape == (n * H, n * W)
    assert small.store.width == view_of(SCENE.with_size(n * W, n * H).camera, SCENE.guard_band).store_width


def test_one_sample_is_the_plain_image():
    assert SCENE.camera.samples == 1
    plain = Renderer(SCENE).render()
    assert np.array_equal(Renderer(SCENE.with_samples(1)).render(), plain)


def test_guard_band_scales_with_the_samples():
    v1, v3 = sample_view_of(SCENE.camera, 0.25), sample_view_of(SCENE.with_samples(3).camera, 0.25)
    assert (v3.width, v3.height) == (3 * v1.width, 3 * v1.height)
    assert v3.guard_x == round(0.25 * 3 * W) and v3.guard_y == round(0.25 * 3 * H)
    assert v3.s == pytest.approx(v1.s / 3) and v3.a == v1.a and v3.b == pytest.approx(v1.b)


def test_reference_averages_its_samples_too():
    scene = glass_scene(32, 24, guard_band=0.25)
    n = 2
    ref = render_reference(scene.with_samples(n))
    big = render_reference(scene.with_size(n * 32, n * 24))
    assert ref.image.shape == (24, 32, 3) and ref.image.dtype == np.float64
    expected = big.image.reshape(24, n, 32, n, 3).sum(axis=(1, 3)) / (n * n)
    assert np.array_equal(ref.image, expected)
    blocks = big.on_path.reshape(24, n, 32, n)
    assert np.array_equal(ref.on_path, blocks.all(axis=(1, 3)))
    assert np.array_equal(ref.depth, big.depth.reshape(24, n, 32, n).max(axis=(1, 3)))
    hits = big.hit_surface.reshape(24, n, 32, n)
    uniform = (hits == hits[:, :1, :, :1]).all(axis=(1, 3))
    assert np.array_equal(ref.hit_surface, np.where(uniform, hits[:, 0, :, 0], -1))
    assert (ref.hit_surface == 0).any() and (ref.hit_surface == -1).any()  # the ball, its rim


def test_block_mean():
    x = np.arange(4 * 6 * 3, dtype=np.float32).reshape(4, 6, 3)
    out = block_mean(x, 2)
    assert out.shape == (2, 3, 3) and out.dtype == np.float32
    assert out[0, 0, 0] == (x[0, 0, 0] + x[0, 1, 0] + x[1, 0, 0] + x[1, 1, 0]) / 4
    assert np.array_equal(block_mean(x, 1), x) and block_mean(x, 1) is not x
    assert block_mean(x.astype(np.float64), 2, np.float64).dtype == np.float64
    grey = block_mean(np.ones((6, 9), np.float32), 3)  # no channel axis
    assert grey.shape == (2, 3) and (grey == 1).all()


# -- incremental frames ------------------------------------------------------------

EXTRA = (
    Surface("blue", "sphere", {"center": (0.9, 0.25, 0.6), "radius": 0.25}, (24, 12),
            material=Material(color=(0.2, 0.3, 0.9))),
    Surface("pane", "box", {"center": (-0.9, 0.4, 0.9), "size": (0.5, 0.6, 0.1)}, (2, 2),
            material=Material(opacity=0.2, ior=1.4)),
)
MOVING = replace(glass_scene(40, 30, guard_band=0.25), surfaces=glass_scene().surfaces + EXTRA)
edit = st.tuples(st.integers(0, len(MOVING.surfaces) - 1), st.floats(-0.4, 0.4), st.floats(-0.2, 0.2),
                 st.booleans())


@settings(max_examples=10, deadline=None)
@given(st.sampled_from([2, 3]), st.lists(edit, min_size=1, max_size=4))
def test_incremental_equals_full_with_samples(n, edits):
    renderer = Renderer(MOVING.with_samples(n))
    renderer.render()
    for index, scene in edited_states(MOVING.with_samples(n), edits):
        renderer.update(scene, [index])
        image = renderer.render()
        fresh = Renderer(scene)
        assert renderer.store.digest() == fresh.store.digest()
        assert np.array_equal(image, fresh.render())
        assert np.array_equal(image, renderer.render(full=True))


def test_a_change_of_samples_rebuilds():
    renderer = Renderer(MOVING)
    renderer.render()
    update = renderer.update(MOVING.with_samples(2), [])
    assert update.rebuilt and renderer.samples == 2 and renderer.store.width == 2 * 40 + 2 * 20
    assert np.array_equal(renderer.render(), Renderer(MOVING.with_samples(2)).render())


_SCRIPT = """
import numpy as np
from conftest import glass_scene
from engine.render import Renderer
np.save(sys.argv[1], Renderer(glass_scene(40, 30, guard_band=0.25).with_samples(3)).render())
"""


def test_images_are_identical_for_one_and_two_threads(tmp_path):
    images = images_per_thread_count(tmp_path, _SCRIPT, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    assert images[0].shape == (30, 40, 3)
    assert np.array_equal(images[0], images[1])


# -- the scene model and the memory estimate ------------------------------------------

BALL = 'format = 1\n[camera]\n{camera}\n[[surface]]\nid = "ball"\nkind = "sphere"\ncenter = [0, 0, -5]\nradius = 1\n'


def test_samples_field():
    assert Camera().samples == 1
    assert scene_from_dict(tomllib.loads(BALL.format(camera="samples = 3"))).camera.samples == 3
    assert scene_from_dict(tomllib.loads(BALL.format(camera=""))).camera.samples == 1
    with pytest.raises(SceneError, match=r"^<python>: camera: samples must be <= 8, got 9$"):
        validate_scene(SCENE.with_samples(9))


def test_estimate_grows_with_the_square_of_the_samples():
    scene = validate_scene(replace(glass_scene(640, 480), lights=(Light(),)))
    one = estimate_memory(scene)
    for n in (2, 3):
        more = estimate_memory(scene.with_samples(n))
        assert (more.store_width, more.store_height) == (n * one.store_width, n * one.store_height)
        assert 0.95 * n * n <= more.points / one.points <= 1.05 * n * n
        assert 0.95 * n * n <= more.store / one.store <= 1.05 * n * n
        assert more.meshes == one.meshes  # the tessellation does not depend on the samples
        assert 0.75 * n * n <= more.total / one.total <= n * n


@pytest.mark.parametrize("aa, size", [("full", (320, 240)), ("adaptive", (160, 120))])
def test_estimate_with_samples_is_within_a_factor_of_the_real_store(aa, size):
    scene = validate_scene(replace(glass_scene(160, 120), lights=(Light(),))).with_samples(2)
    scene = replace(scene, camera=replace(scene.camera, aa=aa))
    estimate, real = estimate_memory(scene), Renderer(scene).store
    assert (estimate.store_width, estimate.store_height) == (real.width, real.height) == size
    assert 0.5 * real.stats()["bytes"] <= estimate.store <= 3 * real.stats()["bytes"]


# -- adaptive anti-aliasing (docs/scene-format.md "Adaptive anti-aliasing") ---------------

def adaptive(scene, n, threshold=2 / 255, view="raw"):
    return replace(scene, view=view, camera=replace(scene.camera, samples=n, aa="adaptive", aa_threshold=threshold))


def naive_refined(e, surface, threshold):
    """The rule written out pixel by pixel: any of the 8 neighbours inside the
    image differs by more than threshold in a channel, or in its surface."""
    h, w = surface.shape
    out = np.zeros((h, w), bool)
    for j in range(h):
        for i in range(w):
            for dj in (-1, 0, 1):
                for di in (-1, 0, 1):
                    y, x = j + dj, i + di
                    if (dj or di) and 0 <= y < h and 0 <= x < w:
                        if np.any(np.abs(e[j, i] - e[y, x]) > threshold) or surface[j, i] != surface[y, x]:
                            out[j, i] = True
    return out


@pytest.mark.parametrize("view", ["raw", "srgb"])
@pytest.mark.parametrize("n", [2, 3])
def test_adaptive_is_the_mean_where_refined_and_the_base_sample_elsewhere(n, view):
    """The rule and the mean, exactly, on the adaptive trace's own samples;
    and the samples themselves, traced over a store of the base samples,
    against every sample traced as one plain image (its store at every sample)."""
    from engine.color import display

    scene = adaptive(SCENE, n, view=view)
    r = Renderer(scene)
    image = r.render()
    samples = r.tracer.image
    b = n // 2
    base = samples[b::n, b::n]
    surface = r.aovs()["surface"]
    refine = naive_refined(display(base, view), surface, 2 / 255)
    assert np.array_equal(r.last_refined, refine)
    assert 0.05 < refine.mean() < 0.95
    assert np.array_equal(image[refine], box_filter(samples, n)[refine])
    assert np.array_equal(image[~refine], base[~refine])
    big = Renderer(SCENE.with_size(n * W, n * H))  # every sample, traced as one plain image
    e8 = lambda c: np.rint(display(c, view) * 255)  # noqa: E731
    full = box_filter(big.render(), n)
    full[~refine] = big.tracer.image[b::n, b::n][~refine]
    # a refined sample's rays march over a store n times coarser than the big image's (so does the
    # base sample's): at this small size, agreement within 8/255 on 99 % of the pixels
    assert (np.abs(e8(image) - e8(full)).max(axis=-1) <= 8).mean() >= 0.99
    # the base samples' first points are the big image's at the same samples
    assert (surface == big.aovs()["surface"][b::n, b::n]).mean() >= 0.999


@pytest.mark.parametrize("n", [2, 3])
def test_a_refined_sample_s_first_point_is_the_one_back_projection_gives_it(n):
    """The first point a refined pixel's other sample finds among the stored
    base samples' points (engine.trace._refract_kernels.sample_hit) against
    the first of its own sequence in a store of every sample (the raster)."""
    scene = adaptive(SCENE, n)
    r = Renderer(scene)
    r.render()
    big = Renderer(SCENE.with_size(n * W, n * H))
    v = big.view
    b = n // 2
    ids = [s.id for s in scene.surfaces]
    refined = np.argwhere(np.repeat(np.repeat(r.last_refined, n, axis=0), n, axis=1))
    others = [(int(x), int(y)) for y, x in refined if x % n != b or y % n != b]
    assert len(others) > 200
    same = near = 0
    for x, y in others:
        seq = big.store.sequence(x + v.guard_x, y + v.guard_y)
        chain = r.trace_pixel(x, y)[1]
        if not seq.size or not chain:
            same += not seq.size and not chain
            near += not seq.size and not chain
            continue
        first = seq[0]
        same += chain[0].surface_id == ids[big.store.sid[first]]
        # the same point, to float32 rounding (the raster's is stored as float32)
        near += np.linalg.norm(np.subtract(chain[0].position, big.store.pos[first])) <= 1e-6 * big.store.z[first]
    assert same / len(others) >= 0.995
    assert near / len(others) >= 0.995


def test_adaptive_pays_only_for_the_refined_samples():
    """The trace runs on the base samples and on the refined pixels' samples only."""
    scene = adaptive(SCENE, 3)
    r = Renderer(scene)
    r.render()
    traced = r.last_depth > 0
    refine_big = np.repeat(np.repeat(r.last_refined, 3, axis=0), 3, axis=1)
    base = np.zeros_like(traced)
    base[1::3, 1::3] = True
    # a sample that found a point was asked for; samples not asked for were never traced
    assert not (traced & ~(refine_big | base)).any()
    full = Renderer(replace(scene, camera=replace(scene.camera, aa="full")))
    full.render()
    assert (full.last_depth > 0).sum() > traced.sum()


def test_with_one_sample_aa_has_no_effect():
    plain = Renderer(SCENE).render()
    assert np.array_equal(Renderer(adaptive(SCENE, 1)).render(), plain)


def test_threshold_and_view_change_no_sample_but_the_choice():
    r = Renderer(adaptive(SCENE, 2))
    r.render()
    loose = adaptive(SCENE, 2, threshold=1.0)
    r.update(loose, [])
    image = r.render()
    assert np.array_equal(image, Renderer(loose).render())


@settings(max_examples=8, deadline=None)
@given(st.sampled_from([2, 3]), st.lists(edit, min_size=1, max_size=4))
def test_incremental_equals_full_with_adaptive_samples(n, edits):
    scene = adaptive(MOVING, n, view="srgb")
    renderer = Renderer(scene)
    renderer.render()
    for index, state in edited_states(scene, edits):
        renderer.update(state, [index])
        image = renderer.render()
        fresh = Renderer(state)
        assert np.array_equal(image, fresh.render())
        assert np.array_equal(renderer.last_refined, fresh.last_refined)
        for name, value in renderer.aovs().items():
            assert np.array_equal(value, fresh.aovs()[name]), name
        assert np.array_equal(image, renderer.render(full=True))


_ADAPTIVE_SCRIPT = """
import numpy as np
from dataclasses import replace
from conftest import glass_scene
from engine.render import Renderer
s = glass_scene(40, 30, guard_band=0.25)
s = replace(s, view="srgb", camera=replace(s.camera, samples=3, aa="adaptive"))
r = Renderer(s)
np.save(sys.argv[1], np.concatenate([r.render().ravel(), r.aovs()["depth"].ravel()]))
"""


def test_adaptive_images_are_identical_for_one_and_two_threads(tmp_path):
    images = images_per_thread_count(tmp_path, _ADAPTIVE_SCRIPT,
                                     os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    assert np.array_equal(images[0], images[1])


def test_adaptive_agrees_with_the_reference_s_rule():
    """The reference applies the same rule to its exact base samples; the
    images agree within 8/255 on at least 99.5 % of the pixels that are on
    path (the guard band keeps the glass's rays in the store)."""
    from engine.color import display

    scene = adaptive(glass_scene(96, 72, guard_band=0.25), 2, view="srgb")
    ours = Renderer(scene).render()
    ref = render_reference(scene)
    assert ref.refined is not None and 0.02 < ref.refined.mean() < 0.9
    e8 = lambda c: np.rint(display(c, "srgb") * 255)  # noqa: E731
    ok = np.abs(e8(ours) - e8(ref.image)).max(axis=-1) <= 8
    assert ok[ref.on_path].mean() >= 0.995


# -- render outputs (docs/scene-format.md "Render outputs") ---------------------------------

@pytest.mark.parametrize("n", [1, 2])
def test_aovs_against_the_reference_s_first_hits(n):
    scene = adaptive(glass_scene(96, 72, guard_band=0.25), n)
    ours = Renderer(scene)
    ours.render()
    a, b = ours.aovs(), render_reference(scene).aovs
    assert a["depth"].dtype == a["normal"].dtype == a["alpha"].dtype == np.float32 and a["surface"].dtype == np.int32
    both = np.isfinite(a["depth"]) & np.isfinite(b["depth"])
    assert both.mean() > 0.9
    rel = np.abs(a["depth"][both] - b["depth"][both]) / b["depth"][both]
    assert (rel <= 1e-3).mean() >= 0.99
    cos = np.clip((a["normal"][both] * b["normal"][both]).sum(axis=-1), -1.0, 1.0)
    assert (np.degrees(np.arccos(cos)) <= 2.0).mean() >= 0.99
    assert (a["surface"] == b["surface"]).mean() >= 0.995
    assert (a["alpha"] == b["alpha"]).mean() >= 0.995
    none = a["surface"] == -1
    assert np.isinf(a["depth"][none]).all() and (a["normal"][none] == 0).all()
    assert np.allclose(np.linalg.norm(a["normal"][~none], axis=-1), 1.0, atol=1e-5)


@pytest.mark.parametrize("aa", ["full", "adaptive"])
def test_alpha_is_the_share_of_samples_that_meet_a_surface(aa):
    ball = Surface("ball", "sphere", {"center": (0.0, 0.0, -5.0), "radius": 1.0}, (32, 16))
    from engine.scene import Scene
    scene = Scene(camera=Camera(width=24, height=18, samples=3, aa=aa), surfaces=(ball,))
    r = Renderer(scene)
    r.render()
    alpha = r.aovs()["alpha"]
    big = Renderer(scene.with_samples(1).with_size(72, 54))
    big.render()
    hits = (big.aovs()["surface"] >= 0).reshape(18, 3, 24, 3).sum(axis=(1, 3))
    assert np.array_equal(alpha, (hits / 9).astype(np.float32))
    assert {0.0, 1.0} < set(np.unique(alpha).tolist())  # empty, full and edge pixels
