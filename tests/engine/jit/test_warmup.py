"""The compile helper (engine/jit/warmup.py): its example arguments have the real
trace's types, frames wait for it where they start, and nothing depends on
the helper succeeding."""

import os
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np
import pytest

from engine.jit import _compiling
from engine.trace import _refract_kernels as RK
from anim.driver import Driver
from engine.store import _store_kernels as SK
from engine.jit import warmup
from engine.render import Renderer
from tests.conftest import glass_scene


def _this_tree():
    """The environment of a subprocess run from this tree (with this process's numba cache)."""
    root = str(Path(__file__).resolve().parents[3])
    return dict(os.environ, PYTHONPATH=os.pathsep.join([root] + [p for p in [os.environ.get("PYTHONPATH")] if p]))


def _empty_cache(tmp_path):
    """The environment of a subprocess with its own, empty numba cache, run from this tree."""
    return dict(_this_tree(), NUMBA_CACHE_DIR=str(tmp_path / "numba"))


def _types(args):
    return tuple(numba.typeof(a) for a in args)


@pytest.mark.parametrize("precision, hit_test", [(np.float32, "surfel"), (np.float32, "paper"),
                                                 (np.float64, "surfel")])
def test_trace_example_has_the_real_call_types(monkeypatch, precision, hit_test):
    seen = []
    monkeypatch.setattr(RK, "trace_tiles", lambda *args: seen.append(_types(args)))
    Renderer(glass_scene(16, 12, opacity=0.2), hit_test, precision=precision).render()
    assert seen and set(seen) == {_types(warmup.trace_example(precision, hit_test))}


def test_pyramid_examples_have_the_real_call_types(monkeypatch):
    examples = {disp.py_func.__name__: _types(args) for disp, args in warmup.pyramid_examples(np.float32, "surfel")}
    seen = {"tile_intervals": set(), "group_intervals": set()}
    for name in seen:
        def record(*args, _f=getattr(RK, name), _name=name):
            seen[_name].add(_types(args))
            return _f(*args)
        monkeypatch.setattr(RK, name, record)
    Renderer(glass_scene(16, 12), "surfel").render()
    assert {name: {types} for name, types in examples.items()} == seen


_LEAVES_CHECK = """
import numpy as np
from engine.jit import warmup
from engine.render import Renderer
from tests.conftest import glass_scene
for hit in ("surfel", "paper"):
    Renderer(glass_scene(16, 12), hit).render()
    for disp, args in warmup.leaf_examples(np.float32, hit) + warmup.march_examples(np.float32, hit):
        sig = tuple(disp.typeof_pyval(a) for a in args)
        assert sig in disp.signatures, (disp.py_func.__name__, sig, disp.signatures)
print("ok")
"""


