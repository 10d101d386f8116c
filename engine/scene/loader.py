"""Scene files (TOML, docs/scene-format.md formats 1 and 2) -> :class:`engine.scene.Scene`.

:func:`load_scene` reads and parses a file; :func:`scene_from_dict` turns a
parsed document into model objects, checking what only the document can show
(unknown keys, missing keys, tables where tables go), and then hands the
scene to the same checks that Python scene modules get through
:func:`validate_scene`.  All of it happens before any rendering; every error
is a :class:`SceneError` whose message names the file, the table, the key and
the value::

    glass.toml: surface "ball": material.ior must be > 0, got -1.5

The user-facing reference of the format is docs/scene-format.md.
"""

from __future__ import annotations

import os
import tomllib
from pathlib import Path
from typing import Any, Mapping

import engine.scene.checks as v
from engine.scene.checks import SceneError, Where
from engine.scene.fields import FIELDS, attributes, children, required_keys
from engine.scene.schema import check_scene
from engine.scene.model import Camera, Checker, Environment, Key, Light, Material, Scene, Surface, Texture

__all__ = ["SceneError", "load_scene", "scene_from_dict", "validate_scene", "FORMAT_VERSION", "FORMAT_VERSIONS"]

#: The newest format version; every one in FORMAT_VERSIONS is read.
FORMAT_VERSION = 2
FORMAT_VERSIONS = (1, 2)

# The keys each table may and must have are the table's (engine.scene.fields).
TOP_KEYS = ("format", *FIELDS)
#: Surface table keys that are not geometry (these map onto Surface attributes).
SURFACE_COMMON = tuple(attributes("surface"))
#: Surface table keys of every kind (the rest of a table is its kind's geometry).
_EVERY_SURFACE = frozenset(k for k, f in children("surface").items() if not f.kinds)


def load_scene(path: str | os.PathLike) -> Scene:
    """Read, check and build the scene in a TOML file.

    Parameters
    ----------
    path : str or path-like
        The scene file.  Relative image paths in it are taken from its folder.

    Returns
    -------
    Scene
        Validated and normalised (floats, tuples, keys sorted by time).

    Raises
    ------
    SceneError
        The file is missing, is not TOML, or breaks the format.
    """
    p = Path(path)
    name = p.name or str(path)
    try:
        data = p.read_bytes()
    except FileNotFoundError:
        raise SceneError(f"scene file not found: {path}") from None
    except OSError as exc:
        raise SceneError(f"{name}: cannot read the scene file: {exc.strerror}") from None
    try:
        doc = tomllib.loads(data.decode("utf-8-sig"))  # a byte order mark is no mistake
    except UnicodeDecodeError as exc:
        raise SceneError(f"{name}: not UTF-8 text: {exc.reason} at byte {exc.start}") from None
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"{name}: invalid TOML: {exc}") from None
    return scene_from_dict(doc, source=str(p), base_dir=p.parent)


def scene_from_dict(doc: Mapping[str, Any], source: str = "name.toml",
                    base_dir: str | os.PathLike | None = None) -> Scene:
    """Build and check the scene of a parsed TOML document.

    Parameters
    ----------
    doc : mapping
        What ``tomllib`` returns for the file.
    source : str
        The file's path or name; messages show its basename, and it becomes
        ``Scene.source``.
    base_dir : str or path-like, optional
        Folder for relative image paths; default the folder of ``source``.

    Raises
    ------
    SceneError
    """
    top = Where(str(source))
    v.table(top, "document", doc)
    # the version first: a later version may have keys this one does not know
    v.required(top, doc, ("format",))
    fmt = doc["format"]
    if not (isinstance(fmt, int) and not isinstance(fmt, bool) and fmt in FORMAT_VERSIONS):
        raise top.error(f"format must be {' or '.join(map(str, FORMAT_VERSIONS))}, got {v.show(fmt)}")
    v.no_unknown_keys(top, doc, TOP_KEYS)

    settings = _settings(top.at("scene"), doc.get("scene", {}), base_dir)
    camera = _camera(top.at("camera"), doc.get("camera", {}))
    lights = tuple(_light(top.at(f"light {i + 1}"), t)
                   for i, t in enumerate(_tables(top, doc, "light", "[[light]]")))
    imports = _tables(top, doc, "import", "[[import]]")
    if "surface" not in doc and not imports:
        raise top.error("a scene needs at least one surface ([[surface]]), got none")
    surfaces = tuple(_surface(top, t, i)
                     for i, t in enumerate(_tables(top, doc, "surface", "[[surface]]")))
    if imports:  # glTF files' surfaces, camera, lights and animation (engine.scene.gltf_scene)
        from engine.scene.gltf_scene import apply_imports

        folder = base_dir if base_dir is not None else os.path.dirname(os.path.abspath(str(source)))
        camera, lights, surfaces, settings = apply_imports(
            top, imports, folder, camera=camera, camera_given="camera" in doc, lights=lights,
            surfaces=surfaces, settings=settings)
    # a guard band left out is resolved by Scene itself, as for Python scenes
    scene = Scene(camera=camera, lights=lights, surfaces=surfaces, source=str(source), format=fmt,
                  **settings)
    base = os.path.abspath(base_dir) if base_dir is not None else None
    return check_scene(scene, base)


