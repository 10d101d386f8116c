"""Image textures (docs/scene-format.md material ``texture``).

Every texture of a scene is packed into one atlas, so kernels take two
arrays, whatever the number of textures (a structure of arrays, not a list
of images):

``tex_atlas`` : ndarray of shape (T, 3), float32
    The texels of every texture, one texture after another, each row major
    (texel (x, y) of texture k is row ``offset_k + y * W_k + x``), as linear
    floats: integer values / their type's maximum, sRGB-decoded where the
    texture's ``colorspace`` is ``"srgb"`` (:func:`engine.trace.environment.load_image`).
    A (1, 3) zero dummy when the scene has no texture.
``tex_table`` : ndarray of shape (K, TEX_COLS), int64
    Per texture: ``[TEX_OFFSET]`` its first row in the atlas, ``[TEX_W]``
    its width and ``[TEX_H]`` its height in texels.

Texture k is the k-th distinct texture (:func:`texture_key`: its file, or
glTF file and image, its colorspace and factor) in the order the materials
list them (:func:`texture_keys`); the materials table holds k in its
``M_TEXTURE`` column (:func:`engine.trace.shade.material_table`), so the two
tables agree without being passed to each other.  A texture's ``factor``
multiplies its texels when the atlas is built (glTF's baseColorFactor); the
default (1, 1, 1) leaves them as they are.

Sampling (fixed; scene files depend on it): C at (u, v) is the bilinear
interpolation of the texels at continuous coordinates
x = fract(u * repeat[0]) W - 0.5, y = fract(v * repeat[1]) H - 0.5
(texel centres at integers; image row 0 at v = 0), wrapping at every edge.
"""

from __future__ import annotations

import functools
import math
import os

import numpy as np

from engine.jit import njit_inline
from engine.trace.environment import is_float_image, load_image

TEX_OFFSET, TEX_W, TEX_H = range(3)
TEX_COLS = 3

__all__ = ["TEX_COLS", "TEX_H", "TEX_OFFSET", "TEX_W", "sample_texture", "texture_arrays", "texture_image",
           "texture_key", "texture_keys", "texture_paths"]

_WHITE = (1.0, 1.0, 1.0)


def texture_key(texture) -> tuple:
    """What decides a texture's texels: (path, glTF image or None, colorspace, factor);
    colorspace None: the format's default (a scene not validated)."""
    return (texture.path, getattr(texture, "image", None), getattr(texture, "colorspace", None),
            tuple(getattr(texture, "factor", _WHITE)))


def texture_keys(materials) -> tuple[tuple, ...]:
    """The distinct :func:`texture_key` of ``materials`` (a sequence of
    :class:`engine.scene.Material`), in first-seen order: texture k is the k-th."""
    seen: dict[tuple, None] = {}
    for m in materials:
        if m.texture is not None:
            seen.setdefault(texture_key(m.texture), None)
    return tuple(seen)


def texture_paths(materials) -> tuple[str, ...]:
    """The image (or glTF) file of each texture of :func:`texture_keys`."""
    return tuple(key[0] for key in texture_keys(materials))


def _resolved(key: tuple, fmt: int) -> tuple:
    """``key`` with a colorspace of None replaced by format ``fmt``'s default for
    its image (:func:`engine.scene.formats.default_colorspace`; a glTF file's
    images are PNG or JPEG, integers)."""
    path, image, colorspace, factor = key
    if colorspace is None:
        from engine.scene.formats import default_colorspace

        colorspace = default_colorspace(fmt, image is None and is_float_image(path))
    return path, image, colorspace, factor


def texture_image(key: tuple, fmt: int = 1) -> np.ndarray:
    """The texels of one :func:`texture_key`, (H, W, 3) float32: the image file
    (:func:`engine.trace.environment.load_image`) or the glTF file's image
    (:meth:`engine.scene.gltf.Asset.image`), decoded by its colorspace, times
    ``factor`` (glTF's baseColorFactor multiplies the linear colour)."""
    path, image, colorspace, factor = _resolved(key, fmt)
    if image is None:
        img = load_image(path, colorspace)
    else:
        from engine.scene.gltf import read_gltf

        img = read_gltf(path).image(image, colorspace)
    if tuple(factor) != _WHITE:
        img = (img.astype(np.float64) * np.asarray(factor, np.float64)).astype(np.float32)
    return img


