"""``kind = "mesh"``: triangles given by a file, placed by the surface's transform.

A mesh has no (u, v) grid: its triangles are its surface, and they go
through back-projection like a grid's (docs/scene-format.md "Meshes",
docs/surfaces.md).  Where they come from is said in two functions only,
:func:`source` (the mesh as read: bounds, counts, open edges) and
:func:`arrays` (its vertex arrays in object space); both read the file
``path`` once and cache it (:mod:`engine.kinds.meshfile`): a mesh file, or
one ``primitive`` (mesh, primitive) of a glTF file (read by
:mod:`engine.scene.gltf`).  The reference tracer traces the same triangles.
"""

from __future__ import annotations

import os
import warnings

import numpy as np

from engine.kinds.meshfile import MeshFile, MeshFileError, MeshWarning, object_arrays, read_mesh
from engine.kinds.surfaces import Kind, KindField, Mesh, aligned_box, transform_normals, transform_points

#: The ``path`` field's reason it cannot be keyed (after "cannot be keyed").
_PATH_NOT_KEYABLE = ": a mesh's file is read once; animate its transform (translate, rotate, scale)"


def _primitive(g) -> tuple[int, int]:
    return tuple(g.get("primitive", (0, 0)))


def source(g) -> MeshFile:
    """The mesh as read (cached): its file's triangles (a glTF file's
    ``primitive``), in object space."""
    return read_mesh(g["path"], _primitive(g))


def arrays(g):
    """The mesh's vertex arrays in object space, (pos, nrm, uv, tris), cached
    and read-only: shared vertices with vertex normals (``smooth``), else
    three vertices per triangle with its face normal."""
    return object_arrays(g["path"], g.get("smooth", True), _primitive(g))


def triangles(surface) -> Mesh:
    """A mesh surface's :class:`engine.kinds.surfaces.Mesh` in world space: the
    cached arrays through the surface's transform.  ``uv`` and ``tris`` are
    the cache's read-only arrays.

    Parameters
    ----------
    surface : engine.scene.Surface
        Of this kind, ``geometry["path"]`` resolved (the loader makes it absolute).
    """
    pos, nrm, uv, tris = arrays(surface.geometry)
    # a mesh's triangles are its surface: no vertex bends (engine.kinds.surfaces.Mesh)
    return Mesh(np.ascontiguousarray(transform_points(surface, pos)),
                np.ascontiguousarray(transform_normals(surface, nrm)), uv, tris, np.zeros(pos.shape[0]),
                np.zeros((tris.shape[0], 9)))


def bounds(g):
    """The box of the vertices that triangles use."""
    lo, hi = source(g).bounds
    return aligned_box(lo[None], hi[None])


def mesh_size(g, resolution):
    """(vertices, triangles): a flat mesh has three vertices per triangle."""
    m = source(g)
    tris = m.faces.shape[0]
    return (m.positions.shape[0] if g.get("smooth", True) else 3 * tris), tris


def load(where, g, base_dir, transparent):
    """The file: resolved from ``base_dir`` (made absolute in ``g``), read once
    (cached for the frames) and checked; a transparent mesh that is open or
    inconsistently wound gets a :class:`engine.kinds.meshfile.MeshWarning`."""
    from engine.scene.checks import show

    path = g["path"]
    full = os.path.normpath(os.path.join(base_dir if base_dir is not None else os.getcwd(), path))
    if not os.path.isfile(full):
        raise where.error(f"path must name an existing mesh file, got {show(path)} (looked for {full})")
    try:
        mesh = read_mesh(full, _primitive(g))
    except MeshFileError as exc:
        raise where.error(f"path {show(path)} {exc}") from None
    except OSError as exc:
        raise where.error(f"path {show(path)} cannot be read: {exc.strerror or exc}") from None
    g["path"] = full
    if mesh.open_edges and transparent:
        warnings.warn(MeshWarning(str(where.error(
            f"path {show(path)} is transparent but not closed and consistently wound: "
            f"{mesh.open_edges} open edge{'s' if mesh.open_edges != 1 else ''} (refraction takes the "
            "normal's side as inside or outside, so rays through it may bend the wrong way)"))),
            stacklevel=2)


KIND = Kind(
    name="mesh",
    # a mesh file (engine.kinds.meshfile), relative to the scene file; load resolves it
    fields={"path": KindField("string", {"nonempty": True}, interpolation=None, not_keyable=_PATH_NOT_KEYABLE),
            "smooth": KindField("boolean", interpolation="step", default=True),
            # a glTF file's triangles: which of its meshes and which of that mesh's primitives (from 0)
            "primitive": KindField("int_pair", {"ge": 0}, interpolation=None, default=(0, 0),
                                   not_keyable=": a mesh's triangles are read once; animate its transform")},
    closed=True,
    bounds=bounds,
    mesh_size=mesh_size,
    triangles=triangles,
    load=load,
)
