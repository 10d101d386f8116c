"""glTF 2.0 import (engine/scene/gltf.py, engine/scene/gltf_scene.py; docs/scene-format.md
"glTF 2.0 files").

What each test compares with:

- accessors, strips and fans: the bytes the test itself packed and the
  triangle lists glTF 2.0 section 3.7.2.1 writes;
- the same geometry and materials as a TOML scene with PLY and PNG files,
  written by the test from the format's mapping rules: the same model, the
  same triangles and texels from the other readers, the same image bit for bit;
- animation: slerp, step and Hermite values computed here from their
  definitions (numpy), the parents' products as 4 x 4 matrices;
- bad files: one line, exit status 2, nothing written (the command line);
- ``[[import]]``: the placed triangles against the import's transform applied
  by matrices to the file's.
"""

from __future__ import annotations

import math
import os
import struct
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from anim.cli import main
from anim.driver import Driver
from anim.sceneio import load
from anim.timeline import Timeline
from engine.kinds.mesh import triangles as placed_mesh
from engine.kinds.meshfile import read_mesh
from engine.render import Renderer
from engine.scene.checks import SceneError
from engine.scene.gltf import GltfError, GltfWarning, read_gltf
from engine.scene.gltf_scene import import_gltf
from engine.scene.loader import load_scene
from scenes.gltf.make_gltf import BYTE, SHORT, UBYTE, USHORT, Builder, gem_facets, png_bytes, quad, quat, tiles
from scenes.meshes.make_meshes import write_ply

SIZE = (64, 48)


def _rot(q) -> np.ndarray:
    """The rotation matrix of a quaternion (x, y, z, w), from its definition (unit first)."""
    x, y, z, w = np.asarray(q, np.float64) / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def _trs(t, q, s) -> np.ndarray:
    m = np.eye(4)
    m[:3, :3] = _rot(q) * np.asarray(s, np.float64)[None, :]
    m[:3, 3] = t
    return m


def _f32(x) -> np.ndarray:
    """Values as a glTF file stores them (float32), back as float64."""
    return np.asarray(x, np.float32).astype(np.float64)


def _box_prim(b: Builder, material=None, size=0.6):
    from scenes.gltf.make_gltf import box

    pos, nrm, uv, tris = box((size, size, size))
    return b.primitive(pos, tris, normals=nrm, uv=uv, material=material)


# ---------------------------------------------------------------- decoding


def test_accessors_strided_normalised_and_sparse(tmp_path):
    b = Builder()
    vec = np.arange(12, dtype=np.float32).reshape(4, 3) * 0.5
    strided = b.add_accessor(vec, stride=20)  # 12 bytes of data every 20
    ub = b.add_accessor(np.array([[0, 255], [51, 102]]), UBYTE, normalized=True)
    sb = b.add_accessor(np.array([[-128, 127], [-127, 0]]), BYTE, normalized=True)
    us = b.add_accessor(np.array([[65535], [13107]]), USHORT, normalized=True)
    ss = b.add_accessor(np.array([[-32768], [16383]]), SHORT, normalized=True)
    plain = b.add_accessor(np.array([[3], [65000]]), USHORT)  # not normalised: the integers themselves
    sparse = b.add_accessor(vec, sparse=([1, 3], [[9.0, 9.0, 9.0], [-1.0, -2.0, -3.0]]))
    zeros = b.add_accessor(np.zeros((5, 2), np.float32), sparse=([4], [[7.0, 8.0]]), view=False)
    b.add_node("n", mesh=b.add_mesh([_box_prim(b)]))
    a = read_gltf(b.save(tmp_path / "a.glb"))
    np.testing.assert_array_equal(a.accessor(strided), vec)
    np.testing.assert_array_equal(a.accessor(ub), [[0.0, 1.0], [0.2, 0.4]])
    np.testing.assert_array_equal(a.accessor(sb), [[-1.0, 1.0], [-1.0, 0.0]])  # max(c / 127, -1)
    np.testing.assert_array_equal(a.accessor(us), [[1.0], [0.2]])
    np.testing.assert_array_equal(a.accessor(ss), [[-1.0], [16383 / 32767]])
    np.testing.assert_array_equal(a.accessor(plain), [[3.0], [65000.0]])
    expect = vec.astype(np.float64)
    expect[1], expect[3] = 9.0, (-1.0, -2.0, -3.0)
    np.testing.assert_array_equal(a.accessor(sparse), expect)
    np.testing.assert_array_equal(a.accessor(zeros), [[0, 0]] * 4 + [[7.0, 8.0]])


