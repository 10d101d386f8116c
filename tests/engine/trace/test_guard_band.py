"""The guard band (docs/scene-format.md ``guard_band``, issue 10).

The store covers ``round(g * width)`` / ``round(g * height)`` more pixels on
each side than the image, so refracted rays that leave the frame still find
the points just beyond it.  Checked here: the all-pixel agreement with the
exact tracer rises with g on the scenes made for it (numbers measured with
``python -m tools.accuracy --guard-bands``); the band changes nothing in the
image of an opaque scene (bit for bit, since the image's own rays do not
depend on it); incremental frames still equal full rebuilds; and the store's
size is the documented one.
"""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from anim.driver import Driver
from engine.scene.loader import load_scene
from engine.reference import build_tables, render_reference
from engine.render import Renderer, view_of
from engine.scene import Camera, Checker, Key, Light, Material, Scene, Surface

from conftest import glass_scene, to8

SCENES = Path(__file__).resolve().parents[3] / "scenes" / "accuracy"
TOLERANCE = 8  # tools/accuracy: agreement within 8 of 255 per channel
BANDS = (0.0, 0.1, 0.25, 0.5)
SIZE = (160, 120)
#: Share of all pixels within 8/255 of the exact image at 160 x 120, surfel
#: hit test, for the guard bands of BANDS (measured, issue 10).
MEASURED = {
    "edge_glass": (0.9393, 0.9677, 0.9843, 0.9941),
    "high_ior": (0.9607, 0.9674, 0.9748, 0.9822),
}
MARGIN = 0.01  # around each measured share (other machines, kernel tweaks)
MONOTONE_SLACK = 0.002  # a wider band may lose a few pixels at pattern edges


def _within(scene, exact_image):
    ours = Renderer(scene, "surfel").render()
    diff = np.abs(to8(ours) - to8(exact_image)).max(axis=-1)
    return float((diff <= TOLERANCE).mean())


@pytest.mark.parametrize("name", sorted(MEASURED))
def test_agreement_rises_with_the_guard_band(name):
    scene = load_scene(SCENES / f"{name}.toml").with_size(*SIZE)
    exact = render_reference(scene, build_tables(scene)).image
    within = [_within(replace(scene, guard_band=g), exact) for g in BANDS]
    for g, got, want in zip(BANDS, within, MEASURED[name]):
        assert abs(got - want) <= MARGIN, f"{name} guard {g}: {got:.4f}, measured {want:.4f}"
    assert within[BANDS.index(0.25)] > within[0], within
    gain = MEASURED[name][BANDS.index(0.25)] - MEASURED[name][0]
    assert within[BANDS.index(0.25)] - within[0] >= gain / 2, within
    for lo, hi in zip(within, within[1:]):
        assert hi >= lo - MONOTONE_SLACK, within


def test_reference_image_does_not_depend_on_the_guard_band():
    scene = load_scene(SCENES / "high_ior.toml").with_size(64, 48)
    base = render_reference(scene)
    for g in (0.1, 0.5):
        res = render_reference(replace(scene, guard_band=g))
        assert np.array_equal(res.image, base.image) and np.array_equal(res.depth, base.depth)
        assert (res.on_path >= base.on_path).all()  # a wider store keeps every on-path pixel
        assert res.on_path.sum() > base.on_path.sum()


def opaque_scene(width=96, height=72, guard_band=0.0):
    """Several opaque kinds over a checker floor that reaches far beyond the view."""
    mat = Material(color=(0.8, 0.5, 0.3), shading="phong")
    return Scene(
        camera=Camera(eye=(0.0, 1.2, 4.0), look_at=(0.0, 0.5, 0.0), fov=50.0, width=width, height=height),
        surfaces=(
            Surface("floor", "rectangle", {"corner": (-20.0, 0.0, 10.0), "edge_u": (40.0, 0.0, 0.0),
                                           "edge_v": (0.0, 0.0, -30.0)}, (4, 4),
                    material=Material(shading="lambert", checker=Checker((40, 30), (0.1, 0.1, 0.1)))),
            Surface("ball", "sphere", {"center": (-1.6, 0.5, 0.0), "radius": 0.5}, (32, 16), material=mat),
            Surface("box", "box", {"center": (1.7, 0.4, 0.3), "size": (0.8, 0.8, 0.8)}, (4, 4),
                    rotate=(0.0, 30.0, 0.0), pivot=(1.7, 0.4, 0.3),
                    material=Material(color=(0.2, 0.6, 0.9), checker=Checker((4, 4), (0.9, 0.9, 0.9)))),
            Surface("can", "cylinder", {"base": (0.0, 0.0, -0.6), "axis": (0.0, 1.0, 0.0), "radius": 0.35,
                                        "caps": True}, (24, 4), material=Material(color=(0.3, 0.8, 0.3))),
            Surface("ring", "torus", {"center": (0.6, 1.3, 0.4), "axis": (0.3, 1.0, 0.2), "major": 0.4,
                                      "minor": 0.12}, (32, 12), material=Material(color=(0.9, 0.8, 0.2))),
            Surface("disk", "disk", {"center": (-0.7, 1.4, -0.2), "normal": (0.2, 0.3, 1.0), "radius": 0.3},
                    (16, 4), material=Material(color=(0.7, 0.2, 0.7), shading="lambert")),
        ),
        lights=(Light(direction=(-1.0, -2.0, -1.0)),),
        background=(0.2, 0.3, 0.5),
        guard_band=guard_band,
    )


