"""engine/jit/patches.py: numba's internals are patched only on the tested
numba versions, and the plain numba path, forced, renders the same images."""

import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from packaging.requirements import Requirement

from engine.jit import patches

ROOT = Path(__file__).resolve().parents[3]


def _env(**extra):
    """The environment of a subprocess run from this tree."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
    env.pop(patches.SWITCH, None)
    env.update(extra)
    return env


def test_the_gate_opens_on_tested_versions_only():
    tested = sorted(patches.TESTED_VERSIONS)[0]
    assert patches.applies(tested, {})
    assert patches.applies(tested, {patches.SWITCH: "1"})
    assert not patches.applies(tested, {patches.SWITCH: "0"})
    for untested in ("0.69.0", "0.68.0", "0.68.1rc1", "1.0.0", ""):
        assert untested not in patches.TESTED_VERSIONS
        assert not patches.applies(untested, {})


def test_pyproject_allows_every_tested_version():
    """The bound on numba in pyproject.toml and the set of tested versions go together."""
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    numba_req = next(Requirement(d) for d in deps if Requirement(d).name == "numba")
    assert numba_req.specifier, "numba is bounded"
    assert all(numba_req.specifier.contains(v) for v in patches.TESTED_VERSIONS)
    assert not numba_req.specifier.contains("0.69.0")


# in a fresh process: a numba that says it is another version, then the engine
_UNTESTED = """
import json, sys
import numba
numba.__version__ = sys.argv[1]
from numba.core.registry import CPUDispatcher
from numba.core.types.functions import BaseFunction
import engine.jit
from engine.jit import patches, warmup
from engine.trace import _refract_kernels as RK
kernels = [RK.march, RK.hit_surfel, RK.trace_tiles, RK.refract]
print(json.dumps({
    "active": patches.ACTIVE,
    "memo": patches.typing_memo_installed(),
    "get_call_type_replaced": hasattr(BaseFunction.get_call_type, "__wrapped__"),
    "sub_dispatcher": engine.jit.SubDispatcher is not None,
    "plain": [type(k) is CPUDispatcher for k in kernels],
    "names": [k.py_func.__qualname__ for k in kernels],
    "options": sorted(set().union(*(k.targetoptions for k in kernels))),
    "overload_options": [engine.jit.OVERLOAD_OPTIONS, engine.jit.OVERLOAD_FORCE_OPTIONS],
    "cached": warmup.cached(),
    "helper": warmup.start(),
}))
"""


def _untested(version, **env):
    done = subprocess.run([sys.executable, "-c", _UNTESTED, version], env=_env(**env), capture_output=True, text=True,
                          timeout=300, cwd=ROOT)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_an_untested_numba_version_gets_no_patch():
    got = _untested("0.99.0")
    assert not got["active"] and not got["memo"] and not got["get_call_type_replaced"]
    assert not got["sub_dispatcher"] and all(got["plain"])
    assert got["names"] == ["march.plain", "hit_surfel.plain", "trace_tiles.plain", "refract.plain"]
    # numba's documented options only
    assert got["options"] == ["boundscheck", "error_model", "fastmath", "nogil", "nopython"]
    assert got["overload_options"] == [{}, {"nogil": True, "fastmath": False, "error_model": "numpy"}]
    assert got["cached"] is None and got["helper"] is False


def test_the_switch_turns_every_patch_off_on_a_tested_version():
    got = _untested(sorted(patches.TESTED_VERSIONS)[0], **{patches.SWITCH: "0"})
    assert not got["active"] and not got["memo"] and not got["get_call_type_replaced"]
    assert not got["sub_dispatcher"] and all(got["plain"])


def test_the_running_numba_gets_the_patches_if_tested():
    """The other side of the gate: the patches are in place on this numba if it is a tested one."""
    import numba

    got = _untested(numba.__version__)
    if numba.__version__ not in patches.TESTED_VERSIONS:
        assert not got["active"] and not got["memo"] and all(got["plain"])
        return
    assert got["active"] and got["memo"] and got["get_call_type_replaced"] and got["sub_dispatcher"]
    assert got["plain"] == [False, False, True, False]  # march, hit_surfel, refract: only kernels call them
    assert got["names"] == ["march", "hit_surfel", "trace_tiles", "refract"]
    assert "no_cfunc_wrapper" in got["options"] and "no_cpython_wrapper" in got["options"]


# the frames of a few scenes, both hit tests, incremental frames included, as raw float32 bytes
_FRAMES = """
import hashlib, json, sys, warnings
warnings.simplefilter("ignore")
import numpy as np
from anim.driver import Driver
from anim.sceneio import load
from engine.jit import patches
from tests.conftest import glass_scene
scenes = {"glass": glass_scene(32, 24, opacity=0.2, shadows=True)}
for name in sys.argv[1:]:
    scenes[name] = load(name).with_size(40, 30)
out = {"active": patches.ACTIVE}
for name, scene in scenes.items():
    for hit in ("surfel", "paper"):
        driver = Driver(scene, hit_test=hit)
        for k in sorted({0, 1, driver.frame_count - 1} & set(range(driver.frame_count))):
            out[f"{name}|{hit}|{k}"] = hashlib.sha256(np.ascontiguousarray(driver.render(k)[0]).tobytes()).hexdigest()
print(json.dumps(out))
"""
#: Scenes with what the chain does beside refraction: a mirror floor, Fresnel
#: interfaces, absorption, a texture, an environment map, samples, an animation.
_SCENES = ("scenes/accuracy/mirror_floor.toml", "scenes/accuracy/fresnel_sphere.toml",
           "scenes/accuracy/absorbing_cube.toml", "scenes/accuracy/texture_sphere.toml", "scenes/planet.toml",
           "scenes/accuracy/samples2.toml", "scenes/rolling_ball.toml")


@pytest.mark.slow
def test_plain_numba_renders_the_same_images(tmp_path):
    """Patches off (a fresh process with an empty cache: everything compiles
    with plain numba.njit) against patches on (a process of its own)."""
    runs = {}
    for switch in ("0", "1"):
        env = _env(**{patches.SWITCH: switch, "NUMBA_CACHE_DIR": str(tmp_path / f"cache{switch}")})
        if switch == "1" and "NUMBA_CACHE_DIR" in os.environ:
            env["NUMBA_CACHE_DIR"] = os.environ["NUMBA_CACHE_DIR"]  # the patched kernels may be cached already
        runs[switch] = subprocess.Popen([sys.executable, "-c", _FRAMES, *_SCENES], env=env, cwd=ROOT,
                                        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    out = {}
    for switch, proc in runs.items():
        stdout, stderr = proc.communicate(timeout=3000)
        assert proc.returncode == 0, stderr[-2000:]
        out[switch] = json.loads(stdout.strip().splitlines()[-1])
    plain, patched = out["0"], out["1"]
    assert plain.pop("active") is False and patched.pop("active") is True
    assert len(plain) >= 2 * (len(_SCENES) + 1) and plain == patched
    assert np.unique(list(plain.values())).size > len(_SCENES)  # the frames differ from each other


def test_nothing_outside_engine_jit_reaches_into_numba_core():
    """numba's internals (and its event API) are named in engine/jit/ only."""
    outside = [p for folder in ("engine", "anim", "tools") for p in sorted((ROOT / folder).rglob("*.py"))
               if (ROOT / "engine" / "jit") not in p.parents]
    assert len(outside) > 30
    assert [str(p.relative_to(ROOT)) for p in outside if "numba.core" in p.read_text()] == []
