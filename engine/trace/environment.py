"""What rays that find nothing see (docs/scene-format.md ``environment``).

Kernels read two arrays built by :func:`environment_arrays`:

``env_params`` : ndarray of shape (ENV_COLS,), float64
    ``[ENV_KIND]`` kind code (:data:`ENV_NONE`, :data:`ENV_GRADIENT`,
    :data:`ENV_IMAGE`); ``[ENV_BG_R:ENV_BG_B+1]`` the scene's background
    colour; ``[ENV_ZEN_R:...]``, ``[ENV_HOR_R:...]``, ``[ENV_NAD_R:...]`` the
    gradient's zenith, horizon and nadir colours; ``[ENV_ROTATE]`` the image's
    rotation about +y in radians.
``env_image`` : ndarray of shape (H, W, 3), float32
    The equirectangular image as linear floats (:func:`load_image`: integer
    values / their type's maximum, sRGB-decoded for ``colorspace = "srgb"``;
    an OpenEXR image as it is), or a (1, 1, 3) dummy when the kind is not
    ``image``.

Equirectangular convention (fixed; scene files depend on it)
------------------------------------------------------------
For a unit world direction d, first undo the environment's rotation:
d' = R_y(-rotate) d (so ``rotate`` turns the image about +y, right-handed).
Then

- longitude lon = atan2(d'x, -d'z), in (-pi, pi]: 0 towards -z (the default
  camera's forward direction), +pi/2 towards +x;
- u = 0.5 + lon / (2 pi): the image's centre column looks along -z, its left
  and right edges along +z, and u grows to the right as seen by a camera that
  looks along -z with +y up;
- latitude: v = acos(d'y) / pi, row 0 (the top) is +y, the bottom row -y.

The image is sampled bilinearly at continuous texel coordinates
(x, y) = (u W - 0.5, v H - 0.5) (texel centres at integers + 0.5 in u W,
v H), wrapping in x (longitude) and clamping in y (latitude).
"""

from __future__ import annotations

import functools
import math
import os

import numpy as np

from engine.jit import njit_force, njit_sub

ENV_NONE, ENV_GRADIENT, ENV_IMAGE = 0, 1, 2
ENV_KIND = 0
ENV_BG_R, ENV_BG_G, ENV_BG_B = 1, 2, 3
ENV_ZEN_R, ENV_ZEN_G, ENV_ZEN_B = 4, 5, 6
ENV_HOR_R, ENV_HOR_G, ENV_HOR_B = 7, 8, 9
ENV_NAD_R, ENV_NAD_G, ENV_NAD_B = 10, 11, 12
ENV_ROTATE = 13
ENV_COLS = 14

_KIND_CODES = {"gradient": ENV_GRADIENT, "image": ENV_IMAGE}


def load_image(path: str, colorspace: str = "linear") -> np.ndarray:
    """Read an image (an environment's, a texture's) as linear float32 (H, W, 3).

    Integer images are divided by their type's maximum (8-bit: 255, 16-bit:
    65535) and then, for ``colorspace = "srgb"``, decoded with the sRGB
    transfer function (:func:`engine.color.decode`); float images (OpenEXR
    ``.exr``) are linear and taken as they are.  Grey images are repeated
    over the three channels and an alpha channel is dropped.  The result is
    cached per file (path, size, modification time) and colorspace, so frames
    and validation do not decode it again; it is read-only.
    """
    st = os.stat(path)
    return _load_cached(os.path.abspath(path), st.st_size, st.st_mtime_ns, colorspace)


def is_float_image(path: str) -> bool:
    """Whether the image file holds float values (linear by definition:
    OpenEXR), not integers."""
    st = os.stat(path)
    return _read_cached(os.path.abspath(path), st.st_size, st.st_mtime_ns)[1]


#: The name environments have always used.
load_environment_image = load_image

#: Suffixes of the float image files, read with OpenEXR (not imageio).
FLOAT_SUFFIXES = (".exr",)


@functools.lru_cache(maxsize=8)
def _load_cached(path: str, size: int, mtime_ns: int, colorspace: str) -> np.ndarray:
    values, is_float = _read_cached(path, size, mtime_ns)
    img = _as_linear(values, colorspace if not is_float else "linear")
    img.flags.writeable = False
    return img


def _as_linear(values: np.ndarray, colorspace: str) -> np.ndarray:
    """Float values (integers / their maximum) as linear float32: decoded with
    the sRGB transfer function for ``colorspace = "srgb"``."""
    if colorspace == "srgb":
        from engine.color import decode

        return np.ascontiguousarray(decode(values), dtype=np.float32)
    return np.ascontiguousarray(values, dtype=np.float32)


