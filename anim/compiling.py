"""Say on stderr while numba compiles the kernels (a first run with an empty cache).

The kernels are cached on disk (``engine/jit/__init__.py``), so compiling happens
once per machine; but that first run spends most of its time compiling, and
a silent terminal then looks like a hang.  :class:`CompileNotice` listens
to numba's ``"numba:compile"`` events and, from the first compile on, prints
``compiling kernels (first run only) 12 s``: redrawn in place every second
on a terminal, a line every :attr:`CompileNotice.LOG_EVERY` seconds in a
log.  Loading a kernel from the cache raises no such event, so a warm run
prints nothing.  Waiting for the process that compiles the trace kernels
meanwhile (:mod:`engine.jit.warmup`) is compiling too: its event
(``engine.jit.events.HELPER``) counts alike.
"""

from __future__ import annotations

import sys
import threading
import time

from engine.jit import events as event

__all__ = ["CompileNotice"]


class _Listener(event.Listener):
    """Counts nested compiles: ``depth`` > 0 while any dispatcher compiles."""

    def __init__(self, notice: CompileNotice):
        self.notice = notice

    def on_start(self, ev):
        self.notice._started()

    def on_end(self, ev):
        self.notice._ended()


class CompileNotice:
    """A context manager that reports compiling on ``stream`` while it lasts.

    Parameters
    ----------
    stream : text file, optional
        Default ``sys.stderr``.
    quiet : bool
        Listen (``seconds`` is still measured) but print nothing.
    clock : callable, optional
        Monotonic seconds (tests pass their own).

    Attributes
    ----------
    seconds : float
        Wall time from the first compile's start to the last one's end.
    """

    DELAY = 0.5  # seconds of compiling before the first message (a tiny compile says nothing)
    LOG_EVERY = 10.0  # seconds between lines when the stream is not a terminal
    QUIET = 1.0  # seconds without compiling after which the message is closed
    POLL = 0.25  # seconds between looks at the state
    MESSAGE = "compiling kernels (first run only)"

    def __init__(self, stream=None, quiet: bool = False, clock=time.monotonic):
        self.stream = sys.stderr if stream is None else stream
        self.quiet = quiet
        self._clock = clock
        try:
            self.tty = bool(self.stream.isatty())
        except (AttributeError, ValueError):
            self.tty = False
        self._lock = threading.Lock()
        self._depth = 0
        self._first = None  # clock at the first compile's start
        self._last_end = None
        self._stop = threading.Event()
        self._thread = None
        self._listener = _Listener(self)

    @property
    def compiled(self) -> bool:
        """Whether anything was compiled."""
        return self._first is not None

    @property
    def seconds(self) -> float:
        if self._first is None:
            return 0.0
        end = self._last_end if self._depth == 0 and self._last_end is not None else self._clock()
        return end - self._first

    # -- numba events (called on the compiling thread) ----------------------
    def _started(self):
        with self._lock:
            self._depth += 1
            if self._first is None:
                self._first = self._clock()
                if not self.quiet:
                    self._thread = threading.Thread(target=self._tick, name="compile-notice", daemon=True)
                    self._thread.start()

    def _ended(self):
        with self._lock:
            self._depth = max(0, self._depth - 1)
            if self._depth == 0:
                self._last_end = self._clock()

    # -- the ticker ---------------------------------------------------------
    def _tick(self):
        """Status lines while compiling; a closing line once it has been quiet
        for a moment (later frames may compile a kernel or two more)."""
        last_line = None
        pending = False  # a status was printed, its closing line not yet
        while not self._stop.wait(self.POLL):
            now = self._clock()
            with self._lock:
                depth, first, last_end = self._depth, self._first, self._last_end
            if depth > 0 and now - first >= self.DELAY:
                if self.tty or last_line is None or now - last_line >= self.LOG_EVERY:
                    self._write(f"{self.MESSAGE} {now - first:.0f} s", end="")
                    last_line = now
                    pending = True
            elif depth == 0 and pending and now - last_end >= self.QUIET:
                self._finish(last_end - first)
                pending = last_line = None
        if pending:
            self._finish(self.seconds)

    def _finish(self, seconds: float):
        self._write(f"compiled kernels in {seconds:.0f} s (cached for later runs)", end="\n")

    def _write(self, text: str, end: str):
        if self.tty:  # redrawn in place, padded to cover the previous line
            self.stream.write("\r" + text.ljust(79) + end)
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    # -- context ------------------------------------------------------------
    def __enter__(self) -> CompileNotice:
        event.register(event.COMPILE, self._listener)
        event.register(event.HELPER, self._listener)  # waiting for a helper process that compiles
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()

    def close(self) -> None:
        """Stop listening (and close the message if one is showing)."""
        event.unregister(event.COMPILE, self._listener)
        event.unregister(event.HELPER, self._listener)
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
