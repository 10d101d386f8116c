"""glTF 2.0 assets (``.gltf`` with its files, ``.glb``): read once, decoded with numpy.

docs/scene-format.md "glTF 2.0 files" says what a file becomes; this
module reads it, and :mod:`engine.scene.gltf_scene` maps it onto the scene
model.  pygltflib parses the JSON document into its typed model of the
format (every property, with the format's defaults, extensions as plain
dicts); everything binary is decoded here with numpy:

- the GLB container: header, JSON chunk and BIN chunk, checked against the
  file's length (pygltflib's reader slices a truncated file silently);
- buffers: the GLB's BIN chunk, external files (relative to the ``.gltf``,
  percent-decoded), ``data:`` URIs (base64);
- accessors: byte offsets and strides, every component type, normalised
  integers (glTF 2.0 section 3.11: ``max(c / 127, -1)``, ``c / 255``,
  ``max(c / 32767, -1)``, ``c / 65535``), sparse substitution, bounds;
- primitives: triangles, strips and fans (converted), indexed or not, as
  the arrays a mesh file gives (:class:`Primitive`; the mesh kind,
  :func:`engine.kinds.meshfile.read_mesh`, takes them as it takes a file's);
- images: PNG or JPEG bytes from a buffer view, a ``data:`` URI or a file,
  decoded as a texture file is (:func:`engine.trace.environment.decode_image`);
- node transforms (``matrix``, or translation, rotation and scale) and
  animation channels (LINEAR with spherical rotation, STEP, CUBICSPLINE).

:func:`read_gltf` caches an :class:`Asset` by the file's absolute path, size
and modification time (as mesh files are cached), and every buffer is read
when the asset is: after that no frame reads a file.  Decoded accessors,
primitives and images are cached in the asset.  The asset remembers the
external files it read (``Asset.files``: buffers and images beside a
``.gltf``) and is read again when one of them changes; its ``generation``
tells the caches built on it (meshes, texture atlases) a re-read apart.

Transforms are ``(T, Q, S)``: translation (3), unit rotation quaternion
(x, y, z, w) and scale (3), tuples of floats, the node's ``T R S``.

Every mistake is a :class:`GltfError` whose message starts with the file's
name (``gem.glb: accessor 3 is out of range: ...``).
"""

from __future__ import annotations

import base64
import itertools
import json
import math
import os
import struct
import urllib.parse
from bisect import bisect_right
from typing import Any, NamedTuple

import numpy as np

from engine.kinds.surfaces import slerp

__all__ = ["Asset", "Channel", "EXTENSIONS", "GltfError", "GltfWarning", "IDENTITY", "Primitive", "compose",
           "decompose", "hermite", "is_gltf", "quat_mul", "quat_rotate", "read_gltf"]

#: The file types of glTF 2.0 (lower case; the checks ignore case).
EXTENSIONS = (".gltf", ".glb")
#: The transform of a node that gives none: (T, Q, S).
IDENTITY = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), (1.0, 1.0, 1.0))
#: Extensions a file may require that this reader understands (the rest are
#: errors: glTF 2.0 section 3.12, a file that requires one cannot be read without it).
SUPPORTED_REQUIRED = ("KHR_materials_transmission", "KHR_materials_ior", "KHR_materials_volume",
                      "KHR_lights_punctual", "KHR_mesh_quantization")

_COMPONENTS = {5120: np.dtype("<i1"), 5121: np.dtype("<u1"), 5122: np.dtype("<i2"),
               5123: np.dtype("<u2"), 5125: np.dtype("<u4"), 5126: np.dtype("<f4")}
#: glTF 2.0 section 3.11: the float a normalised integer component stands for.
_NORMALISED = {5120: 127.0, 5121: 255.0, 5122: 32767.0, 5123: 65535.0}
_WIDTHS = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT2": 4, "MAT3": 9, "MAT4": 16}
_MODES = {0: "points", 1: "lines", 2: "line loops", 3: "line strips", 4: "triangles",
          5: "triangle strips", 6: "triangle fans"}
_GLB_MAGIC, _CHUNK_JSON, _CHUNK_BIN = b"glTF", b"JSON", b"BIN\x00"
#: A matrix whose columns' rotation part is orthonormal to within this is a T R S.
_ORTHO = 1e-5
#: Animated paths and the width of their values.
_PATHS = {"translation": 3, "rotation": 4, "scale": 3}


class GltfError(ValueError):
    """A glTF file that cannot be used; the message names the file and the cause.

    Attributes
    ----------
    cause : str
        The message without the file's name.
    """

    def __init__(self, name: str, cause: str):
        super().__init__(f"{name}: {cause}")
        self.cause = cause


class GltfWarning(UserWarning):
    """A feature of a glTF file that has no counterpart here: ignored (docs/scene-format.md)."""


