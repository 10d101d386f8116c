"""Colour management (docs/scene-format.md "Colour management"): the sRGB
transfer function and the view transform, in one place.

Every colour the engine shades with is linear RGB (Rec. 709 primaries).
Images read as colour are decoded to linear on load (:func:`decode`, by
their ``colorspace``); what an image file stores is the displayed value e of
the linear image c (:func:`display`): c scaled by 2^exposure, then the view
transform, ``"raw"`` (e = c) or ``"srgb"`` (:func:`encode`).  OpenEXR
outputs hold c itself.

The transfer function is IEC 61966-2-1's, with its breakpoints:

- decode (encoded v to linear): v / 12.92 for v <= 0.04045, else
  ((v + 0.055) / 1.055)^2.4;
- encode (linear c to v): 12.92 c for c <= 0.0031308, else
  1.055 c^(1/2.4) - 0.055, on clip(c, 0, 1).

The numpy functions work in float64 (the trace never sees encoded values:
images are decoded before they reach it, and the view transform runs on the
finished frame); :func:`encode1` and :func:`display1` are the same formulas
for kernels, those of adaptive anti-aliasing's rule and of
:func:`stored_integers`, the integers an 8- or 16-bit file stores.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["DECODE_BREAK", "ENCODE_BREAK", "VIEWS", "decode", "display", "display1", "encode", "encode1", "exposure_scale",
           "from_srgb", "stored_integers"]

#: The breakpoints of IEC 61966-2-1: encoded values at or below DECODE_BREAK
#: and linear ones at or below ENCODE_BREAK lie on the straight segment.
DECODE_BREAK = 0.04045
ENCODE_BREAK = 0.0031308
_SLOPE = 12.92
_GAMMA = 2.4
_OFFSET = 0.055
#: The view transforms (``[scene] view``).
VIEWS = ("raw", "srgb")


def decode(v) -> np.ndarray:
    """sRGB-encoded values in [0, 1] -> linear, float64 (any shape)."""
    v = np.asarray(v, dtype=np.float64)
    curve = ((np.maximum(v, DECODE_BREAK) + _OFFSET) / (1.0 + _OFFSET)) ** _GAMMA
    return np.where(v <= DECODE_BREAK, v / _SLOPE, curve)


def encode(c) -> np.ndarray:
    """Linear values -> sRGB-encoded values in [0, 1], float64 (any shape);
    c is clipped to [0, 1] first and NaN stays NaN."""
    c = np.clip(np.asarray(c, dtype=np.float64), 0.0, 1.0)
    curve = (1.0 + _OFFSET) * np.maximum(c, ENCODE_BREAK) ** (1.0 / _GAMMA) - _OFFSET
    return np.where(c <= ENCODE_BREAK, _SLOPE * c, curve)


def exposure_scale(exposure: float) -> float:
    """2^exposure, exactly (a power of two for whole EVs)."""
    return 2.0 ** float(exposure)


def display(image, view: str = "raw", exposure: float = 0.0) -> np.ndarray:
    """The displayed value e of a linear image c (docs/scene-format.md
    "Colour management").

    Parameters
    ----------
    image : ndarray of float (any shape)
        Linear colours c.
    view : {"raw", "srgb"}
    exposure : float
        EV: c is scaled by 2^exposure first.

    Returns
    -------
    ndarray of float
        ``"raw"``: 2^exposure c, not clipped; with exposure 0 the input
        itself (no copy, not converted), so a format 1 frame goes to the
        8-bit quantisation exactly as it always did.  ``"srgb"``: the sRGB
        encoding of clip(2^exposure c, 0, 1), float64.
    """
    if view not in VIEWS:
        raise ValueError(f"view must be one of {VIEWS}, got {view!r}")
    c = image
    if exposure != 0.0:
        c = np.asarray(c, dtype=np.float64) * exposure_scale(exposure)
    if view == "raw":
        return c
    return encode(c)


# -- for kernels (numba), the same functions on one value --------------------------------

from engine.jit import njit, njit_inline, split_run  # noqa: E402  (after the numpy API, which needs no numba)


@njit_inline
def encode1(c):
    """:func:`encode` of one value (numba; the same formula, clipped first)."""
    c = min(max(c, 0.0), 1.0)
    if c <= ENCODE_BREAK:
        return _SLOPE * c
    return (1.0 + _OFFSET) * c ** (1.0 / _GAMMA) - _OFFSET


@njit_inline
def display1(c, srgb, scale):
    """The displayed value of one linear value (numba): ``scale`` is
    2^exposure (:func:`exposure_scale`), ``srgb`` the view ("srgb": 1, "raw": 0)."""
    c = c * scale
    return encode1(c) if srgb else c


#: Buckets of the 8-bit sRGB table per octave of c (:func:`quantised_rows`), and
#: its octaves: c in [2^-9, 1), frexp exponents -8..0.
_BUCKET_BITS = 11
_OCTAVES = 9
_TABLE_LO = 2.0 ** -_OCTAVES  # the table's smallest c
#: A table entry's distance from the nearest rounding boundary, in units of
#: the stored integers, below which the bucket is evaluated value by value
#: (far above the few ulps by which ``pow`` and the formula's rounding may
#: move e).
_SAFE = 1e-9


@njit
def quantised_table(top, out):
    """For :func:`quantised_rows`: per bucket of c (``out`` int16 of
    _OCTAVES 2^_BUCKET_BITS), the stored integer round(encode1(c) top) that
    every c of the bucket has, or -1 where it may differ within the bucket
    (a rounding boundary within _SAFE of the bucket's range, or the
    formula's breakpoint inside it).  e is increasing in c, so a bucket's
    values lie between those of its first and last c."""
    nb = 1 << _BUCKET_BITS
    for o in range(_OCTAVES):
        ex = o - (_OCTAVES - 1)
        for j in range(nb):
            first = math.ldexp(0.5 + j / (2.0 * nb), ex)
            end = math.ldexp(0.5 + (j + 1) / (2.0 * nb), ex)
            last = np.nextafter(end, 0.0)
            lo = encode1(first) * top
            hi = encode1(last) * top
            a = math.floor(lo - _SAFE + 0.5)
            b = math.floor(hi + _SAFE + 0.5)
            crosses = first <= ENCODE_BREAK and ENCODE_BREAK < last
            out[o * nb + j] = -1 if a != b or crosses else a


@njit
def quantised_rows(image, bits, srgb, scale, scaled, top, table, lo, hi, out):
    """Rows ``lo..hi-1`` of ``out`` (rows, k) unsigned integers: round(clip(e,
    0, 1) top) of each value of ``image`` (rows, k) float, e its displayed
    value (:func:`display1`; ``scaled``: times ``scale`` first, as
    :func:`display` scales only for an exposure), rounded half to even, NaN
    0: :func:`stored_integers`.  With sRGB and a ``table``
    (:func:`quantised_table`; empty: none), c in [2^-9, 1) takes its bucket's
    integer where the table has one, without the ``pow``; its bucket from
    ``bits`` (the float32 image's bits as uint32) where given, else from
    ``math.frexp``."""
    nb = 1 << _BUCKET_BITS
    lookup = srgb and table.size > 0
    for r in range(lo, hi):
        for q in range(image.shape[1]):
            c = np.float64(image[r, q])
            if scaled:
                c = c * scale
            if lookup and c >= _TABLE_LO and c < 1.0:
                if bits.size > 0:  # float32, not scaled: its exponent and first mantissa bits
                    b = bits[r, q]
                    k = ((b >> 23) - (127 - _OCTAVES)) * nb + ((b >> (23 - _BUCKET_BITS)) & (nb - 1))
                else:
                    m, ex = math.frexp(c)
                    k = (ex + _OCTAVES - 1) * nb + int((m - 0.5) * (2 * nb))
                t = table[k]
                if t >= 0:
                    out[r, q] = t
                    continue
            e = encode1(c) if srgb else c
            if e != e:  # NaN
                out[r, q] = 0
            else:
                out[r, q] = np.rint(min(max(e, 0.0), 1.0) * top)


#: Rows of :func:`stored_integers` a thread takes at least.
_ROWS = 16
#: :func:`quantised_table` of 8-bit sRGB outputs, made on first use.
_TABLES: dict = {}


def stored_integers(image, view: str, exposure: float, top: int, dtype) -> np.ndarray:
    """What an integer image file stores of the linear image c:
    round(clip(e, 0, 1) * top) as ``dtype`` (``top`` 255 for 8 bits, 65535
    for 16), e = :func:`display` (c, view, exposure), rounded half to even,
    NaN 0 (docs/scene-format.md "Colour management").

    A float32 or float64 image goes through one kernel on the numba threads,
    without float64 temporaries of the whole image; the bits are those of
    :func:`display` followed by numpy's clip, product and rounding, which
    other inputs take.  8-bit sRGB reads most values' integers from a table
    of c's buckets instead of computing the ``pow`` (:func:`quantised_table`)."""
    image = np.asarray(image)
    if view not in VIEWS:
        raise ValueError(f"view must be one of {VIEWS}, got {view!r}")
    if image.dtype not in (np.float32, np.float64) or image.size == 0:
        x = np.clip(np.asarray(display(image, view, exposure), dtype=np.float64), 0.0, 1.0)
        x *= float(top)
        np.rint(x, out=x)
        x[np.isnan(x)] = 0.0
        return x.astype(dtype)
    flat = np.ascontiguousarray(image).reshape(image.shape[0] if image.ndim > 1 else 1, -1)
    out = np.empty(flat.shape, dtype)
    srgb, scale = view == "srgb", exposure_scale(exposure)
    scaled = float(exposure) != 0.0
    table = np.zeros(0, np.int16)
    if srgb and top == 255:
        table = _TABLES.get(top)
        if table is None:
            table = _TABLES[top] = np.empty(_OCTAVES << _BUCKET_BITS, np.int16)
            quantised_table(float(top), table)
    bits = flat.view(np.uint32) if flat.dtype == np.float32 and not scaled else np.zeros((0, 0), np.uint32)
    split_run(flat.shape[0], lambda a, b: quantised_rows(flat, bits, srgb, scale, scaled, float(top), table, a, b, out),
              _ROWS)
    return out.reshape(image.shape)


def from_srgb(r: float, g: float, b: float) -> tuple[float, float, float]:
    """The linear colour of an sRGB-encoded one (a colour picker's values in
    [0, 1]), as a scene's colours are written: ``Material(color=from_srgb(0.8, 0.3, 0.2))``."""
    return tuple(float(x) for x in decode((r, g, b)))