def test_strips_and_fans_are_triangles(tmp_path):
    b = Builder()
    pos = [(0, 0, 0), (1, 0, 0), (0, 1, 0), (1, 1, 0), (0, 2, 0)]
    b.add_node("list", mesh=b.add_mesh([b.primitive(pos, [0, 1, 2, 2, 1, 3])]))
    b.add_node("strip", mesh=b.add_mesh([b.primitive(pos, mode=5)]))  # not indexed
    b.add_node("fan", mesh=b.add_mesh([b.primitive(pos, [4, 0, 1, 3], mode=6)]))
    a = read_gltf(b.save(tmp_path / "s.glb"))
    # glTF 2.0 section 3.7.2.1: strip p_i = (i, i + 1 + i % 2, i + 2 - i % 2), fan p_i = (i + 1, i + 2, 0)
    assert a.primitive(0, 0).faces.tolist() == [[0, 1, 2], [2, 1, 3]]
    assert a.primitive(1, 0).faces.tolist() == [[0, 1, 2], [1, 3, 2], [2, 3, 4]]
    assert a.primitive(2, 0).faces.tolist() == [[0, 1, 4], [1, 3, 4]]


def test_gltf_bin_and_data_uri_read_as_glb(tmp_path):
    """One document saved three ways, and its image as a file beside it: the same meshes and texels."""
    png = png_bytes(tiles(16, 2))
    (tmp_path / "t.png").write_bytes(png)
    meshes, images = [], []
    for name, buffer, embed in (("a.glb", "auto", "view"), ("b.gltf", "bin", "file"), ("c.gltf", "data", "data")):
        b = Builder()
        b.add_image(png, embed=embed, uri="t.png")
        b.add_node("box", mesh=b.add_mesh([_box_prim(b)]))
        a = read_gltf(b.save(tmp_path / name, buffer))
        meshes.append(a.primitive(0, 0))
        images.append(a.image(0))
    assert (tmp_path / "b.bin").is_file()
    for m, im in zip(meshes[1:], images[1:]):
        for x, y in zip(m, meshes[0]):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(im, images[0])
    np.testing.assert_array_equal(images[0] * 255.0, tiles(16, 2))


def test_asset_is_read_once(tmp_path, monkeypatch):
    b = Builder()
    b.add_node("box", mesh=b.add_mesh([_box_prim(b)]))
    path = b.save(tmp_path / "once.gltf", "bin")
    scene = load(path).with_size(*SIZE)
    opened = []
    monkeypatch.setattr("builtins.open", _counting(open, opened))
    load(path)
    read_mesh(path, (0, 0))
    placed_mesh(scene.surfaces[0])
    assert opened == []


def _touch(path: Path, data: bytes) -> None:
    """Rewrite ``path`` with ``data``, its mtime a second later (a file system's clock may not
    tick between two writes of a test; an editor's writes are seconds apart)."""
    before = path.stat().st_mtime_ns
    path.write_bytes(data)
    os.utime(path, ns=(before + 10**9, before + 10**9))


def test_a_changed_bin_or_image_beside_an_unchanged_gltf_is_read_again(tmp_path):
    """A .gltf's .bin and image files are part of what its caches are keyed by; the preview
    watches them (anim.preview.session.named_files)."""
    from anim.preview.session import named_files
    from engine.kinds.meshfile import object_arrays

    png = png_bytes(tiles(16, 2))
    (tmp_path / "t.png").write_bytes(png)
    b = Builder()
    b.add_image(png, embed="file", uri="t.png")
    b.add_node("box", mesh=b.add_mesh([_box_prim(b)]))
    path = b.save(tmp_path / "m.gltf", "bin")
    first = read_mesh(path, (0, 0)).positions.copy()
    arrays = object_arrays(path, True, (0, 0))[0].copy()
    np.testing.assert_array_equal(read_gltf(path).image(0) * 255.0, tiles(16, 2))
    assert {str(tmp_path / "m.bin"), str(tmp_path / "t.png")} <= set(named_files(load(path)))
    # the same layout with a box half the size, written over m.bin alone
    (tmp_path / "o").mkdir()
    other = Builder()
    other.add_image(png, embed="file", uri="t.png")
    other.add_node("box", mesh=other.add_mesh([_box_prim(other, size=0.3)]))
    other.save(tmp_path / "o" / "m.gltf", "bin")
    gltf_bytes = Path(path).read_bytes()
    _touch(tmp_path / "m.bin", (tmp_path / "o" / "m.bin").read_bytes())
    assert Path(path).read_bytes() == gltf_bytes
    np.testing.assert_allclose(read_mesh(path, (0, 0)).positions, 0.5 * first, rtol=1e-6)
    np.testing.assert_allclose(object_arrays(path, True, (0, 0))[0], 0.5 * arrays, rtol=1e-6)
    _touch(tmp_path / "t.png", png_bytes(tiles(16, 4)))
    np.testing.assert_array_equal(read_gltf(path).image(0) * 255.0, tiles(16, 4))


