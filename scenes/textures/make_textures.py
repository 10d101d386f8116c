"""Generate the project's texture images (committed beside this script).

    python scenes/textures/make_textures.py

- ``planet.png`` (512 x 256): an equirectangular map of a made-up planet
  (oceans, continents by height, ice caps), for a sphere's (u, v)
  (u around, v from the north pole): periodic in u, so the seam at u = 0
  does not show.
- ``tiles.png`` (256 x 256): terracotta tiles in a staggered bond with
  grout lines, periodic in both directions, so ``repeat`` tiles it
  seamlessly (the teapot's wall).

Everything is drawn from seeded random numbers by FFT-filtered noise (which
is periodic by construction), so the images are the same on every run.  Row
0 of each image is v = 0 (docs/scene-format.md ``texture``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent


def periodic_noise(rng: np.random.Generator, h: int, w: int, scale: float, octaves: int = 5) -> np.ndarray:
    """Fractal noise in [0, 1] of shape (h, w), periodic in both axes:
    white noise low-passed in the frequency domain, ``scale`` texels the
    largest feature, each octave half the size and weight."""
    fy = np.fft.fftfreq(h)[:, None]
    fx = np.fft.fftfreq(w)[None, :]
    f = np.hypot(fx, fy)
    out = np.zeros((h, w))
    amp = 1.0
    for o in range(octaves):
        cutoff = (2.0 ** o) / scale
        spectrum = np.fft.fft2(rng.standard_normal((h, w))) * np.exp(-(f / cutoff) ** 2)
        layer = np.fft.ifft2(spectrum).real
        out += amp * layer / layer.std()
        amp *= 0.5
    return (out - out.min()) / (out.max() - out.min())


def _smoothstep(a: float, b: float, x: np.ndarray) -> np.ndarray:
    t = np.clip((x - a) / (b - a), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _mix(a, b, t):
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return a + (b - a) * t[..., None]


def planet(w: int = 512, h: int = 256, seed: int = 7) -> np.ndarray:
    """The planet map, float (h, w, 3) in [0, 1]."""
    rng = np.random.default_rng(seed)
    height = periodic_noise(rng, h, w, scale=90.0)
    lat = np.abs(np.linspace(-1.0, 1.0, h))[:, None] * np.ones((1, w))  # 0 equator, 1 poles
    sea = 0.52
    land = _smoothstep(sea - 0.01, sea + 0.01, height)  # coasts a few texels soft
    depth = np.clip((sea - height) / sea, 0.0, 1.0)
    ocean = _mix((0.10, 0.35, 0.62), (0.03, 0.10, 0.32), depth)
    alt = np.clip((height - sea) / (1.0 - sea), 0.0, 1.0)
    dry = 0.8 * _smoothstep(0.4, 0.9, 1.0 - np.abs(lat - 0.3) * 4.0)  # deserts near 25 degrees
    green = _mix((0.22, 0.50, 0.18), (0.72, 0.62, 0.38), dry)
    ground = _mix(green, (0.45, 0.35, 0.25), _smoothstep(0.3, 0.7, alt))
    ground = _mix(ground, (0.92, 0.92, 0.95), _smoothstep(0.75, 0.9, alt))  # snow on peaks
    img = _mix(ocean, ground, land)
    ice = _smoothstep(0.87, 0.91, lat + 0.08 * (periodic_noise(rng, h, w, scale=30.0) - 0.5))
    img = _mix(img, (0.95, 0.97, 1.0), ice)
    return np.clip(img, 0.0, 1.0)


def tiles(size: int = 256, rows: int = 4, cols: int = 4, seed: int = 3) -> np.ndarray:
    """Staggered tiles with grout, float (size, size, 3) in [0, 1]."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:size, 0:size] + 0.5
    th = size / rows
    tw = size / cols
    row = np.floor(y / th).astype(int)
    xs = (x + (row % 2) * tw / 2.0) % size  # every other row shifted by half a tile
    col = np.floor(xs / tw).astype(int)
    gx = np.minimum(xs % tw, tw - xs % tw)
    gy = np.minimum(y % th, th - y % th)
    grout = 1.0 - _smoothstep(2.0, 4.0, np.minimum(gx, gy))  # lines about 5 texels wide
    shade = rng.uniform(0.85, 1.1, size=(rows, cols))[row % rows, col % cols]
    grain = periodic_noise(rng, size, size, scale=24.0, octaves=4)
    base = np.array([0.72, 0.36, 0.22])
    tile = base[None, None, :] * (shade * (0.85 + 0.3 * grain))[..., None]
    img = _mix(tile, (0.85, 0.82, 0.76), grout)
    return np.clip(img, 0.0, 1.0)


def write(path: Path, img: np.ndarray) -> None:
    import imageio.v3 as iio

    iio.imwrite(path, np.rint(img * 255.0).astype(np.uint8))


def main() -> int:
    write(HERE / "planet.png", planet())
    write(HERE / "tiles.png", tiles())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
