"""Everything of the project that reaches into numba's internals, behind one door.

Three things make a cold start (an empty numba cache) shorter; each uses
numba internals that its documentation does not promise to keep:

- target options numba has but does not document: ``no_cfunc_wrapper`` on
  every kernel, ``_nrt=False`` and ``forceinline`` on some (:data:`NO_NRT`,
  :data:`FORCE`);
- :class:`SubDispatcher`, the dispatcher of kernels that only other kernels
  call, compiled without the CPython wrapper (numba's internal dispatcher
  constructor and ``no_cpython_wrapper`` flag);
- a memo of numba's typing of calls (:func:`install_typing_memo`), which
  replaces ``BaseFunction.get_call_type``;

and :func:`cache_holds` reads the cache's index so that the compile helper
(:mod:`engine.jit.warmup`) is started only when it has work.

They apply only when numba's version is one of :data:`TESTED_VERSIONS`
(the versions the test suite ran on, bit-identical images included) and
the environment does not set ``DISCRETE_REFRACTION_NUMBA_PATCHES=0``
(:data:`SWITCH`).  Otherwise (:data:`ACTIVE` is False) every kernel is a
plain ``numba.njit`` kernel with documented options only, nothing of numba
is replaced, and no compile helper starts: the first run is slower, the
compiled arithmetic and so every image the same (no fastmath either way).
The plain kernels are compiled from copies of the functions named
``<name>.plain``, so that their cache entries are never those the patched
kernels wrote (numba's cache index does not tell compile flags apart, and
a kernel without its CPython wrapper, loaded for a call from Python, would
crash).

``DISCRETE_REFRACTION_TYPING_MEMO=0`` (:data:`MEMO_SWITCH`) leaves out the
typing memo alone, for comparisons.
"""

from __future__ import annotations

import os
import threading
import types

import numba

__all__ = ["ACTIVE", "FORCE", "MEMO_SWITCH", "NO_NRT", "SWITCH", "SubDispatcher", "TESTED_VERSIONS", "applies",
           "cache_holds", "decorator", "install_typing_memo", "overload_options", "typing_memo_installed"]

#: The numba versions the patches were tested on (CI and the development
#: machine run the whole suite on each).  Add a version only after the suite,
#: with its bit-identity checks, has passed on it; pyproject.toml's bound on
#: numba follows this set.
TESTED_VERSIONS = frozenset({"0.68.1"})
#: Setting this environment variable to 0 turns every patch off (plain numba).
SWITCH = "DISCRETE_REFRACTION_NUMBA_PATCHES"
#: Setting this environment variable to 0 turns off the typing memo only.
MEMO_SWITCH = "DISCRETE_REFRACTION_TYPING_MEMO"


def applies(version: str, environ) -> bool:
    """Whether the patches apply for numba ``version`` under ``environ`` (a mapping like ``os.environ``)."""
    return version in TESTED_VERSIONS and environ.get(SWITCH, "1") != "0"


#: Whether the patches are applied in this process (decided once, at import).
ACTIVE = applies(numba.__version__, os.environ)

#: Undocumented target options of every kernel when :data:`ACTIVE`: no kernel
#: is a first-class function value (a ``cfunc``), the only use of the C
#: wrapper numba builds beside the CPython one, and without it a cold start
#: builds and optimises less (docs/performance.md).
_EVERY = {"no_cfunc_wrapper": True} if ACTIVE else {}
#: For hot functions that allocate nothing but take many arrays: no reference
#: counting of the array arguments on every call.
NO_NRT = {"_nrt": False}
#: For a helper that would be inlined at the IR level many times over: it
#: compiles once on its own and LLVM inlines it (``alwaysinline``), so the
#: machine code is as inlined but numba types and copies its IR only once.
FORCE = {"forceinline": True, "_nrt": False}
#: The target options a :class:`SubDispatcher` adds to its decorator's (its twin has none of them).
_SUB_ONLY = {"nopython": True, "boundscheck": None, "no_cpython_wrapper": True}


