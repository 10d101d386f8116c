"""The pinhole camera of docs/how-it-works.md "Conventions".

forward f = normalize(look_at - eye), right r = normalize(f x up),
up' = r x f.  View coordinates of P: x = (P-eye).r, y = (P-eye).up',
z = (P-eye).f.  The image plane is z = 1 with half-width a = tan(fov/2),
pixel size s = 2a/width and half-height b = s*height/2; pixel (i, j) has
its centre at x = -a + (i + 0.5) s, y = b - (j + 0.5) s.

A guard band widens the *store's* view by ``guard_x`` / ``guard_y`` pixels on
each side at the same pixel density; the image is the central
``width`` x ``height`` part.  Store pixel (I, J) is image pixel
(I - guard_x, J - guard_y).

Anti-aliasing (``[camera] samples = N``, docs/scene-format.md) is a camera N
times wider and higher: :func:`sample_view_of` is the view of its N width x
N height *sample grid*, which the trace runs at, and with ``aa = "full"``
the store too (the guard band is a fraction of that grid's size, so it
scales with N); with ``aa = "adaptive"`` the store runs at
:func:`base_view_of`, one pixel per image pixel at its base sample.
:func:`block_mean` averages the N x N samples of each image pixel.  Sample
(I, J) lies in image pixel (I // N, J // N), at the centre of its sub-pixel
(I % N, J % N).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from engine.jit import split_run
from engine._sample_kernels import block_mean_rows


#: Near plane, view-space z: the store holds no point closer than this.
NEAR = 1e-3


def _unit(v):
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


@dataclass(frozen=True)
class View:
    """A camera resolved into the numbers that kernels use.

    Attributes
    ----------
    eye : ndarray of shape (3,), float64
    basis : ndarray of shape (3, 3), float64
        Rows r, up', f: ``basis @ (P - eye)`` gives view coordinates.
    a, b, s : float
        Image half-width, half-height on the plane z = 1, pixel size.
    width, height : int
        Image size in pixels.
    guard_x, guard_y : int
        Store pixels beyond the image on each side.
    """

    eye: np.ndarray
    basis: np.ndarray
    a: float
    b: float
    s: float
    width: int
    height: int
    guard_x: int = 0
    guard_y: int = 0

    @property
    def store_width(self) -> int:
        return self.width + 2 * self.guard_x

    @property
    def store_height(self) -> int:
        return self.height + 2 * self.guard_y

    @property
    def store_a(self) -> float:
        """Half-width of the store's view on the plane z = 1."""
        return self.a + self.guard_x * self.s

    @property
    def store_b(self) -> float:
        return self.b + self.guard_y * self.s

    def to_view(self, points):
        """World points (..., 3) -> view coordinates (..., 3), float64."""
        p = np.asarray(points, dtype=np.float64) - self.eye
        return p @ self.basis.T

    def project(self, view_points):
        """View coordinates (..., 3), z > 0 -> continuous image pixel coords (..., 2)."""
        v = np.asarray(view_points, dtype=np.float64)
        x = v[..., 0] / v[..., 2]
        y = v[..., 1] / v[..., 2]
        return np.stack([(x + self.a) / self.s, (self.b - y) / self.s], axis=-1)

    def pixel_directions(self, store: bool = False):
        """Unnormalised view-space ray directions (x, y, 1) of pixel centres.

        Returns an array of shape (height, width, 3), float64 (the store's
        size when ``store`` is true).
        """
        if store:
            w, h, a, b = self.store_width, self.store_height, self.store_a, self.store_b
        else:
            w, h, a, b = self.width, self.height, self.a, self.b
        x = -a + (np.arange(w) + 0.5) * self.s
        y = b - (np.arange(h) + 0.5) * self.s
        d = np.empty((h, w, 3))
        d[..., 0] = x[None, :]
        d[..., 1] = y[:, None]
        d[..., 2] = 1.0
        return d

    def world_directions(self, store: bool = False):
        """Unit world-space directions of the pixel-centre rays, (h, w, 3)."""
        d = self.pixel_directions(store) @ self.basis
        return d / np.linalg.norm(d, axis=-1, keepdims=True)


class ViewArrays(NamedTuple):
    """The camera as every kernel reads it (back-projection, the trace, the
    exact tracer): a :class:`View`'s numbers under its names, built by
    :meth:`of`.  (The near plane is :data:`NEAR` for every view; the store's
    half-width ``store_a`` is ``a + guard_x * s``, and ``store_b`` alike.)

    Attributes
    ----------
    eye : ndarray of shape (3,), float64
    basis : ndarray of shape (3, 3), float64
        Rows r, up', f.
    a, b : float
        The image's half-width and half-height on the plane z = 1.
    guard_x, guard_y : int
        Guard band: store pixel (i, j) is image pixel (i - guard_x, j - guard_y).
    s : float
        Pixel size on the plane z = 1.
    store_width, store_height : int
        The store's size in pixels, guard band included.
    """

    # Only what the kernels read: three more scalars made the trace 25 % slower (warm, one thread).
    eye: np.ndarray
    basis: np.ndarray
    a: float
    b: float
    guard_x: int
    guard_y: int
    s: float
    store_width: int
    store_height: int

    @classmethod
    def of(cls, view: View) -> ViewArrays:
        """The numbers of ``view``."""
        return cls(np.ascontiguousarray(view.eye, dtype=np.float64),
                   np.ascontiguousarray(view.basis, dtype=np.float64), float(view.a), float(view.b),
                   int(view.guard_x), int(view.guard_y), float(view.s), int(view.store_width),
                   int(view.store_height))