class Primitive(NamedTuple):
    """One triangle primitive in its mesh's object space, as a mesh file gives it
    (read-only arrays).

    Attributes
    ----------
    positions : ndarray of shape (V, 3), float64
    normals : ndarray of shape (V, 3), float64, or None
        NORMAL as the file has it (the mesh kind normalises it).
    uv : ndarray of shape (V, 2), float64, or None
        TEXCOORD_0 as the format's (u, v): ``(u, 1 - v)`` (glTF's v runs downwards).
    faces : ndarray of shape (T, 3), int32
    """

    positions: np.ndarray
    normals: np.ndarray | None
    uv: np.ndarray | None
    faces: np.ndarray


def is_gltf(path: str | os.PathLike) -> bool:
    """Whether ``path`` names a glTF file by its extension (any case)."""
    return os.path.splitext(os.fspath(path))[1].lower() in EXTENSIONS


def read_gltf(path: str | os.PathLike) -> "Asset":
    """The glTF file at ``path``, parsed, its buffers read (cached).

    The cache is keyed by the absolute path, the size and the modification
    time of the file itself, and an asset whose external files (a ``.bin``,
    images) changed since they were read is read again too.

    Raises
    ------
    GltfError
        Missing or truncated file, not glTF 2.0, a buffer that cannot be read.
    """
    full = os.path.abspath(os.fspath(path))
    name = os.path.basename(full)
    try:
        st = os.stat(full)
    except FileNotFoundError:
        raise GltfError(name, f"file not found (looked for {full})") from None
    except OSError as exc:
        raise GltfError(name, f"cannot be read: {exc.strerror or exc}") from None
    key = (full, st.st_size, st.st_mtime_ns)
    asset = _ASSETS.get(key)
    if asset is None or not asset.fresh():
        asset = _read(full)
        _ASSETS[key] = asset
        while len(_ASSETS) > _ASSET_LIMIT:  # the oldest first (dicts keep insertion order)
            del _ASSETS[next(iter(_ASSETS))]
    return asset


#: Assets read, by (path, size, mtime); at most _ASSET_LIMIT (a scene's imports stay cached together).
_ASSETS: dict = {}
_ASSET_LIMIT = 32
_generations = itertools.count()


def clear_cache() -> None:
    """Forget every asset read (benchmarks of a cold load)."""
    _ASSETS.clear()


def file_stamp(path: str):
    """What tells a change of the file at ``path``: (size, mtime_ns, inode), None if it is missing."""
    try:
        st = os.stat(path)
    except OSError:
        return None
    return st.st_size, st.st_mtime_ns, st.st_ino


def _read(full: str) -> "Asset":
    name = os.path.basename(full)
    try:
        with open(full, "rb") as f:
            data = f.read()
    except OSError as exc:
        raise GltfError(name, f"cannot be read: {exc.strerror or exc}") from None
    if data[:4] == _GLB_MAGIC or os.path.splitext(full)[1].lower() == ".glb":
        text, blob = _glb_chunks(name, data)
    else:
        text, blob = data, None
    return Asset(full, _document(name, text), blob)


def _glb_chunks(name: str, data: bytes) -> tuple[bytes, bytes | None]:
    """The JSON and BIN chunks of a GLB file (glTF 2.0 section 4.4), checked
    against its length."""
    if len(data) < 12:
        raise GltfError(name, f"is truncated: a GLB file starts with a 12-byte header, the file has "
                              f"{len(data)} bytes")
    magic, version, length = struct.unpack_from("<4sII", data)
    if magic != _GLB_MAGIC:
        raise GltfError(name, "is not glTF 2.0: a .glb file starts with the bytes 'glTF'")
    if version != 2:
        raise GltfError(name, f"is not glTF 2.0: its GLB header gives version {version}")
    if length > len(data):
        raise GltfError(name, f"is truncated: its header gives {length} bytes, the file has {len(data)}")
    offset, chunks = 12, []
    while offset < length:
        if offset + 8 > length:
            raise GltfError(name, f"is truncated: chunk {len(chunks)} has no complete header "
                                  f"(at byte {offset} of {length})")
        size, kind = struct.unpack_from("<I4s", data, offset)
        start, end = offset + 8, offset + 8 + size
        if end > length:
            raise GltfError(name, f"is truncated: chunk {len(chunks)} needs bytes {start} to {end}, "
                                  f"the file has {length}")
        chunks.append((kind, data[start:end]))
        offset = end
    if not chunks or chunks[0][0] != _CHUNK_JSON:
        raise GltfError(name, "is not glTF 2.0: a .glb file's first chunk must be its JSON")
    blob = chunks[1][1] if len(chunks) > 1 and chunks[1][0] == _CHUNK_BIN else None
    return chunks[0][1], blob


