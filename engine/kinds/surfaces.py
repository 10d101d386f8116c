"""What every surface kind shares: the record a kind's module fills in, the
vector helpers, the axis frame, the seams of a (u, v) grid and the transform.

A kind is one module of :mod:`engine.kinds` (``sphere.py``, ``box.py``, ...)
that defines a :class:`Kind`; the registry :data:`engine.kinds.KINDS` lists
them, and everything that depends on the kind asks its record (its fields
for :mod:`engine.scene.fields`, its grids for
:func:`engine.kinds.tessellate.tessellate`, its bounds for
:mod:`engine.store.budget`, its exact primitives for
:mod:`engine.reference.tracer`), never its name.

Every function here is vectorised numpy in float64.  A kind's evaluation
at (u, v) takes arrays ``u`` and ``v`` that broadcast against each other (any
shape ``S``) and returns object-space positions and unit normals of shape
``S + (3,)``, following docs/scene-format.md "Surface kinds and their (u, v)
parameters" (``docs/surfaces.md`` is the user-facing summary).

The transform of docs/scene-format.md (scale, then the ``quaternion``, then
rotate about x, y, z, both around the pivot, then translate) is written as
one affine map ``P' = M P + offset`` with ``M = R S``, ``R = Rz Ry Rx Q``
and ``offset = pivot - R pivot + translate`` (the same as
``pivot + R (S P - pivot) + translate``), applied
component by component with the same expression for every point, so that
bit-identical inputs give bit-identical outputs.

This module imports nothing of the project: the kinds' modules import it,
and :mod:`engine.scene.fields` gathers their fields.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Mapping, NamedTuple

import numpy as np

TAU = 2.0 * math.pi

# -- the record of a kind ------------------------------------------------------------


class KindField(NamedTuple):
    """One geometry field of a kind, as its module declares it for the field
    table (:data:`engine.scene.fields.FIELDS`, which turns it into a ``Field``).

    Attributes
    ----------
    check : str
        The name of the field's value check in :mod:`engine.scene.checks`
        (``"point"``, ``"positive"``, ...).  By name: the kinds import nothing
        of :mod:`engine.scene`, whose field table gathers them.
    bounds : mapping
        Keyword arguments of that check (``{"gt": 0}``).
    interpolation : {"lerp", "step"} or None
        How keys of the field blend; None: it cannot be keyed.
    default : object
        The value when a surface leaves the field out; None: required.
    not_keyable : str
        For a field that cannot be keyed: what the message says after
        "cannot be keyed".
    """

    check: str
    bounds: Mapping[str, Any] = {}
    interpolation: str | None = "lerp"
    default: Any = None
    not_keyable: str = ""


#: (positions, normals) of one object-space (u, v) grid, each (nu+1, nv+1, 3).
Grid = tuple[np.ndarray, np.ndarray]


class Mesh(NamedTuple):
    """One surface's triangles in world space, as back-projection and the
    trace read them.

    Attributes
    ----------
    pos, nrm : ndarray of shape (V, 3), float64
        Vertex positions and unit normals.
    uv : ndarray of shape (V, 2), float64
    tris : ndarray of shape (T, 3), int32
        Vertex rows of each triangle.
    bend : ndarray of shape (V,), float64
        Per vertex, how far a triangle's points follow the curved surface
        its vertex normals describe (:data:`engine.kinds.tessellate.CURVED`),
        or 0 where the triangles themselves are the surface (flat patches,
        mesh files).
    mids : ndarray of shape (T, 9), float64
        Per triangle, the curved surface's normals at its edge midpoints
        (:func:`engine.store._curved_kernels.mid_normals`; zeros where it is flat),
        computed once with the mesh.
    """

    pos: np.ndarray
    nrm: np.ndarray
    uv: np.ndarray
    tris: np.ndarray
    bend: np.ndarray
    mids: np.ndarray


class Kind(NamedTuple):
    """A surface kind: everything the engine knows about it, in one record.

    ``geometry`` below is a surface's ``Surface.geometry`` mapping (checked:
    every field of the kind is there) and ``surface`` an
    :class:`engine.scene.Surface`.

    Attributes
    ----------
    name : str
        The ``kind`` of docs/scene-format.md.
    fields : mapping of str to KindField
        Its geometry fields, in the order messages list them.
    closed : bool
        A ray that crosses it meets it twice (a front and a back point per
        covered pixel, :mod:`engine.store.budget`): sphere, box, cylinder
        (caps or not), torus, hair tubes, meshes.  Open: rectangle, disk,
        bezier.
    bounds : callable
        ``bounds(geometry)``: object-space parallelepipeds that hold it,
        (B, 4, 3) float64, an origin and three edges each (the memory
        estimate).
    mesh_size : callable
        ``mesh_size(geometry, resolution)``: (vertices, triangles) of its
        tessellation or its given triangles (the memory estimate).
    grids : callable or None
        ``grids(geometry, u, v)``: its tessellation, a list of object-space
        :data:`Grid` with seams copied (:mod:`engine.kinds.tessellate`), at
        the grid parameters ``u`` (nu+1,) and ``v`` (nv+1,).  None: its
        triangles are given (``triangles``).
    grids_many : callable or None
        ``grids_many(geometries, u, v)``: ``grids`` of many surfaces of the
        kind at once, bit for bit, as (positions, normals), each
        (S, G, nu+1, nv+1, 3) (G grids each); None: ``grids`` one by one
        (:func:`engine.kinds.tessellate.tessellate_many`).
    triangles : callable or None
        ``triangles(surface)``: the kind's own triangles in world space, a
        :class:`Mesh` (a mesh: its file's, read once and cached).  None: they
        come from ``grids``.
    primitives : callable or None
        ``primitives(geometry)``: the exact primitives the reference tracer
        intersects (:mod:`engine.reference.tracer`), a list of ``(code,
        params, points)``: the primitive code of
        :mod:`engine.reference._kernels` (the ``PRIMITIVE`` its module
        names), its parameters (arrays, flattened in order into the row) and
        object-space points whose hull holds it.  None: the reference traces
        its triangles.
    reference_resolution : tuple of 2 int
        Traced as triangles from ``grids``: the fewest (u, v) quads per grid
        of the reference's fine tessellation.
    relations : callable or None
        ``relations(where, label, geometry)``: what no single field shows
        (``major > minor``), checked at every state; raises SceneError.
    check_keys : callable or None
        ``check_keys(where, geometry, keys)``: the keys' values against the
        base (``keys``: each key's values, flattened); raises SceneError.
    load : callable or None
        ``load(where, geometry, base_dir, transparent)``: what the geometry
        names outside the scene (a mesh's file), resolved from ``base_dir``,
        read (cached) and checked; it may rewrite ``geometry`` (the absolute
        path).  ``transparent``: some state of the surface has opacity < 1.
    """

    name: str
    fields: Mapping[str, KindField]
    closed: bool
    bounds: Callable[[Mapping[str, Any]], np.ndarray]
    mesh_size: Callable[[Mapping[str, Any], tuple[int, int]], tuple[int, int]]
    grids: Callable[[Mapping[str, Any], np.ndarray, np.ndarray], list[Grid]] | None = None
    grids_many: Callable[..., tuple[np.ndarray, np.ndarray]] | None = None
    triangles: Callable[[Any], Mesh] | None = None
    primitives: Callable[[Mapping[str, Any]], list] | None = None
    reference_resolution: tuple[int, int] = (1, 1)
    relations: Callable[..., None] | None = None
    check_keys: Callable[..., None] | None = None
    load: Callable[..., None] | None = None


def grid_mesh_size(patches: Callable[[Mapping[str, Any]], int]):
    """The ``mesh_size`` of a kind tessellated as ``patches(geometry)`` grids
    of ``resolution = (nu, nv)`` quads: (nu+1)(nv+1) vertices and 2 nu nv
    triangles each."""
    def mesh_size(geometry, resolution):
        nu, nv = (int(x) for x in resolution)
        n = patches(geometry)
        return n * (nu + 1) * (nv + 1), 2 * n * nu * nv
    return mesh_size


def one_grid(geometry) -> int:
    """``patches`` of a kind with one grid (:func:`grid_mesh_size`)."""
    return 1


# -- small vector helpers (elementwise, so results never depend on layout) ----


def vec3(x) -> np.ndarray:
    """``x`` as a float64 array of shape (3,)."""
    return np.asarray(x, dtype=np.float64).reshape(3)


def dot(a, b):
    """Dot products along the last axis."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def cross(a, b):
    """Cross products along the last axis (broadcasting)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    a, b = np.broadcast_arrays(a, b)
    out = np.empty(a.shape, dtype=np.float64)
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def norm(a):
    """Lengths along the last axis."""
    return np.sqrt(dot(a, a))


#: Lengths outside [TINY, HUGE] are measured on the vector scaled to its
#: largest component first: their squares would underflow or overflow.
TINY, HUGE = 1e-100, 1e100


def normalize(a):
    """Unit vectors along ``a`` (..., 3), at any finite scale; zero vectors stay zero."""
    a = np.asarray(a, dtype=np.float64)
    n = norm(a)
    extreme = ~((n >= TINY) & (n <= HUGE))
    if extreme.any():
        big = np.max(np.abs(a), axis=-1, keepdims=True)
        a = np.where(extreme[..., None], a / np.where(big > 0.0, big, 1.0), a)
        n = norm(a)
    safe = np.where(n > 0.0, n, 1.0)
    return a / safe[..., None]


def full(shape, vec):
    """``vec`` (3,) repeated to ``shape + (3,)`` (a copy)."""
    return np.broadcast_to(vec3(vec), tuple(shape) + (3,)).copy()


# -- the axis frame -------------------------------------------------------------


def axis_frame(a):
    """The frame that "around an axis" starts from (docs/scene-format.md).

    ``ahat = a / |a|``; ``h = (1, 0, 0)`` if ``|ahat_x| <= 0.9`` else
    ``(0, 0, -1)``; ``e0 = normalize(h - (h . ahat) ahat)``;
    ``e1 = ahat x e0``.  Going around the axis at parameter u is
    ``rho(u) = cos(2 pi u) e0 + sin(2 pi u) e1``, so u = 0 is at ``e0`` and
    u increases counter-clockwise seen from the tip of ``a`` (right-handed).
    For ``a = +y`` this gives ``e0 = +x``, ``e1 = -z``, the sphere's phi.

    Parameters
    ----------
    a : array_like of shape (3,)
        The axis; non-zero.

    Returns
    -------
    e0, e1, ahat : ndarray of shape (3,), float64
        A right-handed orthonormal frame (``e0 x e1 = ahat``).
    """
    a = vec3(a)
    if not (np.all(np.isfinite(a)) and np.any(a != 0.0)):
        raise ValueError(f"axis must be a finite non-zero vector, got {a.tolist()}")
    ahat = normalize(a)
    h = np.array([1.0, 0.0, 0.0]) if abs(ahat[0]) <= 0.9 else np.array([0.0, 0.0, -1.0])
    e0 = h - float(dot(h, ahat)) * ahat
    e0 = e0 / float(norm(e0))
    e1 = cross(ahat, e0)
    return e0, e1, ahat


def around(e0, e1, u):
    """``rho(u) = cos(2 pi u) e0 + sin(2 pi u) e1``.

    Parameters
    ----------
    e0, e1 : array_like of shape (3,)
    u : array_like of shape S

    Returns
    -------
    ndarray of shape S + (3,), float64
    """
    u = np.asarray(u, dtype=np.float64)
    c = np.cos(TAU * u)[..., None]
    s = np.sin(TAU * u)[..., None]
    return c * vec3(e0) + s * vec3(e1)


def perpendiculars(t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors perpendicular to each (non-zero) row of ``t`` (N, 3),
    with :func:`axis_frame`'s choice of ``h`` (the memory estimate's boxes,
    not a kind's grid)."""
    a = t / np.sqrt(np.sum(t * t, axis=1, keepdims=True))
    h = np.where(np.abs(a[:, :1]) <= 0.9, [[1.0, 0.0, 0.0]], [[0.0, 0.0, -1.0]])
    e0 = h - np.sum(h * a, axis=1, keepdims=True) * a
    e0 /= np.sqrt(np.sum(e0 * e0, axis=1, keepdims=True))
    return e0, cross(a, e0)


def row(x) -> np.ndarray:
    """``x`` as a float64 array of shape (1, 3) (one box's vectors, :attr:`Kind.bounds`)."""
    return np.asarray(x, dtype=np.float64).reshape(1, 3)


def aligned_box(lo, hi) -> np.ndarray:
    """The axis-aligned box from ``lo`` to ``hi`` (each (1, 3)) as one
    parallelepiped of :attr:`Kind.bounds`, (1, 4, 3)."""
    return np.concatenate([lo[:, None], (hi - lo)[:, :, None] * np.eye(3)[None]], axis=1)


# -- the seams of a grid (engine.kinds.tessellate) --------------------------------


def close_u(p, n):
    """The last row of a grid is a copy of its first (u closes: 1 is 0)."""
    p[-1] = p[0]
    n[-1] = n[0]


def close_v(p, n):
    """The last column of a grid is a copy of its first (v closes)."""
    p[:, -1] = p[:, 0]
    n[:, -1] = n[:, 0]


def centre_row(p, n, centre):
    """A disk's grid: v = 0 is the one exact centre point, and u closes."""
    p[:, 0] = centre
    close_u(p, n)


# -- transform -------------------------------------------------------------------


def _cos_sin_degrees(angle):
    """cos and sin of an angle in degrees, exact at multiples of 90."""
    a = float(angle)
    q = a / 90.0
    if q == round(q):
        return ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0))[int(round(q)) % 4]
    r = math.radians(a)
    return math.cos(r), math.sin(r)


def rotation_matrix(rotate):
    """R = Rz Ry Rx for ``rotate`` = (ax, ay, az) degrees (right-handed).

    Parameters
    ----------
    rotate : array_like of shape (3,)

    Returns
    -------
    ndarray of shape (3, 3), float64
    """
    (cx, sx), (cy, sy), (cz, sz) = (_cos_sin_degrees(a) for a in vec3(rotate))
    rx = np.array([[1.0, 0.0, 0.0], [0.0, cx, -sx], [0.0, sx, cx]])
    ry = np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
    rz = np.array([[cz, -sz, 0.0], [sz, cz, 0.0], [0.0, 0.0, 1.0]])
    return rz @ ry @ rx


#: The quaternion (x, y, z, w) of no rotation: a surface's default.
IDENTITY_QUATERNION = (0.0, 0.0, 0.0, 1.0)


def quaternion_matrix(q):
    """The rotation of quaternion ``q`` = (x, y, z, w), any non-zero length.

    ``R = I + s (w [v]x + [v]x^2)`` with ``s = 2 / |q|^2`` (v = (x, y, z)):
    the rotation by the angle 2 atan2(|v|, w) about v, the same for q and
    any multiple of it (glTF's ``rotation``, docs/scene-format.md).

    Parameters
    ----------
    q : array_like of shape (4,)

    Returns
    -------
    ndarray of shape (3, 3), float64
    """
    x, y, z, w = (float(c) for c in q)
    s = 2.0 / (x * x + y * y + z * z + w * w)
    return np.array([
        [1.0 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
        [s * (x * y + z * w), 1.0 - s * (x * x + z * z), s * (y * z - x * w)],
        [s * (x * z - y * w), s * (y * z + x * w), 1.0 - s * (x * x + y * y)]])


def slerp(a, b, s: float) -> tuple[float, float, float, float]:
    """Spherical linear interpolation of quaternions (x, y, z, w), along the
    shorter arc: the unit quaternion at the share ``s`` of the angle from
    ``a`` to ``b`` (or to ``-b``, which is the same rotation, when
    ``a . b < 0``).  ``a`` and ``b`` may have any non-zero length; equal
    keys give ``a`` itself.

    ``sin((1 - s) theta) / sin(theta) a + sin(s theta) / sin(theta) b`` of
    the unit quaternions, theta their angle; where theta is below 1e-6 rad,
    their normalised linear blend (the same to float precision).
    """
    if a == b:
        return a
    na = math.sqrt(sum(x * x for x in a))
    nb = math.sqrt(sum(x * x for x in b))
    ua = tuple(x / na for x in a)
    ub = tuple(x / nb for x in b)
    d = sum(x * y for x, y in zip(ua, ub))
    if d < 0.0:
        ub, d = tuple(-x for x in ub), -d
    theta = math.acos(min(d, 1.0))
    if theta < 1e-6:
        out = tuple((1.0 - s) * x + s * y for x, y in zip(ua, ub))
    else:
        sin = math.sin(theta)
        wa, wb = math.sin((1.0 - s) * theta) / sin, math.sin(s * theta) / sin
        out = tuple(wa * x + wb * y for x, y in zip(ua, ub))
    n = math.sqrt(sum(x * x for x in out))
    return tuple(x / n for x in out)


def surface_rotation(surface):
    """R = Rz Ry Rx Q of a surface: its ``quaternion`` first, then ``rotate``
    (exactly ``rotation_matrix(rotate)`` when the quaternion is the identity).

    Returns
    -------
    ndarray of shape (3, 3), float64
    """
    rot = rotation_matrix(surface.rotate)
    q = tuple(getattr(surface, "quaternion", IDENTITY_QUATERNION))
    if q == IDENTITY_QUATERNION:
        return rot
    return rot @ quaternion_matrix(q)


def _scale3(surface):
    s = np.asarray(surface.scale, dtype=np.float64)
    return np.broadcast_to(s, (3,)).astype(np.float64) if s.ndim == 0 else vec3(s)


def _is_identity(surface):
    # a surface without a quaternion field turns by none (the field's default)
    if tuple(getattr(surface, "quaternion", IDENTITY_QUATERNION)) != IDENTITY_QUATERNION:
        return False
    scale, rotate, translate = surface.scale, surface.rotate, surface.translate
    if type(scale) is tuple and type(rotate) is tuple and type(translate) is tuple:  # a validated surface
        return scale == (1.0, 1.0, 1.0) and rotate == (0.0, 0.0, 0.0) and translate == (0.0, 0.0, 0.0)
    return (np.all(_scale3(surface) == 1.0) and np.all(vec3(rotate) == 0.0)
            and np.all(vec3(translate) == 0.0))


def affine(surface):
    """The surface's transform as ``P' = M P + offset``.

    Parameters
    ----------
    surface : engine.scene.Surface
        Uses ``scale`` (number or 3 numbers), ``quaternion``, ``rotate``
        (degrees), ``translate`` and ``pivot``.

    Returns
    -------
    M : ndarray of shape (3, 3), float64
        ``R S`` (R = :func:`surface_rotation`).
    offset : ndarray of shape (3,), float64
        ``pivot - R pivot + translate``.
    """
    rot = surface_rotation(surface)
    pivot = vec3(surface.pivot)
    m = rot * _scale3(surface)[None, :]
    offset = (pivot - _apply_linear(rot, pivot)) + vec3(surface.translate)
    return m, offset


def _apply_linear(m, p):
    p = np.asarray(p, dtype=np.float64)
    out = np.empty(p.shape, dtype=np.float64)
    for k in range(3):
        out[..., k] = m[k, 0] * p[..., 0] + m[k, 1] * p[..., 1] + m[k, 2] * p[..., 2]
    return out


def transform_points(surface, points):
    """Object-space points -> world: ``pivot + R (S P - pivot) + translate``.

    S = diag(scale), R = Rz Ry Rx Q (the quaternion first, then rotate
    degrees about x, then y, then z).  The same elementwise expression is used for every point, so equal
    input points give bit-identical outputs.  An identity transform returns
    an exact copy.

    Parameters
    ----------
    surface : engine.scene.Surface
    points : array_like of shape (..., 3)

    Returns
    -------
    ndarray of shape (..., 3), float64
    """
    p = np.asarray(points, dtype=np.float64)
    if _is_identity(surface):
        return p.copy()
    m, offset = affine(surface)
    out = _apply_linear(m, p)
    out += offset
    return out


def transform_normals(surface, normals):
    """Object-space normals -> world: ``normalize(R (N / scale))``.

    Parameters
    ----------
    surface : engine.scene.Surface
    normals : array_like of shape (..., 3)

    Returns
    -------
    ndarray of shape (..., 3), float64
        Unit normals (an identity transform returns an exact copy).
    """
    n = np.asarray(normals, dtype=np.float64)
    if _is_identity(surface):
        return n.copy()
    m = surface_rotation(surface) / _scale3(surface)[None, :]
    return normalize(_apply_linear(m, n))


def inverse_transform_points(surface, points):
    """World points -> object space: ``S^-1 R^T (P' - offset)``.

    Parameters
    ----------
    surface : engine.scene.Surface
    points : array_like of shape (..., 3)

    Returns
    -------
    ndarray of shape (..., 3), float64
    """
    p = np.asarray(points, dtype=np.float64)
    if _is_identity(surface):
        return p.copy()
    _, offset = affine(surface)
    return inverse_transform_directions(surface, p - offset)


def inverse_transform_directions(surface, directions):
    """World directions -> object space: ``S^-1 R^T d``, not normalised.

    A ray o + t d in world space maps to o' + t d' in object space with the
    same t.

    Parameters
    ----------
    surface : engine.scene.Surface
    directions : array_like of shape (..., 3)

    Returns
    -------
    ndarray of shape (..., 3), float64
    """
    d = np.asarray(directions, dtype=np.float64)
    if _is_identity(surface):
        return d.copy()
    minv = surface_rotation(surface).T / _scale3(surface)[:, None]
    return _apply_linear(minv, d)
