"""Frames in Python and in notebooks: :func:`render_frame` -> :class:`Frame`.

>>> import anim                                          # doctest: +SKIP
>>> scene = anim.load("scenes/rolling_ball.toml")
>>> anim.render_frame(scene, 12)                         # Jupyter shows the image

A :class:`Frame` holds the linear float image the renderer made;
``np.asarray(frame)`` is that image, :meth:`Frame.to_uint8` what the command
line writes to an 8-bit PNG (the scene's ``view`` and ``exposure`` applied),
and ``_repr_png_`` the PNG bytes of it, which IPython and Jupyter display.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from anim.outputs.video import to_uint16, to_uint8

__all__ = ["Frame", "render_frame"]


@dataclass(frozen=True, eq=False)
class Frame:
    """One rendered frame.

    Attributes
    ----------
    image : ndarray of shape (H, W, 3), float32
        Linear RGB as the renderer made it (values may lie outside [0, 1];
        the conversions clip).
    index : int or None
        The frame index in its scene.
    time : float or None
        The scene time of the frame, in seconds.
    view : {"raw", "srgb"}
    exposure : float
        The scene's ``view`` and ``exposure``: what :meth:`to_uint8`,
        :meth:`to_uint16` and :meth:`save` store of the linear image
        (:func:`engine.color.display`).
    aovs : dict of str to ndarray, or None
        The render outputs (docs/scene-format.md "Render outputs"), by name:
        ``depth`` (H, W) float32, ``normal`` (H, W, 3) float32, ``surface``
        (H, W) int32 (-1: none), ``alpha`` (H, W) float32; :meth:`aov` and
        the properties of the same names read them.
    """

    image: np.ndarray
    index: int | None = None
    time: float | None = None
    view: str = "raw"
    exposure: float = 0.0
    aovs: dict | None = None

    def aov(self, name: str) -> np.ndarray:
        """The render output ``name``: "depth", "normal", "surface" or "alpha"."""
        from engine.samples import AOVS

        if name not in AOVS:
            raise KeyError(f"no render output {name!r} (there are {', '.join(AOVS)})")
        if self.aovs is None or name not in self.aovs:
            raise KeyError(f"this frame holds no render output {name!r}")
        return self.aovs[name]

    @property
    def depth(self) -> np.ndarray:
        """View-space z of each pixel's first point (+inf: none), (H, W) float32."""
        return self.aov("depth")

    @property
    def normal(self) -> np.ndarray:
        """The first point's outward world-space unit normal (0: none), (H, W, 3) float32."""
        return self.aov("normal")

    @property
    def surface(self) -> np.ndarray:
        """The first point's surface, its index in the scene's list (-1: none), (H, W) int32."""
        return self.aov("surface")

    @property
    def alpha(self) -> np.ndarray:
        """The share of each pixel's samples that meet a surface, (H, W) float32."""
        return self.aov("alpha")

    def save_exr(self, path) -> Path:
        """Write the frame as an OpenEXR file: linear R, G, B and every render
        output it holds (:func:`anim.outputs.exr.write_exr`)."""
        from anim.outputs.exr import write_exr

        return write_exr(path, self.image, self.aovs)

    @property
    def width(self) -> int:
        return self.image.shape[1]

    @property
    def height(self) -> int:
        return self.image.shape[0]

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.image.shape

    def display(self) -> np.ndarray:
        """The displayed values e of the image (after exposure and view), not quantised."""
        from engine.color import display

        return display(self.image, self.view, self.exposure)

    def to_uint8(self) -> np.ndarray:
        """round(clip(e, 0, 1) * 255): ndarray of shape (H, W, 3), uint8, as the PNGs and videos get it."""
        return to_uint8(self.image, self.view, self.exposure)

    def to_uint16(self) -> np.ndarray:
        """round(clip(e, 0, 1) * 65535): ndarray of shape (H, W, 3), uint16, as ``--bit-depth 16`` PNGs get it."""
        return to_uint16(self.image, self.view, self.exposure)

    def __array__(self, dtype=None, copy=None):
        image = self.image if dtype is None else self.image.astype(dtype, copy=False)
        return image.copy() if copy else image

    def _repr_png_(self) -> bytes:
        """The 8-bit PNG of the frame (IPython's display hook)."""
        import imageio.v3 as iio

        from anim.outputs.pngio import with_srgb_chunks

        data = iio.imwrite("<bytes>", self.to_uint8(), extension=".png")
        return with_srgb_chunks(data) if self.view == "srgb" else data

    def save(self, path, bit_depth: int = 8) -> Path:
        """Write the frame as a PNG, 8- or 16-bit (atomically, like the command line)."""
        from anim.outputs.video import write_png

        if bit_depth not in (8, 16):
            raise ValueError(f"bit_depth must be 8 or 16, got {bit_depth}")
        return write_png(path, self.to_uint8() if bit_depth == 8 else self.to_uint16(), self.view == "srgb")

    def __repr__(self) -> str:
        at = "" if self.index is None else f" {self.index}"
        return f"<Frame{at} {self.width}x{self.height}>"


def render_frame(scene, k: int = 0, *, size: tuple[int, int] | None = None,
                 guard_band: float | None = None, hit_test: str | None = None,
                 samples: int | None = None, view: str | None = None,
                 exposure: float | None = None) -> Frame:
    """Render frame ``k`` of ``scene``.

    Parameters
    ----------
    scene : engine.scene.Scene or str or PathLike
        A scene, or the path of a ``.toml`` file or ``.py`` scene module
        (loaded with :func:`anim.load`).
    k : int
        Frame index, 0 <= k < the scene's frame count.
    size : (int, int), optional
        (width, height), overriding the camera's (``--size``).
    guard_band : float, optional
        Overrides the scene's (``--guard-band``).
    hit_test : {"paper", "surfel"}, optional
        Default: the renderer's.
    samples : int, optional
        N x N samples per pixel, overriding the camera's (``--samples``),
        an integer in 1..8.
    view : {"raw", "srgb"}, optional
        Overrides the scene's (``--view``).
    exposure : float, optional
        EV, overriding the scene's (``--exposure``).

    The overrides are checked and applied as the command line's are
    (:func:`anim.request.apply_overrides`).

    Returns
    -------
    Frame
        The same pixels as ``python -m anim render SCENE -o out.png --frame k``
        (a full build of frame k equals the incremental frames bit for bit).

    Raises
    ------
    ValueError
        ``k`` out of range, a bad ``size``, ``guard_band``, ``samples``,
        ``view`` or ``exposure``;
        engine.scene.loader.SceneError for a bad scene file.
    """
    from anim.driver import Driver
    from anim.request import Overrides, apply_overrides
    from engine.render import DEFAULT_HIT_TEST

    scene = apply_overrides(scene, Overrides(size, samples, guard_band, view, exposure))
    count = scene.frame_count
    if not 0 <= k < count:
        raise ValueError(f"frame {k}: the scene has frames 0..{count - 1}")
    driver = Driver(scene, hit_test=hit_test or DEFAULT_HIT_TEST)
    image, stats = driver.render(k)
    return Frame(image, k, stats.time, scene.view, float(scene.exposure), driver.renderer.aovs())
