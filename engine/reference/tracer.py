"""An exact analytic ray tracer of the scene model: the yardstick for accuracy.

It follows the rules of docs/how-it-works.md "The refraction trace" with exact ray
geometry instead of the point store:

- Eye rays go through the pixel centres (:meth:`engine.camera.View.world_directions`).
  With ``[camera] samples = N`` they go through the N x N sub-pixel centres
  (the camera's sample grid, :func:`engine.camera.sample_view_of`) and each
  pixel is the mean of its samples, exactly as the renderer does it.
- At the nearest hit (ray parameter t > ``eps``): C = texture, material or checker
  colour at the hit's exact (u, v) (:func:`engine.trace.shade.surface_color`),
  I_near = :func:`engine.trace.shade.shade` with V = -ray direction.
- With ``[scene] shadows = true`` each light's term there is multiplied by
  its visibility (docs/scene-format.md "Shadows"), from an exact shadow ray
  towards the light through the same geometry, not refracted: every
  crossing of a surface multiplies by its 1 - opacity
  (:func:`engine.reference._kernels.visibility`; the ray starts ``eps``
  off P along the normal, on the light's side).  Without shadows the
  kernels get :class:`engine.trace.shade.NoShadows` and the image is the same,
  bit for bit, as before shadows existed.
- Opacity 1 stops the chain.  Otherwise the ray refracts (Snell; N turned to
  face V, cos1 = N.V, eta = ambient_ior / ior when entering, that is when
  D.N_outward < 0, else ior / ambient_ior; k = 1 - eta^2 (1 - cos1^2);
  k >= 0: T = -eta V + (eta cos1 - sqrt(k)) N, k < 0: total internal
  reflection T = 2 cos1 N - V) and continues from the hit point along T.
- Colours composite from the back: I = t I_near + (1 - t) I_far.  A ray that
  finds nothing, and the ray leaving a transparent point found after
  ``max_depth`` refractions (the chain's point max_depth + 1), take
  :func:`engine.trace.environment.environment_color`.

Geometry.  Each surface kind's record (:data:`engine.kinds.KINDS`) says how
it is traced.  Kinds with exact primitives
(:attr:`engine.kinds.surfaces.Kind.primitives`: sphere, rectangle (two-sided),
box (six rectangles with outward normals), disk and cylinder (side, and caps
if ``caps``)) are intersected exactly in the surface's object space: the
world ray is mapped with the inverse of the affine transform
P' = pivot + R (S P - pivot) + translate (R = Rz Ry Rx, degrees), which
keeps the ray parameter, and the object normal goes back to the world as
normalize(R (N / scale)) -- so non-uniform scale is exact.  (u, v) are
solved from each kind's parameterisation (docs/scene-format.md).  The other
kinds with (u, v) grids (torus, bezier, hair) are traced as fine triangle
meshes from :func:`engine.kinds.tessellate.tessellate` at a higher resolution
(:data:`MESH_REFINE` times the surface's, at least the kind's
:attr:`engine.kinds.surfaces.Kind.reference_resolution`),
with normal and (u, v) interpolated barycentrically (Moller-Trumbore), and
a bounding box per block of :data:`BLOCK` x :data:`BLOCK` quads.  A kind
whose triangles are given (``kind = "mesh"``) is traced as they are, with the
vertices, normals and (u, v) the engine back-projects
(:func:`engine.store.raster.surface_mesh`), in blocks of :data:`MESH_LEAF`
triangles that a BVH over them groups (:func:`engine.reference._kernels.build_bvh`).
The blocks of every surface are then the leaves of one BVH, which the
kernels walk depth first: a ray costs in proportion to the log of the
triangles it could meet, not to their number (100k triangles and more).

This module is the Python side: it flattens the scene into
:class:`ReferenceTables` and hands them to the numba kernels of
:mod:`engine.reference._kernels` (arrays in, arrays out) as small
NamedTuples; one ``prange`` iteration per image row writes only that row,
so images are bit-identical for any thread count.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

import engine.reference._kernels as K
from engine.kinds import kind_of
from engine.kinds.surfaces import affine
from engine.reference._kernels import (  # noqa: F401  (the table layout, public here as before)
    BI_COUNT, BI_MAT, BI_START, BI_SURFACE, K_CYLINDER, K_DISK, K_RECT, K_SPHERE, PF_COLS, PF_INV,
    PF_NRM, PF_PAR, PI_COLS, PI_KIND, PI_MAT, PI_SURFACE, R_CB, R_CG, R_CR, R_DX, R_DY, R_DZ,
    R_ENTERING, R_IB, R_IG, R_INDEX, R_IR, R_MESH, R_NX, R_NY, R_NZ, R_OPACITY, R_PX, R_PY, R_PZ,
    R_SURFACE, R_T, R_TIR, R_TX, R_TY, R_TZ, R_U, R_V, REC_COLS, TRI_COLS, Geometry, Occluders,
    TraceParams)
from engine.camera import ViewArrays, block_mean, sample_view_of, samples_of
from engine.samples import base_samples, refine_samples
from engine.trace.environment import environment_arrays
from engine.trace.shade import M_OPACITY, NoShadows, Shading, light_table, material_table
from engine.trace.texture import texture_arrays

#: Triangles of a kind traced as a mesh are grouped in blocks of BLOCK x BLOCK quads, one bounding box each.
BLOCK = 8
#: Kinds traced as meshes are tessellated at this multiple of their own
#: resolution, and at least at their kind's ``reference_resolution``.
MESH_REFINE = 4
#: Triangles of a mesh file per block (a leaf of the BVH over its triangles).
MESH_LEAF = 4
#: Hits closer than EPS_REL * scene size along the ray are ignored (self hits).
EPS_REL = 1e-9


# --------------------------------------------------------------------------
# geometry of the scene model (docs/scene-format.md), in numpy


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


# --------------------------------------------------------------------------
# tables


@dataclass(frozen=True)
class ReferenceTables:
    """A static scene flattened for the kernels (:func:`build_tables`).

    The column layouts are the ``PI_*``, ``PF_*``, ``TRI_*`` and ``BI_*``
    constants of :mod:`engine.reference._kernels` (also importable from here).

    Attributes
    ----------
    geometry : engine.reference._kernels.Geometry
        The analytic primitives, the mesh kinds' triangles and their blocks'
        bounding boxes (xmin, ymin, zmin, xmax, ymax, zmax) in the BVH's
        leaf order, and the BVH over the blocks
        (:func:`engine.reference._kernels.build_bvh`), as the kernels read them.
    materials, lights, env_params, env_image, tex_atlas, tex_table : ndarray
        The shading tables (:class:`engine.trace.shade.Shading`).
    eps : float
        Self-hit epsilon along a ray, ``EPS_REL * scale``.
    scale : float
        The scene's size: the largest extent or coordinate of its bounds
        (the eye included).
    """

    geometry: Geometry
    materials: np.ndarray
    lights: np.ndarray
    env_params: np.ndarray
    env_image: np.ndarray
    eps: float
    scale: float
    tex_atlas: np.ndarray
    tex_table: np.ndarray


def _prim_row(code, a, b, params):
    a_inv = np.linalg.inv(a)
    row = np.zeros(PF_COLS)
    inv = np.hstack([a_inv, (-a_inv @ b)[:, None]])
    row[PF_INV:PF_INV + 12] = inv.ravel()
    row[PF_NRM:PF_NRM + 9] = a_inv.T.ravel()  # (R S)^-T = R S^-1
    flat = np.concatenate([np.ravel(np.asarray(p, dtype=np.float64)) for p in params])
    row[PF_PAR:PF_PAR + flat.size] = flat
    return row


def _mesh_patches(surface, kind):
    from engine.kinds import tessellate as tess

    nu, nv = surface.resolution
    mu, mv = kind.reference_resolution
    fine = replace(surface, resolution=(max(MESH_REFINE * int(nu), mu), max(MESH_REFINE * int(nv), mv)))
    return tess.tessellate(fine)


def _mesh_triangles(patches):
    """Triangles of the patches grouped in blocks of BLOCK x BLOCK quads.

    Returns (tri (T, TRI_COLS), [(start, count)] per block).
    """
    tris = []
    blocks = []
    start = 0
    for patch in patches:
        p = np.asarray(patch.positions, dtype=np.float64)
        n = np.asarray(patch.normals, dtype=np.float64)
        uv = np.asarray(patch.uv, dtype=np.float64)
        nu, nv = p.shape[0] - 1, p.shape[1] - 1
        for i0 in range(0, nu, BLOCK):
            for j0 in range(0, nv, BLOCK):
                i1, j1 = min(i0 + BLOCK, nu), min(j0 + BLOCK, nv)
                ii, jj = np.meshgrid(np.arange(i0, i1), np.arange(j0, j1), indexing="ij")
                ii, jj = ii.ravel(), jj.ravel()
                quads = []
                for a, b, c in (((0, 0), (1, 0), (1, 1)), ((0, 0), (1, 1), (0, 1))):
                    cols = []
                    for arr in (p, n, uv):
                        for di, dj in (a, b, c):
                            cols.append(arr[ii + di, jj + dj])
                    quads.append(np.hstack(cols))
                block = np.vstack(quads)
                tris.append(block)
                blocks.append((start, block.shape[0]))
                start += block.shape[0]
    if not tris:
        return np.zeros((0, TRI_COLS)), []
    return np.vstack(tris), blocks


def _file_mesh_triangles(surface):
    """A mesh surface's triangles, exactly as the engine back-projects them
    (:func:`engine.store.raster.surface_mesh`: the same vertices, normals and uv),
    grouped into blocks of at most :data:`MESH_LEAF` by a BVH over them.

    Returns (tri (T, TRI_COLS), [(start, count)] per block).
    """
    from engine.store.raster import surface_mesh

    m = surface_mesh(surface)
    pos, nrm, uv, tris = m.pos, m.nrm, m.uv, m.tris
    if not tris.shape[0]:
        return np.zeros((0, TRI_COLS)), []
    corners = pos[tris]  # (T, 3, 3)
    perm, node_i, _ = K.build_bvh(np.ascontiguousarray(corners.min(axis=1)),
                                  np.ascontiguousarray(corners.max(axis=1)), MESH_LEAF)
    t = tris[perm]
    tri = np.hstack([pos[t].reshape(-1, 9), nrm[t].reshape(-1, 9), uv[t].reshape(-1, 6)])
    leaves = node_i[node_i[:, K.N_COUNT] > 0]
    return np.ascontiguousarray(tri), [(int(a), int(c)) for a, c in leaves[:, :2]]


def build_tables(scene) -> ReferenceTables:
    """Flatten a static scene into the kernels' tables.

    Material row k is ``scene.surfaces[k].material``; invisible surfaces get
    no primitives.
    """
    materials = material_table([s.material for s in scene.surfaces])
    lights = light_table(tuple(scene.lights))
    env_params, env_image = environment_arrays(scene)
    tex_atlas, tex_table = texture_arrays([s.material for s in scene.surfaces], getattr(scene, "format", 1))
    prim_i, prim_f, corners = [], [], [np.asarray(scene.camera.eye, dtype=np.float64)]
    tri_parts, blk_i, blk_f = [], [], []
    ntri = 0
    for k, surface in enumerate(scene.surfaces):
        if not surface.visible:
            continue
        kind = kind_of(surface)
        if kind.primitives is None:  # traced as triangles: given, or a fine tessellation
            tri, blocks = (_file_mesh_triangles(surface) if kind.grids is None
                           else _mesh_triangles(_mesh_patches(surface, kind)))
            for start, count in blocks:
                pts = tri[start:start + count, 0:9].reshape(-1, 3)
                blk_i.append((ntri + start, count, k, k))
                blk_f.append(np.concatenate([pts.min(axis=0), pts.max(axis=0)]))
            if tri.shape[0]:
                corners.append(tri[:, 0:9].reshape(-1, 3))
            tri_parts.append(tri)
            ntri += tri.shape[0]
            continue
        a, b = affine(surface)
        for code, params, pts in kind.primitives(surface.geometry):
            prim_i.append((code, k, k))
            prim_f.append(_prim_row(code, a, b, params))
            corners.append(np.asarray(pts, dtype=np.float64) @ a.T + b)
    allpts = np.vstack([np.atleast_2d(c) for c in corners])
    size = float(np.max(np.ptp(allpts, axis=0))) if allpts.shape[0] > 1 else 1.0
    scale = max(size, float(np.max(np.abs(allpts))), 1e-12)
    eps = EPS_REL * scale
    blk_f = np.array(blk_f, dtype=np.float64).reshape(-1, 6)
    if blk_f.shape[0]:
        blk_f[:, :3] -= eps  # flat blocks (a planar bezier) stay hittable
        blk_f[:, 3:] += eps
    blk_i = np.array(blk_i, dtype=np.int64).reshape(-1, 4)
    # the blocks in the BVH's leaf order: leaf k is block k
    perm, node_i, node_f = K.build_bvh(np.ascontiguousarray(blk_f[:, :3]), np.ascontiguousarray(blk_f[:, 3:]), 1)
    blk_i, blk_f = blk_i[perm], blk_f[perm]
    return ReferenceTables(
        geometry=Geometry(
            prim_i=np.ascontiguousarray(np.array(prim_i, dtype=np.int64).reshape(-1, PI_COLS)),
            prim_f=np.ascontiguousarray(np.array(prim_f, dtype=np.float64).reshape(-1, PF_COLS)),
            tri=np.ascontiguousarray(np.vstack(tri_parts) if tri_parts else np.zeros((0, TRI_COLS))),
            blk_i=np.ascontiguousarray(blk_i),
            blk_f=np.ascontiguousarray(blk_f),
            node_i=np.ascontiguousarray(node_i),
            node_f=np.ascontiguousarray(node_f)),
        materials=materials if materials.shape[0] else np.zeros((1, materials.shape[1])),
        lights=np.ascontiguousarray(lights),
        env_params=env_params,
        env_image=env_image,
        tex_atlas=tex_atlas,
        tex_table=tex_table,
        eps=eps,
        scale=scale,
    )


# --------------------------------------------------------------------------
# public API


@dataclass(frozen=True)
class ReferenceResult:
    """The exact image and facts about each pixel's chain.

    With ``[camera] samples = N`` each pixel sums up its N x N samples as
    said below; with one sample it is the sample.

    Attributes
    ----------
    image : ndarray of shape (h, w, 3), float64
        Linear colours, not clipped (the mean of the samples).
    on_path : ndarray of shape (h, w), bool
        Every point of the exact chain projects inside the store's view
        (guard band included, z > 0): the pixels the discrete method could
        possibly get right.  With samples: every sample's chain does.
    depth : ndarray of shape (h, w), int32
        Number of chain points (the most of any sample).
    hit_surface : ndarray of shape (h, w), int32
        Index into ``scene.surfaces`` of the first surface hit, -1 for none;
        with samples, the surface every sample hits first, -1 if they differ.
    aovs : dict of str to ndarray
        The render outputs of the exact first hits, as the renderer gives
        them (:func:`engine.samples.aovs_of`): ``depth``, ``normal`` and
        ``surface`` of each pixel's base sample, ``alpha`` the share of its
        samples that hit a surface.
    refined : ndarray of shape (h, w), bool, or None
        With ``aa = "adaptive"`` and samples: the pixels that took the mean
        of their samples (the rule of :func:`engine.samples.refined` on the
        exact base samples); the others took their base sample.  None otherwise.
    """

    image: np.ndarray
    on_path: np.ndarray
    depth: np.ndarray
    hit_surface: np.ndarray
    aovs: dict | None = None
    refined: np.ndarray | None = None


@dataclass(frozen=True)
class Hit:
    """One point of a chain (see :func:`trace_ray`)."""

    t: float  # ray parameter from the previous point (or the origin)
    point: np.ndarray
    normal: np.ndarray  # the surface's own unit normal (outward, or stored for two-sided kinds)
    u: float
    v: float
    surface: int  # index into scene.surfaces
    surface_id: str
    mesh: bool  # traced as a triangle mesh (torus, bezier, hair, mesh)
    color: np.ndarray  # C: material or checker colour at (u, v)
    shaded: np.ndarray  # I_near
    opacity: float
    entering: bool  # D.N < 0
    direction_in: np.ndarray
    direction_out: np.ndarray | None  # None at an opaque point
    total_internal_reflection: bool


def _kernel_tables(scene, tables: ReferenceTables) -> tuple[TraceParams, Shading, Geometry,
                                                             Occluders | NoShadows]:
    """The kernels' NamedTuples of one scene and its tables: the trace's
    parameters, shading and geometry, and what casts shadows
    (:func:`_occluders`)."""
    params = TraceParams(float(tables.eps))
    # material row k is surface k's (build_tables), as in the trace
    mat_of = np.arange(tables.materials.shape[0], dtype=np.int32)
    shading = Shading(tables.materials, mat_of, tables.lights, float(scene.ambient), float(scene.ambient_ior),
                      int(scene.max_depth), tables.env_params, tables.env_image, tables.tex_atlas, tables.tex_table)
    occ = _occluders(tables) if scene.shadows else NoShadows(0)
    return params, shading, tables.geometry, occ


def _occluders(tables: ReferenceTables) -> Occluders:
    """Exact shadow rays through the tables' geometry (the kernels' occluders
    with ``[scene] shadows = true``; without, :class:`engine.trace.shade.NoShadows`)."""
    opacity = np.ascontiguousarray(tables.materials[:, M_OPACITY], dtype=np.float64)
    return Occluders(*tables.geometry, opacity, tables.lights, float(tables.eps))


def render_reference(scene, tables: ReferenceTables | None = None) -> ReferenceResult:
    """Render a static scene exactly (the caller evaluates the timeline).

    Parameters
    ----------
    scene : engine.scene.Scene
    tables : ReferenceTables, optional
        From :func:`build_tables` (built here if not given).
    """
    tables = build_tables(scene) if tables is None else tables
    view = sample_view_of(scene.camera, scene.guard_band)
    h, w = view.height, view.width
    image = np.zeros((h, w, 3))
    on_path = np.zeros((h, w), dtype=np.bool_)
    depth = np.zeros((h, w), dtype=np.int32)
    hit = np.zeros((h, w), dtype=np.int32)
    first_hit = np.zeros((h, w, 4))
    K.render_kernel(ViewArrays.of(view), np.ascontiguousarray(view.world_directions()),
                    *_kernel_tables(scene, tables), image, on_path, depth, hit, first_hit)
    n = samples_of(scene.camera)
    aovs = _aovs(first_hit, hit, n)
    if n == 1:
        return ReferenceResult(image=image, on_path=on_path, depth=depth, hit_surface=hit, aovs=aovs)
    h, w = h // n, w // n

    def blocks(a):
        return a.reshape(h, n, w, n)

    first = hit[::n, ::n]
    same = (blocks(hit) == first[:, None, :, None]).all(axis=(1, 3))
    mean, refine = block_mean(image, n, np.float64), None
    if getattr(scene.camera, "aa", "full") == "adaptive":
        refine = refine_samples(image, n, scene.view, float(scene.exposure), aovs["surface"],
                                float(scene.camera.aa_threshold))
        mean = np.where(refine[..., None], mean, base_samples(image, n))
    return ReferenceResult(image=mean, on_path=blocks(on_path).all(axis=(1, 3)),
                           depth=blocks(depth).max(axis=(1, 3)), hit_surface=np.where(same, first, -1).astype(np.int32),
                           aovs=aovs, refined=refine)


def _aovs(first_hit: np.ndarray, hit: np.ndarray, n: int) -> dict:
    """The render outputs (:func:`engine.samples.aovs_of`) of the exact first
    hits of every sample: the base samples' depth, normal and surface, and
    each pixel's share of samples that hit something."""
    base = base_samples(first_hit, n)
    h, w = base.shape[:2]
    alpha = (hit >= 0).reshape(h, n, w, n).mean(axis=(1, 3))
    return {"depth": base[..., 0].copy(), "normal": base[..., 1:].copy(),
            "surface": base_samples(hit, n).astype(np.int32), "alpha": alpha}