def _counting(real, log):
    def wrapper(file, *args, **kw):
        log.append(file)
        return real(file, *args, **kw)
    return wrapper


# ---------------------------------------------------------------- glTF against TOML + PLY

YFOV = 0.7
ROUGH = 0.3


def _twin(tmp_path) -> tuple[Path, Path]:
    """One scene written twice: as ``model.glb`` and as ``model.toml`` with PLY and PNG
    files, the TOML's values taken from docs/scene-format.md's mapping rules (a glTF
    file alone takes format 2's defaults, so the TOML is format 2)."""
    png = png_bytes(tiles(32, 4))
    (tmp_path / "tiles.png").write_bytes(png)
    b = Builder()
    floor_mat = b.add_material("floor", color=(0.9, 0.8, 0.7, 1.0), roughness=1.0,
                               texture=b.add_texture(b.add_image(png)))
    glass = b.add_material("glass", roughness=ROUGH, extensions={
        "KHR_materials_transmission": {"transmissionFactor": 0.9},
        "KHR_materials_ior": {"ior": 1.6},
        "KHR_materials_volume": {"thicknessFactor": 0.5, "attenuationColor": [0.8, 0.9, 0.95],
                                 "attenuationDistance": 2.0}})
    metal = b.add_material("metal", color=(0.7, 0.7, 0.75, 1.0), metallic=0.8, roughness=0.05)
    floor = quad((-3.0, 0.0, 3.0), (6.0, 0.0, 0.0), (0.0, 0.0, -6.0), cells=(2, 2))
    gem = gem_facets()
    b.add_node("floor", mesh=b.add_mesh([b.primitive(floor[0], floor[3], normals=floor[1], uv=floor[2],
                                                     material=floor_mat)]))
    q, t, s = quat((0.3, 1.0, 0.2), 33.0), (0.2, 0.7, -0.1), (0.8, 0.7, 0.9)
    b.add_node("gem", mesh=b.add_mesh([b.primitive(gem[0], gem[2], normals=gem[1], material=glass)]),
               translation=t, rotation=q, scale=s)
    b.add_node("cube", mesh=b.add_mesh([_box_prim(b, metal, 0.5)]), translation=(-1.2, 0.25, -0.8))
    b.add_node("lamp", light=b.add_light("point", color=(1.0, 0.9, 0.8), intensity=400.0), translation=(1.0, 3.0, 2.0))
    b.add_node("cam", camera=b.add_camera(YFOV, aspect=4.0 / 3.0), translation=(0.0, 1.2, 4.0))
    glb = b.save(tmp_path / "model.glb")

    from scenes.gltf.make_gltf import box

    cube = box((0.5, 0.5, 0.5))
    for name, (pos, nrm, uv, tris) in (("floor", floor), ("gem", (gem[0], gem[1], None, gem[2])), ("cube", cube)):
        uv_format = None if uv is None else np.column_stack([_f32(uv)[:, 0], 1.0 - _f32(uv)[:, 1]])
        write_ply(tmp_path / f"{name}.ply", _f32(pos), tris.tolist(), normals=_f32(nrm), uv=uv_format)
    r = ROUGH
    fov = math.degrees(2.0 * math.atan(4.0 / 3.0 * math.tan(YFOV / 2.0)))
    # material factors, node transforms, camera and light are JSON numbers: exact
    absorption = [-math.log(c) / 2.0 for c in (0.8, 0.9, 0.95)]
    vec = lambda v: "[" + ", ".join(repr(float(x)) for x in v) + "]"  # noqa: E731
    toml = f"""
format = 2
[scene]
name = "model"
[camera]
eye = [0.0, 1.2, 4.0]
look_at = [0.0, 1.2, 3.0]
fov = {fov!r}
width = 640
height = 480
[[light]]
kind = "point"
position = [1.0, 3.0, 2.0]
color = [1.0, 0.9, 0.8]
intensity = {400.0 / 683.0!r}
falloff = "inverse_square"
[[surface]]
id = "model/floor/0"
kind = "mesh"
path = "floor.ply"
[surface.material]
color = [0.9, 0.8, 0.7]
shading = "lambert"
texture = {{ path = "tiles.png", colorspace = "srgb", factor = [0.9, 0.8, 0.7] }}
[[surface]]
id = "model/gem/0"
kind = "mesh"
path = "gem.ply"
scale = {vec(s)}
quaternion = {vec(q)}
translate = {vec(t)}
[surface.material]
opacity = {1.0 - 0.9!r}
fresnel = true
ior = 1.6
absorption = {vec(absorption)}
shininess = {2.0 / r ** 4 - 2.0!r}
specular = {0.5 * (1.0 - r)!r}
[[surface]]
id = "model/cube/0"
kind = "mesh"
path = "cube.ply"
translate = [-1.2, 0.25, -0.8]
[surface.material]
color = [0.7, 0.7, 0.75]
mirror = 0.8
shininess = 1024.0
specular = {0.5 * (1.0 - 0.05)!r}
"""
    (tmp_path / "model.toml").write_text(toml)
    return glb, tmp_path / "model.toml"