def _document(name: str, text: bytes):
    """The pygltflib model of a glTF 2.0 JSON document, its version checked first."""
    try:
        raw = json.loads(text.decode("utf-8-sig"))
    except UnicodeDecodeError as exc:
        raise GltfError(name, f"is not glTF 2.0: its JSON is not UTF-8 ({exc.reason} at byte {exc.start})") \
            from None
    except ValueError as exc:
        raise GltfError(name, f"is not glTF 2.0: not JSON ({exc})") from None
    asset = raw.get("asset") if isinstance(raw, dict) else None
    version = asset.get("version") if isinstance(asset, dict) else None
    if not isinstance(version, str):
        raise GltfError(name, "is not glTF 2.0: it has no asset.version")
    if version.split(".")[0] != "2":
        raise GltfError(name, f"is not glTF 2.0: asset.version is {json.dumps(version)}")
    minimum = asset.get("minVersion")
    if isinstance(minimum, str) and _version(minimum) > (2, 0):
        raise GltfError(name, f"needs a reader of glTF {minimum} (asset.minVersion); this one reads 2.0")
    required = raw.get("extensionsRequired", [])
    for ext in required if isinstance(required, list) else []:
        if ext not in SUPPORTED_REQUIRED:
            raise GltfError(name, f"requires the extension {ext}, which is not supported")
    import pygltflib

    try:
        return pygltflib.GLTF2.from_json(json.dumps(raw), infer_missing=True)
    except Exception as exc:  # the library's decoder: a document it cannot type is no glTF
        raise GltfError(name, f"is not glTF 2.0: {type(exc).__name__}: {exc}") from None


def _version(text: str) -> tuple[int, ...]:
    try:
        return tuple(int(p) for p in text.split("."))
    except ValueError:
        return (99,)


def _data_uri(uri: str) -> bytes:
    """The bytes of a ``data:[<mime>][;base64],<data>`` URI (RFC 2397)."""
    head, _, body = uri.partition(",")
    if head.endswith(";base64"):
        return base64.b64decode(body, validate=False)
    return urllib.parse.unquote_to_bytes(body)


def _int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


class Channel(NamedTuple):
    """One animation channel: a node's translation, rotation or scale over time.

    Attributes
    ----------
    node : int
    path : {"translation", "rotation", "scale"}
    interpolation : {"LINEAR", "STEP", "CUBICSPLINE"}
    times : tuple of float
        Key times in seconds, non-decreasing.
    values : tuple of tuple of float
        The value at each key (3 or 4 numbers).
    in_tangents, out_tangents : tuple of tuple of float
        CUBICSPLINE's a_k and b_k per key (empty otherwise).
    """

    node: int
    path: str
    interpolation: str
    times: tuple[float, ...]
    values: tuple[tuple[float, ...], ...]
    in_tangents: tuple[tuple[float, ...], ...] = ()
    out_tangents: tuple[tuple[float, ...], ...] = ()

    def at(self, t: float) -> tuple[float, ...]:
        """The value at time ``t``: the first key's before it, the last key's
        after it (glTF 2.0 section 3.11 "Animations"), a key's own at its time."""
        times = self.times
        if t <= times[0]:
            return self.values[0]
        if t >= times[-1]:
            return self.values[-1]
        i = bisect_right(times, t) - 1
        if t == times[i] or self.interpolation == "STEP":
            return self.values[i]
        td = times[i + 1] - times[i]
        s = (t - times[i]) / td
        if self.interpolation == "CUBICSPLINE":
            v = hermite(self.values[i], self.out_tangents[i], self.values[i + 1],
                        self.in_tangents[i + 1], s, td)
            if self.path == "rotation":
                n = math.sqrt(sum(x * x for x in v))
                v = tuple(x / n for x in v)
            return v
        if self.path == "rotation":
            return slerp(self.values[i], self.values[i + 1], s)
        a, b = self.values[i], self.values[i + 1]
        return tuple(x if x == y else (1.0 - s) * x + s * y for x, y in zip(a, b))


def hermite(v0, b0, v1, a1, s: float, td: float) -> tuple[float, ...]:
    """glTF's cubic spline between two keys (glTF 2.0 appendix C):
    ``(2s^3 - 3s^2 + 1) v0 + td (s^3 - 2s^2 + s) b0 + (-2s^3 + 3s^2) v1 + td (s^3 - s^2) a1``,
    with v the keys' values, b0 the first's out-tangent, a1 the second's
    in-tangent and td the time between them."""
    s2, s3 = s * s, s * s * s
    h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2
    return tuple(h00 * p + td * h10 * m + h01 * q + td * h11 * n for p, m, q, n in zip(v0, b0, v1, a1))


# ---------------------------------------------------------------- transforms

