"""Mesh files of ``kind = "mesh"`` (docs/scene-format.md "Surface kinds"): read once, cached.

A glTF file's primitives are meshes too: :func:`read_mesh` takes them from
the file's read-once asset (:mod:`engine.scene.gltf`), keyed by the file and
(mesh, primitive), and everything below treats them as it treats a file's.

A mesh is a surface whose tessellation is given.  :func:`read_mesh` reads a
``.ply``, ``.obj`` or ``.stl`` file with meshio (an ``.off`` file with the
small reader here: meshio's takes triangles only), splits its
polygons into triangles and checks it; the result is cached by resolved
path, size and modification time, so that validation, budget, every frame
of an animation and the reference tracer read the file once.
:func:`object_arrays` gives its vertex arrays in object space, and the mesh
kind (:func:`engine.kinds.mesh.triangles`) places them in world space per
frame, as :func:`engine.store.raster.mesh_arrays` does for the parametric
kinds: only the transform is computed per frame.

Conventions
-----------
- Polygons are split into a fan ``(v0, vk, vk+1)``, in file order.  A quad
  ``(a, b, c, d)`` becomes ``(a, b, c), (a, c, d)``: the split the
  parametric kinds use for a grid quad ``(i, j), (i+1, j), (i+1, j+1),
  (i, j+1)`` (:func:`engine.store.raster._grid_triangles`).
- ``smooth = true``: one vertex per file vertex, with the file's vertex
  normals where it has them, else the area-weighted average of the normals
  of the faces around the vertex (the sum of their unnormalised cross
  products, normalised).  ``smooth = false``: every triangle gets three
  vertices of its own that carry its face normal, so the back-projection's
  interpolation of vertex normals gives the face normal everywhere on it
  (flat shading with no change to the kernels).
- (u, v): the file's texture coordinates where it has one pair per vertex
  (PLY ``u, v`` / ``s, t`` / ``texture_u, texture_v``; OBJ ``vt`` when
  there is one per ``v``: meshio reads the vertex index of each face
  corner only), else 0.  Values in [0, 1] are kept as they are (1 stays 1,
  as a parametric kind's last grid line); others are taken modulo 1.
- Open edges: with the vertices welded by equal positions, an edge is
  closed when exactly two faces use it, once in each direction; any other
  edge (a border, a non-manifold edge, or two faces wound alike) is open.

The face normals of ``smooth = false`` and the averaged normals are
computed in object space and transformed like any kind's normals
(:func:`engine.kinds.surfaces.transform_normals`, in :mod:`engine.kinds.mesh`).
"""

from __future__ import annotations

import functools
import os
from typing import NamedTuple

import numpy as np

from engine.kinds.surfaces import cross, dot, normalize

__all__ = ["EXTENSIONS", "MeshFile", "MeshFileError", "MeshWarning", "count_open_edges", "object_arrays",
           "read_mesh", "unit_normals", "wrap_uv"]

#: The file types the mesh kind reads (lower case; the check ignores case).
EXTENSIONS = (".ply", ".obj", ".stl", ".off")
#: Names of the texture coordinates in PLY vertex properties, in the order tried.
_UV_NAMES = (("u", "v"), ("s", "t"), ("texture_u", "texture_v"), ("texture_s", "texture_t"))
_NORMAL_NAMES = ("nx", "ny", "nz")
#: File normals whose lengths are all within this of 1 are used as given; else normalised.
UNIT_TOLERANCE = 1e-9


class MeshFileError(ValueError):
    """A mesh file that cannot be used; the message says why, without the file's name."""


class MeshWarning(UserWarning):
    """A usable mesh that will not render as meant (a transparent mesh that is open)."""


