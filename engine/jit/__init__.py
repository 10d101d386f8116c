"""The project's jit decorators (one place, so every kernel compiles alike).

``njit`` caches compiled code on disk and never uses fastmath, so results do
not change between runs.  All use numpy's error model: a float division by
zero gives inf or NaN instead of raising ZeroDivisionError, so no division
carries a test and a branch to raise (the kernels guard their divisors, so
results are the same; a cold start compiles about 7 % less code).
``pjit`` adds ``parallel=True`` for kernels whose outer ``prange``
iterations write disjoint outputs (bit-identical for any thread count).
The engine's hot kernels are serial ``njit`` kernels over a range instead,
run on the numba threads by :func:`split_run`: parfor lowering made a cold
start (empty cache) cost 1.5-5 s more per kernel.

Kernels that only other kernels call (``njit_sub``, ``njit_nonrt_sub``,
``njit_force``) compile without the wrappers a call from Python enters
through (:class:`SubDispatcher`): the code is the same, and a cold start
builds and emits less.  numba's typing of calls is memoised
(:mod:`engine.jit._call_types`): a cold start types each distinct call once.
"""

import os
import threading
import types

# OpenMP threads that spin while waiting steal the only other core from the
# caller on a 2-core machine under load: 50 ms of overhead per parallel call
# was measured with the default policy, 1.5 ms with this one.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numba  # noqa: E402  (after the environment it reads)
from numba.core.registry import CPUDispatcher  # noqa: E402

from engine.jit._call_types import install as _install_call_type_memo  # noqa: E402

_install_call_type_memo()  # before any kernel compiles

#: No kernel is a first-class function value (numba's ``FunctionType``, a
#: ``cfunc``), the only use of the C wrapper numba builds beside the CPython
#: one: without it a cold start builds and optimises less (one-process
#: still, side by side: see docs/performance.md).
_OPTIONS = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy", "no_cfunc_wrapper": True}
#: ``_OPTIONS`` as numba's target options (caching is the dispatcher's, not the target's).
_TARGET = {k: v for k, v in _OPTIONS.items() if k != "cache"}


class SubDispatcher(CPUDispatcher):
    """The dispatcher of a kernel that other kernels call: it compiles
    without the CPython and C wrappers (numba's ``no_cpython_wrapper``,
    ``no_cfunc_wrapper``), which a kernel's caller never uses.

    Each wrapper unboxes or boxes every argument, and the kernels' arguments
    are NamedTuples of arrays: on a cold start the wrappers of the kernels
    below the top ones were 7 % of the compile (still, one process:
    48.5 s against 52.2 s CPU, three pairs).  The machine code of the kernel
    itself, and so every image, is the same.

    A call from Python (tests, tools) goes to a twin dispatcher with the
    wrappers, made on the first such call.  The twin's function is a copy
    with its own ``__qualname__``, so its cache entries are its own: numba's
    cache index does not tell compile flags apart, and a wrapper-less entry
    loaded for a call from Python would crash.
    """

    _lock = threading.Lock()

    def __call__(self, *args, **kwargs):
        return self.from_python(*args, **kwargs)

    @property
    def from_python(self) -> CPUDispatcher:
        """The twin dispatcher, with wrappers, that calls from Python use."""
        twin = self.__dict__.get("_twin")
        if twin is None:
            with self._lock:
                twin = self.__dict__.get("_twin")
                if twin is None:
                    f = self.py_func
                    g = types.FunctionType(f.__code__, f.__globals__, f.__name__, f.__defaults__, f.__closure__)
                    g.__qualname__ = f.__qualname__ + ".from_python"
                    g.__doc__ = f.__doc__
                    options = {k: v for k, v in self.targetoptions.items() if k not in _SUB_ONLY}
                    twin = self._twin = numba.njit(cache=True, **options)(g)
        return twin


#: The target options a :class:`SubDispatcher` adds to its decorator's (its twin has none of them).
#: (``no_cfunc_wrapper`` is in ``_OPTIONS``: kernel and twin alike have no C wrapper.)
_SUB_ONLY = {"nopython": True, "boundscheck": None, "no_cpython_wrapper": True}


def _sub(**options):
    """A decorator for kernels that only other kernels call (:class:`SubDispatcher`)."""
    target = dict(_TARGET, **options, **_SUB_ONLY)

    def decorate(func):
        disp = SubDispatcher(py_func=func, locals={}, targetoptions=dict(target))
        disp.enable_caching()
        return disp

    return decorate


njit = numba.njit(**_OPTIONS)
#: ``njit`` for a kernel that only other kernels call.
njit_sub = _sub()
#: For small helpers called per visited pixel with array arguments: inlined
#: at the numba IR level, so no per-call reference counting of the arrays
#: (which cost ~100 ns a call in the march).
njit_inline = numba.njit(**_OPTIONS, inline="always")
_FORCE = {"forceinline": True, "_nrt": False}
#: For a helper that would be inlined at the IR level many times over: it
#: compiles once on its own and LLVM inlines it (``alwaysinline``), so the
#: machine code is as inlined but numba types and copies its IR only once.
#: Only other kernels call these.
njit_force = _sub(**_FORCE)
pjit = numba.njit(**_OPTIONS, parallel=True)
prange = numba.prange
#: For hot functions that allocate nothing but take many arrays: without the
#: runtime's reference counting of array arguments on every call.
njit_nonrt = numba.njit(**_OPTIONS, _nrt=False)
#: ``njit_nonrt`` for a kernel that only other kernels call.
njit_nonrt_sub = _sub(_nrt=False)
#: ``jit_options`` of the project's ``overload`` implementations (inlined
#: into their callers, ``inline="always"``): numba also compiles each on its
#: own to type it, and that compile needs no C wrapper (nor, as numba's
#: default for overloads already says, a CPython one).
OVERLOAD_OPTIONS = {"no_cfunc_wrapper": True}
#: ``jit_options`` of an ``overload`` implementation that compiles as an
#: ``njit_force`` kernel does (not inlined at the IR level: once, then by LLVM).
OVERLOAD_FORCE_OPTIONS = dict(_TARGET, **_FORCE, **OVERLOAD_OPTIONS)


_pool = None  # worker threads of split_run, made on first use
_pool_size = 0


def split_run(n: int, run, grain: int = 1) -> list:
    """Call ``run(lo, hi)`` on contiguous chunks of range(n), one chunk per
    numba thread (``numba.get_num_threads()``), concurrently; returns their
    results in chunk order.

    For kernels whose iterations write disjoint outputs: a serial ``njit``
    kernel (``nogil``) over a chunk, run from Python threads, parallelises
    like a ``prange`` with numba's static schedule (same contiguous chunks),
    but compiles without parfor lowering, which cost 1.5-5 s a kernel on a
    cold start.  The caller's thread runs the first chunk; chunks have at
    least ``grain`` iterations (one chunk if n < 2 grain), so that small
    inputs do not pay for waking a thread.
    """
    global _pool, _pool_size
    threads = max(1, min(numba.get_num_threads(), n // max(grain, 1)))
    if threads == 1:
        return [run(0, n)]
    if _pool is None or _pool_size < threads - 1:
        from concurrent.futures import ThreadPoolExecutor

        _pool = ThreadPoolExecutor(max_workers=threads - 1, thread_name_prefix="engine-split")
        _pool_size = threads - 1
    bounds = [n * k // threads for k in range(threads + 1)]
    futures = [_pool.submit(run, bounds[k], bounds[k + 1]) for k in range(1, threads)]
    first = run(bounds[0], bounds[1])
    return [first] + [f.result() for f in futures]