def test_gltf_renders_as_the_same_toml_and_ply(tmp_path):
    """The glTF file and its TOML + PLY + PNG twin: the same model, the same
    triangles and texels through different readers, the same image bit for bit."""
    glb, toml = _twin(tmp_path)
    a, b = load(glb), load_scene(toml)
    assert len(a.surfaces) == len(b.surfaces) == 3
    for x, y in zip(a.surfaces, b.surfaces):
        assert x.id == y.id and x.material == replace(y.material, texture=x.material.texture)
        assert (x.scale, x.quaternion, x.translate, x.rotate) == (y.scale, y.quaternion, y.translate, y.rotate)
        for p, q in zip(placed_mesh(x), placed_mesh(y)):
            np.testing.assert_array_equal(p, q)
    tex_a, tex_b = a.surfaces[0].material.texture, b.surfaces[0].material.texture
    assert (tex_a.image, tex_a.colorspace, tex_a.factor) == (0, "srgb", tex_b.factor) and tex_b.image is None
    assert a.camera == b.camera and a.lights == b.lights
    size = dict(width=SIZE[0], height=SIZE[1])
    image_a = Renderer(replace(a, camera=replace(a.camera, **size))).render()
    image_b = Renderer(replace(b, camera=replace(b.camera, **size))).render()
    assert np.array_equal(image_a, image_b)
    from engine.color import display

    assert a.view == "srgb" and display(image_a, a.view, a.exposure).std() > 0.02  # a picture, not a blank


# ---------------------------------------------------------------- animation

T_KEYS = [0.0, 1.0, 2.5]
Q_KEYS = [quat((0, 1, 0), 0.0), quat((0, 1, 0), 100.0), quat((0.2, 1, 0), 300.0)]
P_KEYS = [(0.0, 0.0, 0.0), (1.0, 0.5, 0.0), (0.5, 0.0, -1.0)]
TANGENTS = [((0.0, 0.0, 0.0), (0.5, 0.0, 0.0)), ((0.0, 1.0, 0.0), (0.0, 1.0, 0.0)),
            ((-1.0, 0.0, 0.0), (0.0, 0.0, 0.0))]  # (in, out) per key
S_KEYS = [(1.0, 1.0, 1.0), (1.5, 1.5, 1.5), (0.8, 0.8, 0.8)]


def _animated(tmp_path) -> Path:
    b = Builder()
    child = b.add_node("child", mesh=b.add_mesh([_box_prim(b, size=0.2)]), translation=(0.0, 0.6, 0.3),
                       rotation=quat((1, 0, 0), 30.0))
    parent = b.add_node("parent", mesh=b.add_mesh([_box_prim(b)]), children=[child])
    b.add_node("ground", mesh=b.add_mesh([_box_prim(b, size=2.0)]), translation=(0.0, -1.5, 0.0))
    cam = b.add_node("cam", camera=b.add_camera(0.8), translation=(0.0, 0.5, 5.0))
    cubic = [row for (a, o), v in zip(TANGENTS, P_KEYS) for row in (a, v, o)]
    b.add_animation([(parent, "rotation", T_KEYS, Q_KEYS, "LINEAR"),
                     (parent, "translation", T_KEYS, cubic, "CUBICSPLINE"),
                     (parent, "scale", T_KEYS, S_KEYS, "STEP"),
                     (cam, "translation", [0.0, 2.0], [(0.0, 0.5, 5.0), (1.0, 1.0, 4.0)], "LINEAR")], "move")
    return b.save(tmp_path / "anim.glb")


def _slerp(q0, q1, s):
    """Spherical linear interpolation from its definition, on the shorter arc."""
    a = np.asarray(q0, np.float64) / np.linalg.norm(q0)
    b = np.asarray(q1, np.float64) / np.linalg.norm(q1)
    if a @ b < 0:
        b = -b
    theta = math.acos(min(1.0, a @ b))
    return (math.sin((1 - s) * theta) * a + math.sin(s * theta) * b) / math.sin(theta)


