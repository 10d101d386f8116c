"""The project's jit decorators (one place, so every kernel compiles alike).

``njit`` caches compiled code on disk and never uses fastmath, so results do
not change between runs; ``pjit`` adds ``parallel=True`` for kernels whose
outer ``prange`` iterations write disjoint outputs (bit-identical for any
thread count).
"""

import os

# OpenMP threads that spin while waiting steal the only other core from the
# caller on a 2-core machine under load: 50 ms of overhead per parallel call
# was measured with the default policy, 1.5 ms with this one.
os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

import numba  # noqa: E402  (after the environment it reads)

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
