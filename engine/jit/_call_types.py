"""A memo of numba's typing of function calls, so a cold start types each
distinct call once, not once per call site.

numba types every call site, operators and indexing included, through
``BaseFunction.get_call_type``: it tries the function's typing templates in
turn (``operator.getitem`` and the arithmetic operators have dozens, most of
them ``@overload`` templates of other types, each of which hashes and
compares the compile's flags before saying no), and an ``inline="always"``
overload re-runs its implementation's front end and type inference at every
call.  Nothing of that is remembered between call sites, so ``v[i, 3]`` costs
about 1 ms of typing each time it appears.  On a cold still (one process)
these calls were 12 s of about 45 s, for 13,700 calls of which 850 are
distinct.

:func:`install` wraps ``get_call_type`` in a memo keyed on what its result
depends on: the function type (its templates), the typing context, the
argument types, the keywords' types and the compile's flags (numba's own key
for an overload's implementation; here a snapshot of the options they set,
:class:`_Flags`).
A hit also restores what a resolution leaves for lowering, the function
type's implementation key for the signature, so the state lowering reads is
what numba's own resolution would have left.  Only successful resolutions
are remembered; a failure is resolved again, with numba's error.  The
compiled code, and so every image, is the same: the memo returns the very
signature numba returned for the same call.

Installed by :mod:`engine.jit`, before any kernel compiles, unless the
environment sets ``DISCRETE_REFRACTION_TYPING_MEMO=0`` (for comparisons).
It is process-wide: other code's numba functions compiled in the same
process (a notebook's, say) are typed through it too, to the same result.
If numba's internals differ from those this was written against, nothing is
installed and numba types as usual.
"""

from __future__ import annotations

import os

#: Setting this environment variable to 0 leaves numba's typing as it is.
SWITCH = "DISCRETE_REFRACTION_TYPING_MEMO"
_installed = False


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


def install() -> bool:
    """Wrap numba's ``BaseFunction.get_call_type`` in the memo (once); whether it is installed."""
    global _installed
    if _installed:
        return True
    if os.environ.get(SWITCH, "1") == "0":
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
    _installed = True
    return True
