"""Write the project's glTF 2.0 scenes (committed beside this script), with pygltflib.

    python -m scenes.gltf.make_gltf [FOLDER]

- ``gem.glb``: a glass gem (KHR_materials_transmission, KHR_materials_ior
  and KHR_materials_volume: clear, ior 1.7, a faint green attenuation) on a
  textured floor (a tile image embedded in the file, sRGB, as glTF's base
  colours are) before a plain wall, under a sun (KHR_lights_punctual,
  directional), seen by the file's perspective camera.
- ``turntable.glb``: an animated scene: a glass box on a stand that turns
  (rotation keys, LINEAR: spherical) and moves (translation keys,
  CUBICSPLINE with tangents), a child ball that steps up and down (STEP), and
  a camera that moves along keys, over a checker floor.

:class:`Builder` is the small writer both use (and the tests, for their
own files): accessors of any component type (normalised, strided, sparse),
meshes, nodes, materials, images, cameras, lights and animations, saved as
``.glb``, as ``.gltf`` with a ``.bin`` file, or as ``.gltf`` with a data URI.
The output depends on nothing but this script.
"""

from __future__ import annotations

import base64
import io
import math
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent

FLOAT, UBYTE, USHORT, UINT, BYTE, SHORT = 5126, 5121, 5123, 5125, 5120, 5122
_DTYPES = {FLOAT: "<f4", UBYTE: "<u1", USHORT: "<u2", UINT: "<u4", BYTE: "<i1", SHORT: "<i2"}
_TYPES = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}


