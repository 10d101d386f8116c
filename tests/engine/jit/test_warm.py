"""``discrete-refraction warm`` (anim/cli.py): every kernel a render needs goes
into numba's cache, with progress on stderr; a bad scene is refused before
anything compiles."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from anim.cli import main, shipped_scenes
from anim.sceneio import load

ROOT = Path(__file__).resolve().parents[3]
SCENE = """
format = 1

[camera]
eye = [0.0, 1.0, 4.0]
look_at = [0.0, 0.4, 0.0]
width = 64
height = 48

[[surface]]
id = "ball"
kind = "sphere"
center = [0.0, 0.6, 0.0]
radius = 0.6
resolution = [32, 16]
[surface.material]
opacity = 0.2
ior = 1.5

[[surface]]
id = "floor"
kind = "rectangle"
corner = [-4.0, 0.0, 4.0]
edge_u = [8.0, 0.0, 0.0]
edge_v = [0.0, 0.0, -8.0]
resolution = [4, 4]

[[light]]
kind = "directional"
direction = [-1.0, -2.0, -1.0]
"""


def _scene(tmp_path) -> Path:
    path = tmp_path / "ball.toml"
    path.write_text(SCENE)
    return path


def test_warm_renders_each_scene_and_says_so(tmp_path, capsys):
    path = _scene(tmp_path)
    assert main(["warm", str(path)]) == 0
    err = capsys.readouterr().err.splitlines()
    assert err[0].startswith("warm: compiling the kernels into numba's cache on 1 scene")
    assert err[1].startswith(f"warm: 1/1 {path} ") and err[1].endswith(" s")
    assert err[-1].startswith("warm: done in ")


def test_warm_refuses_a_bad_scene_before_compiling(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(SCENE.replace("radius = 0.6", "radius = -1.0"))
    assert main(["warm", str(_scene(tmp_path)), str(bad)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "bad.toml" in err[0] and "radius" in err[0]


def test_the_shipped_scenes_use_every_surface_kind():
    from engine.scene.fields import KINDS

    paths = shipped_scenes()
    assert {p.suffix for p in paths} == {".toml", ".py"} and not any(p.name == "__init__.py" for p in paths)
    used = {s.kind for p in paths for s in load(p).surfaces}
    assert used == set(KINDS)


# in a fresh process: the compiles that rendering the scenes with the command line and the reference take
_COUNT = """
import json, sys
from engine.jit import events
compiled = []
class Count(events.Listener):
    def on_start(self, e):
        compiled.append(e.data["dispatcher"].py_func.__qualname__)
    def on_end(self, e):
        pass
events.register(events.COMPILE, Count())
from anim.cli import main
from anim.sceneio import load
from engine.reference import render_reference
out, scenes = sys.argv[1], sys.argv[2:]
for k, scene in enumerate(scenes):
    frames = f"0:{min(2, load(scene).frame_count)}"  # an incremental frame if animated
    for hit in ("surfel", "paper"):
        assert main(["render", scene, "-o", f"{out}/f_{k}_{hit}_##.png", "--frames", frames, "--size", "80x60",
                     "--hit-test", hit, "--quiet"]) == 0
    render_reference(load(scene).with_size(30, 20))
print(json.dumps(compiled))
"""


@pytest.mark.slow
def test_after_warm_a_render_compiles_nothing(tmp_path):
    """From an empty cache: ``warm`` on two scenes (one animated), then
    renders of them at another size, in a fresh process, compile nothing."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba"),
               PYTHONPATH=os.pathsep.join([str(ROOT)] + [p for p in [os.environ.get("PYTHONPATH")] if p]))
    scenes = [str(_scene(tmp_path)), str(ROOT / "scenes" / "rolling_ball.toml")]
    warm = subprocess.run([sys.executable, "-m", "anim", "warm", *scenes], env=env, capture_output=True, text=True,
                          timeout=3000, cwd=tmp_path)
    assert warm.returncode == 0, warm.stderr[-2000:]
    assert "warm: 2/2 " in warm.stderr
    done = subprocess.run([sys.executable, "-c", _COUNT, str(tmp_path), *scenes], env=env, capture_output=True,
                          text=True, timeout=900, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    assert json.loads(done.stdout.strip().splitlines()[-1]) == []
    assert len(list(tmp_path.glob("f_*.png"))) == 2 * (1 + 2)  # the renders did render (the ball is static)
