"""Load a scene from a TOML file or a Python scene module.

A scene module is a ``.py`` file that defines ``scene() -> engine.scene.Scene``
(it may take keyword arguments with defaults).  Both kinds go through the
same validation (``engine.loader.validate_scene``).
"""

from __future__ import annotations

import importlib.util
import os
import sys
from dataclasses import replace

from engine.loader import SceneError, load_scene, validate_scene
from engine.scene import Scene


def load(path: str | os.PathLike) -> Scene:
    """The scene in ``path`` (``.toml`` or ``.py``), validated."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise SceneError(f"scene file not found: {path}")
    if path.endswith(".toml"):
        return load_scene(path)
    if path.endswith(".py"):
        return validate_scene(_load_module(path))
    raise SceneError(f"{os.path.basename(path)}: a scene is a .toml file or a .py scene module")


def _load_module(path: str) -> Scene:
    name = "_scene_" + os.path.splitext(os.path.basename(path))[0]
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    try:
        spec.loader.exec_module(module)
    except Exception as exc:  # a user's module: report, do not crash
        raise SceneError(f"{os.path.basename(path)}: the scene module failed to import: "
                         f"{type(exc).__name__}: {exc}") from exc
    make = getattr(module, "scene", None)
    if not callable(make):
        raise SceneError(f"{os.path.basename(path)}: a scene module must define scene() -> Scene")
    result = make()
    if not isinstance(result, Scene):
        raise SceneError(f"{os.path.basename(path)}: scene() must return an engine.scene.Scene, "
                         f"got {type(result).__name__}")
    if result.source == "<python>":
        result = replace(result, source=os.path.basename(path))
    return result
