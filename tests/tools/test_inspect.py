"""The pyvista inspector (tools/inspect.py), off screen on a small glass sphere scene."""

from dataclasses import replace
from pathlib import Path

import imageio.v3 as iio
import numpy as np
import pytest

from conftest import glass_scene
from engine.render import Renderer
from engine.scene import Light
from engine.trace.shade import surface_color
from tools import inspect as I

W, H = 64, 48
PIXELS = [(32, 20), (29, 27)]  # through the ball: chains of several points
TESTS = Path(__file__).resolve().parents[1]
SHADOW_RESOLUTION = 64
POINT_LIGHT = (0.9, 1.8, 1.2)
#: (kind, lights) of the light-store scenes: the glass scene's sun, a point light, and both
LIGHTS = {"directional": None, "point": (Light(kind="point", position=POINT_LIGHT),),
          "both": (Light(direction=(-1.0, -2.0, -1.0)), Light(kind="point", position=POINT_LIGHT))}


def shadow_scene(kind="directional", shadows=True):
    """The glass scene with shadows from a directional light, a point light or both."""
    scene = glass_scene(W, H, opacity=0.1, shadows=shadows, shadow_resolution=SHADOW_RESOLUTION)
    return scene if LIGHTS[kind] is None else replace(scene, lights=LIGHTS[kind])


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


@pytest.fixture(scope="module")
def lit():
    """kind -> a rendered Renderer of :func:`shadow_scene`."""
    out = {}
    for kind in LIGHTS:
        out[kind] = Renderer(shadow_scene(kind))
        out[kind].render()
    return out