def make_view(eye, look_at, up, fov, width, height, guard_band: float = 0.0) -> View:
    """Build a :class:`View` from camera fields (see docs/scene-format.md ``[camera]``)."""
    eye = np.asarray(eye, dtype=np.float64)
    f = _unit(np.asarray(look_at, dtype=np.float64) - eye)
    r = _unit(np.cross(f, np.asarray(up, dtype=np.float64)))
    u = np.cross(r, f)
    a = math.tan(math.radians(fov) / 2.0)
    s = 2.0 * a / width
    b = s * height / 2.0
    gx = int(round(guard_band * width))
    gy = int(round(guard_band * height))
    return View(eye, np.stack([r, u, f]), a, b, s, int(width), int(height), gx, gy)


def samples_of(camera) -> int:
    """N of a camera's N x N samples per pixel (1 for an object without ``samples``)."""
    return int(getattr(camera, "samples", 1))


def view_of(camera, guard_band: float = 0.0) -> View:
    """The :class:`View` of a camera: its ``eye``, ``look_at``, ``up``,
    ``fov``, ``width`` and ``height`` (an :class:`engine.scene.Camera` or any
    object with those attributes), the store widened by ``guard_band``
    (a fraction of the image size on each side, docs/scene-format.md)."""
    return make_view(camera.eye, camera.look_at, camera.up, camera.fov,
                     camera.width, camera.height, guard_band)


def sample_view_of(camera, guard_band: float = 0.0) -> View:
    """The :class:`View` of a camera's sample grid: :func:`view_of` the same
    camera at ``samples`` times its width and height (itself when
    ``samples`` is 1).  The trace and the exact tracer run at this view,
    and with ``aa = "full"`` the store too (with ``aa = "adaptive"`` it runs
    at :func:`base_view_of`); the guard band is ``guard_band`` of the grid's
    size, exactly as for a camera of that size with one sample, so an
    ``aa = "full"`` frame is the box-filtered frame of that camera, bit for
    bit."""
    n = samples_of(camera)
    return make_view(camera.eye, camera.look_at, camera.up, camera.fov,
                     camera.width * n, camera.height * n, guard_band)


def base_view_of(camera, guard_band: float = 0.0) -> View:
    """The :class:`View` whose pixel centres are the *base samples* of a
    camera's N x N sample grid (docs/scene-format.md "Adaptive
    anti-aliasing"): the image's own size, its pixel grid moved by
    (N // 2 + 1/2) / N - 1/2 of a pixel right and down, so that pixel (i, j)'s
    centre is sample (N i + N // 2, N j + N // 2)'s.  (``a`` and ``b`` are
    then the moved grid's, not the image's half-width and half-height: the
    kernels take them as the pixel grid's origin only.)  The store of
    adaptive anti-aliasing runs at this view, with ``guard_band`` of the
    image's size; :func:`view_of` itself when N is 1 or odd."""
    view = view_of(camera, guard_band)
    n = samples_of(camera)
    shift = ((n // 2 + 0.5) / n - 0.5) * view.s
    if shift == 0.0:
        return view
    return View(view.eye, view.basis, view.a - shift, view.b - shift, view.s, view.width, view.height,
                view.guard_x, view.guard_y)


def store_step_of(camera) -> int:
    """Samples per store pixel side of a camera: N with ``aa = "adaptive"``
    and N >= 2 samples (the store holds the base samples,
    :func:`base_view_of`), else 1 (the store is the sample grid)."""
    n = samples_of(camera)
    return n if n > 1 and getattr(camera, "aa", "full") == "adaptive" else 1


def store_view_of(camera, guard_band: float = 0.0) -> View:
    """The :class:`View` a camera's store is built at: :func:`base_view_of`
    with adaptive anti-aliasing (:func:`store_step_of` > 1), else
    :func:`sample_view_of`."""
    if store_step_of(camera) > 1:
        return base_view_of(camera, guard_band)
    return sample_view_of(camera, guard_band)


def block_mean(image: np.ndarray, n: int, dtype=np.float32) -> np.ndarray:
    """The mean of each n x n block of an image (the box filter of supersampling).

    Parameters
    ----------
    image : ndarray of shape (n * h, n * w, ...)
        The samples (float32 or float64; other dtypes are taken as float64).
    n : int
        Samples per pixel side.
    dtype : numpy dtype
        Of the result.  The mean is taken in float64 (the n^2 float32 samples
        sum exactly there for the colours of a frame) and rounded once to
        ``dtype``.

    Returns
    -------
    ndarray of shape (h, w, ...), ``dtype``
        A new array; with ``n = 1`` a copy of ``image`` in ``dtype``.  Each
        value is the float64 sum of its block, rows then columns, divided by
        n^2 and rounded once (:func:`engine._sample_kernels.block_mean_rows`),
        so the same for any number of threads.
    """
    if n == 1:
        return np.array(image, dtype=dtype)
    samples = np.ascontiguousarray(image)
    if samples.dtype not in (np.float32, np.float64):
        samples = samples.astype(np.float64)
    shape = samples.shape
    flat = samples.reshape(shape[0], shape[1], -1)
    out = np.empty((shape[0] // n, shape[1] // n, flat.shape[2]), dtype)
    # rows of the result on the numba threads (each writes its own rows)
    split_run(out.shape[0], lambda lo, hi: block_mean_rows(flat, n, lo, hi, out), 16)
    return out.reshape(out.shape[:2] + shape[2:])