def texture_arrays(materials, fmt: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """The atlas and table of the textures of ``materials`` (module docstring).

    Images are decoded once per file (:func:`engine.trace.environment.load_image`
    caches them), and the atlas of one set of files is built once: the same
    arrays come back (read-only) while the files do not change, so frames
    that only key a ``repeat`` neither copy the atlas nor compare it
    element by element (:meth:`engine.trace.shade.Shading.same_as`).

    A texture whose ``colorspace`` is None (a scene not validated) gets the
    default of format ``fmt`` for its image
    (:func:`engine.scene.formats.default_colorspace`).

    Returns
    -------
    tex_atlas : ndarray of shape (T, 3), float32
    tex_table : ndarray of shape (K, TEX_COLS), int64
    """
    keys = texture_keys(materials)
    stamps = []
    resolved = []
    for key in keys:
        st = os.stat(key[0])
        stamps.append((st.st_size, st.st_mtime_ns, _generation(key[0])))
        resolved.append(_resolved(key, fmt))
    return _atlas(tuple(resolved), tuple(stamps))


def _generation(path: str) -> int:
    """A glTF file's asset generation (its images may be files beside it, read
    again when they change: :func:`engine.scene.gltf.read_gltf`); -1 for an image file."""
    from engine.scene.gltf import is_gltf, read_gltf

    return read_gltf(path).generation if is_gltf(path) else -1


@functools.lru_cache(maxsize=4)
def _atlas(keys: tuple[tuple, ...], stamps: tuple) -> tuple[np.ndarray, np.ndarray]:
    images = [texture_image(k) for k in keys]
    table = np.zeros((len(images), TEX_COLS), dtype=np.int64)
    offset = 0
    for k, img in enumerate(images):
        h, w = img.shape[:2]
        table[k] = (offset, w, h)
        offset += w * h
    if images:
        atlas = np.ascontiguousarray(np.concatenate([img.reshape(-1, 3) for img in images]),
                                     dtype=np.float32)
    else:
        atlas = np.zeros((1, 3), dtype=np.float32)
    atlas.flags.writeable = False
    table.flags.writeable = False
    return atlas, table


@njit_inline
def _wrap(i, n):
    i = i % n
    if i < 0:
        i += n
    return i


@njit_inline
def sample_texture(tex_atlas, tex_table, k, s, t):
    """Bilinear sample of texture ``k`` at texture coordinates (s, t) =
    (u * repeat[0], v * repeat[1]): x = fract(s) W - 0.5,
    y = fract(t) H - 0.5, wrapping (module docstring).  Returns (r, g, b)
    as float64."""
    off = tex_table[k, TEX_OFFSET]
    w = tex_table[k, TEX_W]
    h = tex_table[k, TEX_H]
    x = (s - math.floor(s)) * w - 0.5
    y = (t - math.floor(t)) * h - 0.5
    x0 = math.floor(x)
    y0 = math.floor(y)
    fx = x - x0
    fy = y - y0
    ix0 = _wrap(np.int64(x0), w)
    ix1 = _wrap(ix0 + 1, w)
    r0 = off + _wrap(np.int64(y0), h) * w
    r1 = off + _wrap(np.int64(y0) + 1, h) * w
    w00 = (1.0 - fx) * (1.0 - fy)
    w10 = fx * (1.0 - fy)
    w01 = (1.0 - fx) * fy
    w11 = fx * fy
    a = r0 + ix0
    b = r0 + ix1
    c = r1 + ix0
    d = r1 + ix1
    f64 = np.float64
    return (w00 * f64(tex_atlas[a, 0]) + w10 * f64(tex_atlas[b, 0]) + w01 * f64(tex_atlas[c, 0])
            + w11 * f64(tex_atlas[d, 0]),
            w00 * f64(tex_atlas[a, 1]) + w10 * f64(tex_atlas[b, 1]) + w01 * f64(tex_atlas[c, 1])
            + w11 * f64(tex_atlas[d, 1]),
            w00 * f64(tex_atlas[a, 2]) + w10 * f64(tex_atlas[b, 2]) + w01 * f64(tex_atlas[c, 2])
            + w11 * f64(tex_atlas[d, 2]))