@pytest.fixture(scope="module")
def shadow_files(tmp_path_factory):
    """kind -> :func:`shadow_scene` as a scene module, for the command line."""
    folder = tmp_path_factory.mktemp("shadow_scenes")
    out = {}
    for kind in ("directional", "point"):
        out[kind] = folder / f"{kind}.py"
        lights = "" if LIGHTS[kind] is None else f", lights={LIGHTS[kind]!r}"
        out[kind].write_text(f"import sys\nfrom dataclasses import replace\nsys.path.insert(0, {str(TESTS)!r})\n"
                             "from conftest import glass_scene\nfrom engine.scene import Light\n\n\n"
                             f"def scene():\n    return replace(glass_scene({W}, {H}, opacity=0.1, shadows=True, "
                             f"shadow_resolution={SHADOW_RESOLUTION}){lights})\n")
    return out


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
    ref = np.array([surface_color(renderer._shading, renderer.mat_of[s], u, v)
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


# -- --light: a light's store as the cloud ---------------------------------------
def _store_points(store, lo, hi):
    """Positions of the live points of ``store`` in store pixels lo..hi-1, sorted (read from the pool)."""
    h = np.concatenate([store.surfaces[k] for k in sorted(store.surfaces)])
    h = h[(store.pix[h] >= lo) & (store.pix[h] < hi)]
    pos = store.pos[h]
    return pos[np.lexsort(pos.T[::-1])]


def _sorted_rows(a):
    return a[np.lexsort(a.T[::-1])]


@pytest.mark.parametrize("kind", list(LIGHTS))
def test_light_cloud_holds_exactly_the_light_stores_points(lit, kind):
    r = lit[kind]
    sh = r.shadows
    rr = sh.R * sh.R
    counts = []
    for k in range(len(r.scene.lights)):
        first, count = sh.light_face[k]
        c = I.light_cloud(r, k)
        assert c["pos"].shape[0] > 0
        np.testing.assert_array_equal(_sorted_rows(c["pos"]),
                                      _store_points(sh.store, first * rr, (first + count) * rr))
        assert set(np.unique(c["face"])) <= set(range(count))
        assert np.array_equal(c["face"], c["pix"] // rr - first)
        counts.append(c["pos"].shape[0])
    assert sum(counts) == sh.store.npoints  # the lights' clouds split the store


@pytest.mark.parametrize("kind", ["directional", "point"])
def test_light_plotter_cloud_is_the_light_cloud_subsampled(lit, kind):
    r = lit[kind]
    c = I.light_cloud(r, 0)
    n = c["pos"].shape[0]
    for max_points in (10 ** 7, n // 3):
        plotter, info = I.build_plotter(r, r.render(), color="depth", pixels=[PIXELS[0]], max_points=max_points,
                                        off_screen=True, window_size=(80, 60), light=0)
        try:
            keep = I.subsample(n, max_points)
            assert info["total"] == n and info["shown"] == keep.size == min(n, max_points)
            np.testing.assert_array_equal(info["cloud"].points, c["pos"][keep])
            np.testing.assert_array_equal(info["cloud"]["z"], c["z"][keep])
            assert info["light"] == 0 and PIXELS[0] in info["chains"]  # camera chains are kept
        finally:
            plotter.close()


def test_light_depth_is_along_the_lights_faces(lit):
    from engine.trace import _shadow_kernels as SK

    r = lit["point"]
    c = I.light_cloud(r, 0)
    faces = r.shadows.faces[c["face"]]
    along = np.einsum("ij,ij->i", c["pos"] - np.array(POINT_LIGHT), faces[:, SK.F_FX:SK.F_FZ + 1])
    np.testing.assert_allclose(c["z"], along, rtol=1e-5, atol=1e-5)


def test_light_facing_follows_the_normals(lit):
    r = lit["directional"]
    c = I.light_cloud(r, 0)
    facing = I.light_facing(r, 0, c)
    ids = [s.id for s in r.scene.surfaces]
    floor = c["sid"] == ids.index("floor")
    assert facing[floor].all()  # the sun shines down on the floor
    ball = c["sid"] == ids.index("ball")
    assert 0.3 < facing[ball].mean() < 0.7  # it sees the ball's front and back


def test_light_marks_directional_and_point(lit):
    from engine.trace import _shadow_kernels as SK

    r = lit["both"]
    for k, kind in enumerate(("directional", "point")):
        plotter, info = I.build_plotter(r, r.render(), color="surface", max_points=2000, off_screen=True,
                                        window_size=(80, 60), light=k)
        try:
            marks = info["light_marks"]
            assert marks["kind"] == kind
            if kind == "directional":
                face = r.shadows.faces[r.shadows.light_face[k, 0]]
                f = face[SK.F_FX:SK.F_FZ + 1]
                assert marks["window"].n_lines == 4 and marks["box"].n_lines == 8
                side = np.linalg.norm(np.diff(marks["window"].points, axis=0), axis=1)
                np.testing.assert_allclose(side[:3], 2.0 * face[SK.F_HALF], rtol=1e-6)
                # the arrow runs along the light through the window's centre
                centre = marks["window"].points.mean(axis=0)
                axis = marks["arrow"].points - centre
                off = axis - np.outer(axis @ f, f)
                assert np.linalg.norm(off, axis=1).min() < 1e-3 * face[SK.F_HALF]
                assert _holds(plotter, marks["arrow"]) and _holds(plotter, marks["window"])
            else:
                np.testing.assert_allclose(marks["sphere"].center, POINT_LIGHT, atol=1e-6)
                assert marks["cube"].n_lines == 12 and marks["corner_rays"].n_lines == 8
                assert _holds(plotter, marks["sphere"]) and _holds(plotter, marks["cube"])
        finally:
            plotter.close()


@pytest.mark.parametrize("color", I.COLORS)
def test_every_colour_mode_builds_for_a_light(lit, color):
    r = lit["point"]
    plotter, info = I.build_plotter(r, r.render(), color=color, max_points=500, off_screen=True,
                                    window_size=(80, 60), light=0)
    try:
        assert sum(m.n_points for m in info["cloud_meshes"]) == info["shown"] == 500
    finally:
        plotter.close()


def test_build_plotter_refuses_a_missing_light(lit, renderer):
    with pytest.raises(ValueError, match="shadows"):
        I.build_plotter(renderer, renderer.render(), light=0)
    with pytest.raises(ValueError, match="0..0"):
        I.build_plotter(lit["point"], lit["point"].render(), light=1)


@pytest.mark.parametrize("kind", ["directional", "point"])
def test_light_screenshot_differs_from_the_camera_cloud(shadow_files, tmp_path, capsys, kind):
    shots = {}
    for name, extra in (("camera", []), ("light", ["--light", "0"])):
        shots[name] = tmp_path / f"{name}.png"
        assert I.main([str(shadow_files[kind]), "--size", "96x72", "--screenshot", str(shots[name]),
                       "--window", "160x120", "--max-points", "3000"] + extra) == 0
    text = capsys.readouterr().out
    light, camera = iio.imread(shots["light"]), iio.imread(shots["camera"])
    assert light.shape[:2] == (120, 160)
    assert light.reshape(-1, light.shape[-1]).std(axis=0).max() > 5.0  # not a constant image
    assert np.abs(light.astype(int) - camera.astype(int)).max() > 50
    faces = 1 if kind == "directional" else 6
    assert f"light 0 ({kind}" in text and f"{faces} face(s) of {SHADOW_RESOLUTION}x{SHADOW_RESOLUTION}" in text
    assert "showing 3000 of" in text


@pytest.mark.parametrize("scene, light, message", [
    ("plain", "0", "has no shadows: set [scene] shadows = true"),
    ("point", "1", "the scene has 1 light (0..0)"),
    ("point", "-1", "--light must be >= 0"),
    ("point", "one", "--light"),
])
def test_bad_light_exits_2_with_one_line(scene_file, shadow_files, capsys, scene, light, message):
    path = scene_file if scene == "plain" else shadow_files[scene]
    assert I.main([str(path), "--light", light]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("error:") and message in err


def test_inspects_a_gltf_scene(tmp_path, capsys):
    """The inspector on an imported, animated scene: its frame's store, like any scene's."""
    path = Path(__file__).resolve().parents[2] / "scenes" / "gltf" / "turntable.glb"
    out = tmp_path / "gltf.png"
    assert I.main([str(path), "--frame", "24", "--size", "64x48", "--pixel", "32", "30",
                   "--screenshot", str(out), "--window", "80x60"]) == 0
    assert iio.imread(out).shape[:2] == (60, 80)
    text = capsys.readouterr().out
    assert "surface 2 'turntable/spinner/0':" in text and "pixel (32, 30)" in text