def _renamed(func, suffix: str):
    """A copy of the plain function ``func`` whose ``__qualname__`` ends in
    ``suffix``: numba names a kernel's cache files by it, so the copy's
    entries are its own."""
    g = types.FunctionType(func.__code__, func.__globals__, func.__name__, func.__defaults__, func.__closure__)
    g.__kwdefaults__ = func.__kwdefaults__
    g.__qualname__ = func.__qualname__ + suffix
    g.__doc__ = func.__doc__
    return g


def decorator(options: dict, internal: dict | None = None, sub: bool = False):
    """A jit decorator with numba's documented ``options`` and, when
    :data:`ACTIVE`, the undocumented ``internal`` ones (:data:`NO_NRT`,
    :data:`FORCE`), as a :class:`SubDispatcher` if ``sub`` (a kernel that
    only other kernels call).  Not :data:`ACTIVE`: ``numba.njit(**options)``
    of a copy of the function (``<name>.plain``)."""
    if not ACTIVE:
        jit = numba.njit(**options)
        return lambda func: jit(_renamed(func, ".plain"))
    options = dict(options, **_EVERY, **(internal or {}))
    if not sub:
        return numba.njit(**options)
    target = dict({k: v for k, v in options.items() if k != "cache"}, **_SUB_ONLY)

    def decorate(func):
        disp = SubDispatcher(py_func=func, locals={}, targetoptions=dict(target))
        if options.get("cache"):
            disp.enable_caching()
        return disp

    return decorate


def overload_options(options: dict, internal: dict | None = None) -> dict:
    """``jit_options`` of an ``overload`` implementation: the documented
    ``options`` and, when :data:`ACTIVE`, the undocumented ``internal`` ones
    and :data:`_EVERY`'s (numba compiles each implementation on its own to
    type it, and that compile needs no C wrapper)."""
    return dict(options, **_EVERY, **(internal or {})) if ACTIVE else dict(options)


# -- kernels that only other kernels call -----------------------------------------------------------

if ACTIVE:
    from numba.core.registry import CPUDispatcher

    class SubDispatcher(CPUDispatcher):
        """The dispatcher of a kernel that other kernels call: it compiles
        without the CPython and C wrappers (numba's ``no_cpython_wrapper``,
        ``no_cfunc_wrapper``), which a kernel's caller never uses.

        Each wrapper unboxes or boxes every argument, and the kernels'
        arguments are NamedTuples of arrays: on a cold start the wrappers of
        the kernels below the top ones were 7 % of the compile (still, one
        process: 48.5 s against 52.2 s CPU, three pairs).  The machine code
        of the kernel itself, and so every image, is the same.

        A call from Python (tests, tools) goes to a twin dispatcher with the
        wrappers, made on the first such call.  The twin's function is a
        copy with its own ``__qualname__``, so its cache entries are its
        own: numba's cache index does not tell compile flags apart, and a
        wrapper-less entry loaded for a call from Python would crash.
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
                        options = {k: v for k, v in self.targetoptions.items() if k not in _SUB_ONLY}
                        twin = self._twin = numba.njit(cache=True, **options)(_renamed(self.py_func,
                                                                                       ".from_python"))
            return twin
else:
    #: Not :data:`ACTIVE`: kernels that only other kernels call are plain ``numba.njit`` kernels.
    SubDispatcher = None


# -- the compile cache --------------------------------------------------------------------------------

def cache_holds(dispatcher, args: tuple) -> bool | None:
    """Whether numba's disk cache holds ``dispatcher``'s code for the types
    of ``args``; None if that cannot be told (not :data:`ACTIVE`, caching
    off, or a cache laid out otherwise).

    Reads the cache's index only (a few ms), through the dispatcher's cache
    object; loading the entry is left to the first call.
    """
    if not ACTIVE:
        return None
    try:
        sig = tuple(numba.typeof(a) for a in args)
        cache = dispatcher._cache
        key = cache._index_key(sig, dispatcher.targetctx.codegen())
        return key in cache._cache_file._load_index()
    except Exception:  # the cache is a NullCache, or numba's internals differ: unknown
        return None


# -- the typing memo ----------------------------------------------------------------------------------

_memo_installed = False


class _Flags:
    """A snapshot of a compile's flags (None outside a compile) as a memo key:
    equal when the options set are the same with equal values.  numba's own
    key compares every option's value; two flags equal by that but with an
    option set to its default in one only are unequal here, which costs a
    miss and nothing else."""

    __slots__ = ("_set",)

    def __init__(self, flags):
        self._set = None if flags is None else dict(flags._values)

    def __hash__(self):
        return 0 if self._set is None else hash(tuple(sorted(self._set)))

    def __eq__(self, other):
        return isinstance(other, _Flags) and self._set == other._set


def typing_memo_installed() -> bool:
    """Whether :func:`install_typing_memo` replaced numba's ``get_call_type`` in this process."""
    return _memo_installed