class Builder:
    """A glTF 2.0 document and its one binary buffer, built up piece by piece.

    Every ``add_*`` method returns the new object's index.  Node 0.. are
    the scene's roots unless made children (``children=``) of another node.
    """

    def __init__(self, name: str | None = None, generator: str = "discrete-refraction scenes/gltf/make_gltf.py"):
        import pygltflib as g

        self.g = g
        self.doc = g.GLTF2(asset=g.Asset(version="2.0", generator=generator), scene=0,
                           scenes=[g.Scene(name=name, nodes=[])])
        self.blob = bytearray()
        self._children: set[int] = set()

    # -- binary data ----------------------------------------------------------
    def add_view(self, data: bytes, stride: int | None = None, target: int | None = None) -> int:
        self.blob += b"\0" * (-len(self.blob) % 4)
        self.doc.bufferViews.append(self.g.BufferView(buffer=0, byteOffset=len(self.blob), byteLength=len(data),
                                                      byteStride=stride, target=target))
        self.blob += data
        return len(self.doc.bufferViews) - 1

    def add_accessor(self, values, component: int = FLOAT, *, normalized: bool = False,
                     stride: int | None = None, target: int | None = None, bounds: bool = False,
                     sparse: tuple | None = None, view: bool = True) -> int:
        """An accessor of ``values`` (N, width) or (N,), stored as ``component``.

        ``stride``: bytes between elements (padding after each); ``sparse``:
        (indices, values) substituted into ``values`` (which may be None
        with ``view=False``: all zeros but those)."""
        arr = np.asarray(values)
        arr = arr.reshape(len(arr), -1) if arr.ndim != 1 else arr[:, None]
        count, width = arr.shape
        dtype = np.dtype(_DTYPES[component])
        acc = self.g.Accessor(componentType=component, count=count, type=_TYPES[width], normalized=normalized or None)
        if view:
            rows = arr.astype(dtype)
            element = dtype.itemsize * width
            if stride is not None and stride != element:
                raw = bytearray(stride * count)
                for k in range(count):
                    raw[k * stride:k * stride + element] = rows[k].tobytes()
                data = bytes(raw)
            else:
                data = rows.tobytes()
            acc.bufferView = self.add_view(data, stride, target)
            acc.byteOffset = 0
        if bounds:
            acc.min = [float(x) for x in arr.min(axis=0)]
            acc.max = [float(x) for x in arr.max(axis=0)]
        if sparse is not None:
            idx, vals = sparse
            vals = np.asarray(vals).reshape(len(idx), width).astype(dtype)
            acc.sparse = self.g.Sparse(
                count=len(idx),
                indices=self.g.AccessorSparseIndices(bufferView=self.add_view(np.asarray(idx, "<u2").tobytes()),
                                                     componentType=USHORT),
                values=self.g.AccessorSparseValues(bufferView=self.add_view(vals.tobytes())))
        self.doc.accessors.append(acc)
        return len(self.doc.accessors) - 1

    # -- meshes ---------------------------------------------------------------
    def primitive(self, positions, indices=None, *, normals=None, uv=None, material=None, mode=None,
                  index_component: int = UINT) -> "object":
        """A primitive (not yet in a mesh); ``uv`` as glTF writes it (v downwards)."""
        attrs = self.g.Attributes(POSITION=self.add_accessor(np.asarray(positions, np.float32), bounds=True))
        if normals is not None:
            attrs.NORMAL = self.add_accessor(np.asarray(normals, np.float32))
        if uv is not None:
            attrs.TEXCOORD_0 = self.add_accessor(np.asarray(uv, np.float32))
        prim = self.g.Primitive(attributes=attrs, material=material, mode=mode)
        if indices is not None:
            prim.indices = self.add_accessor(np.asarray(indices).reshape(-1), index_component)
        return prim

    def add_mesh(self, primitives, name: str | None = None) -> int:
        self.doc.meshes.append(self.g.Mesh(primitives=list(primitives), name=name))
        return len(self.doc.meshes) - 1

    def add_node(self, name: str | None = None, *, mesh=None, camera=None, light=None, translation=None,
                 rotation=None, scale=None, matrix=None, children=()) -> int:
        node = self.g.Node(name=name, mesh=mesh, camera=camera, children=list(children),
                           translation=_floats(translation), rotation=_floats(rotation), scale=_floats(scale),
                           matrix=_floats(matrix))
        if light is not None:
            node.extensions = {"KHR_lights_punctual": {"light": light}}
        self.doc.nodes.append(node)
        index = len(self.doc.nodes) - 1
        self._children.update(children)
        return index

    # -- materials, images ------------------------------------------------------
    def add_image(self, png: bytes, *, embed: str = "view", uri: str | None = None) -> int:
        """An image from PNG bytes: in a buffer view (``"view"``), as a data URI
        (``"data"``) or as the file ``uri`` (the caller writes it)."""
        im = self.g.Image(mimeType="image/png")
        if embed == "view":
            im.bufferView = self.add_view(png)
        elif embed == "data":
            im.uri = "data:image/png;base64," + base64.b64encode(png).decode("ascii")
        else:
            im.uri = uri
        self.doc.images.append(im)
        return len(self.doc.images) - 1

    def add_texture(self, image: int) -> int:
        self.doc.textures.append(self.g.Texture(source=image))
        return len(self.doc.textures) - 1

    def add_material(self, name: str | None = None, *, color=(1.0, 1.0, 1.0, 1.0), metallic=0.0, roughness=0.5,
                     texture: int | None = None, alpha_mode: str | None = None, extensions=None) -> int:
        pbr = self.g.PbrMetallicRoughness(baseColorFactor=[float(c) for c in color], metallicFactor=metallic,
                                          roughnessFactor=roughness)
        if texture is not None:
            pbr.baseColorTexture = self.g.TextureInfo(index=texture)
        mat = self.g.Material(name=name, pbrMetallicRoughness=pbr, alphaMode=alpha_mode)
        if extensions:
            mat.extensions = dict(extensions)
            self._uses(*extensions)
        self.doc.materials.append(mat)
        return len(self.doc.materials) - 1

    def _uses(self, *names):
        for n in names:
            if n not in self.doc.extensionsUsed:
                self.doc.extensionsUsed.append(n)

    # -- cameras, lights, animations --------------------------------------------
    def add_camera(self, yfov: float, aspect: float | None = None, znear: float = 0.05, *,
                   orthographic: bool = False) -> int:
        if orthographic:
            cam = self.g.Camera(type="orthographic",
                                orthographic=self.g.Orthographic(xmag=1.0, ymag=1.0, zfar=100.0, znear=znear))
        else:
            cam = self.g.Camera(type="perspective",
                                perspective=self.g.Perspective(yfov=yfov, aspectRatio=aspect, znear=znear))
        self.doc.cameras.append(cam)
        return len(self.doc.cameras) - 1

    def add_light(self, kind: str, color=(1.0, 1.0, 1.0), intensity: float = 1.0) -> int:
        ext = self.doc.extensions.setdefault("KHR_lights_punctual", {"lights": []})
        light = {"type": kind, "color": [float(c) for c in color], "intensity": float(intensity)}
        if kind == "spot":
            light["spot"] = {"innerConeAngle": 0.2, "outerConeAngle": 0.5}
        ext["lights"].append(light)
        self._uses("KHR_lights_punctual")
        return len(ext["lights"]) - 1

    def add_animation(self, channels, name: str | None = None) -> int:
        """``channels``: (node, path, times, values, interpolation) each; for
        CUBICSPLINE, values holds (in-tangent, value, out-tangent) per key."""
        anim = self.g.Animation(name=name, channels=[], samplers=[])
        for node, path, times, values, interpolation in channels:
            t = self.add_accessor(np.asarray(times, np.float32), bounds=True)
            v = self.add_accessor(np.asarray(values, np.float32))
            anim.samplers.append(self.g.AnimationSampler(input=t, output=v, interpolation=interpolation))
            anim.channels.append(self.g.AnimationChannel(sampler=len(anim.samplers) - 1,
                                                         target=self.g.AnimationChannelTarget(node=node, path=path)))
        self.doc.animations.append(anim)
        return len(self.doc.animations) - 1

    # -- saving ---------------------------------------------------------------------
    def finish(self):
        """The document with its scene's roots (every node that is no child)
        and its buffer; call before saving."""
        self.doc.scenes[0].nodes = [i for i in range(len(self.doc.nodes)) if i not in self._children]
        self.doc.buffers = [self.g.Buffer(byteLength=len(self.blob))]
        return self.doc

    def save(self, path: str | Path, buffer: str = "auto") -> Path:
        """Write ``path`` (``.glb``, or ``.gltf``); ``buffer`` for ``.gltf``:
        ``"bin"`` (a ``.bin`` file beside it, the default) or ``"data"``
        (a base64 data URI)."""
        path = Path(path)
        doc = self.finish()
        if path.suffix.lower() == ".glb":
            doc.set_binary_blob(bytes(self.blob))
            doc.save_binary(str(path))
            return path
        if buffer == "data":
            doc.buffers[0].uri = "data:application/octet-stream;base64," + base64.b64encode(bytes(self.blob)).decode()
        else:
            doc.buffers[0].uri = path.with_suffix(".bin").name
            path.with_suffix(".bin").write_bytes(bytes(self.blob))
        path.write_text(doc.gltf_to_json())
        return path