class MeshFile(NamedTuple):
    """One mesh file, triangulated, in object space (arrays read-only).

    Attributes
    ----------
    positions : ndarray of shape (V, 3), float64
    normals : ndarray of shape (V, 3), float64 or None
        The file's vertex normals, normalised unless they are unit to
        :data:`UNIT_TOLERANCE` already (None if it has none, or if any is zero).
    uv : ndarray of shape (V, 2), float64
        Texture coordinates (see the module notes), zeros if none.
    faces : ndarray of shape (T, 3), int32
        Triangles, in file order (polygons fanned).
    open_edges : int
        Edges not shared by exactly two faces wound oppositely (welded by position).
    has_uv : bool
    """

    positions: np.ndarray
    normals: np.ndarray | None
    uv: np.ndarray
    faces: np.ndarray
    open_edges: int
    has_uv: bool

    @property
    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) of the vertices that faces use, (3,) each."""
        used = self.positions[np.unique(self.faces)]
        return used.min(axis=0), used.max(axis=0)


def _read_only(*arrays):
    for a in arrays:
        if a is not None:
            a.flags.writeable = False


def _triangles(mesh) -> np.ndarray:
    """Every polygon cell of a meshio mesh fanned into triangles, in cell order."""
    out = []
    for block in mesh.cells:
        if block.type not in ("triangle", "quad", "polygon") and not block.type.startswith("polygon"):
            continue  # points, lines, volume cells: not a surface
        data = block.data
        if isinstance(data, list):  # ragged polygons
            rows = data
        else:
            data = np.asarray(data, dtype=np.int64)
            if data.ndim != 2 or data.shape[1] < 3:
                continue
            if data.shape[1] == 3:
                out.append(data)
                continue
            k = data.shape[1]
            fan = np.empty((data.shape[0], k - 2, 3), np.int64)
            fan[:, :, 0] = data[:, :1]
            fan[:, :, 1] = data[:, 1:-1]
            fan[:, :, 2] = data[:, 2:]
            out.append(fan.reshape(-1, 3))
            continue
        for row in rows:
            row = np.asarray(row, dtype=np.int64)
            if row.size >= 3:
                out.append(np.stack([np.full(row.size - 2, row[0]), row[1:-1], row[2:]], axis=1))
    return np.concatenate(out) if out else np.zeros((0, 3), np.int64)


def _point_pair(point_data, names, n):
    for a, b in names:
        if a in point_data and b in point_data:
            x, y = np.asarray(point_data[a], np.float64), np.asarray(point_data[b], np.float64)
            if x.shape == (n,) and y.shape == (n,):
                return np.stack([x, y], axis=1)
    return None


def _file_uv(point_data, n):
    uv = _point_pair(point_data, _UV_NAMES, n)
    if uv is None and "obj:vt" in point_data:
        vt = np.asarray(point_data["obj:vt"], np.float64)
        if vt.ndim == 2 and vt.shape[0] == n and vt.shape[1] >= 2:
            uv = vt[:, :2].copy()
    return uv


def _file_normals(point_data, n):
    if all(k in point_data for k in _NORMAL_NAMES):
        nrm = np.stack([np.asarray(point_data[k], np.float64) for k in _NORMAL_NAMES], axis=1)
    elif "obj:vn" in point_data:
        nrm = np.asarray(point_data["obj:vn"], np.float64)
    else:
        return None
    if nrm.shape != (n, 3):
        return None
    return unit_normals(nrm)


def unit_normals(nrm: np.ndarray) -> np.ndarray | None:
    """A file's vertex normals (V, 3) as the mesh kind uses them: as given when
    unit to :data:`UNIT_TOLERANCE`, else normalised; None when one is
    non-finite or zero (then the faces' normals are averaged instead)."""
    nrm = np.asarray(nrm, np.float64)
    if not np.isfinite(nrm).all():
        return None
    length = np.sqrt(dot(nrm, nrm))
    if not (length > 0.0).all():
        return None  # a zero normal cannot be interpolated: compute them instead
    if np.all(np.abs(length - 1.0) <= UNIT_TOLERANCE):
        return nrm  # unit already: as given, bit for bit (a tessellation written out reads back the same)
    return nrm / length[:, None]


def wrap_uv(uv: np.ndarray) -> np.ndarray:
    """Texture coordinates modulo 1, except that values in [0, 1] stay as they are."""
    uv = np.asarray(uv, np.float64)
    return np.where((uv >= 0.0) & (uv <= 1.0), uv, uv - np.floor(uv))


def _weld(positions: np.ndarray) -> np.ndarray:
    """Per vertex, the index of the first vertex with the same position
    (a lexicographic sort; ``np.unique(axis=0)`` is several times slower)."""
    n = positions.shape[0]
    order = np.lexsort((positions[:, 2], positions[:, 1], positions[:, 0]))
    p = positions[order]
    new = np.ones(n, dtype=bool)
    new[1:] = np.any(p[1:] != p[:-1], axis=1)
    group = np.cumsum(new) - 1
    out = np.empty(n, np.int64)
    out[order] = group
    return out


def count_open_edges(positions: np.ndarray, faces: np.ndarray) -> int:
    """Edges of ``faces`` (T, 3) not used exactly once in each direction,
    with vertices welded where their ``positions`` (V, 3) are equal."""
    if not faces.shape[0]:
        return 0
    f = _weld(np.asarray(positions, np.float64))[faces]
    a = f.reshape(-1)
    b = f[:, [1, 2, 0]].reshape(-1)
    keep = a != b  # a degenerate triangle's collapsed edge is no edge
    a, b = a[keep], b[keep]
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    key = lo * (int(f.max()) + 1) + hi
    order = np.argsort(key)
    key = key[order]
    forward = (a < b)[order]
    start = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
    uses = np.diff(np.r_[start, key.size])
    n_fwd = np.add.reduceat(forward.astype(np.int64), start)
    return int(np.count_nonzero(~((uses == 2) & (n_fwd == 1))))


def read_mesh(path: str | os.PathLike, primitive: tuple[int, int] = (0, 0)) -> MeshFile:
    """The mesh file at ``path``, read, triangulated and checked (cached).

    The cache is keyed by the absolute path, the file's size and its
    modification time: an edited file is read again, an unchanged one never.
    A glTF file (``.gltf``, ``.glb``) holds many meshes: ``primitive`` =
    (mesh, primitive) says which one's triangles (:meth:`engine.scene.gltf.Asset.primitive`,
    in the file's read-once cache); every other file is one mesh, (0, 0).

    Raises
    ------
    MeshFileError
        Unknown extension, unreadable or unparseable file, no faces, face
        indices out of range, non-finite vertices.  The message names the cause.
    FileNotFoundError
        There is no such file.
    """
    full = os.path.abspath(os.fspath(path))
    ext = os.path.splitext(full)[1].lower()
    if ext in GLTF_EXTENSIONS:
        return _gltf_mesh(full, tuple(primitive))
    if ext not in EXTENSIONS:
        raise MeshFileError(f"has an unknown extension {ext or '(none)'!r} "
                            "(use .ply, .obj, .stl, .off, .gltf or .glb)")
    if tuple(primitive) != (0, 0):
        raise MeshFileError(f"is one mesh: primitive must be [0, 0] (it picks a glTF file's), "
                            f"got {list(primitive)}")
    return _read_cached(*_file_key(full))


#: glTF files, whose meshes are read by engine.scene.gltf.
GLTF_EXTENSIONS = (".gltf", ".glb")


def _gltf_mesh(full: str, primitive: tuple[int, int]) -> MeshFile:
    if not os.path.isfile(full):
        raise FileNotFoundError(full)
    return _gltf_cached(*_file_key(full), primitive)


@functools.lru_cache(maxsize=256)  # a glTF scene has a mesh per primitive
def _gltf_cached(path: str, size: int, mtime_ns, primitive: tuple[int, int]) -> MeshFile:
    """A glTF primitive (:meth:`engine.scene.gltf.Asset.primitive`) as a mesh file: its
    normals and (u, v) taken as a file's (:func:`unit_normals`, :func:`wrap_uv`)."""
    from engine.scene.gltf import GltfError, read_gltf

    try:
        prim = read_gltf(path).primitive(*primitive)
    except GltfError as exc:
        raise MeshFileError(exc.cause) from None
    pos, faces = prim.positions, prim.faces
    nrm = None if prim.normals is None else unit_normals(prim.normals)
    uv = np.zeros((pos.shape[0], 2)) if prim.uv is None else np.ascontiguousarray(wrap_uv(prim.uv))
    if nrm is not None:
        nrm = np.ascontiguousarray(nrm)
    out = MeshFile(pos, nrm, uv, faces, count_open_edges(pos, faces), prim.uv is not None)
    _read_only(nrm, uv)
    return out


def _file_key(full: str) -> tuple:
    """(path, size, mtime): what the caches of a file's meshes are keyed by.
    A glTF file's meshes also change with its external files (a ``.bin``
    beside a ``.gltf``): its mtime comes with the asset's generation
    (:func:`engine.scene.gltf.read_gltf` reads a changed asset again)."""
    st = os.stat(full)
    if os.path.splitext(full)[1].lower() in GLTF_EXTENSIONS:
        from engine.scene.gltf import GltfError, read_gltf

        try:
            return full, st.st_size, (st.st_mtime_ns, read_gltf(full).generation)
        except GltfError as exc:
            raise MeshFileError(exc.cause) from None
    return full, st.st_size, st.st_mtime_ns


def _read_off(path: str):
    """An OFF file's (points (V, 3), triangles (T, 3)), polygons fanned.

    meshio's OFF reader takes triangles only (and one space between the
    counts), so the format, which is a few lines of text, is read here:
    ``OFF``, then ``V F E``, then V lines of x y z, then F lines of
    ``n i1 ... in`` (colours after the indices are ignored); ``#`` starts a
    comment."""
    with open(path, "rb") as f:
        text = f.read().decode("utf-8", errors="strict")
    lines = [ln.split("#", 1)[0].split() for ln in text.splitlines()]
    words = [w for w in lines if w]
    if not words or not words[0][0].upper().endswith("OFF"):
        raise ValueError("the first line must be OFF")
    if words[0][0].upper() != "OFF":
        raise ValueError(f"only plain OFF is read, got {words[0][0]}")
    head = words[0][1:] or (words[1] if len(words) > 1 else [])
    body = words[1:] if words[0][1:] else words[2:]
    if len(head) < 2:
        raise ValueError("expected the counts of vertices and faces after OFF")
    nv, nf = int(head[0]), int(head[1])
    if nv < 0 or nf < 0 or len(body) < nv + nf:
        raise ValueError(f"expected {nv} vertices and {nf} faces, the file ends before")
    points = np.array([[float(x) for x in w[:3]] for w in body[:nv]], dtype=np.float64).reshape(nv, 3)
    tris = []
    for w in body[nv:nv + nf]:
        k = int(w[0])
        if k < 3 or len(w) < k + 1:
            raise ValueError(f"a face must list n >= 3 vertex indices after its n, got {' '.join(w)}")
        idx = [int(x) for x in w[1:k + 1]]
        tris.extend((idx[0], idx[j], idx[j + 1]) for j in range(1, k - 1))
    return points, np.array(tris, dtype=np.int64).reshape(-1, 3), {}


def _read_meshio(path: str, fmt: str):
    """(points, triangles, point_data) read with meshio's reader of ``fmt``
    (called directly: ``meshio.read`` prints and exits on a parse error)."""
    import importlib

    reader = importlib.import_module(f"meshio.{fmt}")
    mesh = reader.read(path)
    return mesh.points, _triangles(mesh), mesh.point_data


@functools.lru_cache(maxsize=16)
def _read_cached(path: str, size: int, mtime_ns: int) -> MeshFile:
    ext = os.path.splitext(path)[1].lower()
    try:
        points, faces, point_data = _read_off(path) if ext == ".off" else _read_meshio(path, ext[1:])
    except Exception as exc:  # any parser failure: the file is not a mesh we can read
        cause = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise MeshFileError(f"cannot be read as a {ext[1:].upper()} mesh: {cause}") from None
    pos = np.ascontiguousarray(np.asarray(points, dtype=np.float64))
    if pos.ndim != 2 or pos.shape[1] not in (2, 3):
        raise MeshFileError(f"has vertices of {pos.shape[1] if pos.ndim == 2 else 0} coordinates, not 3")
    if pos.shape[1] == 2:
        pos = np.ascontiguousarray(np.column_stack([pos, np.zeros(len(pos))]))
    if not faces.shape[0]:
        raise MeshFileError("has no faces (triangles or polygons)")
    if faces.min() < 0 or faces.max() >= pos.shape[0]:
        bad = int(faces.max()) if faces.max() >= pos.shape[0] else int(faces.min())
        raise MeshFileError(f"has a face that uses vertex {bad}, but its vertices are 0 to {pos.shape[0] - 1}")
    finite = np.isfinite(pos).all(axis=1)
    if not finite.all():  # only vertices that faces use must be finite
        used = np.unique(faces)
        finite = np.isfinite(pos[used]).all(axis=1)
    if not finite.all():
        k = int(used[np.flatnonzero(~finite)[0]])
        raise MeshFileError(f"has a non-finite vertex: vertex {k} is {pos[k].tolist()}")
    n = pos.shape[0]
    uv = _file_uv(point_data, n)
    has_uv = uv is not None
    uv = np.ascontiguousarray(wrap_uv(uv) if has_uv else np.zeros((n, 2)))
    nrm = _file_normals(point_data, n)
    faces = np.ascontiguousarray(faces, dtype=np.int32)
    out = MeshFile(pos, nrm, uv, faces, count_open_edges(pos, faces), has_uv)
    _read_only(pos, nrm, uv, faces)
    return out


def _face_cross(pos: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(p1 - p0) x (p2 - p0) of each triangle: twice its area along its normal."""
    p0, p1, p2 = pos[faces[:, 0]], pos[faces[:, 1]], pos[faces[:, 2]]
    return cross(p1 - p0, p2 - p0)


def _vertex_normals(pos: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted averages of the faces' normals at each vertex (zero where none)."""
    cross = _face_cross(pos, faces)
    acc = np.zeros_like(pos)
    for k in range(3):
        for c in range(3):
            acc[:, c] += np.bincount(faces[:, k], weights=cross[:, c], minlength=pos.shape[0])
    return normalize(acc)


@functools.lru_cache(maxsize=256)  # a glTF scene has a mesh per primitive
def _object_cached(path: str, size: int, mtime_ns, smooth: bool, primitive=(0, 0)):
    ext = os.path.splitext(path)[1].lower()
    mesh = _gltf_mesh(path, primitive) if ext in GLTF_EXTENSIONS else _read_cached(path, size, mtime_ns)
    pos, faces, uv = mesh.positions, mesh.faces, mesh.uv
    if smooth:
        nrm = mesh.normals if mesh.normals is not None else _vertex_normals(pos, faces)
        out = (pos, np.ascontiguousarray(nrm), uv, faces)
    else:
        corners = faces.reshape(-1)
        fn = np.repeat(normalize(_face_cross(pos, faces)), 3, axis=0)
        tris = np.arange(corners.size, dtype=np.int32).reshape(-1, 3)
        out = (np.ascontiguousarray(pos[corners]), np.ascontiguousarray(fn),
               np.ascontiguousarray(uv[corners]), tris)
    _read_only(*out)
    return out


def object_arrays(path: str, smooth: bool = True, primitive: tuple[int, int] = (0, 0)):
    """The mesh's vertex arrays in object space, (pos, nrm, uv, tris) (cached, read-only).

    ``smooth``: shared vertices with vertex normals; else three vertices per
    triangle with its face normal (see the module notes).  ``primitive``:
    a glTF file's (mesh, primitive), as :func:`read_mesh`.
    """
    primitive = tuple(int(k) for k in primitive)
    read_mesh(path, primitive)  # checks the extension; reads the file unless cached
    return _object_cached(*_file_key(os.path.abspath(os.fspath(path))), bool(smooth), primitive)