@pytest.mark.slow
def test_leaf_examples_have_the_real_call_types(tmp_path):
    """In a fresh process with an empty cache (else the leaves are loaded
    inside the trace's cached code and never compiled on their own)."""
    done = subprocess.run([sys.executable, "-c", _LEAVES_CHECK], env=_empty_cache(tmp_path),
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0 and done.stdout.strip() == "ok", done.stderr[-2000:]


def test_cached_after_compiling():
    warmup.compile_trace(np.float32, "surfel")
    assert warmup.cached(np.float32, "surfel") is True
    assert not warmup.start(np.float32, "surfel")  # nothing to compile: no helper
    assert not warmup.pending()


_PLAIN_FRAME = """
import sys
import numpy as np
from anim.driver import Driver
from tests.conftest import glass_scene
np.save(sys.argv[1], Driver(glass_scene(16, 12)).render(0)[0])
"""


def test_a_failed_helper_leaves_the_trace_to_this_process(monkeypatch, tmp_path):
    """The frame after a helper that failed is the frame of a process that never had one."""
    monkeypatch.setattr(_compiling, "_helper", subprocess.Popen([sys.executable, "-c", "raise SystemExit(3)"]))
    assert warmup.pending()
    image, _ = Driver(glass_scene(16, 12)).render(0)
    assert not warmup.pending()
    done = subprocess.run([sys.executable, "-c", _PLAIN_FRAME, str(tmp_path / "frame.npy")], env=_this_tree(),
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert np.array_equal(image, np.load(tmp_path / "frame.npy"))


def test_frames_wait_for_the_helper_where_they_start(monkeypatch):
    """The driver waits before the trace; the tracer itself does not wait."""
    at_trace = []
    trace_tiles = RK.trace_tiles

    def record(*args):
        at_trace.append(_compiling._helper)
        return trace_tiles(*args)

    monkeypatch.setattr(RK, "trace_tiles", record)
    helper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    monkeypatch.setattr(_compiling, "_helper", helper)
    try:
        Renderer(glass_scene(16, 12)).render()
        assert at_trace and set(at_trace) == {helper} and helper.poll() is None  # not waited for
        at_trace.clear()
        helper.kill()  # the driver's wait then returns at once
        Driver(glass_scene(16, 12)).render(0)
        assert at_trace and set(at_trace) == {None} and not warmup.pending()
    finally:
        helper.kill()
        helper.wait()


def test_edit_examples_have_the_real_call_types(monkeypatch):
    """compile_edits calls the store's edit kernels with the types an
    incremental frame does (a surface moved, with shadows), or the
    compiles it does while waiting would be wasted."""
    from dataclasses import replace

    seen = {"edits": set(), "frame": set()}
    kind = ["edits"]
    for module, name in [(SK, "write_points"), (SK, "group_batch"), (SK, "relocation_need"),
                         (SK, "relocations"), (SK, "insert_groups"), (SK, "remove_surface"), (RK, "mark_tiles")]:
        def record(*args, _f=getattr(module, name), _name=name):
            seen[kind[0]].add((_name, _types(args)))
            return _f(*args)
        monkeypatch.setattr(module, name, record)
    warmup.compile_edits(np.float32)
    kind[0] = "frame"
    scene = glass_scene(16, 12, shadows=True)
    renderer = Renderer(scene, "surfel")
    renderer.render()
    ball = scene.surfaces[0]
    moved = replace(scene, surfaces=(replace(ball, translate=(0.1, 0.0, 0.0)),)
                    + scene.surfaces[1:])
    assert not renderer.update(moved, [0]).rebuilt
    renderer.render()
    assert {name for name, _ in seen["frame"]} == {name for name, _ in seen["edits"]}
    assert seen["frame"] <= seen["edits"]


def test_jobs_run_while_the_helper_runs_only(monkeypatch):
    ran = []
    helper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    monkeypatch.setattr(_compiling, "_helper", helper)
    _compiling.while_waiting(lambda: ran.append("busy") or helper.kill())
    _compiling.wait()
    assert ran == ["busy"] and not warmup.pending()
    done = subprocess.Popen([sys.executable, "-c", "pass"])
    done.wait()
    _compiling.set_helper(done)
    _compiling.while_waiting(lambda: ran.append("done"))
    _compiling.wait()
    _compiling.set_helper(subprocess.Popen([sys.executable, "-c", "pass"]))
    _compiling.while_waiting(lambda: ran.append("cancelled"))
    warmup.cancel()
    _compiling.wait()
    assert ran == ["busy"]


def test_cancel_stops_the_helper(monkeypatch):
    helper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    monkeypatch.setattr(_compiling, "_helper", helper)
    warmup.cancel()
    assert helper.poll() is not None and not warmup.pending()


@pytest.mark.slow
def test_the_helper_compiles_into_the_cache(tmp_path):
    """The helper's command fills an empty cache."""
    env = _empty_cache(tmp_path)
    code = ("import sys; from engine.jit import warmup; warmup.main(['float32', 'paper']); "
            "print(warmup.cached(warmup.np.float32, 'paper'))")
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "True"
