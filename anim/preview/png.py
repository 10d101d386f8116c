"""A fast PNG encoder for the preview's frames.

The frame travels over the loopback interface, where size hardly matters
and every millisecond of encoding is latency: rows without a filter and
zlib at level 1 encode a 640 x 480 frame in about 3 ms, where Pillow's
adaptive filters take about 11 ms at its lowest compression level
(measured on the demo's frame).  The file is a plain 8-bit RGB PNG
(no colour chunk: browsers take it as sRGB, as the frames are meant).
"""

from __future__ import annotations

import struct
import zlib

import numpy as np

__all__ = ["encode_png"]

_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def encode_png(rgb: np.ndarray, level: int = 1) -> bytes:
    """The PNG file of an image.

    Parameters
    ----------
    rgb : ndarray of shape (H, W, 3), uint8
    level : int
        zlib's compression level, 0..9.

    Returns
    -------
    bytes
    """
    rgb = np.ascontiguousarray(rgb, np.uint8)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"expected an (H, W, 3) image, got shape {rgb.shape}")
    h, w, _ = rgb.shape
    rows = np.zeros((h, 3 * w + 1), np.uint8)  # each row: filter type 0 (none), then its pixels
    rows[:, 1:] = rgb.reshape(h, 3 * w)
    header = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)  # 8 bits, truecolour, deflate, no interlace
    return (_SIGNATURE + _chunk(b"IHDR", header) + _chunk(b"IDAT", zlib.compress(rows.tobytes(), level))
            + _chunk(b"IEND", b""))