def quat_mul(a, b) -> tuple[float, float, float, float]:
    """The Hamilton product a b of quaternions (x, y, z, w): b's rotation, then a's."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def quat_rotate(q, v) -> tuple[float, float, float]:
    """``v`` rotated by the quaternion ``q`` (any non-zero length: a file's
    float32 keys are unit only to about 1e-7)."""
    x, y, z, w = _unit(q)
    vx, vy, vz = v
    # t = 2 (q.xyz x v); v' = v + w t + q.xyz x t
    tx, ty, tz = 2.0 * (y * vz - z * vy), 2.0 * (z * vx - x * vz), 2.0 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz), vz + w * tz + (x * ty - y * tx))


def _unit(q):
    n = math.sqrt(sum(x * x for x in q))
    return tuple(x / n for x in q)


def _quat_of_matrix(r: np.ndarray) -> tuple[float, float, float, float]:
    """The unit quaternion of a rotation matrix (the largest of 4 pivots, for precision)."""
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = ((r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, s / 4.0)
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        q = (s / 4.0, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s, (r[2, 1] - r[1, 2]) / s)
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        q = ((r[0, 1] + r[1, 0]) / s, s / 4.0, (r[1, 2] + r[2, 1]) / s, (r[0, 2] - r[2, 0]) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        q = ((r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, s / 4.0, (r[1, 0] - r[0, 1]) / s)
    return _unit(tuple(float(x) for x in q))


def _matrix_of(q) -> np.ndarray:
    from engine.kinds.surfaces import quaternion_matrix

    return quaternion_matrix(q)


def decompose(m: np.ndarray) -> tuple[tuple, bool]:
    """A 4 x 4 affine matrix as ``((T, Q, S), sheared)``.

    S holds the columns' lengths (the first negated when the matrix mirrors,
    det < 0); Q the rotation of the columns divided by S.  A linear part
    that is no rotation times a scale (a shear) gives the nearest rotation
    (the orthogonal polar factor) and ``sheared`` True.
    """
    lin = np.asarray(m, dtype=np.float64)[:3, :3]
    t = tuple(float(x) for x in np.asarray(m, dtype=np.float64)[:3, 3])
    s = np.sqrt((lin * lin).sum(axis=0))
    s = np.where(s > 0.0, s, 1.0)
    if np.linalg.det(lin) < 0.0:
        s[0] = -s[0]
    r = lin / s[None, :]
    sheared = bool(np.abs(r.T @ r - np.eye(3)).max() > _ORTHO)
    if sheared:
        u, _, vt = np.linalg.svd(r)
        r = u @ vt
        if np.linalg.det(r) < 0.0:
            u[:, -1] = -u[:, -1]
            r = u @ vt
    return (t, _quat_of_matrix(r), tuple(float(x) for x in s)), sheared


def compose(parent, child) -> tuple[tuple, bool]:
    """The world transform of ``child`` (local T R S) under ``parent`` (world
    T R S), as ``((T, Q, S), sheared)``.

    Exact in T R S form where the product is one (the parent's scale uniform,
    or the child not rotated); otherwise through the matrix product and
    :func:`decompose`, ``sheared`` when it is no T R S.
    """
    if parent == IDENTITY:
        return child, False
    (tp, qp, sp), (tl, ql, sl) = parent, child
    uniform = sp[0] == sp[1] == sp[2]
    if uniform or ql[:3] == (0.0, 0.0, 0.0):
        rt = quat_rotate(qp, tuple(a * b for a, b in zip(sp, tl)))
        t = tuple(a + b for a, b in zip(tp, rt))
        q = _unit(quat_mul(qp, ql)) if ql[:3] != (0.0, 0.0, 0.0) else qp
        return (t, q, tuple(a * b for a, b in zip(sp, sl))), False
    return decompose(_matrix(parent) @ _matrix(child))


def _matrix(trs) -> np.ndarray:
    t, q, s = trs
    out = np.eye(4)
    out[:3, :3] = _matrix_of(q) * np.asarray(s, dtype=np.float64)[None, :]
    out[:3, 3] = t
    return out


# ---------------------------------------------------------------- the asset

class Asset:
    """One glTF file: its document (pygltflib's model) and its buffers.

    Parameters
    ----------
    path : str
        Absolute path of the ``.gltf`` or ``.glb`` file.
    doc : pygltflib.GLTF2
    blob : bytes or None
        A GLB file's BIN chunk.

    Attributes
    ----------
    path, name : str
        The file and its basename (messages name it).
    doc : pygltflib.GLTF2
    buffers : list of bytes
    """

    def __init__(self, path: str, doc, blob: bytes | None):
        self.path = path
        self.name = os.path.basename(path)
        self.folder = os.path.dirname(path)
        self.doc = doc
        #: the external files read (absolute path -> :func:`file_stamp` before reading)
        self.files: dict[str, Any] = {}
        #: unique per asset read: a re-read file is a new generation
        self.generation = next(_generations)
        self.buffers = [self._buffer(i, b, blob) for i, b in enumerate(doc.buffers)]
        self._accessors: dict[int, np.ndarray] = {}
        self._primitives: dict[tuple[int, int], Primitive] = {}
        self._images: dict[tuple[int, str], np.ndarray] = {}

    def error(self, cause: str) -> GltfError:
        return GltfError(self.name, cause)

    def fresh(self) -> bool:
        """Whether the external files it read are as they were then."""
        return all(file_stamp(p) == stamp for p, stamp in self.files.items())

    # -- buffers ------------------------------------------------------------
    def _file(self, uri: str, what: str) -> bytes:
        full = os.path.normpath(os.path.join(self.folder, urllib.parse.unquote(uri)))
        self.files[full] = file_stamp(full)  # stamped before reading: a later write is seen
        try:
            with open(full, "rb") as f:
                return f.read()
        except FileNotFoundError:
            raise self.error(f'{what}: file "{uri}" not found (looked for {full})') from None
        except OSError as exc:
            raise self.error(f'{what}: file "{uri}" cannot be read: {exc.strerror or exc}') from None

    def _buffer(self, i: int, b, blob: bytes | None) -> bytes:
        uri = b.uri
        if uri is None:
            if blob is None or i != 0:
                raise self.error(f"buffer {i} has no uri, and only a .glb file's first buffer is its BIN chunk")
            data = blob
        elif not isinstance(uri, str):
            raise self.error(f"buffer {i}: uri must be a string, got {uri!r}")
        elif uri.startswith("data:"):
            try:
                data = _data_uri(uri)
            except ValueError as exc:
                raise self.error(f"buffer {i}: its data URI cannot be decoded: {exc}") from None
        else:
            data = self._file(uri, f"buffer {i}")
        size = b.byteLength
        if not _int(size) or size < 0:
            raise self.error(f"buffer {i}: byteLength must be an integer >= 0, got {size!r}")
        if len(data) < size:
            raise self.error(f"buffer {i} is truncated: its byteLength is {size}, it holds {len(data)} bytes")
        return data

    def _view(self, index: Any, what: str) -> tuple[bytes, int, int, int | None]:
        """(buffer, first byte, byte length, byte stride) of a buffer view, checked."""
        views = self.doc.bufferViews
        if not _int(index) or not 0 <= index < len(views):
            raise self.error(f"{what}: bufferView {index!r} does not exist ({len(views)} buffer views)")
        v = views[index]
        if not _int(v.buffer) or not 0 <= v.buffer < len(self.buffers):
            raise self.error(f"buffer view {index}: buffer {v.buffer!r} does not exist")
        offset = v.byteOffset or 0
        length = v.byteLength
        if not (_int(offset) and _int(length) and offset >= 0 and length >= 0):
            raise self.error(f"buffer view {index}: byteOffset and byteLength must be integers >= 0")
        data = self.buffers[v.buffer]
        if offset + length > len(data):
            raise self.error(f"buffer view {index} is out of range: it needs bytes {offset} to "
                             f"{offset + length} of buffer {v.buffer}, which has {len(data)}")
        stride = v.byteStride
        if stride is not None and not (_int(stride) and 4 <= stride <= 252):
            raise self.error(f"buffer view {index}: byteStride must be an integer in [4, 252], got {stride!r}")
        return data, offset, length, stride

    # -- accessors ----------------------------------------------------------
    def accessor(self, index: Any, what: str = "") -> np.ndarray:
        """Accessor ``index`` decoded: (count, width) float64 (normalised
        integers as their floats, other integers as their values), read-only
        and cached.

        ``what`` (for messages) names who uses it: ``"mesh 0 primitive 1 POSITION"``.
        """
        key = index if _int(index) else -1
        if key in self._accessors:
            return self._accessors[key]
        where = f"{what}: " if what else ""
        accessors = self.doc.accessors
        if not _int(index) or not 0 <= index < len(accessors):
            raise self.error(f"{where}accessor {index!r} does not exist ({len(accessors)} accessors)")
        a = accessors[index]
        name = f"accessor {index}"
        dtype = _COMPONENTS.get(a.componentType)
        width = _WIDTHS.get(a.type)
        if dtype is None:
            raise self.error(f"{name}: componentType {a.componentType!r} is not one of glTF's")
        if width is None:
            raise self.error(f"{name}: type {a.type!r} is not one of glTF's")
        count = a.count
        if not _int(count) or count < 1:
            raise self.error(f"{name}: count must be an integer >= 1, got {count!r}")
        if a.bufferView is None:
            out = np.zeros((count, width), np.float64)  # all zeros unless sparse says otherwise
        else:
            out = self._read(name, a.bufferView, a.byteOffset or 0, dtype, count, width)
        if a.sparse is not None:
            self._sparse(name, a, dtype, width, out)
        if a.normalized and a.componentType in _NORMALISED:
            out = out / _NORMALISED[a.componentType]
            if a.componentType in (5120, 5122):
                out = np.maximum(out, -1.0)
        out = np.ascontiguousarray(out, dtype=np.float64)
        out.flags.writeable = False
        self._accessors[index] = out
        return out

    def _read(self, name: str, view: Any, offset: Any, dtype: np.dtype, count: int, width: int) -> np.ndarray:
        data, start, length, stride = self._view(view, name)
        if not _int(offset) or offset < 0:
            raise self.error(f"{name}: byteOffset must be an integer >= 0, got {offset!r}")
        element = dtype.itemsize * width
        stride = stride or element
        need = offset + stride * (count - 1) + element
        if need > length:
            raise self.error(f"{name} is out of range: {count} elements of {element} bytes every "
                             f"{stride} from byte {offset} need {need} bytes, its buffer view has {length}")
        raw = np.ndarray((count, width), dtype=dtype, buffer=data, offset=start + offset,
                         strides=(stride, dtype.itemsize))
        return raw.astype(np.float64)

    def _sparse(self, name: str, a, dtype: np.dtype, width: int, out: np.ndarray) -> None:
        sp = a.sparse
        n = sp.count
        if not _int(n) or n < 1 or n > a.count:
            raise self.error(f"{name}: sparse.count must be an integer in [1, {a.count}], got {n!r}")
        itype = _COMPONENTS.get(sp.indices.componentType if sp.indices else None)
        if itype is None or itype.kind != "u" or sp.values is None:
            raise self.error(f"{name}: sparse indices must be unsigned integers, with values")
        idx = self._read(f"{name} sparse indices", sp.indices.bufferView, sp.indices.byteOffset or 0,
                         itype, n, 1)[:, 0].astype(np.int64)
        values = self._read(f"{name} sparse values", sp.values.bufferView, sp.values.byteOffset or 0,
                            dtype, n, width)
        if idx.max() >= a.count:
            raise self.error(f"{name} is out of range: a sparse index is {int(idx.max())}, "
                             f"its elements are 0 to {a.count - 1}")
        out[idx] = values

    # -- primitives ---------------------------------------------------------
    def primitive(self, mesh: int, prim: int) -> Primitive:
        """Mesh ``mesh``'s primitive ``prim`` as triangles in object space (cached).

        Positions from POSITION, normals from NORMAL, (u, v) = (u, 1 - v)
        of TEXCOORD_0.  Strips and fans become triangles (glTF 2.0 section
        3.7.2.1).  Positions that triangles use and texture coordinates
        must be finite.
        """
        key = (mesh, prim)
        if key in self._primitives:
            return self._primitives[key]
        meshes = self.doc.meshes
        if not 0 <= mesh < len(meshes):
            raise self.error(f"mesh {mesh} does not exist ({len(meshes)} meshes)")
        prims = meshes[mesh].primitives or []
        if not 0 <= prim < len(prims):
            raise self.error(f"mesh {mesh} has no primitive {prim} ({len(prims)} primitives)")
        p = prims[prim]
        what = f"mesh {mesh} primitive {prim}"
        mode = 4 if p.mode is None else p.mode
        if mode not in (4, 5, 6):
            kind = _MODES.get(mode, f"mode {mode!r}")
            raise self.error(f"{what} is {kind} (mode {mode}), not triangles: only triangles, strips and "
                             "fans are surfaces")
        attrs = p.attributes
        if getattr(attrs, "POSITION", None) is None:
            raise self.error(f"{what} has no POSITION")
        pos = self.accessor(attrs.POSITION, f"{what} POSITION")
        if pos.shape[1] != 3:
            raise self.error(f"{what}: POSITION must be VEC3, got {pos.shape[1]} components")
        n = pos.shape[0]
        if p.indices is not None:
            idx = self.accessor(p.indices, f"{what} indices")
            if idx.shape[1] != 1:
                raise self.error(f"{what}: indices must be SCALAR")
            order = idx[:, 0].astype(np.int64)
            if order.size and (order.max() >= n or order.min() < 0):
                raise self.error(f"{what}: an index is {int(order.max())}, but its vertices are 0 to {n - 1} "
                                 "(an accessor out of range)")
        else:
            order = np.arange(n, dtype=np.int64)
        faces = _triangles(order, mode)
        if not faces.shape[0]:
            raise self.error(f"{what} has no triangles ({order.size} vertices as {_MODES[mode]})")
        used = np.unique(faces)
        bad = ~np.isfinite(pos[used]).all(axis=1)
        if bad.any():
            k = int(used[np.flatnonzero(bad)[0]])
            raise self.error(f"{what} has a non-finite position: vertex {k} is {pos[k].tolist()}")
        nrm = None
        if getattr(attrs, "NORMAL", None) is not None:
            nrm = self.accessor(attrs.NORMAL, f"{what} NORMAL")
            if nrm.shape != (n, 3):
                raise self.error(f"{what}: NORMAL must be VEC3 with one per vertex ({n})")
        uv = None
        if getattr(attrs, "TEXCOORD_0", None) is not None:
            tc = self.accessor(attrs.TEXCOORD_0, f"{what} TEXCOORD_0")
            if tc.shape != (n, 2):
                raise self.error(f"{what}: TEXCOORD_0 must be VEC2 with one per vertex ({n})")
            if not np.isfinite(tc[used]).all():
                raise self.error(f"{what} has a non-finite TEXCOORD_0")
            uv = np.ascontiguousarray(np.column_stack([tc[:, 0], 1.0 - tc[:, 1]]))
            uv.flags.writeable = False
        faces = np.ascontiguousarray(faces, dtype=np.int32)
        faces.flags.writeable = False
        out = Primitive(pos, nrm, uv, faces)
        self._primitives[key] = out
        return out

    # -- images -------------------------------------------------------------
    def image(self, index: int, colorspace: str = "linear") -> np.ndarray:
        """Image ``index`` decoded as a texture file of that ``colorspace`` is,
        (H, W, 3) float32 (cached): values / their type's maximum, then sRGB-decoded
        for ``"srgb"`` (:func:`engine.trace.environment.load_image`).

        Raises GltfError when it cannot be read or decoded.
        """
        if (index, colorspace) in self._images:
            return self._images[index, colorspace]
        images = self.doc.images
        if not _int(index) or not 0 <= index < len(images):
            raise self.error(f"image {index!r} does not exist ({len(images)} images)")
        im = images[index]
        what = f"image {index}"
        if im.bufferView is not None:
            data, start, length, _ = self._view(im.bufferView, what)
            raw = data[start:start + length]
        elif isinstance(im.uri, str) and im.uri.startswith("data:"):
            try:
                raw = _data_uri(im.uri)
            except ValueError as exc:
                raise self.error(f"{what}: its data URI cannot be decoded: {exc}") from None
        elif isinstance(im.uri, str):
            raw = self._file(im.uri, what)
        else:
            raise self.error(f"{what} has neither a uri nor a bufferView")
        from engine.trace.environment import decode_image

        try:
            pixels = decode_image(raw, colorspace)
        except Exception as exc:  # any decoder failure: not an image we can read
            cause = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise self.error(f"{what} cannot be decoded as an image (PNG, JPEG): {cause}") from None
        pixels.flags.writeable = False
        self._images[index, colorspace] = pixels
        return pixels

    # -- nodes and animation ------------------------------------------------
    def local(self, index: int) -> tuple[tuple, bool]:
        """Node ``index``'s own transform ``((T, Q, S), sheared)`` (its matrix decomposed, or its
        translation, rotation and scale)."""
        node = self.doc.nodes[index]
        if node.matrix is not None and list(node.matrix) != list(np.eye(4).ravel()):
            m = np.asarray(node.matrix, dtype=np.float64)
            if m.shape != (16,) or not np.isfinite(m).all():
                raise self.error(f"node {index}: matrix must be 16 finite numbers")
            return decompose(m.reshape(4, 4).T)  # glTF matrices are column-major
        t = self._vector(index, "translation", node.translation, 3, IDENTITY[0])
        q = self._vector(index, "rotation", node.rotation, 4, IDENTITY[1])
        s = self._vector(index, "scale", node.scale, 3, IDENTITY[2])
        if not any(q):
            raise self.error(f"node {index}: rotation must be a unit quaternion, got {list(q)}")
        return (t, q, s), False

    def _vector(self, index, name, value, width, default):
        if value is None:
            return default
        if (not isinstance(value, list) or len(value) != width
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
                           for x in value)):
            raise self.error(f"node {index}: {name} must be {width} finite numbers, got {value!r}")
        return tuple(float(x) for x in value)

    def roots(self, scene: int | None = None) -> list[int]:
        """The root nodes of a scene (default: the file's ``scene``, else scene 0; a
        file without scenes: every node that is no node's child)."""
        doc = self.doc
        nodes = doc.nodes
        if doc.scenes:
            k = scene if scene is not None else (doc.scene if _int(doc.scene) else 0)
            if not 0 <= k < len(doc.scenes):
                raise self.error(f"scene {k} does not exist ({len(doc.scenes)} scenes)")
            roots = doc.scenes[k].nodes or []
        else:
            children = {c for n in nodes for c in (n.children or [])}
            roots = [i for i in range(len(nodes)) if i not in children]
        for r in roots:
            if not _int(r) or not 0 <= r < len(nodes):
                raise self.error(f"a scene lists node {r!r}, which does not exist ({len(nodes)} nodes)")
        return list(roots)

    def traverse(self, scene: int | None = None) -> list[tuple[int, int | None]]:
        """``(node, parent)`` of every node of a scene, depth first, children in
        file order (the order imported surfaces take)."""
        nodes = self.doc.nodes
        out: list[tuple[int, int | None]] = []
        seen: set[int] = set()
        stack = [(r, None) for r in reversed(self.roots(scene))]
        while stack:
            node, parent = stack.pop()
            if node in seen:
                raise self.error(f"node {node} is reached twice: the node hierarchy must be a tree")
            seen.add(node)
            out.append((node, parent))
            children = nodes[node].children or []
            for c in children:
                if not _int(c) or not 0 <= c < len(nodes):
                    raise self.error(f"node {node} has child {c!r}, which does not exist ({len(nodes)} nodes)")
            stack.extend((c, node) for c in reversed(children))
        return out

    def channels(self, animation: int) -> tuple[list[Channel], list[str]]:
        """The translation, rotation and scale channels of ``animation``, and
        what else it animates (for warnings: ``"morph target weights"``, ...)."""
        anim = self.doc.animations[animation]
        what = f"animation {animation}"
        out, ignored = [], []
        for c, ch in enumerate(anim.channels or []):
            target = ch.target
            path = getattr(target, "path", None)
            if path not in _PATHS:
                ignored.append("morph target weights" if path == "weights" else f"animated {path}")
                continue
            node = target.node
            if node is None:
                continue  # glTF 2.0: no node, no target (an extension's)
            if not _int(node) or not 0 <= node < len(self.doc.nodes):
                raise self.error(f"{what} channel {c}: node {node!r} does not exist")
            samplers = anim.samplers or []
            if not _int(ch.sampler) or not 0 <= ch.sampler < len(samplers):
                raise self.error(f"{what} channel {c}: sampler {ch.sampler!r} does not exist")
            out.append(self._channel(f"{what} sampler {ch.sampler}", samplers[ch.sampler], node, path))
        return out, ignored

    def _channel(self, what: str, sampler, node: int, path: str) -> Channel:
        interpolation = sampler.interpolation or "LINEAR"
        if interpolation not in ("LINEAR", "STEP", "CUBICSPLINE"):
            raise self.error(f"{what}: interpolation {interpolation!r} is not LINEAR, STEP or CUBICSPLINE")
        times = self.accessor(sampler.input, f"{what} input")
        if times.shape[1] != 1:
            raise self.error(f"{what}: the key times must be SCALAR")
        times = times[:, 0]
        if not np.isfinite(times).all() or np.any(np.diff(times) < 0.0) or times[0] < 0.0:
            raise self.error(f"{what}: the key times must be finite, >= 0 and increasing")
        values = self.accessor(sampler.output, f"{what} output")
        width = _PATHS[path]
        per = 3 if interpolation == "CUBICSPLINE" else 1
        if values.shape != (per * times.size, width):
            raise self.error(f"{what}: {path} needs {per * times.size} values of {width} numbers for "
                             f"{times.size} keys, got {values.shape[0]} of {values.shape[1]}")
        if not np.isfinite(values).all():
            raise self.error(f"{what}: its {path} values must be finite")
        rows = [tuple(float(x) for x in r) for r in values]
        if path == "rotation" and any(not any(r) for r in rows[per // 3::per]):
            raise self.error(f"{what}: a rotation key is the zero quaternion")
        ts = tuple(float(t) for t in times)
        if per == 1:
            return Channel(node, path, interpolation, ts, tuple(rows))
        return Channel(node, path, interpolation, ts, tuple(rows[1::3]), tuple(rows[0::3]), tuple(rows[2::3]))


def _triangles(order: np.ndarray, mode: int) -> np.ndarray:
    """Triangles (T, 3) of a primitive's vertex order: a list (mode 4), a
    strip (5: triangle i is (i, i + 1 + i % 2, i + 2 - i % 2), so all keep one
    winding) or a fan (6: (i + 1, i + 2, 0)), as glTF 2.0 section 3.7.2.1
    writes them."""
    n = order.size
    if mode == 4:
        k = n - n % 3
        return order[:k].reshape(-1, 3)
    if n < 3:
        return np.zeros((0, 3), np.int64)
    i = np.arange(n - 2)
    if mode == 5:
        odd = i % 2
        return np.stack([order[i], order[i + 1 + odd], order[i + 2 - odd]], axis=1)
    return np.stack([order[i + 1], order[i + 2], np.full(n - 2, order[0])], axis=1)
