"""OpenEXR frames (``-o x.exr``, numbered ``-o f_####.exr``), written with the
OpenEXR library (the Academy Software Foundation's Python binding).

An EXR holds the linear colour c itself (docs/scene-format.md "Colour
management": before exposure and view, not clipped) as the channels R, G, B
in **float** (32-bit: the renderer's values exactly), and, as ``--aov``
asks, the render outputs (docs/scene-format.md "Render outputs"), also
float: Z (depth), N.X, N.Y, N.Z (normal), A (alpha), and surface (UINT: the
surface index + 1, 0 where none).

The file is not compressed: at 1920 x 1080 with every render output a
compressed write took 0.25-1.2 s (ZIP, PIZ, ZSTD, RLE) where an
uncompressed one takes well under the 100 ms a frame may spend on it
(docs/performance.md); compress afterwards if size matters.  It is tiled,
in tiles of whole rows (:data:`TILE_ROWS` rows the full width): the
library writes those in two thirds of the time it takes for the same
pixels as scan lines (one line per chunk uncompressed); every OpenEXR
reader reads either layout.  The library's threads are not used: for an
uncompressed file they only copy pixels, and cost more than they save on
a machine whose cores are busy, so the write is one thread whatever
``OpenEXR.set_global_thread_count`` says (the same bytes either way).
Like every output, the file is written beside the target and renamed when
complete.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

__all__ = ["AOV_CHANNELS", "TILE_ROWS", "exr_channels", "write_exr"]

#: Rows of a tile (a tile is the image's full width): 16 to 128 rows wrote
#: as fast as each other, 8 rows and 256 x 256 or 64 x 64 tiles slower, one
#: tile of the whole image slowest (docs/performance.md).
TILE_ROWS = 32

#: The EXR channels of each render output.
AOV_CHANNELS = {"depth": ("Z",), "normal": ("N.X", "N.Y", "N.Z"), "surface": ("surface",), "alpha": ("A",)}


def exr_channels(image: np.ndarray, aovs: dict | None = None) -> dict[str, np.ndarray]:
    """The channels of a frame's EXR: "RGB" (H, W, 3) float32 (the binding
    writes it as R, G, B) and those of ``aovs`` (:data:`AOV_CHANNELS`), each
    (H, W) C-contiguous (the binding writes any other layout wrongly)."""
    channels = {"RGB": np.ascontiguousarray(image, dtype=np.float32)}
    for name, value in (aovs or {}).items():
        value = np.asarray(value)
        if name == "depth":
            channels["Z"] = np.ascontiguousarray(value, dtype=np.float32)
        elif name == "normal":
            # the renderer's normals are planar underneath (a (3, H, W) array seen as (H, W, 3)): no copy then
            planes = np.ascontiguousarray(np.moveaxis(value, -1, 0), dtype=np.float32)
            for k, plane in zip(AOV_CHANNELS["normal"], planes):
                channels[k] = plane
        elif name == "surface":
            # index + 1 in one pass: -1 (none) seen as uint32 is 2^32 - 1, and + 1 wraps it to 0
            channels["surface"] = np.ascontiguousarray(value, dtype=np.int32).view(np.uint32) + np.uint32(1)
        elif name == "alpha":
            channels["A"] = np.ascontiguousarray(value, dtype=np.float32)
        else:
            raise ValueError(f"unknown render output {name!r} (known: {', '.join(AOV_CHANNELS)})")
    return channels


def write_exr(path, image: np.ndarray, aovs: dict | None = None) -> Path:
    """Write one frame as an OpenEXR file, atomically.

    Parameters
    ----------
    path : str or PathLike
        Target ``.exr``.
    image : ndarray of shape (H, W, 3), float
        The linear colours.
    aovs : dict, optional
        Render outputs by name (:func:`engine.samples.aovs_of`) to add.

    Returns
    -------
    Path
    """
    import OpenEXR

    from anim.outputs.video import _partial

    path = Path(path)
    channels = exr_channels(image, aovs)
    tiles = OpenEXR.TileDescription()
    tiles.xSize, tiles.ySize, tiles.mode = channels["RGB"].shape[1], TILE_ROWS, OpenEXR.ONE_LEVEL
    header = {"compression": OpenEXR.NO_COMPRESSION, "type": OpenEXR.tiledimage, "tiles": tiles}
    tmp = _partial(path, ".exr")
    try:
        with OpenEXR.File(header, channels, num_threads=0) as f:
            f.write(str(tmp))
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path