def _chain(scene, tables, origin, direction):
    """The chain's records (n, REC_COLS) and its colour (3,) of one ray."""
    o = np.asarray(origin, dtype=np.float64)
    d = _unit(direction)
    rec = np.zeros((K.RECORD_POINTS * (int(scene.max_depth) + 1), REC_COLS))
    stack = np.zeros((K.stack_rows(int(scene.max_depth)), K.STACK_COLS))
    n, r, g, b = K.trace_chain((float(o[0]), float(o[1]), float(o[2])), (float(d[0]), float(d[1]), float(d[2])),
                               *_kernel_tables(scene, tables), rec, stack)
    return rec[:n].copy(), np.array([r, g, b])


def trace_ray(scene, origin, direction, tables: ReferenceTables | None = None) -> list[Hit]:
    """The exact chain of one ray, as a list of :class:`Hit` (nearest first)."""
    tables = build_tables(scene) if tables is None else tables
    rec, _ = _chain(scene, tables, origin, direction)
    hits = []
    for row in rec:
        k = int(row[R_SURFACE])
        opaque = row[R_OPACITY] >= 1.0
        hits.append(Hit(
            t=float(row[R_T]), point=row[R_PX:R_PZ + 1].copy(), normal=row[R_NX:R_NZ + 1].copy(),
            u=float(row[R_U]), v=float(row[R_V]), surface=k, surface_id=scene.surfaces[k].id,
            mesh=bool(row[R_MESH]), color=row[R_CR:R_CB + 1].copy(), shaded=row[R_IR:R_IB + 1].copy(),
            opacity=float(row[R_OPACITY]), entering=bool(row[R_ENTERING]),
            direction_in=row[R_DX:R_DZ + 1].copy(),
            direction_out=None if opaque else row[R_TX:R_TZ + 1].copy(),
            total_internal_reflection=bool(row[R_TIR])))
    return hits


