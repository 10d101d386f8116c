"""numba's compile events (its event API, ``numba.core.event``), for what
says or measures that kernels compile: the first run's notice
(:mod:`anim.compiling`) and ``tools.bench --compile``.  Named here so that
nothing outside :mod:`engine.jit` imports from ``numba.core``."""

from numba.core.event import Listener, register, trigger_event, unregister

__all__ = ["COMPILE", "HELPER", "Listener", "register", "trigger_event", "unregister"]

#: numba's event around the compile of one dispatcher for one signature
#: (``data["dispatcher"]``: the dispatcher; the compiles it triggers nest inside).
COMPILE = "numba:compile"
#: The event around the wait for the compile helper (:func:`engine.jit._compiling.wait`):
#: it is compiling too, in the helper.
HELPER = "engine:compile-helper"
