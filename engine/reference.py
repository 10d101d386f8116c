"""An exact analytic ray tracer of the scene model: the yardstick for accuracy.

It follows the rules of DESIGN.md "The refraction trace" with exact ray
geometry instead of the point store:

- Eye rays go through the pixel centres (:meth:`engine.camera.View.world_directions`).
- At the nearest hit (ray parameter t > ``eps``): C = material or checker
  colour at the hit's exact (u, v) (:func:`engine.shade.surface_color`),
  I_near = :func:`engine.shade.shade` with V = -ray direction.
- Opacity 1 stops the chain.  Otherwise the ray refracts (Snell; N turned to
  face V, cos1 = N.V, eta = ambient_ior / ior when entering, that is when
  D.N_outward < 0, else ior / ambient_ior; k = 1 - eta^2 (1 - cos1^2);
  k >= 0: T = -eta V + (eta cos1 - sqrt(k)) N, k < 0: total internal
  reflection T = 2 cos1 N - V) and continues from the hit point along T.
- Colours composite from the back: I = t I_near + (1 - t) I_far.  A ray that
  finds nothing, and the ray leaving a transparent point found after
  ``max_depth`` refractions (the chain's point max_depth + 1), take
  :func:`engine.environment.environment_color`.

Geometry.  sphere, rectangle (two-sided), box (six rectangles with outward
normals), disk and cylinder (side, and caps if ``caps``) are intersected
exactly in the surface's object space: the world ray is mapped with the
inverse of the affine transform P' = pivot + R (S P - pivot) + translate
(R = Rz Ry Rx, degrees), which keeps the ray parameter, and the object
normal goes back to the world as normalize(R (N / scale)) -- so non-uniform
scale is exact.  (u, v) are solved from each kind's parameterisation
(SCENE_FORMAT.md).  torus, bezier and hair are traced as fine triangle
meshes from :func:`engine.tessellate.tessellate` at a higher resolution
(:data:`MESH_REFINE` times the surface's, at least :data:`MESH_MIN_RES`),
with normal and (u, v) interpolated barycentrically (Moller-Trumbore), and
a bounding box per block of :data:`BLOCK` x :data:`BLOCK` quads.

The kernels read flat tables (:class:`ReferenceTables`); one ``prange``
iteration per image row writes only that row, so images are bit-identical
for any thread count.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from engine import surfaces as sf
from engine._jit import njit, pjit, prange
from engine.camera import make_view
from engine.environment import environment_arrays, environment_color
from engine.shade import M_IOR, M_OPACITY, light_table, material_table, shade, surface_color

# primitive kinds (analytic, object space)
K_SPHERE, K_RECT, K_DISK, K_CYLINDER = 0, 1, 2, 3
# prim_i columns
PI_KIND, PI_SURFACE, PI_MAT = 0, 1, 2
PI_COLS = 3
# prim_f columns: inverse affine (3 x 4, row-major), normal matrix (3 x 3,
# row-major, R diag(1/scale)), then the kind's parameters from PF_PAR:
#   sphere:   center(3), radius
#   rect:     corner(3), edge_u(3), edge_v(3), unit normal(3)
#   disk:     center(3), e0(3), e1(3), unit normal(3), radius
#   cylinder: base(3), e0(3), e1(3), axis unit(3), radius, height
PF_INV = 0
PF_NRM = 12
PF_PAR = 21
PF_COLS = PF_PAR + 14
# tri columns: p0, p1, p2 (9), n0, n1, n2 (9), uv0, uv1, uv2 (6)
TRI_COLS = 24
# blk_i columns: first triangle, count, surface index, material row
BI_START, BI_COUNT, BI_SURFACE, BI_MAT = 0, 1, 2, 3
BLOCK = 8

# chain record columns (one row per chain point)
R_T = 0
R_PX, R_PY, R_PZ = 1, 2, 3
R_NX, R_NY, R_NZ = 4, 5, 6  # the surface's own (outward / stored) unit normal
R_U, R_V = 7, 8
R_SURFACE = 9
R_MESH = 10  # 0: analytic primitive, 1: mesh triangle
R_INDEX = 11  # primitive or triangle index
R_CR, R_CG, R_CB = 12, 13, 14  # C
R_IR, R_IG, R_IB = 15, 16, 17  # I_near
R_OPACITY = 18
R_ENTERING = 19
R_DX, R_DY, R_DZ = 20, 21, 22  # arriving direction
R_TX, R_TY, R_TZ = 23, 24, 25  # leaving direction (0 when opaque)
R_TIR = 26
REC_COLS = 27

#: Mesh kinds are traced at this multiple of their own resolution ...
MESH_REFINE = 4
#: ... and at least at these (u, v) resolutions.
MESH_MIN_RES = {"torus": (256, 128), "bezier": (64, 64), "hair": (16, 64)}
#: Hits closer than EPS_REL * scene size along the ray are ignored (self hits).
EPS_REL = 1e-9

_INF = np.inf


# --------------------------------------------------------------------------
# geometry of the scene model (SCENE_FORMAT.md), in numpy


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


# --------------------------------------------------------------------------
# tables


@dataclass(frozen=True)
class ReferenceTables:
    """Flat arrays the kernels read (see the module's column constants)."""

    prim_i: np.ndarray  # (P, PI_COLS) int64
    prim_f: np.ndarray  # (P, PF_COLS) float64
    tri: np.ndarray  # (T, TRI_COLS) float64
    blk_i: np.ndarray  # (B, 4) int64
    blk_f: np.ndarray  # (B, 6) float64: xmin, ymin, zmin, xmax, ymax, zmax
    materials: np.ndarray
    lights: np.ndarray
    env_params: np.ndarray
    env_image: np.ndarray
    eps: float
    scale: float


def _prim_row(kind, a, b, params):
    a_inv = np.linalg.inv(a)
    row = np.zeros(PF_COLS)
    inv = np.hstack([a_inv, (-a_inv @ b)[:, None]])
    row[PF_INV:PF_INV + 12] = inv.ravel()
    row[PF_NRM:PF_NRM + 9] = a_inv.T.ravel()  # (R S)^-T = R S^-1
    flat = np.concatenate([np.ravel(np.asarray(p, dtype=np.float64)) for p in params])
    row[PF_PAR:PF_PAR + flat.size] = flat
    return row


def _analytic_prims(surface):
    """[(kind, params, object-space corner points for the scene bounds)]."""
    g = surface.geometry
    out = []
    if surface.kind == "sphere":
        c, r = np.asarray(g["center"], dtype=np.float64), float(g["radius"])
        out.append((K_SPHERE, [c, [r]], [c + s * r for s in np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T]))
    elif surface.kind == "rectangle":
        corner, eu, ev = (np.asarray(g[k], dtype=np.float64) for k in ("corner", "edge_u", "edge_v"))
        out.append((K_RECT, [corner, eu, ev, _unit(np.cross(eu, ev))], [corner, corner + eu, corner + ev, corner + eu + ev]))
    elif surface.kind == "box":
        for corner, eu, ev in sf.box_faces(g["center"], g["size"]):
            corner, eu, ev = (np.asarray(x, dtype=np.float64) for x in (corner, eu, ev))
            out.append((K_RECT, [corner, eu, ev, _unit(np.cross(eu, ev))], [corner, corner + eu, corner + ev, corner + eu + ev]))
    elif surface.kind == "disk":
        c, r = np.asarray(g["center"], dtype=np.float64), float(g["radius"])
        e0, e1, n = sf.axis_frame(g["normal"])
        out.append((K_DISK, [c, e0, e1, n, [r]], [c + r * e0, c - r * e0, c + r * e1, c - r * e1]))
    elif surface.kind == "cylinder":
        base, axis, r = np.asarray(g["base"], dtype=np.float64), np.asarray(g["axis"], dtype=np.float64), float(g["radius"])
        e0, e1, ahat = sf.axis_frame(axis)
        height = float(np.linalg.norm(axis))
        top = base + axis
        rim = [p + s * r * e for p in (base, top) for e in (e0, e1) for s in (-1, 1)]
        out.append((K_CYLINDER, [base, e0, e1, ahat, [r, height]], rim))
        if g.get("caps", True):
            out.append((K_DISK, [base, e0, e1, -ahat, [r]], rim[:4]))
            out.append((K_DISK, [top, e0, e1, ahat, [r]], rim[4:]))
    return out


def _mesh_patches(surface):
    from engine import tessellate as tess

    nu, nv = surface.resolution
    mu, mv = MESH_MIN_RES.get(surface.kind, (1, 1))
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


def build_tables(scene) -> ReferenceTables:
    """Flatten a static scene into the kernels' tables.

    Material row k is ``scene.surfaces[k].material``; invisible surfaces get
    no primitives.
    """
    materials = material_table([s.material for s in scene.surfaces])
    lights = light_table(tuple(scene.lights))
    env_params, env_image = environment_arrays(scene)
    prim_i, prim_f, corners = [], [], [np.asarray(scene.camera.eye, dtype=np.float64)]
    tri_parts, blk_i, blk_f = [], [], []
    ntri = 0
    for k, surface in enumerate(scene.surfaces):
        if not surface.visible:
            continue
        if surface.kind in ("torus", "bezier", "hair"):
            tri, blocks = _mesh_triangles(_mesh_patches(surface))
            for start, count in blocks:
                pts = tri[start:start + count, 0:9].reshape(-1, 3)
                blk_i.append((ntri + start, count, k, k))
                blk_f.append(np.concatenate([pts.min(axis=0), pts.max(axis=0)]))
            if tri.shape[0]:
                corners.append(tri[:, 0:9].reshape(-1, 3))
            tri_parts.append(tri)
            ntri += tri.shape[0]
            continue
        a, b = sf.affine(surface)
        for kind, params, pts in _analytic_prims(surface):
            prim_i.append((kind, k, k))
            prim_f.append(_prim_row(kind, a, b, params))
            corners.append(np.asarray(pts, dtype=np.float64) @ a.T + b)
    allpts = np.vstack([np.atleast_2d(c) for c in corners])
    size = float(np.max(np.ptp(allpts, axis=0))) if allpts.shape[0] > 1 else 1.0
    scale = max(size, float(np.max(np.abs(allpts))), 1e-12)
    eps = EPS_REL * scale
    blk_f = np.array(blk_f, dtype=np.float64).reshape(-1, 6)
    if blk_f.shape[0]:
        blk_f[:, :3] -= eps  # flat blocks (a planar bezier) stay hittable
        blk_f[:, 3:] += eps
    return ReferenceTables(
        prim_i=np.ascontiguousarray(np.array(prim_i, dtype=np.int64).reshape(-1, PI_COLS)),
        prim_f=np.ascontiguousarray(np.array(prim_f, dtype=np.float64).reshape(-1, PF_COLS)),
        tri=np.ascontiguousarray(np.vstack(tri_parts) if tri_parts else np.zeros((0, TRI_COLS))),
        blk_i=np.ascontiguousarray(np.array(blk_i, dtype=np.int64).reshape(-1, 4)),
        blk_f=np.ascontiguousarray(blk_f),
        materials=materials if materials.shape[0] else np.zeros((1, materials.shape[1])),
        lights=np.ascontiguousarray(lights),
        env_params=env_params,
        env_image=env_image,
        eps=eps,
        scale=scale,
    )


# --------------------------------------------------------------------------
# kernels


@njit
def _wrap01(x):
    if x < 0.0:
        x += 1.0
    if x >= 1.0:
        x -= 1.0
    return x


@njit
def _roots(a, bh, c):
    """Roots t1 <= t2 of a t^2 + 2 bh t + c = 0 (a > 0), in the stable form
    (no cancellation); (inf, inf) when there is none."""
    disc = bh * bh - a * c
    if disc < 0.0:
        return _INF, _INF
    sq = math.sqrt(disc)
    qq = -(bh + sq) if bh >= 0.0 else -(bh - sq)
    if qq == 0.0:
        return _INF, _INF
    t1 = qq / a
    t2 = c / qq
    if t1 > t2:
        t1, t2 = t2, t1
    return t1, t2


@njit
def _hit_prim(f, kind, ox, oy, oz, dx, dy, dz, tmin, tmax):
    """Object-space hit of one primitive: (t, u, v, nx, ny, nz); t = inf if none."""
    q = PF_PAR
    if kind == K_SPHERE:
        cx, cy, cz, r = f[q], f[q + 1], f[q + 2], f[q + 3]
        wx, wy, wz = ox - cx, oy - cy, oz - cz
        a = dx * dx + dy * dy + dz * dz
        bh = dx * wx + dy * wy + dz * wz
        c = wx * wx + wy * wy + wz * wz - r * r
        t1, t2 = _roots(a, bh, c)
        t = t1
        if t <= tmin:
            t = t2
        if t <= tmin or t >= tmax:
            return _INF, 0.0, 0.0, 0.0, 0.0, 0.0
        nx = (wx + t * dx) / r
        ny = (wy + t * dy) / r
        nz = (wz + t * dz) / r
        theta = math.acos(min(1.0, max(-1.0, ny)))
        u = _wrap01(math.atan2(-nz, nx) / (2.0 * math.pi))
        return t, u, theta / math.pi, nx, ny, nz
    if kind == K_RECT:
        px, py, pz = f[q], f[q + 1], f[q + 2]
        ux, uy, uz = f[q + 3], f[q + 4], f[q + 5]
        vx, vy, vz = f[q + 6], f[q + 7], f[q + 8]
        nx, ny, nz = f[q + 9], f[q + 10], f[q + 11]
        den = nx * dx + ny * dy + nz * dz
        if den == 0.0:
            return _INF, 0.0, 0.0, 0.0, 0.0, 0.0
        t = (nx * (px - ox) + ny * (py - oy) + nz * (pz - oz)) / den
        if t <= tmin or t >= tmax:
            return _INF, 0.0, 0.0, 0.0, 0.0, 0.0
        hx = ox + t * dx - px
        hy = oy + t * dy - py
        hz = oz + t * dz - pz
        g11 = ux * ux + uy * uy + uz * uz
        g12 = ux * vx + uy * vy + uz * vz
        g22 = vx * vx + vy * vy + vz * vz
        a1 = hx * ux + hy * uy + hz * uz
        a2 = hx * vx + hy * vy + hz * vz
        det = g11 * g22 - g12 * g12
        u = (g22 * a1 - g12 * a2) / det
        v = (g11 * a2 - g12 * a1) / det
        if u < 0.0 or u > 1.0 or v < 0.0 or v > 1.0:
            return _INF, 0.0, 0.0, 0.0, 0.0, 0.0
        return t, u, v, nx, ny, nz
    if kind == K_DISK:
        cx, cy, cz = f[q], f[q + 1], f[q + 2]
        e0x, e0y, e0z = f[q + 3], f[q + 4], f[q + 5]
        e1x, e1y, e1z = f[q + 6], f[q + 7], f[q + 8]
        nx, ny, nz = f[q + 9], f[q + 10], f[q + 11]
        r = f[q + 12]
        den = nx * dx + ny * dy + nz * dz
        if den == 0.0:
            return _INF, 0.0, 0.0, 0.0, 0.0, 0.0
        t = (nx * (cx - ox) + ny * (cy - oy) + nz * (cz - oz)) / den
        if t <= tmin or t >= tmax:
            return _INF, 0.0, 0.0, 0.0, 0.0, 0.0
        hx = ox + t * dx - cx
        hy = oy + t * dy - cy
        hz = oz + t * dz - cz
        x = hx * e0x + hy * e0y + hz * e0z
        y = hx * e1x + hy * e1y + hz * e1z
        rr = math.sqrt(x * x + y * y)
        if rr > r:
            return _INF, 0.0, 0.0, 0.0, 0.0, 0.0
        u = _wrap01(math.atan2(y, x) / (2.0 * math.pi))
        return t, u, rr / r, nx, ny, nz
    # K_CYLINDER: the side, u around the axis from e0, v along it
    bx, by, bz = f[q], f[q + 1], f[q + 2]
    e0x, e0y, e0z = f[q + 3], f[q + 4], f[q + 5]
    e1x, e1y, e1z = f[q + 6], f[q + 7], f[q + 8]
    ax, ay, az = f[q + 9], f[q + 10], f[q + 11]
    r, height = f[q + 12], f[q + 13]
    wx, wy, wz = ox - bx, oy - by, oz - bz
    w0 = wx * e0x + wy * e0y + wz * e0z
    w1 = wx * e1x + wy * e1y + wz * e1z
    wa = wx * ax + wy * ay + wz * az
    d0 = dx * e0x + dy * e0y + dz * e0z
    d1 = dx * e1x + dy * e1y + dz * e1z
    da = dx * ax + dy * ay + dz * az
    a = d0 * d0 + d1 * d1
    if a == 0.0:
        return _INF, 0.0, 0.0, 0.0, 0.0, 0.0
    bh = w0 * d0 + w1 * d1
    c = w0 * w0 + w1 * w1 - r * r
    t1, t2 = _roots(a, bh, c)
    for k in range(2):
        t = t1 if k == 0 else t2
        if t <= tmin or t >= tmax:
            continue
        h = wa + t * da
        if h < 0.0 or h > height:
            continue
        x = (w0 + t * d0) / r
        y = (w1 + t * d1) / r
        u = _wrap01(math.atan2(y, x) / (2.0 * math.pi))
        return (t, u, h / height, x * e0x + y * e1x, x * e0y + y * e1y, x * e0z + y * e1z)
    return _INF, 0.0, 0.0, 0.0, 0.0, 0.0


@njit
def _box_range(bf, b, ox, oy, oz, dx, dy, dz, tmin, tmax):
    """Does the ray segment (tmin, tmax) meet block b's bounding box?"""
    t0 = tmin
    t1 = tmax
    for ax in range(3):
        o = ox if ax == 0 else (oy if ax == 1 else oz)
        d = dx if ax == 0 else (dy if ax == 1 else dz)
        lo = bf[b, ax]
        hi = bf[b, ax + 3]
        if d == 0.0:
            if o < lo or o > hi:
                return False
            continue
        ta = (lo - o) / d
        tb = (hi - o) / d
        if ta > tb:
            ta, tb = tb, ta
        if ta > t0:
            t0 = ta
        if tb < t1:
            t1 = tb
        if t0 > t1:
            return False
    return True


@njit
def _hit_triangle(tri, k, ox, oy, oz, dx, dy, dz, tmin, tmax):
    """Moller-Trumbore, two-sided: (t, b1, b2); t = inf if none."""
    p0x, p0y, p0z = tri[k, 0], tri[k, 1], tri[k, 2]
    e1x, e1y, e1z = tri[k, 3] - p0x, tri[k, 4] - p0y, tri[k, 5] - p0z
    e2x, e2y, e2z = tri[k, 6] - p0x, tri[k, 7] - p0y, tri[k, 8] - p0z
    px = dy * e2z - dz * e2y
    py = dz * e2x - dx * e2z
    pz = dx * e2y - dy * e2x
    det = e1x * px + e1y * py + e1z * pz
    if det == 0.0:
        return _INF, 0.0, 0.0
    inv = 1.0 / det
    tx, ty, tz = ox - p0x, oy - p0y, oz - p0z
    b1 = (tx * px + ty * py + tz * pz) * inv
    if b1 < -1e-12 or b1 > 1.0 + 1e-12:
        return _INF, 0.0, 0.0
    qx = ty * e1z - tz * e1y
    qy = tz * e1x - tx * e1z
    qz = tx * e1y - ty * e1x
    b2 = (dx * qx + dy * qy + dz * qz) * inv
    if b2 < -1e-12 or b1 + b2 > 1.0 + 1e-12:
        return _INF, 0.0, 0.0
    t = (e2x * qx + e2y * qy + e2z * qz) * inv
    if t <= tmin or t >= tmax:
        return _INF, 0.0, 0.0
    return t, b1, b2


@njit
def _nearest(prim_i, prim_f, tri, blk_i, blk_f, ox, oy, oz, dx, dy, dz, tmin):
    """Nearest hit: (t, surface, mat, mesh, index, u, v, nx, ny, nz), world unit normal."""
    best = _INF
    surf = -1
    mat = -1
    mesh = 0
    index = -1
    bu = 0.0
    bv = 0.0
    bnx = 0.0
    bny = 0.0
    bnz = 0.0
    for p in range(prim_i.shape[0]):
        f = prim_f[p]
        # object-space ray: o' = Ainv o + binv, d' = Ainv d (ray parameter kept)
        lox = f[0] * ox + f[1] * oy + f[2] * oz + f[3]
        loy = f[4] * ox + f[5] * oy + f[6] * oz + f[7]
        loz = f[8] * ox + f[9] * oy + f[10] * oz + f[11]
        ldx = f[0] * dx + f[1] * dy + f[2] * dz
        ldy = f[4] * dx + f[5] * dy + f[6] * dz
        ldz = f[8] * dx + f[9] * dy + f[10] * dz
        t, u, v, nx, ny, nz = _hit_prim(f, prim_i[p, PI_KIND], lox, loy, loz, ldx, ldy, ldz, tmin, best)
        if t < best:
            best = t
            surf = prim_i[p, PI_SURFACE]
            mat = prim_i[p, PI_MAT]
            mesh = 0
            index = p
            bu = u
            bv = v
            m = PF_NRM
            wx = f[m] * nx + f[m + 1] * ny + f[m + 2] * nz
            wy = f[m + 3] * nx + f[m + 4] * ny + f[m + 5] * nz
            wz = f[m + 6] * nx + f[m + 7] * ny + f[m + 8] * nz
            ln = math.sqrt(wx * wx + wy * wy + wz * wz)
            bnx = wx / ln
            bny = wy / ln
            bnz = wz / ln
    for b in range(blk_i.shape[0]):
        if not _box_range(blk_f, b, ox, oy, oz, dx, dy, dz, tmin, best):
            continue
        start = blk_i[b, BI_START]
        for k in range(start, start + blk_i[b, BI_COUNT]):
            t, b1, b2 = _hit_triangle(tri, k, ox, oy, oz, dx, dy, dz, tmin, best)
            if t < best:
                best = t
                surf = blk_i[b, BI_SURFACE]
                mat = blk_i[b, BI_MAT]
                mesh = 1
                index = k
                b0 = 1.0 - b1 - b2
                bu = b0 * tri[k, 18] + b1 * tri[k, 20] + b2 * tri[k, 22]
                bv = b0 * tri[k, 19] + b1 * tri[k, 21] + b2 * tri[k, 23]
                wx = b0 * tri[k, 9] + b1 * tri[k, 12] + b2 * tri[k, 15]
                wy = b0 * tri[k, 10] + b1 * tri[k, 13] + b2 * tri[k, 16]
                wz = b0 * tri[k, 11] + b1 * tri[k, 14] + b2 * tri[k, 17]
                ln = math.sqrt(wx * wx + wy * wy + wz * wz)
                if ln == 0.0:  # degenerate vertex normals: the facet's normal
                    e1x, e1y, e1z = tri[k, 3] - tri[k, 0], tri[k, 4] - tri[k, 1], tri[k, 5] - tri[k, 2]
                    e2x, e2y, e2z = tri[k, 6] - tri[k, 0], tri[k, 7] - tri[k, 1], tri[k, 8] - tri[k, 2]
                    wx = e1y * e2z - e1z * e2y
                    wy = e1z * e2x - e1x * e2z
                    wz = e1x * e2y - e1y * e2x
                    ln = math.sqrt(wx * wx + wy * wy + wz * wz)
                bnx = wx / ln
                bny = wy / ln
                bnz = wz / ln
    return best, surf, mat, mesh, index, bu, bv, bnx, bny, bnz


@njit
def _trace_chain(ox, oy, oz, dx, dy, dz, max_depth, eps, ambient_ior, ambient,
                 materials, lights, env_params, env_image, prim_i, prim_f, tri, blk_i, blk_f, rec):
    """Follow one ray through at most ``max_depth`` refractions; fill ``rec``
    (max_depth + 1, REC_COLS); return (n, r, g, b)."""
    far_r, far_g, far_b = 0.0, 0.0, 0.0
    n = 0
    for k in range(max_depth + 1):
        t, surf, mat, mesh, index, u, v, nx, ny, nz = _nearest(
            prim_i, prim_f, tri, blk_i, blk_f, ox, oy, oz, dx, dy, dz, eps)
        if surf < 0:
            far_r, far_g, far_b = environment_color(env_params, env_image, dx, dy, dz)
            break
        px = ox + t * dx
        py = oy + t * dy
        pz = oz + t * dz
        vx, vy, vz = -dx, -dy, -dz
        cr, cg, cb = surface_color(materials, mat, u, v)
        ir, ig, ib = shade(materials, lights, ambient, mat, cr, cg, cb, px, py, pz, nx, ny, nz, vx, vy, vz)
        opacity = materials[mat, M_OPACITY]
        row = rec[k]
        row[R_T] = t
        row[R_PX] = px
        row[R_PY] = py
        row[R_PZ] = pz
        row[R_NX] = nx
        row[R_NY] = ny
        row[R_NZ] = nz
        row[R_U] = u
        row[R_V] = v
        row[R_SURFACE] = surf
        row[R_MESH] = mesh
        row[R_INDEX] = index
        row[R_CR] = cr
        row[R_CG] = cg
        row[R_CB] = cb
        row[R_IR] = ir
        row[R_IG] = ig
        row[R_IB] = ib
        row[R_OPACITY] = opacity
        row[R_DX] = dx
        row[R_DY] = dy
        row[R_DZ] = dz
        row[R_TX] = 0.0
        row[R_TY] = 0.0
        row[R_TZ] = 0.0
        row[R_TIR] = 0.0
        n = k + 1
        dn = dx * nx + dy * ny + dz * nz
        entering = dn < 0.0
        row[R_ENTERING] = 1.0 if entering else 0.0
        if opacity >= 1.0:
            break
        # refraction (DESIGN.md "The refraction trace", step 1)
        fx, fy, fz = nx, ny, nz
        if dn > 0.0:  # turn N to face V
            fx, fy, fz = -nx, -ny, -nz
        cos1 = fx * vx + fy * vy + fz * vz
        ior = materials[mat, M_IOR]
        eta = ambient_ior / ior if entering else ior / ambient_ior
        kk = 1.0 - eta * eta * (1.0 - cos1 * cos1)
        if kk >= 0.0:
            c2 = eta * cos1 - math.sqrt(kk)
            tx = -eta * vx + c2 * fx
            ty = -eta * vy + c2 * fy
            tz = -eta * vz + c2 * fz
        else:
            tx = 2.0 * cos1 * fx - vx
            ty = 2.0 * cos1 * fy - vy
            tz = 2.0 * cos1 * fz - vz
            row[R_TIR] = 1.0
        ln = math.sqrt(tx * tx + ty * ty + tz * tz)
        tx /= ln
        ty /= ln
        tz /= ln
        row[R_TX] = tx
        row[R_TY] = ty
        row[R_TZ] = tz
        ox, oy, oz = px, py, pz
        dx, dy, dz = tx, ty, tz
        if k == max_depth:
            far_r, far_g, far_b = environment_color(env_params, env_image, dx, dy, dz)
    # composite from the back: I = t I_near + (1 - t) I_far (paper 2.5)
    r, g, b = far_r, far_g, far_b
    for k in range(n - 1, -1, -1):
        op = rec[k, R_OPACITY]
        r = op * rec[k, R_IR] + (1.0 - op) * r
        g = op * rec[k, R_IG] + (1.0 - op) * g
        b = op * rec[k, R_IB] + (1.0 - op) * b
    return n, r, g, b


@pjit
def _render_kernel(eye, dirs, basis, store_a, store_b, s, store_w, store_h,
                   max_depth, eps, ambient_ior, ambient, materials, lights, env_params, env_image,
                   prim_i, prim_f, tri, blk_i, blk_f, image, on_path, depth, hit_surface):
    h = dirs.shape[0]
    w = dirs.shape[1]
    for j in prange(h):
        rec = np.zeros((max_depth + 1, REC_COLS))
        for i in range(w):
            n, r, g, b = _trace_chain(eye[0], eye[1], eye[2], dirs[j, i, 0], dirs[j, i, 1], dirs[j, i, 2],
                                      max_depth, eps, ambient_ior, ambient, materials, lights,
                                      env_params, env_image, prim_i, prim_f, tri, blk_i, blk_f, rec)
            image[j, i, 0] = r
            image[j, i, 1] = g
            image[j, i, 2] = b
            depth[j, i] = n
            hit_surface[j, i] = int(rec[0, R_SURFACE]) if n > 0 else -1
            inside = True
            for k in range(n):
                qx = rec[k, R_PX] - eye[0]
                qy = rec[k, R_PY] - eye[1]
                qz = rec[k, R_PZ] - eye[2]
                vz = basis[2, 0] * qx + basis[2, 1] * qy + basis[2, 2] * qz
                if not vz > 0.0:
                    inside = False
                    break
                vx = basis[0, 0] * qx + basis[0, 1] * qy + basis[0, 2] * qz
                vy = basis[1, 0] * qx + basis[1, 1] * qy + basis[1, 2] * qz
                X = (vx / vz + store_a) / s
                Y = (store_b - vy / vz) / s
                if not (X >= 0.0 and X < store_w and Y >= 0.0 and Y < store_h):
                    inside = False
                    break
            on_path[j, i] = inside


# --------------------------------------------------------------------------
# public API


@dataclass(frozen=True)
class ReferenceResult:
    """The exact image and facts about each pixel's chain.

    Attributes
    ----------
    image : ndarray of shape (h, w, 3), float64
        Linear colours, not clipped.
    on_path : ndarray of shape (h, w), bool
        Every point of the exact chain projects inside the store's view
        (guard band included, z > 0): the pixels the discrete method could
        possibly get right.
    depth : ndarray of shape (h, w), int32
        Number of chain points.
    hit_surface : ndarray of shape (h, w), int32
        Index into ``scene.surfaces`` of the first surface hit, -1 for none.
    """

    image: np.ndarray
    on_path: np.ndarray
    depth: np.ndarray
    hit_surface: np.ndarray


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
    mesh: bool  # traced as a triangle mesh (torus, bezier, hair)
    color: np.ndarray  # C: material or checker colour at (u, v)
    shaded: np.ndarray  # I_near
    opacity: float
    entering: bool  # D.N < 0
    direction_in: np.ndarray
    direction_out: np.ndarray | None  # None at an opaque point
    total_internal_reflection: bool


def _view(scene):
    c = scene.camera
    return make_view(c.eye, c.look_at, c.up, c.fov, c.width, c.height, guard_band=scene.guard_band)


def render_reference(scene, tables: ReferenceTables | None = None) -> ReferenceResult:
    """Render a static scene exactly (the caller evaluates the timeline).

    Parameters
    ----------
    scene : engine.scene.Scene
    tables : ReferenceTables, optional
        From :func:`build_tables` (built here if not given).
    """
    tables = build_tables(scene) if tables is None else tables
    view = _view(scene)
    dirs = np.ascontiguousarray(view.world_directions())
    h, w = view.height, view.width
    image = np.zeros((h, w, 3))
    on_path = np.zeros((h, w), dtype=np.bool_)
    depth = np.zeros((h, w), dtype=np.int32)
    hit = np.zeros((h, w), dtype=np.int32)
    _render_kernel(np.ascontiguousarray(view.eye, dtype=np.float64), dirs,
                   np.ascontiguousarray(view.basis, dtype=np.float64),
                   float(view.store_a), float(view.store_b), float(view.s),
                   float(view.store_width), float(view.store_height),
                   int(scene.max_depth), float(tables.eps), float(scene.ambient_ior), float(scene.ambient),
                   tables.materials, tables.lights, tables.env_params, tables.env_image,
                   tables.prim_i, tables.prim_f, tables.tri, tables.blk_i, tables.blk_f,
                   image, on_path, depth, hit)
    return ReferenceResult(image=image, on_path=on_path, depth=depth, hit_surface=hit)


def _chain(scene, tables, origin, direction):
    o = np.asarray(origin, dtype=np.float64)
    d = _unit(direction)
    rec = np.zeros((int(scene.max_depth) + 1, REC_COLS))
    n, r, g, b = _trace_chain(o[0], o[1], o[2], d[0], d[1], d[2], int(scene.max_depth), float(tables.eps),
                              float(scene.ambient_ior), float(scene.ambient), tables.materials, tables.lights,
                              tables.env_params, tables.env_image, tables.prim_i, tables.prim_f,
                              tables.tri, tables.blk_i, tables.blk_f, rec)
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