def _hermite(t):
    """glTF's cubic spline (appendix C) between the keys around t, written out here."""
    k = max(i for i in range(len(T_KEYS)) if T_KEYS[i] <= t)
    if k == len(T_KEYS) - 1:
        return _f32(P_KEYS[k])
    td = T_KEYS[k + 1] - T_KEYS[k]
    s = (t - T_KEYS[k]) / td
    v0, v1 = _f32(P_KEYS[k]), _f32(P_KEYS[k + 1])
    b0, a1 = _f32(TANGENTS[k][1]), _f32(TANGENTS[k + 1][0])
    return ((2 * s ** 3 - 3 * s ** 2 + 1) * v0 + td * (s ** 3 - 2 * s ** 2 + s) * b0
            + (-2 * s ** 3 + 3 * s ** 2) * v1 + td * (s ** 3 - s ** 2) * a1)


def _expected_parent(t):
    """(translation, rotation matrix, scale) of the parent at time t, from the definitions."""
    k = max(i for i in range(len(T_KEYS)) if T_KEYS[i] <= t)
    if t >= T_KEYS[-1]:
        q = _f32(Q_KEYS[-1])
    else:
        s = (t - T_KEYS[k]) / (T_KEYS[k + 1] - T_KEYS[k])
        q = _f32(Q_KEYS[k]) if s == 0 else _slerp(_f32(Q_KEYS[k]), _f32(Q_KEYS[k + 1]), s)
    return _hermite(t), _rot(q), _f32(S_KEYS[k])  # scale: STEP holds the key at or before t


@pytest.mark.parametrize("t", [0.0, 0.4, 1.0, 1.7, 2.5, 3.5])
def test_node_transforms_equal_an_independent_evaluation(tmp_path, t):
    scene = load(_animated(tmp_path))
    assert scene.duration == 2.5  # the last key time
    state = Timeline(scene).at(t)
    parent, child = state.surfaces[0], state.surfaces[1]
    pt, pr, ps = _expected_parent(t)
    np.testing.assert_allclose(parent.translate, pt, rtol=0, atol=1e-12)
    np.testing.assert_allclose(_rot(parent.quaternion), pr, rtol=0, atol=1e-12)
    np.testing.assert_allclose(parent.scale, ps, rtol=0, atol=0)
    # the child: the parent's matrix times its own
    world = np.eye(4)
    world[:3, :3], world[:3, 3] = pr * ps[None, :], pt
    world = world @ _trs((0.0, 0.6, 0.3), quat((1, 0, 0), 30.0), (1, 1, 1))  # JSON numbers: exact
    np.testing.assert_allclose(child.translate, world[:3, 3], rtol=0, atol=1e-12)
    np.testing.assert_allclose(_rot(child.quaternion) * np.asarray(child.scale)[None, :], world[:3, :3],
                               rtol=0, atol=1e-12)
    # the camera moves linearly along its keys, and holds after them
    s = min(t / 2.0, 1.0)
    eye = (1 - s) * _f32((0.0, 0.5, 5.0)) + s * _f32((1.0, 1.0, 4.0))
    np.testing.assert_allclose(state.camera.eye, eye, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.subtract(state.camera.look_at, state.camera.eye), (0, 0, -1), atol=1e-12)


def test_slerp_takes_the_shorter_arc(tmp_path):
    """Keys q and -q' (the same rotation as q'): halfway is the short way round."""
    b = Builder()
    node = b.add_node("n", mesh=b.add_mesh([_box_prim(b)]))
    q0, q1 = quat((0, 0, 1), 10.0), tuple(-c for c in quat((0, 0, 1), 50.0))
    b.add_animation([(node, "rotation", [0.0, 1.0], [q0, q1], "LINEAR")])
    state = Timeline(load(b.save(tmp_path / "arc.glb"))).at(0.5)
    np.testing.assert_allclose(_rot(state.surfaces[0].quaternion), _rot(quat((0, 0, 1), 30.0)), atol=1e-6)


def test_toml_quaternion_keys_slerp(tmp_path):
    (tmp_path / "q.toml").write_text(f"""
format = 1
[[surface]]
id = "b"
kind = "box"
center = [0.0, 0.0, -3.0]
size = [1.0, 1.0, 1.0]
quaternion = {list(quat((0, 1, 0), 0.0))}
[[surface.keys]]
time = 2.0
quaternion = {list(quat((1, 1, 0), 170.0))}
""")
    scene = load_scene(tmp_path / "q.toml")
    for t in (0.0, 0.5, 1.3, 2.0, 3.0):
        got = Timeline(scene).at(t).surfaces[0].quaternion
        s = min(t / 2.0, 1.0)
        want = _slerp(quat((0, 1, 0), 0.0), quat((1, 1, 0), 170.0), s) if 0 < s < 1 else \
            (quat((0, 1, 0), 0.0) if s == 0 else quat((1, 1, 0), 170.0))
        np.testing.assert_allclose(got, want, atol=1e-12)


