"""Write the project's own mesh files (closed, outward-wound), as ASCII PLY.

``python -m scenes.meshes.make_meshes [FOLDER]`` (default: this folder)
writes:

- ``gem.ply``: a faceted gem (a round brilliant simplified to 8-fold
  symmetry): an octagonal table (one polygon, which the loader fans into
  triangles), a crown of 16 triangles, a girdle and a pavilion of 8
  triangles meeting at the culet.  For ``smooth = false``.
- ``icosphere.ply``: an icosahedron subdivided 3 times (1280 triangles) on
  the unit sphere, with the exact sphere normals as vertex normals and
  (u, v) = the sphere kind's (docs/scene-format.md), so ``smooth = true``
  renders it round.

Numbers are written with ``repr``, so the files read back to the same
floats; the output depends on nothing but this script.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def write_ply(path, positions, faces, normals=None, uv=None, comment=""):
    """An ASCII PLY file: vertices (x, y, z[, nx, ny, nz][, u, v]) and faces
    (lists of vertex indices, any length >= 3)."""
    pos = np.asarray(positions, np.float64)
    cols = [pos]
    props = ["x", "y", "z"]
    if normals is not None:
        cols.append(np.asarray(normals, np.float64))
        props += ["nx", "ny", "nz"]
    if uv is not None:
        cols.append(np.asarray(uv, np.float64))
        props += ["u", "v"]
    table = np.hstack(cols)
    lines = ["ply", "format ascii 1.0"]
    if comment:
        lines.append(f"comment {comment}")
    lines.append(f"element vertex {len(pos)}")
    lines += [f"property double {p}" for p in props]
    lines += [f"element face {len(faces)}", "property list uchar int vertex_indices", "end_header"]
    lines += [" ".join(repr(float(x)) for x in row) for row in table]
    lines += [" ".join(str(int(i)) for i in [len(f), *f]) for f in faces]
    Path(path).write_text("\n".join(lines) + "\n")


def gem(n=8, table=0.55, crown=0.32, pavilion=0.8):
    """A faceted gem of girdle radius 1 centred on the y axis: (positions, faces)."""
    pts, faces = [], []
    ang = lambda k, half=0.0: 2.0 * math.pi * (k + half) / n  # noqa: E731
    top = [len(pts) + k for k in range(n)]
    pts += [(table * math.cos(ang(k)), crown, -table * math.sin(ang(k))) for k in range(n)]
    girdle = [len(pts) + k for k in range(n)]
    pts += [(math.cos(ang(k, 0.5)), 0.0, -math.sin(ang(k, 0.5))) for k in range(n)]
    culet = len(pts)
    pts.append((0.0, -pavilion, 0.0))
    faces.append(top)  # the table: counter-clockwise seen from +y (outward normal +y)
    for k in range(n):
        k1 = (k + 1) % n
        faces.append([top[k], girdle[k], top[k1]])  # crown: star facets
        faces.append([top[k1], girdle[k], girdle[k1]])  # crown: bezel facets
        faces.append([girdle[k1], girdle[k], culet])  # pavilion
    return np.array(pts), faces


def icosphere(levels=3):
    """A unit icosphere: (positions, triangles), outward wound."""
    t = (1.0 + math.sqrt(5.0)) / 2.0
    v = [(-1, t, 0), (1, t, 0), (-1, -t, 0), (1, -t, 0), (0, -1, t), (0, 1, t), (0, -1, -t), (0, 1, -t),
         (t, 0, -1), (t, 0, 1), (-t, 0, -1), (-t, 0, 1)]
    pts = [np.array(p, np.float64) / np.linalg.norm(p) for p in v]
    tris = [(0, 11, 5), (0, 5, 1), (0, 1, 7), (0, 7, 10), (0, 10, 11), (1, 5, 9), (5, 11, 4), (11, 10, 2),
            (10, 7, 6), (7, 1, 8), (3, 9, 4), (3, 4, 2), (3, 2, 6), (3, 6, 8), (3, 8, 9), (4, 9, 5),
            (2, 4, 11), (6, 2, 10), (8, 6, 7), (9, 8, 1)]
    for _ in range(levels):
        mid = {}

        def middle(a, b):
            key = (min(a, b), max(a, b))
            if key not in mid:
                p = pts[a] + pts[b]
                pts.append(p / np.linalg.norm(p))
                mid[key] = len(pts) - 1
            return mid[key]

        tris = [f for a, b, c in tris for f in
                ((a, middle(a, b), middle(c, a)), (b, middle(b, c), middle(a, b)),
                 (c, middle(c, a), middle(b, c)), (middle(a, b), middle(b, c), middle(c, a)))]
    return np.array(pts), [list(f) for f in tris]


def sphere_uv(p):
    """The sphere kind's (u, v) of unit points (docs/scene-format.md): u = atan2(-z, x) / 2 pi, v = theta / pi."""
    u = np.mod(np.arctan2(-p[:, 2], p[:, 0]) / (2.0 * math.pi), 1.0)
    v = np.arccos(np.clip(p[:, 1], -1.0, 1.0)) / math.pi
    return np.stack([u, v], axis=1)


def main(argv=None) -> int:
    out = Path(argv[0]) if argv else HERE
    out.mkdir(parents=True, exist_ok=True)
    pos, faces = gem()
    write_ply(out / "gem.ply", pos, faces, comment="faceted gem, scenes/meshes/make_meshes.py")
    pos, faces = icosphere(3)
    write_ply(out / "icosphere.ply", pos, faces, normals=pos, uv=sphere_uv(pos),
              comment="icosphere (3 subdivisions), scenes/meshes/make_meshes.py")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
