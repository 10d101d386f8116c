"""The project's jit decorators (one place, so every kernel compiles alike).

``njit`` caches compiled code on disk and never uses fastmath, so results do
not change between runs; ``pjit`` adds ``parallel=True`` for kernels whose
outer ``prange`` iterations write disjoint outputs (bit-identical for any
thread count).  The engine's hot kernels are serial ``njit`` kernels over a
range instead, run on the numba threads by :func:`split_run`: parfor
lowering made a cold start (empty cache) cost 1.5-5 s more per kernel.
"""

import os

# OpenMP threads that spin while waiting steal the only other core from the
# caller on a 2-core machine under load: 50 ms of overhead per parallel call
# was measured with the default policy, 1.5 ms with this one.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numba  # noqa: E402  (after the environment it reads)


def _share_inline_copies() -> None:
    """Make numba's IR inlining copy a callee's blocks with one memo.

    numba 0.68 (``InlineWorker.inline_ir``) deep-copies a callee's IR block
    by block, each with its own memo, so every block copies the callee's
    whole variable scope again: quadratic in the callee's size, and 15 % of
    a cold start here (the march inlines its levels into each other).  One
    memo per ``inline_ir`` call gives the copy a single deep copy of the
    blocks would (the same IR, so the same machine code); skipped if numba
    changed.
    """
    import copy

    from numba.core import inline_closurecall as icc

    worker = getattr(icc, "InlineWorker", None)
    if getattr(icc, "copy", None) is not copy or worker is None or not hasattr(worker, "inline_ir"):
        return

    class _SharedMemoCopy:
        """``copy`` as inline_closurecall sees it: deepcopy with the memo of
        the current inline_ir call."""

        memo = None

        def __getattr__(self, name):
            return getattr(copy, name)

        def deepcopy(self, x, memo=None):
            return copy.deepcopy(x, self.memo if memo is None else memo)

    shim = _SharedMemoCopy()
    original = worker.inline_ir

    def inline_ir(self, *args, **kwargs):
        shim.memo = {}
        try:
            return original(self, *args, **kwargs)
        finally:
            shim.memo = None

    icc.copy = shim
    worker.inline_ir = inline_ir


_share_inline_copies()

njit = numba.njit(cache=True, nogil=True, fastmath=False)
#: For small helpers called per visited pixel with array arguments: inlined
#: at the numba IR level, so no per-call reference counting of the arrays
#: (which cost ~100 ns a call in the march).
njit_inline = numba.njit(cache=True, nogil=True, fastmath=False, inline="always")
pjit = numba.njit(cache=True, nogil=True, fastmath=False, parallel=True)
prange = numba.prange
#: For hot functions that allocate nothing but take many arrays: without the
#: runtime's reference counting of array arguments on every call.
njit_nonrt = numba.njit(cache=True, nogil=True, fastmath=False, _nrt=False)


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