@functools.lru_cache(maxsize=8)
def _read_cached(path: str, size: int, mtime_ns: int) -> tuple[np.ndarray, bool]:
    values, is_float = _decode(path)
    values.flags.writeable = False
    return values, is_float


def decode_image(source: bytes, colorspace: str = "linear") -> np.ndarray:
    """An integer image's bytes (a glTF file's embedded PNG or JPEG) decoded as
    :func:`load_image` decodes a file (not cached)."""
    values, _ = _decode(source)
    return _as_linear(values, colorspace)


def _decode(source: str | bytes) -> tuple[np.ndarray, bool]:
    """The pixels of an image file (its path) or of its bytes as (H, W, 3)
    float64 (integers divided by their type's maximum) and whether they were
    floats."""
    is_path = isinstance(source, str)
    if is_path and source.lower().endswith(FLOAT_SUFFIXES):
        img = _read_exr(source)
    elif is_path and (size := _png16_size(source)) is not None:
        img = _read_png16(source, *size)
    else:
        import imageio.v3 as iio

        img = np.asarray(iio.imread(source))
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    if img.ndim != 3 or img.shape[2] not in (1, 2, 3, 4):
        what = f"image {source!r}" if is_path else "image"
        raise ValueError(f"{what}: expected (H, W, 3) pixels, got shape {img.shape}")
    if img.shape[2] in (1, 2):
        img = np.repeat(img[:, :, :1], 3, axis=2)
    img = img[:, :, :3]
    if np.issubdtype(img.dtype, np.integer):
        return img.astype(np.float64) / float(np.iinfo(img.dtype).max), False
    return img.astype(np.float64), True


def _png16_size(path: str) -> tuple[int, int] | None:
    """(width, height) of a 16-bit RGB or RGBA PNG, else None (Pillow, imageio's
    PNG reader, drops such images to 8 bits)."""
    with open(path, "rb") as f:
        head = f.read(26)
    if len(head) < 26 or head[:8] != b"\x89PNG\r\n\x1a\n" or head[12:16] != b"IHDR":
        return None
    width, height = int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
    depth, colour = head[24], head[25]
    return (width, height) if depth == 16 and colour in (2, 6) else None


def _read_png16(path: str, width: int, height: int) -> np.ndarray:
    """A 16-bit RGB(A) PNG's colour as uint16 (H, W, 3), decoded by ffmpeg
    (imageio-ffmpeg's), which keeps the 16 bits."""
    import subprocess

    import imageio_ffmpeg

    run = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-v", "error", "-i", path, "-frames:v", "1",
                          "-f", "rawvideo", "-pix_fmt", "rgb48le", "-"], capture_output=True, check=False)
    if run.returncode != 0 or len(run.stdout) != width * height * 6:
        raise ValueError(f"image {path!r}: cannot decode the 16-bit PNG")
    return np.frombuffer(run.stdout, "<u2").reshape(height, width, 3).astype(np.uint16)


def _read_exr(path: str) -> np.ndarray:
    """An OpenEXR file's colour (its R, G, B channels, else Y as grey, else
    its only channel), float; the OpenEXR library reads it."""
    import OpenEXR

    with OpenEXR.File(path, separate_channels=True) as f:
        channels = {name: np.asarray(ch.pixels) for name, ch in f.channels().items()}
    if all(k in channels for k in "RGB"):
        img = np.stack([channels[k] for k in "RGB"], axis=-1)
    elif "Y" in channels:
        img = channels["Y"]
    elif len(channels) == 1:
        img = next(iter(channels.values()))
    else:
        raise ValueError(f"image {path!r}: no R, G, B (or Y) channels, got {sorted(channels)}")
    if not np.issubdtype(img.dtype, np.floating):
        raise ValueError(f"image {path!r}: colour channels must be half or float, got {img.dtype}")
    if not np.isfinite(img).all():
        raise ValueError(f"image {path!r}: holds values that are not finite")
    return img


def _resolve_path(path: str, source: str) -> str:
    if os.path.isabs(path) or os.path.exists(path):
        return path
    if source and not source.startswith("<"):
        candidate = os.path.join(os.path.dirname(os.path.abspath(source)), path)
        if os.path.exists(candidate):
            return candidate
    return path


