"""engine/jit/patches.py's typing memo: numba's typing of calls, memoised,
resolves each distinct call once, and the code compiled with the memo is
the code compiled without it."""

import os
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np
from numba.core import compiler

from engine.jit import patches

ROOT = Path(__file__).resolve().parents[3]

# Compiles the kernels a render compiles first (engine.jit.warmup.leaf_examples: refraction, the
# segment's clip, the environment, shading with shadow lookups; overloads inlined and not, IR
# inlining, the memo's flags of three decorators) and prints a digest of each one's machine code.
_DIGESTS = """
import hashlib, sys
from engine.jit import warmup
for disp, args in warmup.leaf_examples():
    sig = tuple(disp.typeof_pyval(a) for a in args)
    disp.compile(sig)
    asm = disp.inspect_asm(sig)
    print(disp.py_func.__qualname__, hashlib.sha256(asm.encode()).hexdigest())
"""


def test_the_memo_is_installed_when_the_engine_compiles():
    from numba.core.types.functions import BaseFunction

    assert patches.typing_memo_installed()
    assert BaseFunction.get_call_type.__wrapped__ is not None


def test_the_machine_code_is_the_same_with_and_without_the_memo(tmp_path):
    runs = {}
    for memo in ("1", "0"):
        env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / f"cache{memo}"), PYTHONPATH=str(ROOT))
        env[patches.MEMO_SWITCH] = memo
        runs[memo] = subprocess.Popen([sys.executable, "-c", _DIGESTS], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, text=True)
    out = {}
    for memo, proc in runs.items():
        stdout, stderr = proc.communicate(timeout=600)
        assert proc.returncode == 0, stderr
        out[memo] = stdout.splitlines()
    from engine.jit import warmup

    assert len(out["1"]) == len(warmup.leaf_examples())
    assert out["1"] == out["0"]


def _count(func, args):
    """Calls of numba's typing of ``operator.getitem`` while ``func`` compiles
    for ``args``: (typed, resolved by numba's own resolution)."""
    from numba.core.types.functions import BaseFunction

    counts = {"typed": 0, "resolved": 0}
    memoised = BaseFunction.get_call_type
    resolve = memoised.__wrapped__

    def counted(what, through):
        def get_call_type(self, context, a, kws):
            if str(self.typing_key) == "<built-in function getitem>":
                counts[what] += 1
            return through(self, context, a, kws)
        return get_call_type

    # the memo calls numba's resolution through its closure: count it there by swapping the cell
    cell = next(c for c in memoised.__closure__ if c.cell_contents is resolve)
    cell.cell_contents = counted("resolved", resolve)
    BaseFunction.get_call_type = counted("typed", memoised)
    try:
        result = numba.njit(func)(*args)
    finally:
        cell.cell_contents = resolve
        BaseFunction.get_call_type = memoised
    return counts, result


def test_a_call_repeated_at_many_sites_is_resolved_once():
    def many(v, i):
        x = 0.0
        x += v[i, 3] * 2.0
        x += v[i, 3] * 3.0
        x += v[i, 3] * 4.0
        x += v[i, 3] * 5.0
        x += v[i, 3] * 6.0
        return x

    v = np.arange(12.0).reshape(3, 4)
    counts, result = _count(many, (v, 1))
    # numba types v[i, 3] at each of its five sites, and again as it lowers each (with the index
    # tuple's literal 3 as int64); the memo resolves each of those two calls once
    assert counts["typed"] >= 10
    assert counts["resolved"] == 2
    assert result == many(v, 1)


def test_flags_are_told_apart_by_their_values():
    a, b, c = compiler.Flags(), compiler.Flags(), compiler.Flags()
    a.nrt = b.nrt = True
    c.nrt = False
    assert patches._Flags(a) == patches._Flags(b)
    assert hash(patches._Flags(a)) == hash(patches._Flags(b))
    assert patches._Flags(a) != patches._Flags(c)
    assert patches._Flags(None) == patches._Flags(None)
    assert patches._Flags(a) != patches._Flags(None)
    # a snapshot: changing the flags afterwards does not change the key
    key = patches._Flags(a)
    a.nrt = False
    assert key == patches._Flags(b)