def ray_color(scene, origin, direction, tables: ReferenceTables | None = None) -> np.ndarray:
    """The composited colour (3,) seen along one ray."""
    tables = build_tables(scene) if tables is None else tables
    return _chain(scene, tables, origin, direction)[1]


def light_visibility(scene, light: int, point, normal, tables: ReferenceTables | None = None) -> float:
    """Light ``light``'s exact visibility from ``point`` (docs/scene-format.md
    "Shadows"), whether or not ``scene.shadows`` is set: the product of
    1 - opacity over the crossings of the segment towards the light.

    Parameters
    ----------
    scene : engine.scene.Scene
    light : int
        Index into ``scene.lights``.
    point, normal : array_like of shape (3,)
        A point and its surface's unit normal (either orientation: the
        shadow ray starts just off the point on the light's side).
    tables : ReferenceTables, optional
    """
    tables = build_tables(scene) if tables is None else tables
    if not 0 <= int(light) < tables.lights.shape[0]:
        raise IndexError(f"light must be in [0, {tables.lights.shape[0]}), got {light}")
    occ = _occluders(tables)
    p = np.asarray(point, dtype=np.float64)
    n = _unit(normal)
    return float(K.visibility(occ, int(light), (float(p[0]), float(p[1]), float(p[2])),
                              (float(n[0]), float(n[1]), float(n[2]))))
