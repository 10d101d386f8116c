"""engine/jit/__init__.py: kernels that only other kernels call compile without the
wrappers a call from Python needs, and a call from Python still works."""

import importlib
import math

import numpy as np

from engine import jit as _jit
from engine.trace import _refract_kernels as RK
from engine.render import Renderer
from tests.conftest import glass_scene

_KERNEL_MODULES = ("engine.store._curved_kernels", "engine.store._raster_kernels", "engine.trace._refract_kernels",
                   "engine.trace._shadow_kernels", "engine.store._store_kernels", "engine.trace.environment", "engine.trace.shade")


def _sub_kernels():
    out = {}
    for name in _KERNEL_MODULES:
        module = importlib.import_module(name)
        for attr, value in vars(module).items():
            if isinstance(value, _jit.SubDispatcher):
                out[f"{name}.{attr}"] = value
    return out


def _has_cpython_wrapper(cres) -> bool:
    """Whether the compiled (or cache-loaded) code defines the CPython wrapper's symbol."""
    return cres.library.get_pointer_to_function(cres.fndesc.llvm_cpython_wrapper_name) != 0


def test_a_sub_kernel_compiles_without_its_wrapper_and_its_twin_with():
    args = (0.3, -0.4, -0.8, 0.0, 0.0, 1.0, 1.5, 1.0)
    sig = tuple(RK.refract.typeof_pyval(a) for a in args)
    RK.refract.compile(sig)
    assert not _has_cpython_wrapper(RK.refract.overloads[sig])
    twin = RK.refract.from_python
    assert not isinstance(twin, _jit.SubDispatcher)
    twin.compile(sig)
    assert _has_cpython_wrapper(twin.overloads[sig])


def test_a_call_from_python_gives_the_python_function_s_result():
    d = np.array([0.3, -0.4, -0.8])
    d /= np.linalg.norm(d)
    args = (*d, 0.0, 0.0, 1.0, 1.5, 1.0)
    got = RK.refract(*args)
    want = RK.refract.py_func(*args)
    assert got == want
    # and Snell's law holds: sin(theta_t) = sin(theta_i) / 1.5 for a ray entering the glass
    sin_i = math.hypot(d[0], d[1])
    sin_t = math.hypot(got[0], got[1]) / math.sqrt(sum(c * c for c in got[:3]))
    assert abs(sin_t - sin_i / 1.5) < 1e-12


def test_the_twin_has_cache_entries_of_its_own():
    """numba's cache index does not tell compile flags apart: the twin must
    not load the wrapper-less entries of the kernel (that would crash)."""
    for name, disp in _sub_kernels().items():
        if disp._cache is None or not hasattr(disp._cache, "_cache_file"):
            continue
        twin = disp.from_python
        assert twin._cache._cache_file._index_name != disp._cache._cache_file._index_name, name


def test_the_kernels_a_render_calls_from_python_have_wrappers():
    """A render never calls a wrapper-less kernel from Python (each such call
    would compile a twin on a cold start): no twin is made while rendering."""
    subs = _sub_kernels()
    assert {"engine.trace._refract_kernels.march", "engine.trace._refract_kernels.hit_surfel", "engine.trace.shade.shade"} <= set(subs)
    before = {name for name, d in subs.items() if "_twin" in d.__dict__}
    scene = glass_scene(24, 18, opacity=0.2)
    for hit in ("surfel", "paper"):
        renderer = Renderer(scene, hit)
        renderer.render()
    after = {name for name, d in subs.items() if "_twin" in d.__dict__}
    assert after == before
