"""Lighting of one point (docs/scene-format.md "Shading of one point").

Kernels read two flat tables built here:

``materials`` : ndarray of shape (M, MAT_COLS), float64
    One row per material: colour, opacity, ior, shading code, specular,
    shininess, checker counts and checker colour, mirror, Fresnel,
    absorption, and the texture's index in the scene's texture atlas
    (:mod:`engine.trace.texture`; -1: none) and its repeat.
``lights`` : ndarray of shape (L, LIGHT_COLS), float64
    kind (0 directional, 1 point), direction or position,
    E = intensity * colour, and whether E falls off as 1 / r^2 (point lights
    with ``falloff = "inverse_square"``).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba.extending import overload

from engine.jit import OVERLOAD_OPTIONS, njit_force, njit_inline
from engine.scene import SHADINGS, Light, Material
from engine.trace.texture import sample_texture, texture_key, texture_keys

# materials table columns
M_R, M_G, M_B, M_OPACITY, M_IOR, M_SHADING, M_SPECULAR, M_SHININESS = range(8)
M_CHECK_U, M_CHECK_V, M_CK_R, M_CK_G, M_CK_B = range(8, 13)
M_MIRROR, M_FRESNEL, M_ABS_R, M_ABS_G, M_ABS_B = range(13, 18)  # mirror m, fresnel (0 or 1), absorption
M_TEXTURE, M_TEX_REPEAT_U, M_TEX_REPEAT_V = range(18, 21)  # texture index (-1: none) and its repeat
MAT_COLS = 21
# lights table columns; L_FALLOFF: 1 for a point light's inverse-square fall-off, else 0
L_KIND, L_X, L_Y, L_Z, L_R, L_G, L_B, L_FALLOFF = range(8)
LIGHT_COLS = 8
UNLIT, LAMBERT, PHONG = 0, 1, 2


def material_row(m: Material, texture: int = -1) -> np.ndarray:
    """The table row of one material; ``texture`` is its texture's index in
    the atlas (:func:`engine.trace.texture.texture_arrays`), -1 for none."""
    row = np.zeros(MAT_COLS)
    row[M_R:M_B + 1] = m.color
    row[M_OPACITY] = m.opacity
    row[M_IOR] = m.ior
    row[M_SHADING] = SHADINGS.index(m.shading)
    row[M_SPECULAR] = m.specular
    row[M_SHININESS] = m.shininess
    if m.checker is not None:
        row[M_CHECK_U], row[M_CHECK_V] = m.checker.checks
        row[M_CK_R:M_CK_B + 1] = m.checker.color
    row[M_MIRROR] = m.mirror
    row[M_FRESNEL] = float(m.fresnel)
    row[M_ABS_R:M_ABS_B + 1] = m.absorption
    row[M_TEXTURE] = float(texture)
    if m.texture is not None:
        row[M_TEX_REPEAT_U], row[M_TEX_REPEAT_V] = m.texture.repeat
    return row


def material_table(materials) -> np.ndarray:
    """Rows of ``materials`` (a sequence of Material), their texture indices
    those of :func:`engine.trace.texture.texture_arrays` of the same sequence."""
    index = {key: k for k, key in enumerate(texture_keys(materials))}
    rows = [material_row(m, -1 if m.texture is None else index[texture_key(m.texture)]) for m in materials]
    return np.ascontiguousarray(np.array(rows, dtype=np.float64).reshape(-1, MAT_COLS))


def light_table(lights: tuple[Light, ...]) -> np.ndarray:
    table = np.zeros((len(lights), LIGHT_COLS))
    for k, light in enumerate(lights):
        if light.kind == "directional":
            d = np.asarray(light.direction, dtype=np.float64)
            table[k, L_KIND] = 0.0
            table[k, L_X:L_Z + 1] = -d / np.linalg.norm(d)  # towards the light
        else:
            table[k, L_KIND] = 1.0
            table[k, L_X:L_Z + 1] = light.position
        table[k, L_R:L_B + 1] = light.intensity * np.asarray(light.color, dtype=np.float64)
        table[k, L_FALLOFF] = float(light.kind == "point" and getattr(light, "falloff", "none") == "inverse_square")
    return table


class Shading(NamedTuple):
    """Everything that colours a point and touches no point: the shading
    tables of the trace (:mod:`engine.trace.refract`) and of the exact
    tracer (:mod:`engine.reference`) alike.

    Attributes
    ----------
    materials : ndarray of shape (M, MAT_COLS), float64
        :func:`material_table`.
    mat_of : ndarray of shape (S,), int32
        Surface index -> row of ``materials``.
    lights : ndarray of shape (L, LIGHT_COLS), float64
        :func:`light_table`.
    ambient : float
    ambient_ior : float
    max_depth : int
        Refractions per chain at most.
    env_params : ndarray of shape (ENV_COLS,), float64
    env_image : ndarray of shape (h, w, 3), float32
        :func:`engine.trace.environment.environment_arrays`.
    tex_atlas : ndarray of shape (T, 3), float32
    tex_table : ndarray of shape (K, TEX_COLS), int64
        Every texture of the scene: :func:`engine.trace.texture.texture_arrays`.
    """

    materials: np.ndarray
    mat_of: np.ndarray
    lights: np.ndarray
    ambient: float
    ambient_ior: float
    max_depth: int
    env_params: np.ndarray
    env_image: np.ndarray
    tex_atlas: np.ndarray
    tex_table: np.ndarray

    def same_as(self, other: Shading | None) -> bool:
        """Whether ``other`` colours every point as this does (arrays that
        are the same object, as cached images are, compare at once)."""
        return other is not None and all(
            (a == b) if not isinstance(a, np.ndarray)
            else (a is b or (a.shape == b.shape and a.dtype == b.dtype and np.array_equal(a, b)))
            for a, b in zip(self, other))


class NoShadows(NamedTuple):
    """The occluders of a scene without shadows: every light is fully
    visible from every point (:func:`light_visibility` is 1)."""

    off: int = 0


def light_visibility(occ, reads, k, p, n):
    """Visibility of light ``k`` from point ``p`` with unit normal ``n``
    (turned to face the viewer), in [0, 1] (docs/scene-format.md "Shadows"):
    the product of 1 - opacity over the surfaces crossed towards the light.
    ``reads`` (uint64 bitset words) is where an implementation records what
    it read, for incremental frames.

    ``occ`` says what occludes: :class:`NoShadows`, the engine's light
    stores (:mod:`engine.trace._shadow_kernels`) or the reference tracer's exact
    geometry (:mod:`engine.reference._kernels`).  Each registers an
    implementation for its type (numba ``overload``, inlined), chosen when a
    kernel compiles, so :func:`shade` is written once for all of them.

    (``reads`` is an argument of its own, not a field of ``occ``: numba
    0.68 loses writes to an array held by a tuple built in jitted code and
    passed to an inlined overload.)
    """
    raise NotImplementedError("numba only")


@overload(light_visibility, inline="always", jit_options=OVERLOAD_OPTIONS)
def _no_shadows(occ, reads, k, p, n):
    if getattr(occ, "instance_class", None) is NoShadows:
        return lambda occ, reads, k, p, n: 1.0
    return None


#: A branch whose weight (its largest channel) is below this is not traced
#: and adds nothing (docs/scene-format.md "Reflection, Fresnel and absorption").
BRANCH_CUTOFF = 1.0 / 1024.0
# columns of a ray stack (the tracers' trees): a ray waiting to be followed
S_PX, S_PY, S_PZ, S_DX, S_DY, S_DZ, S_WR, S_WG, S_WB, S_EVENTS, S_CUR, S_SIDE, S_AR, S_AG, S_AB = range(15)
STACK_COLS = 15


@njit_inline
def stack_rows(max_depth):
    """Rows of the ray stack a tree of ``max_depth`` events needs: a ray
    followed to its end pushes at most one sibling per event."""
    return max_depth + 2


@njit_inline
def push_ray(stack, top, p, d, w, events, cur, side, absorb):
    """Put a ray on row ``top`` of a ray stack (S_* columns); returns the new top."""
    row = stack[top]
    row[S_PX], row[S_PY], row[S_PZ] = p
    row[S_DX], row[S_DY], row[S_DZ] = d
    row[S_WR], row[S_WG], row[S_WB] = w
    row[S_EVENTS] = events
    row[S_CUR] = cur
    row[S_SIDE] = side
    row[S_AR], row[S_AG], row[S_AB] = absorb
    return top + 1


@njit_inline
def absorbed(w, absorb, d):
    """Weight w after the distance d inside a surface of absorption
    ``absorb`` (per channel exp(-a d); d infinite: nothing is left where a > 0)."""
    out0, out1, out2 = w
    if absorb[0] > 0.0:
        out0 *= math.exp(-absorb[0] * d)
    if absorb[1] > 0.0:
        out1 *= math.exp(-absorb[1] * d)
    if absorb[2] > 0.0:
        out2 *= math.exp(-absorb[2] * d)
    return out0, out1, out2


@njit_inline
def fresnel_reflectance(cos1, eta):
    """Unpolarised Fresnel reflectance of an interface (docs/scene-format.md
    "Reflection, Fresnel and absorption"): F = (r_s^2 + r_p^2) / 2 with
    r_s = (eta cos1 - cos2) / (eta cos1 + cos2) and
    r_p = (cos1 - eta cos2) / (cos1 + eta cos2); ``cos1`` = N.V (N facing V,
    in [0, 1]), ``eta`` = ior_from / ior_to, cos2 the refracted cosine.
    1 under total internal reflection (and at the critical angle)."""
    k = 1.0 - eta * eta * (1.0 - cos1 * cos1)
    if not k > 0.0:
        return 1.0
    cos2 = math.sqrt(k)
    rs = (eta * cos1 - cos2) / (eta * cos1 + cos2)
    rp = (cos1 - eta * cos2) / (cos1 + eta * cos2)
    return 0.5 * (rs * rs + rp * rp)


@njit_force
def surface_color(shading, mat, u, v):
    """The colour C of material row ``mat`` at (u, v): its texture's
    bilinear sample, or the checker's colour (u = 1 is the last cell), or
    the material colour.

    ``shading`` is a :class:`Shading` (it reads ``materials``, ``tex_atlas``
    and ``tex_table``), the trace's and the exact tracer's alike, so both
    evaluate one function.
    """
    materials = shading.materials
    tex = materials[mat, M_TEXTURE]
    if tex >= 0.0:
        return sample_texture(shading.tex_atlas, shading.tex_table, int(tex),
                              u * materials[mat, M_TEX_REPEAT_U], v * materials[mat, M_TEX_REPEAT_V])
    cu = materials[mat, M_CHECK_U]
    cv = materials[mat, M_CHECK_V]
    if cu > 0.0 and cv > 0.0:
        iu = min(math.floor(u * cu), cu - 1.0)
        iv = min(math.floor(v * cv), cv - 1.0)
        if (int(iu) + int(iv)) % 2 == 1:
            return materials[mat, M_CK_R], materials[mat, M_CK_G], materials[mat, M_CK_B]
    return materials[mat, M_R], materials[mat, M_G], materials[mat, M_B]


@njit_force
def shade(materials, lights, ambient, mat, color, p, n, v, occ, reads):
    """Shaded colour of a point.

    Parameters
    ----------
    materials : ndarray of shape (M, MAT_COLS), float64
    lights : ndarray of shape (L, LIGHT_COLS), float64
    ambient : float
    mat : int
        Row of ``materials``.
    color : (float, float, float)
        The point's colour C (texture, checker or material colour at its (u, v):
        :func:`surface_color`).
    p : (float, float, float)
        World position.
    n : (float, float, float)
        Unit normal (either orientation; it is turned to face V here).
    v : (float, float, float)
        V, the unit vector from the point back along the arriving ray.
    occ : NoShadows or another occluder type (see :func:`light_visibility`)
        Each light's lambert and phong terms are multiplied by its
        visibility from the point; ``ambient`` never is.
    reads : ndarray of uint64
        Where the visibility lookups record what they read.

    Returns
    -------
    (r, g, b) : floats
    """
    cr, cg, cb = color
    px, py, pz = p
    nx, ny, nz = n
    vx, vy, vz = v
    code = int(materials[mat, M_SHADING])
    if code == UNLIT:
        return cr, cg, cb
    if nx * vx + ny * vy + nz * vz < 0.0:
        nx, ny, nz = -nx, -ny, -nz
    dr = ambient
    dg = ambient
    db = ambient
    sr = 0.0
    sg = 0.0
    sb = 0.0
    spec = materials[mat, M_SPECULAR]
    shin = materials[mat, M_SHININESS]
    for k in range(lights.shape[0]):
        falloff = 1.0
        if lights[k, L_KIND] == 0.0:
            lx, ly, lz = lights[k, L_X], lights[k, L_Y], lights[k, L_Z]
        else:
            lx = lights[k, L_X] - px
            ly = lights[k, L_Y] - py
            lz = lights[k, L_Z] - pz
            ln = math.sqrt(lx * lx + ly * ly + lz * lz)
            if ln == 0.0:
                continue
            if lights[k, L_FALLOFF] > 0.0:
                falloff = 1.0 / (ln * ln)
            lx /= ln
            ly /= ln
            lz /= ln
        ndl = nx * lx + ny * ly + nz * lz
        if ndl <= 0.0 and code != PHONG:
            continue  # no term: the light is behind the surface
        vis = light_visibility(occ, reads, k, (px, py, pz), (nx, ny, nz))
        if vis <= 0.0:
            continue
        # exact when vis is 1: no shadow changes no bit (nor does falloff 1, no fall-off)
        er, eg, eb = lights[k, L_R] * vis, lights[k, L_G] * vis, lights[k, L_B] * vis
        if falloff != 1.0:
            er, eg, eb = er * falloff, eg * falloff, eb * falloff
        if ndl > 0.0:
            dr += er * ndl
            dg += eg * ndl
            db += eb * ndl
        if code == PHONG:
            rx = 2.0 * ndl * nx - lx
            ry = 2.0 * ndl * ny - ly
            rz = 2.0 * ndl * nz - lz
            rdv = rx * vx + ry * vy + rz * vz
            if rdv > 0.0:
                w = rdv ** shin
                sr += er * w
                sg += eg * w
                sb += eb * w
    return cr * dr + spec * sr * (code == PHONG), cg * dg + spec * sg * (code == PHONG), cb * db + spec * sb * (code == PHONG)
