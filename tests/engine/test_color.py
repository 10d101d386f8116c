"""engine.color against IEC 61966-2-1 (docs/scene-format.md "Colour
management"), and images decoded by their colorspace."""

import math

import numpy as np
import pytest

from engine.color import DECODE_BREAK, ENCODE_BREAK, decode, display, encode, stored_integers
from engine.trace.environment import load_image


def standard_decode(v: float) -> float:
    """The standard's formula, written out once more in plain Python."""
    return v / 12.92 if v <= 0.04045 else ((v + 0.055) / 1.055) ** 2.4


def standard_encode(c: float) -> float:
    c = min(max(c, 0.0), 1.0)
    return 12.92 * c if c <= 0.0031308 else 1.055 * c ** (1 / 2.4) - 0.055


@pytest.mark.parametrize("bits", [8, 16])
def test_encode_inverts_decode_over_every_code(bits):
    top = 2 ** bits - 1
    v = np.arange(top + 1) / top
    assert np.abs(encode(decode(v)) - v).max() <= 1 / 65535
    # and they are the standard's functions at every code
    for k in range(0, top + 1, max(1, top // 4096)):
        x = k / top
        assert decode(x) == pytest.approx(standard_decode(x), rel=1e-12, abs=1e-15)
        assert encode(x) == pytest.approx(standard_encode(x), rel=1e-12, abs=1e-15)


def test_the_standard_s_breakpoints():
    assert (DECODE_BREAK, ENCODE_BREAK) == (0.04045, 0.0031308)
    # both pieces meet at the breakpoints (to the standard's rounding of its constants)
    assert decode(DECODE_BREAK) == DECODE_BREAK / 12.92
    assert ((DECODE_BREAK + 0.055) / 1.055) ** 2.4 == pytest.approx(DECODE_BREAK / 12.92, rel=1e-4)
    assert encode(ENCODE_BREAK) == 12.92 * ENCODE_BREAK
    assert 1.055 * ENCODE_BREAK ** (1 / 2.4) - 0.055 == pytest.approx(12.92 * ENCODE_BREAK, rel=1e-4)
    # just above each breakpoint, the curve
    above = np.nextafter(DECODE_BREAK, 1.0)
    assert decode(above) == pytest.approx(((above + 0.055) / 1.055) ** 2.4, rel=1e-14)
    assert encode(0.5) == pytest.approx(1.055 * 0.5 ** (1 / 2.4) - 0.055, rel=1e-14)
    assert (decode(0.0), encode(0.0)) == (0.0, 0.0)
    assert (decode(1.0), encode(1.0)) == (pytest.approx(1.0, abs=1e-15), pytest.approx(1.0, abs=1e-15))


def test_encode_clips():
    np.testing.assert_allclose(encode(np.array([-0.5, 2.0])), [0.0, 1.0], atol=1e-15)


def test_display():
    c = np.array([[0.0, 0.001, 0.25], [0.5, 1.0, 3.0]], np.float32)
    assert display(c, "raw") is c  # format 1: untouched
    np.testing.assert_array_equal(display(c, "raw", 1.0), c.astype(np.float64) * 2.0)
    np.testing.assert_allclose(display(c, "srgb", -2.0),
                               [[standard_encode(float(x) / 4) for x in row] for row in c], rtol=1e-12)
    with pytest.raises(ValueError):
        display(c, "log")


def test_images_decode_by_colorspace(tmp_path):
    import imageio.v3 as iio

    from anim.outputs.pngio import encode_png16

    codes8 = np.arange(256, dtype=np.uint8).reshape(16, 16, 1).repeat(3, axis=2)
    iio.imwrite(tmp_path / "a.png", codes8)
    linear = load_image(str(tmp_path / "a.png"), "linear")
    srgb = load_image(str(tmp_path / "a.png"), "srgb")
    assert linear.dtype == srgb.dtype == np.float32
    assert np.array_equal(linear, (codes8 / 255.0).astype(np.float32))
    expected = np.vectorize(standard_decode)(codes8 / 255.0)
    np.testing.assert_allclose(srgb, expected, rtol=1e-6, atol=1e-9)
    # 16-bit: divided by 65535
    codes16 = (np.arange(48, dtype=np.uint32) * 1365).astype(np.uint16).reshape(4, 4, 3)
    (tmp_path / "b.png").write_bytes(encode_png16(codes16))
    np.testing.assert_array_equal(load_image(str(tmp_path / "b.png")), (codes16 / 65535.0).astype(np.float32))
    np.testing.assert_allclose(load_image(str(tmp_path / "b.png"), "srgb"),
                               np.vectorize(standard_decode)(codes16 / 65535.0), rtol=1e-6, atol=1e-9)
    assert math.isclose(float(srgb[8, 0, 0]), standard_decode(128 / 255), rel_tol=1e-6)


def _stored_by_numpy(image, view, exposure, top):
    """The stored integer rule in numpy, value by value: round(clip(e, 0, 1) top), NaN 0."""
    x = np.clip(np.asarray(display(image, view, exposure), dtype=np.float64), 0.0, 1.0) * top
    x = np.rint(x)
    x[np.isnan(x)] = 0.0
    return x


@pytest.mark.parametrize("view", ["raw", "srgb"])
@pytest.mark.parametrize("exposure", [0.0, 1.0, -0.7])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_stored_integers_are_the_rule_for_every_code_and_odd_values(view, exposure, dtype):
    """The kernel's integers equal numpy's display and rounding: every 16-bit
    code's value, values around the breakpoint and 1, above and below the
    range, NaN and infinities; 8 and 16 bits; images of any shape and stride."""
    codes = np.arange(65536) / 65535
    odd = [np.nan, np.inf, -np.inf, -0.0, -1e-30, ENCODE_BREAK, np.nextafter(ENCODE_BREAK, 1.0), 0.5 / 255,
           0.5 / 65535, 1.0, np.nextafter(1.0, 2.0), 1.7, 1e30]
    rng = np.random.default_rng(7)
    values = np.concatenate([codes, odd, rng.random(30_000) ** 3, rng.random(30_000) * 1.4 - 0.2]).astype(dtype)
    image = values[:values.size // 3 * 3].reshape(-1, 1, 3)
    with np.errstate(invalid="ignore", over="ignore"):
        for top, out in ((255, np.uint8), (65535, np.uint16)):
            for im in (image, image[:, 0], image[::3, :, ::2], image[0, 0]):
                got = stored_integers(im, view, exposure, top, out)
                assert got.dtype == out and got.shape == im.shape
                assert np.array_equal(got, _stored_by_numpy(im, view, exposure, top))


def test_8_bit_srgb_at_every_rounding_boundary():
    """Around each 8-bit code's boundary (the linear value whose encoding is
    (k - 1/2) / 255), 200 float32 neighbours on each side: the table of
    buckets that 8-bit sRGB reads gives numpy's integers."""
    half = (np.arange(1, 256) - 0.5) / 255
    edges = decode(half).astype(np.float32)
    steps = np.arange(-200, 201, dtype=np.int32)
    values = (edges.view(np.int32)[:, None] + steps[None, :]).ravel().view(np.float32)
    for exposure in (0.0, 0.5):
        got = stored_integers(values, "srgb", exposure, 255, np.uint8)
        assert np.array_equal(got, _stored_by_numpy(values, "srgb", exposure, 255))
