"""The march's own-surface layers (``Pyramid.tile_own``, ``group_own``):
each layer's normal box and surface id read back from the store's
sequences, after a full build and after edits; and leaving such layers out
changes no pixel (against a trace that never leaves one out)."""

from dataclasses import replace

import numpy as np
import pytest

from conftest import glass_scene
from engine.render import Renderer
from engine.scene import Material, Surface
from engine.trace import _refract_kernels as RK
from engine.trace.refract import Tracer

BALL = Surface("blue", "sphere", {"center": (0.5, 0.25, 0.6), "radius": 0.25}, (24, 12),
               material=Material(opacity=0.2, ior=1.3, fresnel=True))


def _scene(width, height):
    base = glass_scene(width, height)
    glass = replace(base.surfaces[0], material=replace(base.surfaces[0].material, fresnel=True))
    return replace(base, surfaces=(glass,) + base.surfaces[1:] + (BALL,))


def _expected_layer(store, tj, ti, L):
    """(sid or O_MIXED / O_NONE, box lows, box highs) of tile (tj, ti)'s layer L, from the sequences."""
    sids, normals = set(), []
    for j in range(tj * RK.TILE, min(tj * RK.TILE + RK.TILE, store.height)):
        for i in range(ti * RK.TILE, min(ti * RK.TILE + RK.TILE, store.width)):
            seq = store.sequence(i, j)
            chosen = seq[L:] if L == RK.TILE_LAYERS - 1 else seq[L:L + 1]
            sids.update(int(store.sid[g]) for g in chosen)
            normals.extend(store.nrm[g] for g in chosen)
    if not sids:
        return RK.O_NONE, None, None
    n = np.array(normals, np.float32)
    return (float(sids.pop()) if len(sids) == 1 else RK.O_MIXED), n.min(axis=0), n.max(axis=0)


def _check_layers(renderer):
    store, pyramid = renderer.store, renderer.tracer._pyramid
    th, tw = pyramid.tiles.shape[:2]
    o = pyramid.tile_own
    for tj in range(th):
        for ti in range(tw):
            for L in range(RK.TILE_LAYERS):
                sid, lo, hi = _expected_layer(store, tj, ti, L)
                assert o[tj, ti, L, RK.O_SID] == sid, (tj, ti, L)
                if lo is not None:
                    assert list(o[tj, ti, L, RK.O_NX:RK.O_NZ + 2:2]) == list(lo), (tj, ti, L)
                    assert list(o[tj, ti, L, RK.O_NX + 1:RK.O_NZ + 2:2]) == list(hi), (tj, ti, L)
    go = pyramid.group_own
    for gj in range(go.shape[0]):
        for gi in range(go.shape[1]):
            rows = o[gj * RK.GROUP:(gj + 1) * RK.GROUP, gi * RK.GROUP:(gi + 1) * RK.GROUP].reshape(-1, RK.TILE_LAYERS,
                                                                                               RK.OWN_COLS)
            for L in range(RK.TILE_LAYERS):
                s = {float(x) for x in rows[:, L, RK.O_SID]} - {RK.O_NONE}
                want = RK.O_NONE if not s else (s.pop() if len(s) == 1 else RK.O_MIXED)
                assert go[gj, gi, L, RK.O_SID] == want, (gj, gi, L)
                for c in (RK.O_NX, RK.O_NY, RK.O_NZ):
                    assert go[gj, gi, L, c] == rows[:, L, c].min() and go[gj, gi, L, c + 1] == rows[:, L, c + 1].max()


def test_layers_hold_the_sequences_after_builds_and_edits():
    scene = _scene(40, 30)
    renderer = Renderer(scene)
    renderer.render()
    _check_layers(renderer)
    for dx in (0.3, -0.6):  # the small glass ball moves: its old and new tiles change
        renderer.update_surface(len(scene.surfaces) - 1, replace(BALL, translate=(dx, 0.0, 0.0)))
        renderer.render()
        _check_layers(renderer)


@pytest.mark.parametrize("hit_test", ["surfel", "paper"])
def test_leaving_out_own_layers_changes_no_pixel(monkeypatch, hit_test):
    scene = _scene(96, 72)
    left_out = Renderer(scene, hit_test=hit_test).render()
    update = Tracer._update_pyramid

    def never_left_out(self, store):
        pyramid = update(self, store)
        pyramid.tile_own[..., RK.O_SID] = RK.O_MIXED
        pyramid.group_own[..., RK.O_SID] = RK.O_MIXED
        return pyramid

    monkeypatch.setattr(Tracer, "_update_pyramid", never_left_out)
    walked = Renderer(scene, hit_test=hit_test).render()
    assert np.array_equal(left_out, walked)


def test_a_left_out_tile_holds_only_points_the_march_skips():
    # every layer taken as near (a window over all depths): a tile is left out only if each of its
    # points is of the ray's own surface and faces away from it as the march computes it, point by point
    renderer = Renderer(_scene(40, 30))
    renderer.render()
    store, pyramid = renderer.store, renderer.tracer._pyramid
    near_not_own = RK._near_not_own.py_func
    f64 = np.float64  # float32 pyramid values times float64 ones, as in the kernel
    rng = np.random.default_rng(3)
    th, tw = pyramid.tiles.shape[:2]
    left_out = 0
    for _ in range(40):
        t = rng.normal(size=3)
        tx, ty, tz = t / np.linalg.norm(t)
        side = float(rng.choice([-1.0, 1.0]))
        for own in {int(s) for s in store.sid[store.seq[:store.seq_len.sum()]]}:
            for tj in range(th):
                for ti in range(tw):
                    if near_not_own(pyramid.tiles, pyramid.tile_own, tj, ti, f64(1e-300), f64(-1.0), f64(-1e300),
                                    f64(1e300), f64(own), (f64(side * tx), f64(side * ty), f64(side * tz))):
                        continue
                    points = [g for j in range(tj * RK.TILE, min(tj * RK.TILE + RK.TILE, store.height))
                              for i in range(ti * RK.TILE, min(ti * RK.TILE + RK.TILE, store.width))
                              for g in store.sequence(i, j)]
                    left_out += bool(points)
                    for g in points:
                        n = store.nrm[g].astype(np.float64)
                        assert store.sid[g] == own and side * (tx * n[0] + ty * n[1] + tz * n[2]) < 0.0
    assert left_out > 0