def _floats(v):
    return None if v is None else [float(x) for x in v]


def png_bytes(pixels: np.ndarray) -> bytes:
    """An (H, W, 3) uint8 image as PNG bytes."""
    import imageio.v3 as iio

    buf = io.BytesIO()
    iio.imwrite(buf, np.asarray(pixels, np.uint8), extension=".png")
    return buf.getvalue()


# ---------------------------------------------------------------- geometry

def quat(axis, degrees) -> tuple[float, float, float, float]:
    """The unit quaternion (x, y, z, w) of a rotation about ``axis``."""
    a = np.asarray(axis, np.float64)
    a = a / np.linalg.norm(a)
    h = math.radians(degrees) / 2.0
    return (*(a * math.sin(h)).tolist(), math.cos(h))


def box(size=(1.0, 1.0, 1.0)):
    """An axis-aligned box centred at 0, 24 vertices (flat faces, outward normals), (u, v) per face:
    (positions, normals, uv, triangles)."""
    h = np.asarray(size, np.float64) / 2.0
    pos, nrm, uv, tris = [], [], [], []
    for axis in range(3):
        for sign in (1.0, -1.0):
            n = np.zeros(3)
            n[axis] = sign
            u = np.zeros(3)
            u[(axis + 1) % 3] = 1.0
            v = np.cross(n, u)
            base = len(pos)
            for du, dv in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                pos.append(n * h + du * u * h + dv * v * h)
                nrm.append(n)
                uv.append(((du + 1) / 2, (1 - dv) / 2))
            tris += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    return np.array(pos), np.array(nrm), np.array(uv), np.array(tris)


def gem_facets(n=8, table=0.55, crown=0.32, pavilion=0.8):
    """A faceted gem of girdle radius 1 about the y axis, flat facets
    (three vertices of its own per triangle, with its normal), outward wound:
    (positions, normals, triangles)."""
    ang = lambda k, half=0.0: 2.0 * math.pi * (k + half) / n  # noqa: E731
    top = [(table * math.cos(ang(k)), crown, -table * math.sin(ang(k))) for k in range(n)]
    gird = [(math.cos(ang(k, 0.5)), 0.0, -math.sin(ang(k, 0.5))) for k in range(n)]
    culet = (0.0, -pavilion, 0.0)
    faces = [(top[0], top[k], top[k + 1]) for k in range(1, n - 1)]  # the table, a fan
    for k in range(n):
        k1 = (k + 1) % n
        faces += [(top[k], gird[k], top[k1]), (top[k1], gird[k], gird[k1]), (gird[k1], gird[k], culet)]
    corners = np.array(faces, np.float64)  # (T, 3, 3)
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    pos = corners.reshape(-1, 3)
    return pos, np.repeat(normal, 3, axis=0), np.arange(len(pos)).reshape(-1, 3)


