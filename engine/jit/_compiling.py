"""The handle of a helper process that compiles kernels into numba's cache
for this one (started by :func:`engine.jit.warmup.start`), and the wait for it
(:func:`wait`, which the frame driver, :meth:`anim.driver.Driver.render`,
calls before a frame's trace, through :func:`engine.jit.warmup.wait`): the
state of the one helper, which the warm-up sets and frames wait on."""

from __future__ import annotations

import subprocess

from engine.jit import events

__all__ = ["EVENT", "TIMEOUT", "cancel", "pending", "set_helper", "wait", "while_waiting"]

#: Seconds :func:`wait` waits for the helper before compiling in this process.
TIMEOUT = 600.0
#: The event around :func:`wait`'s waiting (``anim.compiling`` counts it as compiling).
EVENT = events.HELPER

_helper = None  # the running helper's subprocess.Popen, or None
_jobs = []  # what this process compiles when it would otherwise wait for the helper


def set_helper(process: subprocess.Popen | None) -> None:
    global _helper
    _helper = process
    _jobs.clear()


def while_waiting(job) -> None:
    """Call ``job()`` (compiling kernels needed later, after the first
    trace) at :func:`wait`, if the helper is still running then: the time
    this process would spend idle.  Forgotten by the next :func:`set_helper`
    or :func:`cancel`."""
    _jobs.append(job)


def pending() -> bool:
    """Whether a helper has been started and not waited for."""
    return _helper is not None


def wait(timeout: float = TIMEOUT) -> None:
    """Wait for the helper (if any) to finish writing the cache; after
    ``timeout`` seconds it is stopped.  Whatever it did, the next call of a
    kernel loads it from the cache or compiles it here.  The jobs queued by
    :func:`while_waiting` run first, each only if the helper still runs."""
    global _helper
    helper, _helper = _helper, None
    jobs = _jobs[:]
    _jobs.clear()
    if helper is None:
        return
    for job in jobs:
        if helper.poll() is None:
            job()
    with events.trigger_event(EVENT):
        try:
            helper.wait(timeout)
        except subprocess.TimeoutExpired:
            helper.kill()
            helper.wait()


def cancel() -> None:
    """Stop the helper if it is still running (a render that ended before
    its first trace: an error, Ctrl-C, every frame kept by ``--resume``)."""
    global _helper
    helper, _helper = _helper, None
    _jobs.clear()
    if helper is not None and helper.poll() is None:
        helper.kill()
        helper.wait()