def test_animated_node_is_replaced_incrementally_and_equals_full_rebuilds(tmp_path):
    scene = load(_animated(tmp_path)).with_size(*SIZE)
    inc, full = Driver(scene), Driver(scene, full=True)
    for k in (0, 1, 48, 49, 50, 55, 59):
        a, stats = inc.render(k)
        b, _ = full.render(k)
        assert np.array_equal(a, b), k
        if k in (49, 50, 55):  # the camera has stopped (at 2 s); parent and child move, the ground does not
            assert not stats.rebuilt and set(stats.retessellated) <= {"anim/parent/0", "anim/child/0"}
    assert inc.renderer.store.digest() == full.renderer.store.digest()


# ---------------------------------------------------------------- bad files


def _good(tmp_path, name="m.glb", **kw) -> Path:
    b = Builder()
    b.add_node("box", mesh=b.add_mesh([_box_prim(b)]))
    return b.save(tmp_path / name, **kw)


def _truncated(tmp_path):
    path = _good(tmp_path)
    path.write_bytes(path.read_bytes()[:-100])
    return path, "m.glb: is truncated"


def _missing_bin(tmp_path):
    path = _good(tmp_path, "m.gltf", buffer="bin")
    path.with_suffix(".bin").unlink()
    return path, 'm.gltf: buffer 0: file "m.bin" not found'


def _not_gltf2(tmp_path):
    path = tmp_path / "m.gltf"
    path.write_text('{"asset": {"version": "1.0"}, "meshes": []}')
    return path, 'm.gltf: is not glTF 2.0: asset.version is "1.0"'


def _not_gltf_json(tmp_path):
    path = tmp_path / "m.gltf"
    path.write_text('{"scenes": [], "nodes": [}')
    return path, "m.gltf: is not glTF 2.0: not JSON"


def _points(tmp_path):
    b = Builder()
    b.add_node("dots", mesh=b.add_mesh([b.primitive([(0, 0, 0), (1, 0, 0), (0, 1, 0)], mode=0)]))
    return b.save(tmp_path / "m.glb"), "m.glb: mesh 0 primitive 0 is points (mode 0), not triangles"


def _out_of_range(tmp_path):
    b = Builder()
    b.add_node("box", mesh=b.add_mesh([_box_prim(b)]))
    b.doc.accessors[0].count += 5  # POSITION: more elements than its view holds
    return b.save(tmp_path / "m.glb"), "m.glb: accessor 0 is out of range"