def validate_scene(scene: Scene) -> Scene:
    """Apply the file format's checks to a Python-built scene.

    Messages name ``scene.source`` as the file.  Relative image paths are
    taken from the folder of ``scene.source`` (the working folder when it is
    ``"<python>"``).

    Returns
    -------
    Scene
        A normalised copy: floats, tuples, ``scale`` as a 3-tuple, image path
        absolute, keys sorted by time with ``"material.<field>"`` values flat.
    """
    return check_scene(scene)


# ---------------------------------------------------------------- tables

def _tables(where: Where, doc: Mapping, name: str, header: str) -> list:
    return v.array_of_tables(where, name, doc.get(name, []), header) if name in doc else []


def _keys(where: Where, t: Mapping, header: str) -> tuple[Key, ...]:
    # a key's own fields are its time and ease; the rest are the fields it sets
    if "keys" not in t:
        return ()
    keys = []
    for i, k in enumerate(v.array_of_tables(where, "keys", t["keys"], header)):
        v.required(where, k, ("time",), prefix=f"keys[{i}].")
        values = {f: x for f, x in k.items() if f not in ("time", "ease")}
        keys.append(Key(time=k["time"], values=values, ease=k.get("ease", "linear")))
    return tuple(keys)


def _settings(where: Where, t: Any, base_dir) -> dict:
    v.table(where.at(""), "scene", t)
    v.no_unknown_keys(where, t, children("scene"))
    out = {k: x for k, x in t.items() if k != "environment"}
    if "environment" in t:
        env = v.table(where, "environment", t["environment"])
        v.required(where, env, required_keys("scene", "environment."), prefix="environment.")
        kind = FIELDS["scene"]["environment.kind"].check(where, "environment.kind", env["kind"])
        v.no_unknown_keys(where, env, children("scene", "environment.", kind), prefix="environment.",
                          note=f' for kind "{kind}"')
        v.required(where, env, required_keys("scene", "environment.", kind), prefix="environment.")
        out["environment"] = Environment(**env)
    return out


def _camera(where: Where, t: Any) -> Camera:
    v.table(where.at(""), "camera", t)
    v.no_unknown_keys(where, t, children("camera"))
    fields = {k: x for k, x in t.items() if k != "keys"}
    return Camera(**fields, keys=_keys(where, t, "[[camera.keys]]"))


def _light(where: Where, t: Mapping) -> Light:
    v.no_unknown_keys(where, t, children("light"))
    v.required(where, t, required_keys("light"))
    kind = FIELDS["light"]["kind"].check(where, "kind", t["kind"])
    v.required(where, t, required_keys("light", "", kind))
    fields = {k: x for k, x in t.items() if k != "keys"}
    return Light(**fields, keys=_keys(where, t, "[[light.keys]]"))


def _surface(top: Where, t: Mapping, index: int) -> Surface:
    sid = t.get("id")
    where = top.at(f'surface "{sid}"' if isinstance(sid, str) and sid else f"surface {index + 1}")
    v.required(where, t, required_keys("surface"))
    FIELDS["surface"]["id"].check(where, "id", sid)
    kind = FIELDS["surface"]["kind"].check(where, "kind", t["kind"])
    # the table's keys every surface has go to Surface's attributes, the rest
    # is the kind's geometry (validation names what does not belong there)
    every = _EVERY_SURFACE
    common = {k: t[k] for k in SURFACE_COMMON if k in t}
    geometry = {k: x for k, x in t.items() if k not in every}
    material = _material(where, t["material"]) if "material" in t else Material()
    return Surface(id=sid, kind=kind, geometry=geometry, material=material,
                   keys=_keys(where, t, "[[surface.keys]]"), **common)


def _material(where: Where, t: Any) -> Material:
    v.table(where, "material", t)
    v.no_unknown_keys(where, t, children("surface", "material."), prefix="material.")
    fields = {k: x for k, x in t.items() if k not in ("checker", "texture")}
    if "checker" in t:
        ck = v.table(where, "material.checker", t["checker"])
        v.no_unknown_keys(where, ck, children("surface", "material.checker."),
                          prefix="material.checker.")
        fields["checker"] = Checker(**ck)
    if "texture" in t:
        tx = v.table(where, "material.texture", t["texture"])
        v.no_unknown_keys(where, tx, children("surface", "material.texture."),
                          prefix="material.texture.")
        v.required(where, tx, required_keys("surface", "material.texture."), prefix="material.texture.")
        fields["texture"] = Texture(**tx)
    return Material(**fields)