def quad(corner, edge_u, edge_v, cells=(1, 1)):
    """A rectangle of ``cells`` = (nu, nv) cells, two triangles each, every
    cell with (u, v) from 0 to 1 and vertices of its own (a texture seam
    between cells, as the mesh kind wants one): (positions, normals, glTF
    uv, triangles); glTF's v runs downwards, the format's v = 1 - it."""
    c, eu, ev = (np.asarray(x, np.float64) for x in (corner, edge_u, edge_v))
    n = np.cross(eu, ev)
    n /= np.linalg.norm(n)
    nu, nv = cells
    pos, uv, tris = [], [], []
    for i in range(nu):
        for j in range(nv):
            base = len(pos)
            for du, dv in ((0, 0), (1, 0), (1, 1), (0, 1)):
                pos.append(c + (i + du) / nu * eu + (j + dv) / nv * ev)
                uv.append((float(du), 1.0 - dv))
            tris += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    return np.array(pos), np.repeat(n[None], len(pos), axis=0), np.array(uv), np.array(tris)


def tiles(size=64, cells=4):
    """A tile image: ``cells`` x ``cells`` warm tiles with darker grout, periodic, uint8 (size, size, 3)."""
    y, x = np.mgrid[0:size, 0:size]
    cell = size // cells
    edge = ((x % cell) < 3) | ((y % cell) < 3)
    checker = ((x // cell) + (y // cell)) % 2 == 0
    img = np.where(checker[..., None], np.array([205, 120, 80]), np.array([225, 190, 140]))
    img = np.where(edge[..., None], np.array([70, 60, 55]), img)
    return img.astype(np.uint8)


# ---------------------------------------------------------------- the scenes

def gem_scene() -> Builder:
    """The glass gem on a textured floor under a sun (module docstring)."""
    b = Builder("glass gem (glTF)")
    floor_mat = b.add_material("tiles", roughness=1.0, texture=b.add_texture(b.add_image(png_bytes(tiles()))))
    wall_mat = b.add_material("wall", color=(0.55, 0.62, 0.75, 1.0), roughness=1.0)
    glass = b.add_material("glass", color=(1.0, 1.0, 1.0, 1.0), roughness=0.15, extensions={
        "KHR_materials_transmission": {"transmissionFactor": 1.0},
        "KHR_materials_ior": {"ior": 1.7},
        "KHR_materials_volume": {"thicknessFactor": 1.0, "attenuationColor": [0.85, 0.97, 0.9],
                                 "attenuationDistance": 2.5}})
    pos, nrm, uv, tris = quad((-5.0, 0.0, 4.0), (10.0, 0.0, 0.0), (0.0, 0.0, -9.0), cells=(4, 4))
    b.add_node("floor", mesh=b.add_mesh([b.primitive(pos, tris, normals=nrm, uv=uv, material=floor_mat)]))
    pos, nrm, uv, tris = quad((-5.0, 0.0, -5.0), (10.0, 0.0, 0.0), (0.0, 5.0, 0.0))
    b.add_node("wall", mesh=b.add_mesh([b.primitive(pos, tris, normals=nrm, uv=uv, material=wall_mat)]))
    pos, nrm, tris = gem_facets()
    b.add_node("gem", mesh=b.add_mesh([b.primitive(pos, tris, normals=nrm, material=glass)], "gem"),
               translation=(0.0, 0.85, 0.0), rotation=quat((1.0, 0.0, 0.3), -18.0), scale=(0.9, 0.9, 0.9))
    sun = b.add_light("directional", color=(1.0, 0.97, 0.92), intensity=0.9 * 683.0)
    b.add_node("sun", light=sun, rotation=_look_rotation((-0.6, -1.0, -0.5)))
    # the camera looks down its -z: from (0, 1.6, 4.6) towards (0, 0.7, 0)
    eye, target = np.array([0.0, 1.6, 4.6]), np.array([0.0, 0.7, 0.0])
    b.add_node("camera", camera=b.add_camera(math.radians(34.5), aspect=4.0 / 3.0), translation=eye,
               rotation=_look_rotation(target - eye))
    return b


def turntable_scene() -> Builder:
    """The animated scene (module docstring): 4 seconds."""
    b = Builder("glTF turntable")
    floor_mat = b.add_material("floor", roughness=1.0, texture=b.add_texture(b.add_image(png_bytes(tiles()))))
    stand_mat = b.add_material("wall", color=(0.55, 0.62, 0.75, 1.0), roughness=1.0)
    glass = b.add_material("glass", roughness=0.1, extensions={
        "KHR_materials_transmission": {"transmissionFactor": 1.0}, "KHR_materials_ior": {"ior": 1.5}})
    ball_mat = b.add_material("bead", color=(0.85, 0.25, 0.2, 1.0), roughness=0.3)
    pos, nrm, uv, tris = quad((-8.0, 0.0, 6.0), (16.0, 0.0, 0.0), (0.0, 0.0, -13.0), cells=(6, 5))
    b.add_node("floor", mesh=b.add_mesh([b.primitive(pos, tris, normals=nrm, uv=uv, material=floor_mat)]))
    pos, nrm, uv, tris = quad((-8.0, 0.0, -7.0), (16.0, 0.0, 0.0), (0.0, 7.0, 0.0))
    b.add_node("wall", mesh=b.add_mesh([b.primitive(pos, tris, normals=nrm, uv=uv, material=stand_mat)]))
    pos, nrm, uv, tris = box((0.3, 0.3, 0.3))
    ball = b.add_node("bead", mesh=b.add_mesh([b.primitive(pos, tris, normals=nrm, uv=uv, material=ball_mat)]),
                      translation=(0.0, 0.8, 0.0))
    pos, nrm, uv, tris = box((0.9, 0.9, 0.9))
    spinner = b.add_node("spinner", mesh=b.add_mesh([b.primitive(pos, tris, normals=nrm, uv=uv, material=glass)]),
                         translation=(0.0, 0.5, 0.0), children=[ball])
    eye0, eye1, target = np.array([0.0, 1.8, 4.8]), np.array([1.6, 1.5, 4.4]), np.array([0.0, 0.6, 0.0])
    cam = b.add_node("camera", camera=b.add_camera(math.radians(36.0), aspect=4.0 / 3.0), translation=eye0,
                     rotation=_look_rotation(target - eye0))
    b.add_node("sun", light=b.add_light("directional", intensity=0.9 * 683.0),
               rotation=_look_rotation((-0.5, -1.0, -0.6)))
    turn = [quat((0.0, 1.0, 0.0), a) for a in (0.0, 120.0, 240.0, 359.0)]
    times = [0.0, 4.0 / 3.0, 8.0 / 3.0, 4.0]
    moves = [(0.0, 0.5, 0.0), (0.6, 0.5, -0.3), (0.0, 0.5, -0.6), (-0.4, 0.5, 0.0)]
    tangents = [(0.0, 0.0, 0.0), (0.0, 0.0, -0.4), (-0.4, 0.0, 0.0), (0.0, 0.0, 0.0)]
    cubic = [row for m, t in zip(moves, tangents) for row in (t, m, t)]
    channels = [(spinner, "rotation", times, turn, "LINEAR"),
                (spinner, "translation", times, cubic, "CUBICSPLINE"),
                (ball, "translation", [0.0, 1.0, 2.0, 3.0], [(0.0, 0.8, 0.0), (0.0, 0.95, 0.0),
                                                             (0.0, 0.8, 0.0), (0.0, 0.95, 0.0)], "STEP"),
                (cam, "translation", [0.0, 4.0], [eye0, eye1], "LINEAR"),
                (cam, "rotation", [0.0, 4.0], [_look_rotation(target - eye0), _look_rotation(target - eye1)],
                 "LINEAR")]
    b.add_animation(channels, "turn")
    return b


def _look_rotation(forward, up=(0.0, 1.0, 0.0)) -> tuple[float, float, float, float]:
    """The rotation that turns -z to ``forward`` and keeps +y up (a glTF camera's or light's)."""
    f = np.asarray(forward, np.float64)
    f = f / np.linalg.norm(f)
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    m = np.column_stack([r, u, -f])  # columns: the node's x, y, z in the world
    from engine.scene.gltf import decompose

    full = np.eye(4)
    full[:3, :3] = m
    (_, q, _), _ = decompose(full)
    return q


def main(argv=None) -> int:
    out = Path(argv[0]) if argv else HERE
    out.mkdir(parents=True, exist_ok=True)
    gem_scene().save(out / "gem.glb")
    turntable_scene().save(out / "turntable.glb")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
