"""The pyvista inspector (tools/inspect.py), off screen on a small glass sphere scene."""

from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from conftest import glass_scene
from engine.render import Renderer
from engine.shade import surface_color
from tools import inspect as I

W, H = 64, 48
PIXELS = [(32, 20), (29, 27)]  # through the ball: chains of several points
TESTS = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def renderer():
    return Renderer(glass_scene(W, H, opacity=0.1))


@pytest.fixture(scope="module")
def built(renderer):
    image = renderer.render()
    plotter, info = I.build_plotter(renderer, image, color="rgb", pixels=PIXELS,
                                    max_points=I.DEFAULT_MAX_POINTS, off_screen=True, window_size=(160, 120))
    yield plotter, info
    plotter.close()


@pytest.fixture(scope="module")
def scene_file(tmp_path_factory):
    """The glass scene as a scene module, for the command line."""
    path = tmp_path_factory.mktemp("scenes") / "glass.py"
    path.write_text(f"import sys\nsys.path.insert(0, {str(TESTS)!r})\n"
                    "from conftest import glass_scene\n\n\n"
                    f"def scene():\n    return glass_scene({W}, {H}, opacity=0.1)\n")
    return path


def _datasets(plotter):
    mappers = [getattr(a, "mapper", None) for a in plotter.actors.values()]
    return [getattr(m, "dataset", None) for m in mappers]  # label actors have no dataset


def _holds(plotter, mesh):
    return any(d is mesh for d in _datasets(plotter))


def test_plotter_holds_cloud_frustum_and_one_chain_per_pixel(renderer, built):
    plotter, info = built
    assert info["cloud"].n_points == renderer.store.npoints == info["total"] == info["shown"]
    parts = info["cloud_meshes"]
    assert len(parts) == 2  # opaque floor and wall, the transparent ball
    assert all(_holds(plotter, m) for m in parts)
    assert sum(m.n_points for m in parts) == info["shown"]
    assert _holds(plotter, info["frustum"])
    assert info["frustum"].n_lines == 12  # 4 edges from the eye, the image plane's and the far rectangle
    assert _holds(plotter, info["image_plane"])
    assert sorted(info["chains"]) == sorted(PIXELS)
    for entry in info["chains"].values():
        assert _holds(plotter, entry["polyline"])


@pytest.mark.parametrize("pixel", PIXELS)
def test_chain_polyline_goes_from_the_eye_through_the_traced_points(renderer, built, pixel):
    _, info = built
    _, chain = renderer.trace_pixel(*pixel)
    assert len(chain) >= 3  # front of the ball, back of the ball, floor or wall
    line = info["chains"][pixel]["polyline"]
    assert line.n_lines == 1 and line.n_points == len(chain) + 1
    np.testing.assert_allclose(line.points[0], renderer.view.eye, rtol=1e-6, atol=1e-6)
    expect = np.array([c.position for c in chain])
    np.testing.assert_allclose(line.points[1:], expect, rtol=1e-6, atol=1e-6)  # float32 precision
    # the pixels where each hit was found: one view ray and one image-plane square each
    entry = info["chains"][pixel]
    assert entry["rays"].n_lines == len(chain)
    assert entry["marks"].n_lines == 4 * len(chain)
    assert entry["segments"].n_lines == len(chain) - 1


def test_chain_pixel_rays_pass_through_the_hit_pixels(renderer, built):
    _, info = built
    v = renderer.view
    entry = info["chains"][PIXELS[0]]
    ends = entry["rays"].points[1:]
    for c, end in zip(entry["chain"], ends):
        assert I.pick_to_pixel(v, end) == (c.pixel[0] - v.guard_x, c.pixel[1] - v.guard_y)


def test_pick_on_the_image_plane_maps_to_its_pixel_and_adds_a_chain(renderer, built):
    _, info = built
    v = renderer.view
    x, y = 40, 30
    centre = I._on_plane(v, *I._pixel_xy(v, x, y), info["plane_depth"])
    assert I.pick_to_pixel(v, centre) == (x, y)
    assert I.pick_to_pixel(v, v.eye - v.basis[2]) is None  # behind the eye
    info["add_chain"](x, y)
    assert (x, y) in info["chains"]


