"""The surface kinds: one module each, registered in :data:`KINDS`.

A kind's module (``sphere.py``, ``rectangle.py``, ``box.py``, ``disk.py``,
``cylinder.py``, ``torus.py``, ``bezier.py``, ``hair.py``, ``mesh.py``) holds
everything the engine knows about it, in its :class:`engine.kinds.surfaces.Kind`
record: its geometry fields (gathered by the field table,
:data:`engine.scene.fields.FIELDS`) and their relations, its evaluation at
(u, v) and tessellation, its bounds for the memory estimate, whether it is
closed, and how the reference tracer intersects it.  The rest of the engine
asks the record, never the kind's name.  What the kinds share is
:mod:`engine.kinds.surfaces` (the record, vectors, axis frames, grid seams,
the transform); :mod:`engine.kinds.tessellate` builds any kind's grids and
:mod:`engine.kinds.meshfile` reads mesh files.

Adding a kind is one new module that defines ``KIND``, listed below, plus
its tests (and its rows in docs/scene-format.md and docs/surfaces.md).
"""

import engine.kinds.bezier as bezier
import engine.kinds.box as box
import engine.kinds.cylinder as cylinder
import engine.kinds.disk as disk
import engine.kinds.hair as hair
import engine.kinds.mesh as mesh
import engine.kinds.rectangle as rectangle
import engine.kinds.sphere as sphere
import engine.kinds.torus as torus
from engine.kinds.surfaces import Kind

__all__ = ["KINDS", "Kind", "kind_of"]

#: Every surface kind by name, in the order messages list them.
KINDS: dict[str, Kind] = {k.name: k for k in (sphere.KIND, rectangle.KIND, box.KIND, disk.KIND, cylinder.KIND,
                                               torus.KIND, bezier.KIND, hair.KIND, mesh.KIND)}


def kind_of(surface) -> Kind:
    """The record of ``surface.kind``.

    Raises
    ------
    ValueError
        For a kind that is not one of :data:`KINDS` (validated scenes have none).
    """
    kind = KINDS.get(surface.kind)
    if kind is None:
        raise ValueError(f"surface {surface.id!r}: unknown kind {surface.kind!r}")
    return kind
