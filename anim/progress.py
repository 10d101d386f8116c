"""A small text progress bar for the frame loop, on stderr.

On a terminal the line is redrawn in place with ``\\r``; otherwise (a log
file, CI) a line is printed about every 10 % of the frames, so logs stay short.
The time left is estimated from the frames after the first: the first one
also compiles the kernels on a first run (:mod:`anim.compiling`) and builds
the store, so it says little about the rest.
"""

from __future__ import annotations

import sys
import time

__all__ = ["Progress", "format_seconds"]


def format_seconds(seconds: float) -> str:
    """``m:ss``, or ``h:mm:ss`` from an hour on."""
    s = int(round(max(0.0, seconds)))
    h, rest = divmod(s, 3600)
    m, s = divmod(rest, 60)
    return f"{h}:{m:02d}:{s:02d}" if h else f"{m}:{s:02d}"


class Progress:
    """Frames done / total, elapsed time and estimated time left.

    Parameters
    ----------
    total : int
        Number of frames.
    quiet : bool
        Print nothing.
    stream : text file, optional
        Where to print (default ``sys.stderr``).
    label : str
        Printed before the counts (for example the output's name).
    clock : callable, optional
        Seconds, monotonic (default ``time.monotonic``); tests pass their own.

    Examples
    --------
    >>> with Progress(96) as bar:          # doctest: +SKIP
    ...     for frame in frames:
    ...         render(frame); bar.update()
    """

    BAR_WIDTH = 24
    MIN_REDRAW = 0.1  # seconds between terminal redraws

    def __init__(self, total: int, quiet: bool = False, *, stream=None, label: str = "",
                 clock=time.monotonic):
        self.total = max(0, int(total))
        self.quiet = quiet
        self.stream = sys.stderr if stream is None else stream
        self.label = label
        self._clock = clock
        self.start = clock()
        self.first_done = None  # clock when the first frame was done
        self.done = 0
        self.closed = False
        try:
            self.tty = bool(self.stream.isatty())
        except (AttributeError, ValueError):
            self.tty = False
        self._last_draw = None
        self._step = max(1, -(-self.total // 10))  # non-tty: a line every ceil(total / 10) frames
        self._next_line = self._step
        self._printed_done = -1

    def text(self) -> str:
        """The current status line (without ``\\r`` or newline)."""
        elapsed = self._clock() - self.start
        total = self.total
        if total:
            filled = self.BAR_WIDTH * min(self.done, total) // total
            bar = "[" + "#" * filled + "-" * (self.BAR_WIDTH - filled) + "] "
        else:
            bar = ""
        if self.done >= total:
            left = "done"
        elif self.done >= 2:
            per_frame = (self._clock() - self.first_done) / (self.done - 1)
            left = "~" + format_seconds(per_frame * (total - self.done)) + " left"
        else:
            left = "? left"
        width = len(str(total))
        label = f"{self.label} " if self.label else ""
        return (f"{label}{bar}frame {self.done:>{width}}/{total}  "
                f"{format_seconds(elapsed)} elapsed  {left}")

    def update(self, n: int = 1) -> None:
        """Count ``n`` more frames done."""
        if self.first_done is None and n > 0:
            self.first_done = self._clock()
        self.done += n
        if self.quiet or self.closed:
            return
        if self.tty:
            now = self._clock()
            if (self._last_draw is None or now - self._last_draw >= self.MIN_REDRAW
                    or self.done >= self.total):
                self._draw()
                self._last_draw = now
        elif self.done >= self._next_line or self.done >= self.total:
            self._line()
            while self._next_line <= self.done:
                self._next_line += self._step

    def _draw(self) -> None:
        # Pad so that a shorter line fully covers the previous one.
        self.stream.write("\r" + self.text().ljust(79))
        self.stream.flush()

    def _line(self) -> None:
        self.stream.write(self.text() + "\n")
        self.stream.flush()
        self._printed_done = self.done

    def close(self) -> None:
        """Print the final state (and end the terminal line)."""
        if self.closed:
            return
        self.closed = True
        if self.quiet:
            return
        if self.tty:
            self._draw()
            self.stream.write("\n")
            self.stream.flush()
        elif self._printed_done != self.done:
            self._line()

    def __enter__(self) -> "Progress":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()
