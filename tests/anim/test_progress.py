"""anim.progress and anim.compiling: what the command line says while it works."""

import io

import numba
import numpy as np

from anim.compiling import CompileNotice
from anim.progress import Progress


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_time_left_comes_from_the_frames_after_the_first():
    clock = Clock()
    bar = Progress(11, stream=io.StringIO(), clock=clock)
    clock.t = 100.0  # the first frame compiles: 100 s
    bar.update()
    assert bar.text().endswith("? left")
    clock.t = 102.0  # then 2 s a frame
    bar.update()
    assert bar.text().endswith("~0:18 left")  # 9 frames at 2 s, not at 51 s
    clock.t = 110.0
    bar.update(4)
    assert bar.text().endswith("~0:10 left")


def _fresh_kernel():
    """A function numba has never seen (no cache), so calling it compiles."""
    @numba.njit(cache=False)
    def twice(x):
        return 2.0 * x
    return twice


def test_compiling_is_said_and_closed(monkeypatch):
    monkeypatch.setattr(CompileNotice, "DELAY", 0.0)
    monkeypatch.setattr(CompileNotice, "POLL", 0.005)
    out = io.StringIO()
    kernel = _fresh_kernel()
    with CompileNotice(stream=out) as notice:
        assert not notice.compiled
        assert kernel(np.float64(1.5)) == 3.0
    assert notice.compiled and notice.seconds > 0.0
    lines = out.getvalue().splitlines()
    assert lines[0].startswith("compiling kernels (first run only) ") and lines[0].endswith(" s")
    assert lines[-1].startswith("compiled kernels in ") and lines[-1].endswith("(cached for later runs)")


def test_nothing_compiled_nothing_said(monkeypatch):
    monkeypatch.setattr(CompileNotice, "POLL", 0.01)
    kernel = _fresh_kernel()
    kernel(1.0)  # compiled before the notice listens
    out = io.StringIO()
    with CompileNotice(stream=out) as notice:
        assert kernel(2.0) == 4.0
    assert not notice.compiled and out.getvalue() == ""


def test_quiet_says_nothing(monkeypatch):
    monkeypatch.setattr(CompileNotice, "DELAY", 0.0)
    out = io.StringIO()
    with CompileNotice(stream=out, quiet=True) as notice:
        _fresh_kernel()(1.0)
    assert notice.compiled and notice.seconds > 0.0 and out.getvalue() == ""


def test_waiting_for_the_compile_helper_counts_as_compiling(monkeypatch):
    import subprocess
    import sys

    from engine.jit import _compiling

    monkeypatch.setattr(CompileNotice, "DELAY", 0.0)
    monkeypatch.setattr(CompileNotice, "POLL", 0.005)
    monkeypatch.setattr(_compiling, "_helper", subprocess.Popen([sys.executable, "-c", "import time; time.sleep(0.3)"]))
    out = io.StringIO()
    with CompileNotice(stream=out) as notice:
        _compiling.wait()
    assert notice.compiled and notice.seconds >= 0.2
    assert out.getvalue().splitlines()[0].startswith("compiling kernels (first run only) ")
