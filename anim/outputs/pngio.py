"""16-bit RGB PNG, written and read here.

Pillow (imageio's PNG plugin) neither writes 16-bit RGB nor reads it back
without dropping it to 8 bits (Pillow 13: mode "RGB"), so ``--bit-depth 16``
frames are encoded here: one IHDR (bit depth 16, colour type 2, no
interlace), one zlib IDAT with the "Sub" filter on every row, IEND.  Any PNG
reader decodes them (ffmpeg's ``rgb48`` does, the tests check it).

:func:`decode_png16` reads back what :func:`encode_png16` writes (rows
filtered None, Sub or Up), which is what ``--resume`` needs to know that a
frame is finished; a file it cannot read is rendered again.
"""

from __future__ import annotations

import struct
import zlib

import numpy as np

__all__ = ["decode_png16", "encode_png16", "has_srgb_chunk", "with_srgb_chunks"]

SIGNATURE = b"\x89PNG\r\n\x1a\n"
_BYTES_PER_PIXEL = 6  # three big-endian 16-bit samples


def _chunk(kind: bytes, data: bytes) -> bytes:
    return (struct.pack(">I", len(data)) + kind + data
            + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))


#: The sRGB chunk's rendering intent: 0, perceptual (what photographs and renders take).
SRGB_INTENT = 0
#: The gAMA chunk PNG asks for beside sRGB (1 / 2.2 in units of 1e-5), for
#: readers that know gAMA only.
SRGB_GAMMA = 45455


def with_srgb_chunks(png: bytes) -> bytes:
    """A PNG file with the sRGB and gAMA chunks put right after its IHDR
    (PNG places both before the image data), any it had replaced."""
    if not png.startswith(SIGNATURE):
        raise ValueError("not a PNG file")
    head = len(SIGNATURE) + 12 + 13  # IHDR: length, type, 13 bytes, CRC
    pos, rest = head, []
    while pos + 12 <= len(png):
        (length,) = struct.unpack(">I", png[pos:pos + 4])
        kind = png[pos + 4:pos + 8]
        end = pos + 12 + length
        if kind not in (b"sRGB", b"gAMA"):
            rest.append(png[pos:end])
        pos = end
    return (png[:head] + _chunk(b"sRGB", bytes([SRGB_INTENT])) + _chunk(b"gAMA", struct.pack(">I", SRGB_GAMMA))
            + b"".join(rest))


def has_srgb_chunk(png: bytes) -> bool:
    """Whether a PNG file carries the sRGB chunk (before its image data)."""
    pos = len(SIGNATURE)
    while pos + 12 <= len(png):
        (length,) = struct.unpack(">I", png[pos:pos + 4])
        kind = png[pos + 4:pos + 8]
        if kind == b"sRGB":
            return True
        if kind == b"IDAT":
            return False
        pos += 12 + length
    return False


def encode_png16(frame: np.ndarray, level: int = 6) -> bytes:
    """The PNG file of a 16-bit RGB frame.

    Parameters
    ----------
    frame : ndarray of shape (H, W, 3), uint16
    level : int
        zlib compression level.

    Returns
    -------
    bytes
    """
    h, w, _ = frame.shape
    # PNG samples are big-endian; the "Sub" filter subtracts the byte one pixel
    # to the left (mod 256), which makes smooth rows compress well
    raw = np.ascontiguousarray(frame, dtype=">u2").view(np.uint8).reshape(h, w, _BYTES_PER_PIXEL)
    sub = raw.copy()
    sub[:, 1:] -= raw[:, :-1]
    rows = np.empty((h, 1 + w * _BYTES_PER_PIXEL), np.uint8)
    rows[:, 0] = 1  # filter type Sub
    rows[:, 1:] = sub.reshape(h, -1)
    header = struct.pack(">IIBBBBB", w, h, 16, 2, 0, 0, 0)
    return (SIGNATURE + _chunk(b"IHDR", header)
            + _chunk(b"IDAT", zlib.compress(rows.tobytes(), level)) + _chunk(b"IEND", b""))


def decode_png16(data: bytes) -> np.ndarray | None:
    """The frame in ``data`` if it is a complete 16-bit RGB PNG this module can read, else None.

    Parameters
    ----------
    data : bytes
        A PNG file's contents.

    Returns
    -------
    ndarray of shape (H, W, 3), uint16, or None
        None for anything else: another bit depth or colour type, an
        interlaced image, rows filtered Average or Paeth, a truncated or
        corrupt file (wrong CRC, no IEND).
    """
    if not data.startswith(SIGNATURE):
        return None
    pos, header, idat, ended = len(SIGNATURE), None, [], False
    while pos + 12 <= len(data):
        (length,) = struct.unpack(">I", data[pos:pos + 4])
        kind, body = data[pos + 4:pos + 8], data[pos + 8:pos + 8 + length]
        crc = data[pos + 8 + length:pos + 12 + length]
        if len(body) != length or len(crc) != 4 or \
                struct.unpack(">I", crc)[0] != zlib.crc32(kind + body) & 0xFFFFFFFF:
            return None
        pos += 12 + length
        if kind == b"IHDR":
            header = body
        elif kind == b"IDAT":
            idat.append(body)
        elif kind == b"IEND":
            ended = True
            break
    if not ended or header is None or len(header) != 13:
        return None
    w, h, depth, colour, _, _, interlace = struct.unpack(">IIBBBBB", header)
    if depth != 16 or colour != 2 or interlace != 0 or w < 1 or h < 1:
        return None
    stride = w * _BYTES_PER_PIXEL
    try:
        raw = zlib.decompress(b"".join(idat))
    except zlib.error:
        return None
    if len(raw) != h * (1 + stride):
        return None
    rows = np.frombuffer(raw, np.uint8).reshape(h, 1 + stride)
    out = np.empty((h, w, _BYTES_PER_PIXEL), np.uint8)
    previous = np.zeros((w, _BYTES_PER_PIXEL), np.uint8)
    for y in range(h):
        kind, line = rows[y, 0], rows[y, 1:].reshape(w, _BYTES_PER_PIXEL)
        if kind == 0:
            out[y] = line
        elif kind == 1:  # Sub: a running sum along the row, mod 256
            np.cumsum(line, axis=0, dtype=np.uint8, out=out[y])
        elif kind == 2:  # Up
            np.add(line, previous, out=out[y])
        else:
            return None
        previous = out[y]
    return out.reshape(h, w * 3, 2).view(">u2").reshape(h, w, 3).astype(np.uint16)
