"""The product as pip installs it: package data, extras, the console script.

The slow test builds a wheel, installs it (not editable) into a fresh venv
and uses it from a folder that is not the repository; the quick ones check
what that relies on, in this environment.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tomllib
from fnmatch import fnmatch
from importlib import metadata
from pathlib import Path

import pytest

import engine
from tools import accuracy, gallery
from tools import inspect as inspector
from tools._common import scene_folder

ROOT = Path(__file__).resolve().parents[1]
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
#: What a wheel is built from (the rest of the checkout is not the product).
SOURCES = ("pyproject.toml", "README.md", "engine", "anim", "scenes", "tools")
SIZE = "64x48"


def _requirement_names(requirements) -> set[str]:
    return {r.split(">")[0].split("=")[0].split("[")[0].split("<")[0].strip() for r in requirements}


def test_pyvista_is_an_extra_only():
    project = PYPROJECT["project"]
    assert "pyvista" not in _requirement_names(project["dependencies"])
    extras = project["optional-dependencies"]
    assert "pyvista" in _requirement_names(extras["inspect"])
    assert "pyvista" in _requirement_names(extras["test"])  # tests/tools/test_inspect.py


def test_the_console_script_is_the_cli():
    assert PYPROJECT["project"]["scripts"] == {"discrete-refraction": "anim.cli:main"}


def test_every_scene_file_is_package_data():
    """Each non-Python file under scenes/ matches a package-data glob (a new folder is not forgotten)."""
    globs = PYPROJECT["tool"]["setuptools"]["package-data"]["scenes"]
    folder = ROOT / "scenes"
    files = [p.relative_to(folder).as_posix() for p in folder.rglob("*")
             if p.is_file() and p.suffix not in (".py", ".pyc")]
    assert any(f.startswith("accuracy/") for f in files)
    assert [f for f in files if not any(fnmatch(f, g) and f.count("/") == g.count("/") for g in globs)] == []


def test_the_preview_page_is_package_data_and_its_browser_tests_are_in_the_test_extra():
    globs = PYPROJECT["tool"]["setuptools"]["package-data"]["anim"]
    folder = ROOT / "anim"
    files = [p.relative_to(folder).as_posix() for p in folder.rglob("*")
             if p.is_file() and p.suffix not in (".py", ".pyc")]
    assert {"preview/page.html", "preview/page.js"} <= set(files)
    assert [f for f in files if not any(fnmatch(f, g) and f.count("/") == g.count("/") for g in globs)] == []
    assert "playwright" in _requirement_names(PYPROJECT["project"]["optional-dependencies"]["test"])


def test_tools_find_the_scenes_through_the_package():
    assert scene_folder() == ROOT / "scenes"  # run from the checkout: the repository's copy
    assert accuracy.SCENE_DIR == scene_folder("accuracy") and any(accuracy.SCENE_DIR.glob("*.toml"))
    assert gallery.SCENES == scene_folder()


def test_tools_write_into_the_current_folder_by_default():
    assert not accuracy.DEFAULT_OUT.is_absolute() and not gallery.DEFAULT_OUT.is_absolute()
    assert Path(accuracy.build_parser().parse_args([]).out) == accuracy.DEFAULT_OUT
    assert Path(gallery.build_parser().parse_args([]).out) == gallery.DEFAULT_OUT


def test_the_version_comes_from_the_package_metadata():
    try:
        expected = metadata.version(engine.DISTRIBUTION)
    except metadata.PackageNotFoundError:
        expected = "0+unknown"
    assert engine.__version__ == expected
    from engine import __version__
    assert __version__ == expected


def test_the_render_path_never_imports_pyvista():
    code = ("import anim.cli, anim.driver, engine.render, sys; "
            "print('pyvista' in sys.modules or 'vtk' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         timeout=300, check=True).stdout
    assert out.strip() == "False"


def test_the_inspector_without_pyvista_says_how_to_install_it(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "pyvista", None)  # what an import finds when it is not installed
    assert inspector.main([str(ROOT / "scenes" / "paper_cube.toml")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "pip install 'discrete-refraction[inspect]'" in err


# --------------------------------------------------------------------------
# the wheel in a fresh venv


def _run(argv, cwd: Path, env: dict, timeout: float = 1800) -> subprocess.CompletedProcess:
    done = subprocess.run([str(a) for a in argv], cwd=cwd, env=env, capture_output=True, text=True,
                          timeout=timeout)
    assert done.returncode == 0, f"{argv} exited {done.returncode}:\n{done.stdout}\n{done.stderr}"
    return done


@pytest.mark.slow
def test_the_wheel_works_in_a_fresh_venv_from_another_folder(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    # a copy of the sources: pip builds in the tree it is given, and the checkout stays untouched
    src = tmp_path / "src"
    src.mkdir()
    for name in SOURCES:
        path = ROOT / name
        if path.is_dir():
            shutil.copytree(path, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
        else:
            shutil.copy2(path, src / name)
    wheels = tmp_path / "wheels"
    _run([sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "-w", wheels, src], tmp_path, env)
    (wheel,) = wheels.glob("discrete_refraction-*.whl")

    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", venv], tmp_path, env)
    python, script = venv / "bin" / "python", venv / "bin" / "discrete-refraction"
    _run([python, "-m", "pip", "install", "--quiet", wheel], tmp_path, env)

    here = tmp_path / "elsewhere"  # not the repository: only the installed package can be found
    here.mkdir()
    probe = ("import engine, sys; from tools._common import scene_folder; "
             "print(engine.__file__); print(scene_folder()); print(engine.__version__); "
             "import anim.cli, anim.driver, engine.render; print('pyvista' in sys.modules or 'vtk' in sys.modules); "
             "from importlib import resources; print(resources.files('anim.preview').joinpath('page.js').is_file())")
    engine_file, scenes, version, visual, page = _run([python, "-c", probe], here, env).stdout.split()
    assert page == "True"  # the preview's page is in the wheel
    assert Path(engine_file).is_relative_to(venv) and Path(scenes).is_relative_to(venv)
    assert version == PYPROJECT["project"]["version"]
    assert visual == "False"
    assert sorted(p.name for p in (Path(scenes) / "accuracy").glob("*.toml")) == \
        sorted(p.name for p in (ROOT / "scenes" / "accuracy").glob("*.toml"))

    _run([script, "render", Path(scenes) / "paper_cube.toml", "--size", SIZE, "-o", "cube.png"], here, env)
    assert (here / "cube.png").stat().st_size > 0
    mistake = subprocess.run([script, "render", "missing.toml", "-o", "x.png"], cwd=here, env=env,
                             capture_output=True, text=True, timeout=600)
    assert mistake.returncode == 2 and mistake.stderr.count("\n") == 1  # the script exits with main()'s int

    report = _run([python, "-m", "tools.accuracy", "--size", SIZE], here, env).stdout
    assert "slab" in report and "sphere" in report
    written = sorted(p.name for p in (here / accuracy.DEFAULT_OUT).glob("*.png"))
    assert "slab_paper.png" in written and "slab_surfel.png" in written

    hint = subprocess.run([python, "-m", "tools.inspect", Path(scenes) / "paper_cube.toml"], cwd=here,
                          env=env, capture_output=True, text=True, timeout=600)
    assert hint.returncode == 2 and "pip install 'discrete-refraction[inspect]'" in hint.stderr