def test_guard_band_changes_nothing_in_an_opaque_image():
    images = {}
    for g in (0.0, 0.1, 0.5):
        r = Renderer(opaque_scene(guard_band=g))
        images[g] = r.render()
        if g > 0:  # the floor reaches into the band: the band is really filled
            st, v = r.store, r.view
            lens = st.seq_len.reshape(st.height, st.width)
            band = np.ones_like(lens, dtype=bool)
            band[v.guard_y:v.guard_y + v.height, v.guard_x:v.guard_x + v.width] = False
            assert (lens[band] > 0).mean() > 0.5
    assert images[0.0].dtype == np.float32
    assert np.array_equal(images[0.0], images[0.1])
    assert np.array_equal(images[0.0], images[0.5])


def moving_glass_scene(guard_band=0.1):
    """A glass sphere that rolls out across the right border, and a glass box that turns."""
    base = glass_scene(64, 48, guard_band=guard_band)
    ball = replace(base.surface("ball"), keys=(
        Key(0.0, {"center": (0.0, 0.6, 0.0)}),
        Key(1.0, {"center": (2.2, 0.6, 0.3), "material.ior": 1.8}),
    ))
    box = Surface("box", "box", {"center": (-1.3, 0.35, 0.8), "size": (0.5, 0.7, 0.5)}, (4, 4),
                  pivot=(-1.3, 0.35, 0.8), material=Material(opacity=0.1, ior=1.4),
                  keys=(Key(0.0, {"rotate": (0.0, 0.0, 0.0)}), Key(1.0, {"rotate": (0.0, 90.0, 0.0)})))
    surfaces = (ball,) + tuple(s for s in base.surfaces if s.id != "ball") + (box,)
    return replace(base, surfaces=surfaces, fps=5.0, duration=1.0)


def test_incremental_equals_full_with_a_guard_band():
    scene = moving_glass_scene(guard_band=0.25)
    inc, full = Driver(scene), Driver(scene, full=True)
    assert inc.frame_count == 5
    for k in range(inc.frame_count):
        a, sa = inc.render(k)
        b, sb = full.render(k)
        assert sb.rebuilt and (k == 0 or not sa.rebuilt)
        if k > 0:
            assert set(sa.retessellated) == {"ball", "box"}
        assert inc.renderer.view.store_width == 64 + 2 * 16
        assert inc.renderer.store.digest() == full.renderer.store.digest(), f"frame {k}: store differs"
        assert np.array_equal(a, b), f"frame {k}: {np.count_nonzero((a != b).any(axis=2))} pixels differ"


@pytest.mark.parametrize("size", [(160, 120), (97, 61), (64, 48)])
@pytest.mark.parametrize("g", [0.0, 0.05, 0.1, 0.25, 0.333, 0.5, 1.0])
def test_store_size(size, g):
    w, h = size
    v = view_of(glass_scene(w, h).camera, g)
    assert (v.width, v.height) == (w, h)
    assert (v.guard_x, v.guard_y) == (round(g * w), round(g * h))
    assert v.store_width == w + 2 * round(g * w) and v.store_height == h + 2 * round(g * h)
    assert v.store_a == pytest.approx(v.a * v.store_width / w)  # same pixel density
    assert v.store_b == pytest.approx(v.b * v.store_height / h)


def test_store_grows_with_the_guard_band():
    counts = []
    for g in BANDS:
        r = Renderer(opaque_scene(80, 60, guard_band=g))
        assert (r.store.width, r.store.height) == (80 + 2 * round(g * 80), 60 + 2 * round(g * 60))
        counts.append(r.store.stats()["points"])
    assert all(b > a for a, b in zip(counts, counts[1:])), counts


def test_accuracy_sweep_command_line(tmp_path, capsys):
    """``python -m tools.accuracy --guard-bands``: one row per band, the band's cost in it."""
    import json

    from tools import accuracy

    rows_file = tmp_path / "rows.json"
    code = accuracy.main([str(SCENES / "edge_glass.toml"), "--size", "48x36", "--guard-bands", "0,0.25",
                          "--repeat", "1", "--out", str(tmp_path), "--json", str(rows_file), "--markdown"])
    assert code == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 4 and "guard band" in lines[0] and "store MB" in lines[0]
    rows = json.loads(rows_file.read_text())
    assert [r["guard_band"] for r in rows] == [0.0, 0.25] and {r["hit_test"] for r in rows} == {"surfel"}
    assert [r["store_size"] for r in rows] == ["48x36", "72x54"]
    assert rows[0]["gain"] == 0.0 and rows[1]["store_points"] > rows[0]["store_points"]
    assert {p.name for p in tmp_path.glob("*.png")} == {"edge_glass_surfel_g0.png", "edge_glass_surfel_g0.25.png"}
    assert accuracy.main([str(SCENES / "edge_glass.toml"), "--guard-bands", "0,2", "--out", str(tmp_path)]) == 2
    assert "--guard-bands" in capsys.readouterr().err
