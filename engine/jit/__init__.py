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
through, and numba's typing of calls is memoised, so a cold start builds,
types and emits less.  Both reach into numba's internals, as do a few
undocumented options: all of that is in :mod:`engine.jit.patches`, applied
only on the numba versions it was tested on; on any other, every decorator
here is a plain ``numba.njit`` with the same documented options (a slower
first run, the same images).
"""

import os

# OpenMP threads that spin while waiting steal the only other core from the
# caller on a 2-core machine under load: 50 ms of overhead per parallel call
# was measured with the default policy, 1.5 ms with this one.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numba  # noqa: E402  (after the environment it reads)

from engine.jit import patches  # noqa: E402
from engine.jit.patches import FORCE as _FORCE, NO_NRT as _NO_NRT, SubDispatcher  # noqa: E402

patches.install_typing_memo()  # before any kernel compiles

__all__ = ["OVERLOAD_FORCE_OPTIONS", "OVERLOAD_OPTIONS", "SubDispatcher", "njit", "njit_force", "njit_inline",
           "njit_nonrt", "njit_nonrt_sub", "njit_sub", "pjit", "prange", "split_run"]

#: numba's documented options of every kernel.
_OPTIONS = {"cache": True, "nogil": True, "fastmath": False, "error_model": "numpy"}
#: ``_OPTIONS`` as numba's target options (caching is the dispatcher's, not the target's).
_TARGET = {k: v for k, v in _OPTIONS.items() if k != "cache"}

njit = patches.decorator(_OPTIONS)
#: ``njit`` for a kernel that only other kernels call.
njit_sub = patches.decorator(_OPTIONS, sub=True)
#: For small helpers called per visited pixel with array arguments: inlined
#: at the numba IR level, so no per-call reference counting of the arrays
#: (which cost ~100 ns a call in the march).
njit_inline = patches.decorator(dict(_OPTIONS, inline="always"))
#: For a helper that would be inlined at the IR level many times over
#: (:data:`engine.jit.patches.FORCE`).  Only other kernels call these.
njit_force = patches.decorator(_OPTIONS, _FORCE, sub=True)
pjit = patches.decorator(dict(_OPTIONS, parallel=True))
prange = numba.prange
#: For hot functions that allocate nothing but take many arrays
#: (:data:`engine.jit.patches.NO_NRT`).
njit_nonrt = patches.decorator(_OPTIONS, _NO_NRT)
#: ``njit_nonrt`` for a kernel that only other kernels call.
njit_nonrt_sub = patches.decorator(_OPTIONS, _NO_NRT, sub=True)
#: ``jit_options`` of the project's ``overload`` implementations (inlined
#: into their callers, ``inline="always"``; numba's default for overloads
#: already leaves out the CPython wrapper).
OVERLOAD_OPTIONS = patches.overload_options({})
#: ``jit_options`` of an ``overload`` implementation that compiles as an
#: ``njit_force`` kernel does (not inlined at the IR level: once, then by LLVM).
OVERLOAD_FORCE_OPTIONS = patches.overload_options(_TARGET, _FORCE)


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
