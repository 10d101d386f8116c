"""The project's jit decorators (one place, so every kernel compiles alike).

``njit`` caches compiled code on disk and never uses fastmath, so results do
not change between runs; ``pjit`` adds ``parallel=True`` for kernels whose
outer ``prange`` iterations write disjoint outputs (bit-identical for any
thread count).
"""

import numba

njit = numba.njit(cache=True, nogil=True, fastmath=False)
pjit = numba.njit(cache=True, nogil=True, fastmath=False, parallel=True)
prange = numba.prange