def environment_arrays(scene) -> tuple[np.ndarray, np.ndarray]:
    """The scene's environment as kernel arrays.

    Parameters
    ----------
    scene : engine.scene.Scene

    Returns
    -------
    env_params : ndarray of shape (ENV_COLS,), float64
    env_image : ndarray of shape (H, W, 3), float32
        The equirectangular image, or a (1, 1, 3) zero dummy.
    """
    params = np.zeros(ENV_COLS, dtype=np.float64)
    params[ENV_BG_R:ENV_BG_B + 1] = scene.background
    image = np.zeros((1, 1, 3), dtype=np.float32)
    env = scene.environment
    if env is not None:
        if env.kind not in _KIND_CODES:
            raise ValueError(f"environment.kind must be one of {sorted(_KIND_CODES)}, got {env.kind!r}")
        params[ENV_KIND] = _KIND_CODES[env.kind]
        params[ENV_ZEN_R:ENV_ZEN_B + 1] = env.zenith
        params[ENV_HOR_R:ENV_HOR_B + 1] = env.horizon
        params[ENV_NAD_R:ENV_NAD_B + 1] = env.nadir
        params[ENV_ROTATE] = math.radians(env.rotate)
        if env.kind == "image":
            path = _resolve_path(env.path, getattr(scene, "source", ""))
            colorspace = env.colorspace
            if colorspace is None:  # not validated: the format's default for this image
                from engine.scene.formats import default_colorspace

                colorspace = default_colorspace(getattr(scene, "format", 1), is_float_image(path))
            image = load_environment_image(path, colorspace)
    return params, image


@njit_sub
def _texel(env_image, x, y):
    """Texel at integer column x (wrapped) and row y (clamped)."""
    h = env_image.shape[0]
    w = env_image.shape[1]
    x = x % w
    if x < 0:
        x += w
    if y < 0:
        y = 0
    elif y > h - 1:
        y = h - 1
    return (np.float64(env_image[y, x, 0]), np.float64(env_image[y, x, 1]),
            np.float64(env_image[y, x, 2]))


@njit_sub
def sample_equirect(env_image, u, v):
    """Bilinear sample at (u, v) in [0, 1]^2: wrap in u, clamp in v."""
    h = env_image.shape[0]
    w = env_image.shape[1]
    x = u * w - 0.5
    y = v * h - 0.5
    x0 = math.floor(x)
    y0 = math.floor(y)
    fx = x - x0
    fy = y - y0
    ix = int(x0)
    iy = int(y0)
    r00, g00, b00 = _texel(env_image, ix, iy)
    r10, g10, b10 = _texel(env_image, ix + 1, iy)
    r01, g01, b01 = _texel(env_image, ix, iy + 1)
    r11, g11, b11 = _texel(env_image, ix + 1, iy + 1)
    w00 = (1.0 - fx) * (1.0 - fy)
    w10 = fx * (1.0 - fy)
    w01 = (1.0 - fx) * fy
    w11 = fx * fy
    return (w00 * r00 + w10 * r10 + w01 * r01 + w11 * r11,
            w00 * g00 + w10 * g10 + w01 * g01 + w11 * g11,
            w00 * b00 + w10 * b10 + w01 * b01 + w11 * b11)


@njit_sub
def direction_to_uv(rotate, dx, dy, dz):
    """Equirectangular (u, v) of a unit direction (module docstring)."""
    c = math.cos(rotate)
    s = math.sin(rotate)
    # R_y(-rotate) d
    x = c * dx - s * dz
    z = s * dx + c * dz
    lon = math.atan2(x, -z)
    u = 0.5 + lon / (2.0 * math.pi)
    yy = min(1.0, max(-1.0, dy))
    v = math.acos(yy) / math.pi
    return u, v


@njit_force
def environment_color(env_params, env_image, dx, dy, dz):
    """Colour seen along the unit world direction (dx, dy, dz).

    none: the background colour; gradient: zenith at +y, horizon at y = 0,
    nadir at -y, linear in dy between them; image: bilinear equirectangular
    lookup (module docstring).
    """
    kind = int(env_params[ENV_KIND])
    if kind == ENV_GRADIENT:
        y = min(1.0, max(-1.0, dy))
        if y >= 0.0:
            return ((1.0 - y) * env_params[ENV_HOR_R] + y * env_params[ENV_ZEN_R],
                    (1.0 - y) * env_params[ENV_HOR_G] + y * env_params[ENV_ZEN_G],
                    (1.0 - y) * env_params[ENV_HOR_B] + y * env_params[ENV_ZEN_B])
        y = -y
        return ((1.0 - y) * env_params[ENV_HOR_R] + y * env_params[ENV_NAD_R],
                (1.0 - y) * env_params[ENV_HOR_G] + y * env_params[ENV_NAD_G],
                (1.0 - y) * env_params[ENV_HOR_B] + y * env_params[ENV_NAD_B])
    if kind == ENV_IMAGE:
        u, v = direction_to_uv(env_params[ENV_ROTATE], dx, dy, dz)
        return sample_equirect(env_image, u, v)
    return env_params[ENV_BG_R], env_params[ENV_BG_G], env_params[ENV_BG_B]
