"""Load a scene from a TOML file, a glTF 2.0 file or a Python scene module.

A scene module is a ``.py`` file that defines ``scene() -> engine.scene.Scene``
(it may take keyword arguments with defaults).  A ``.gltf`` or ``.glb`` file
is a scene of its own (``engine.scene.gltf_scene.load_gltf_scene``).  All go
through the same validation (``engine.scene.loader.validate_scene``).  The
suffix may be in any case (``.TOML``, ``.Py``, ``.GLB``).
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import os
import sys
from dataclasses import replace

from engine.scene.checks import one_line
from engine.scene.loader import SceneError, load_scene, validate_scene
from engine.scene import Scene


def load(path: str | os.PathLike) -> Scene:
    """The scene in ``path`` (``.toml``, ``.gltf``, ``.glb`` or ``.py``), validated."""
    path = os.fspath(path)
    if os.path.isdir(path):
        raise SceneError(f"{path}: is a folder, not a scene file")
    if not os.path.isfile(path):
        raise SceneError(f"scene file not found: {path}")
    suffix = os.path.splitext(path)[1].lower()
    if suffix == ".toml":
        return load_scene(path)
    if suffix == ".py":
        return validate_scene(_load_module(path))
    if suffix in (".gltf", ".glb"):
        from engine.scene.gltf_scene import load_gltf_scene

        return load_gltf_scene(path)
    raise SceneError(f"{os.path.basename(path)}: a scene is a .toml file, a glTF file (.gltf, .glb) "
                     "or a .py scene module")


def _load_module(path: str) -> Scene:
    base = os.path.basename(path)
    name = "_scene_" + os.path.splitext(base)[0]
    # an explicit loader: importlib picks one by suffix and knows only lower-case ".py"
    loader = importlib.machinery.SourceFileLoader(name, path)
    spec = importlib.util.spec_from_file_location(name, path, loader=loader)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:  # a user's module: report, do not crash
        raise SceneError(one_line(f"{base}: the scene module failed to import: "
                                  f"{type(exc).__name__}: {exc}")) from exc
    make = getattr(module, "scene", None)
    if not callable(make):
        raise SceneError(f"{base}: a scene module must define scene() -> Scene")
    try:
        result = make()
    except SceneError:  # the module validated a scene itself: its message names it
        raise
    except Exception as exc:  # a mistake in the user's scene(): one line, like a file's
        raise SceneError(one_line(f"{base}: scene() failed: {type(exc).__name__}: {exc}")) from exc
    if not isinstance(result, Scene):
        raise SceneError(f"{base}: scene() must return an engine.scene.Scene, "
                         f"got {type(result).__name__}")
    if result.source == "<python>":
        result = replace(result, source=base)
    return result