def install_typing_memo() -> bool:
    """Memoise numba's typing of function calls (once, when :data:`ACTIVE`
    and :data:`MEMO_SWITCH` is not 0), so a cold start types each distinct
    call once, not once per call site; whether it is installed.

    numba types every call site, operators and indexing included, through
    ``BaseFunction.get_call_type``: it tries the function's typing templates
    in turn (``operator.getitem`` and the arithmetic operators have dozens,
    most of them ``@overload`` templates of other types, each of which
    hashes and compares the compile's flags before saying no), and an
    ``inline="always"`` overload re-runs its implementation's front end and
    type inference at every call.  Nothing of that is remembered between
    call sites, so ``v[i, 3]`` costs about 1 ms of typing each time it
    appears.  On a cold still (one process) these calls were 12 s of about
    45 s, for 13,700 calls of which 850 are distinct.

    The memo is keyed on what the result depends on: the function type (its
    templates), the typing context, the argument types, the keywords' types
    and the compile's flags (numba's own key for an overload's
    implementation; here a snapshot of the options they set,
    :class:`_Flags`).  A hit also restores what a resolution leaves for
    lowering, the function type's implementation key for the signature
    (numba's private ``_impl_keys``), so the state lowering reads is what
    numba's own resolution would have left.  Only successful resolutions are
    remembered; a failure is resolved again, with numba's error.  The
    compiled code, and so every image, is the same: the memo returns the
    very signature numba returned for the same call.

    It is process-wide: other code's numba functions compiled in the same
    process (a notebook's, say) are typed through it too, to the same
    result.  If numba's internals differ from those this was written
    against, nothing is installed and numba types as usual.
    """
    global _memo_installed
    if _memo_installed:
        return True
    if not ACTIVE or os.environ.get(MEMO_SWITCH, "1") == "0":
        return False
    try:
        from numba.core.targetconfig import ConfigStack, TargetConfig
        from numba.core.types.functions import BaseFunction
    except ImportError:
        return False
    resolve = getattr(BaseFunction, "get_call_type", None)
    known = hasattr(ConfigStack, "top_or_none") and isinstance(getattr(TargetConfig(), "_values", None), dict)
    if resolve is None or not known:
        return False
    memo: dict = {}

    def get_call_type(self, context, args, kws):
        try:
            key = (self, context, tuple(args), tuple(sorted(kws.items())), _Flags(ConfigStack.top_or_none()))
            hit = memo.get(key)
        except (TypeError, AttributeError):  # unhashable, or keywords not a dict: resolve as numba does
            return resolve(self, context, args, kws)
        if hit is not None:
            sig, impl_key = hit
            self._impl_keys[sig.args] = impl_key
            return sig
        sig = resolve(self, context, args, kws)
        impl_keys = getattr(self, "_impl_keys", None)
        if sig is not None and impl_keys is not None and sig.args in impl_keys:
            memo[key] = sig, impl_keys[sig.args]
        return sig

    get_call_type.__doc__ = resolve.__doc__
    get_call_type.__wrapped__ = resolve
    BaseFunction.get_call_type = get_call_type
    _memo_installed = True
    return True