def _bad_index(tmp_path):
    b = Builder()
    b.add_node("tri", mesh=b.add_mesh([b.primitive([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [0, 1, 7])]))
    return b.save(tmp_path / "m.glb"), "m.glb: mesh 0 primitive 0: an index is 7, but its vertices are 0 to 2"


def _nan(tmp_path):
    b = Builder()
    b.add_node("tri", mesh=b.add_mesh([b.primitive([(0, 0, 0), (math.nan, 0, 0), (0, 1, 0)])]))
    b.doc.accessors[0].min = b.doc.accessors[0].max = None  # JSON has no nan
    return b.save(tmp_path / "m.glb"), "m.glb: mesh 0 primitive 0 has a non-finite position: vertex 1"


def _bad_image(tmp_path):
    b = Builder()
    mat = b.add_material("m", texture=b.add_texture(b.add_image(b"\x89PNG this is no picture")))
    b.add_node("box", mesh=b.add_mesh([_box_prim(b, mat)]))
    return b.save(tmp_path / "m.glb"), "m.glb: image 0 cannot be decoded as an image"


def _orthographic(tmp_path):
    b = Builder()
    b.add_node("box", mesh=b.add_mesh([_box_prim(b)]))
    b.add_node("cam", camera=b.add_camera(0.5, orthographic=True), translation=(0, 0, 3))
    return b.save(tmp_path / "m.glb"), "m.glb: camera 0 is orthographic"


BAD = [_truncated, _missing_bin, _not_gltf2, _not_gltf_json, _points, _out_of_range, _bad_index, _nan,
       _bad_image, _orthographic]


@pytest.mark.parametrize("make", BAD, ids=[f.__name__.strip("_") for f in BAD])
def test_bad_file_is_one_line_and_exit_2(tmp_path, capsys, make):
    path, fragment = make(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    rc = main(["render", str(path), "-o", str(out / "x.png")])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    assert fragment in err, err
    assert list(out.iterdir()) == []


def test_bad_import_names_the_scene_and_the_file(tmp_path):
    path, fragment = _points(tmp_path)
    (tmp_path / "s.toml").write_text(f'format = 1\n[[import]]\npath = "{path.name}"\n')
    with pytest.raises(SceneError) as info:
        load_scene(tmp_path / "s.toml")
    assert str(info.value).startswith("s.toml: import 1: " + fragment)


@pytest.mark.parametrize("table, message", [
    ('path = "nope.glb"', 'import 1: path must name an existing glTF file, got "nope.glb"'),
    ('path = "m.ply"', 'import 1: path must name a glTF file (.gltf or .glb), got "m.ply"'),
    ('path = "m.glb"\nscale = [1.0, 2.0, 1.0]', "import 1: scale must be one number"),
    ('path = "m.glb"\nanimation = "walk"', 'm.glb: has no animation named "walk"'),
    ('path = "m.glb"\ncolour = 1', 'import 1: unknown key "colour"'),
])
def test_import_mistakes(tmp_path, table, message):
    _good(tmp_path)
    (tmp_path / "s.toml").write_text(f"format = 1\n[[import]]\n{table}\n")
    with pytest.raises(SceneError, match=None) as info:
        load_scene(tmp_path / "s.toml")
    assert message in str(info.value)


# ---------------------------------------------------------------- [[import]] and warnings


def test_import_with_prefix_and_transform_beside_toml_surfaces(tmp_path):
    glb = _animated(tmp_path)
    (tmp_path / "s.toml").write_text("""
format = 1
[camera]
eye = [0.0, 2.0, 6.0]
look_at = [0.0, 0.0, 0.0]
width = 64
height = 48
[[surface]]
id = "ball"
kind = "sphere"
center = [2.0, 0.0, 0.0]
radius = 0.5
[[import]]
path = "anim.glb"
id = "toy"
scale = 0.5
rotate = [0.0, 90.0, 0.0]
translate = [1.0, 0.0, -2.0]
pivot = [0.0, 1.0, 0.0]
""")
    scene = load_scene(tmp_path / "s.toml")
    assert [s.id for s in scene.surfaces] == ["ball", "toy/parent/0", "toy/child/0", "toy/ground/0"]
    assert scene.camera.eye == (0.0, 2.0, 6.0)  # the TOML has a camera: the file's is not taken
    assert scene.duration == 2.5
    mover = Timeline(scene).at(0.4).surfaces[2]  # the child, under its animated parent
    own = load(glb)
    node = Timeline(own).at(0.4).surfaces[1]
    # the import's transform as a matrix: pivot + R (s P - pivot) + translate
    from engine.kinds.surfaces import rotation_matrix

    place = np.eye(4)
    place[:3, :3] = 0.5 * rotation_matrix((0.0, 90.0, 0.0))
    place[:3, 3] = np.array([0.0, 1.0, 0.0]) - rotation_matrix((0.0, 90.0, 0.0)) @ np.array([0.0, 1.0, 0.0]) \
        + np.array([1.0, 0.0, -2.0])
    p = placed_mesh(node).pos
    np.testing.assert_allclose(placed_mesh(mover).pos, p @ place[:3, :3].T + place[:3, 3], atol=1e-12)
    image, _ = Driver(scene).render(10)
    assert np.isfinite(image).all() and image.std() > 0.01


def test_import_takes_the_camera_where_asked(tmp_path):
    _animated(tmp_path)
    (tmp_path / "s.toml").write_text('format = 1\n[camera]\nwidth = 80\nheight = 40\n'
                                     '[[import]]\npath = "anim.glb"\ncamera = true\n')
    cam = load_scene(tmp_path / "s.toml").camera
    assert (cam.width, cam.height, cam.eye) == (80, 40, (0.0, 0.5, 5.0))
    assert cam.fov == pytest.approx(math.degrees(2 * math.atan(2.0 * math.tan(0.4))))
    (tmp_path / "t.toml").write_text('format = 1\n[[import]]\npath = "anim.glb"\n')
    cam = load_scene(tmp_path / "t.toml").camera  # no [camera]: the file's, 4:3 at width 640
    assert (cam.width, cam.height) == (640, 480) and "eye" in cam.animators


def test_unsupported_features_warn_once_each(tmp_path):
    b = Builder()
    shiny = b.add_material("a", metallic=1.0, roughness=0.5, extensions={"KHR_materials_clearcoat": {}})
    masked = b.add_material("b", alpha_mode="MASK")
    b.doc.materials[masked].emissiveFactor = [1.0, 0.0, 0.0]
    b.add_node("x", mesh=b.add_mesh([_box_prim(b, shiny), _box_prim(b, masked)]))
    b.add_node("y", mesh=b.add_mesh([_box_prim(b, shiny)]))
    b.add_node("s", light=b.add_light("spot"))
    path = b.save(tmp_path / "w.glb")
    with pytest.warns(GltfWarning) as caught:
        scene = load(path)
    messages = [str(w.message) for w in caught]
    assert all(m.startswith("w.glb: ") for m in messages)
    for feature in ("clearcoat", "roughness blur", "alphaMode MASK", "emission", "spot lights"):
        assert sum(feature in m for m in messages) == 1, (feature, messages)
    assert scene.lights[0].kind == "point" and scene.lights[0].falloff == "inverse_square"
    assert scene.surfaces[1].material.opacity == 1.0  # MASK: opaque


def test_duplicate_node_names_use_indices_and_orders_depth_first(tmp_path):
    b = Builder()
    leaf = b.add_node("twin", mesh=b.add_mesh([_box_prim(b), _box_prim(b)]))
    b.add_node("root", mesh=b.add_mesh([_box_prim(b)]), children=[leaf])
    b.add_node("twin", mesh=b.add_mesh([_box_prim(b)]), translation=(1, 0, 0))
    b.add_node(None, mesh=b.add_mesh([_box_prim(b)]), translation=(2, 0, 0))
    ids = [s.id for s in import_gltf(b.save(tmp_path / "d.glb")).surfaces]
    assert ids == ["d/root/0", "d/0/0", "d/0/1", "d/2/0", "d/3/0"]


def test_gltf_textures_are_srgb_times_the_base_colour(tmp_path):
    b = Builder()
    mat = b.add_material("t", color=(0.5, 1.0, 0.25, 1.0), texture=b.add_texture(b.add_image(png_bytes(tiles(8, 2)))))
    b.add_node("box", mesh=b.add_mesh([_box_prim(b, mat)]))
    scene = load(b.save(tmp_path / "t.glb"))
    tex = scene.surfaces[0].material.texture
    assert (tex.colorspace, tex.factor, tex.image) == ("srgb", (0.5, 1.0, 0.25), 0)
    from engine.trace.texture import texture_image, texture_key

    v = tiles(8, 2) / 255.0
    linear = np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)  # the sRGB standard's decoding
    np.testing.assert_allclose(texture_image(texture_key(tex)), linear * np.array([0.5, 1.0, 0.25]),
                               rtol=1e-5, atol=1e-7)


def test_glb_header_length_beyond_the_file(tmp_path):
    path = _good(tmp_path)
    data = bytearray(path.read_bytes())
    struct.pack_into("<I", data, 8, len(data) + 4)
    path.write_bytes(bytes(data))
    with pytest.raises(GltfError, match="is truncated: its header gives"):
        read_gltf(path)


def test_no_warning_for_a_plain_file(tmp_path):
    path = _good(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        load(path)


def test_frames_outputs_and_render_frame_on_a_gltf_scene(tmp_path, capsys):
    import anim
    from conftest import read_video

    path = _animated(tmp_path)
    out = tmp_path / "out"
    out.mkdir()
    assert main(["render", str(path), "-o", str(out / "a.mp4"), "-o", str(out / "f_####.png"),
                 "--frames", "40:44", "--size", "64x48", "--quiet"]) == 0
    meta, frames = read_video(out / "a.mp4")
    assert len(frames) == 4 and frames[0].shape == (48, 64, 3)
    assert sorted(p.name for p in out.glob("f_*.png")) == [f"f_{k:04d}.png" for k in range(40, 44)]
    frame = anim.render_frame(str(path), 42, size=SIZE)
    inc = [image for _, image, _ in Driver(load(path).with_size(*SIZE)).frames(40, 43)]
    assert np.array_equal(frame.image, inc[2])  # a full build of frame 42 equals the incremental one


# shown, not raised: the command line prints warnings itself (pytest's default turns them into errors)
@pytest.mark.filterwarnings("always::engine.scene.gltf.GltfWarning")
def test_command_line_prints_each_warning_as_one_line(tmp_path, capsys):
    b = Builder()
    b.add_node("box", mesh=b.add_mesh([_box_prim(b, b.add_material("m", alpha_mode="MASK"))]))
    b.add_node("s", light=b.add_light("spot"), translation=(0, 2, 2))
    b.add_node("cam", camera=b.add_camera(0.8), translation=(0, 0, 3))
    path = b.save(tmp_path / "w.glb")
    assert main(["render", str(path), "-o", str(tmp_path / "w.png"), "--size", "32x24", "--quiet"]) == 0
    err = capsys.readouterr().err.splitlines()
    assert "warning: w.glb: alphaMode MASK: not supported, treated as opaque" in err
    assert "warning: w.glb: spot lights: not supported, lit as point lights" in err