@pytest.mark.parametrize("color", I.COLORS)
def test_every_colour_mode_builds(renderer, color):
    plotter, info = I.build_plotter(renderer, renderer.render(), color=color, pixels=[], max_points=500,
                                    off_screen=True, window_size=(80, 60))
    try:
        assert info["cloud"].n_points == 500
        assert sum(m.n_points for m in info["cloud_meshes"]) == 500
        assert info["chains"] == {}
    finally:
        plotter.close()


def test_point_colours_match_the_shading_kernel(renderer):
    c = renderer.store.canonical()
    got = I.point_colors(renderer.materials, renderer.mat_of, c["sid"], c["uv"])
    ref = np.array([surface_color(renderer.materials, renderer.mat_of[s], u, v)
                    for s, (u, v) in zip(c["sid"], c["uv"].astype(np.float64))])
    np.testing.assert_array_equal(got, np.rint(np.clip(ref, 0.0, 1.0) * 255.0).astype(np.uint8))
    assert len(np.unique(got, axis=0)) >= 4  # checker floor and wall, the ball


def test_subsample_is_deterministic_and_of_the_requested_size(renderer):
    total = renderer.store.npoints
    a, b = I.subsample(total, 1000), I.subsample(total, 1000)
    assert a.size == 1000 and np.array_equal(a, b) and np.all(np.diff(a) > 0)
    assert np.array_equal(I.subsample(total, total + 1), np.arange(total))


def test_screenshot_and_summary(scene_file, tmp_path, capsys):
    out = tmp_path / "inspect.png"
    assert I.main([str(scene_file), "--pixel", "32", "20", "--max-points", "1000",
                   "--screenshot", str(out), "--window", "160x120"]) == 0
    img = iio.imread(out)
    assert img.shape[:2] == (120, 160)
    assert img.reshape(-1, img.shape[-1]).std(axis=0).max() > 5.0  # not a constant image
    text = capsys.readouterr().out
    total = Renderer(glass_scene(W, H, opacity=0.1)).store.npoints
    assert f"showing 1000 of {total} points" in text
    assert "surface 0 'ball':" in text and "sequence lengths" in text
    assert "pixel (32, 20)" in text and "chain of" in text


def test_no_subsampling_below_the_limit(scene_file, tmp_path, capsys):
    assert I.main([str(scene_file), "--screenshot", str(tmp_path / "a.png"), "--window", "80x60"]) == 0
    total = Renderer(glass_scene(W, H, opacity=0.1)).store.npoints
    assert f"showing {total} of {total} points" in capsys.readouterr().out


@pytest.mark.parametrize("args, message", [
    (["missing.toml"], "not found"),
    (["SCENE", "--pixel", str(W), "0"], "outside"),
    (["SCENE", "--pixel", "0", "-1"], "outside"),
    (["SCENE", "--color", "bogus"], "invalid choice"),
    (["SCENE", "--size", "64by48"], "--size"),
    (["SCENE", "--frame", "5"], "--frame"),
    (["SCENE", "--max-points", "0"], "--max-points"),
    (["SCENE", "--screenshot", "out.jpg"], "--screenshot"),
    (["SCENE", "--pixel", "3"], "--pixel"),
])
def test_bad_arguments_exit_2_with_one_line(scene_file, tmp_path, capsys, args, message):
    args = [str(scene_file) if a == "SCENE" else a for a in args]
    args = [str(tmp_path / a) if a == "out.jpg" else a for a in args]
    assert I.main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error:") and message in err


def test_guard_band_adds_the_store_frustum_and_keeps_image_pixels():
    r = Renderer(glass_scene(W, H, opacity=0.1, guard_band=0.25))
    assert r.view.guard_x > 0
    plotter, info = I.build_plotter(r, r.render(), color="surface", pixels=[PIXELS[0]], max_points=10 ** 6,
                                    off_screen=True, window_size=(80, 60))
    try:
        assert info["store_frustum"] is not None and _holds(plotter, info["store_frustum"])
        assert info["shown"] == r.store.npoints
        _, chain = r.trace_pixel(*PIXELS[0])
        np.testing.assert_allclose(info["chains"][PIXELS[0]]["polyline"].points[1:],
                                   [c.position for c in chain], rtol=1e-6, atol=1e-6)
    finally:
        plotter.close()
