"""prt/rgbe.py: the backdrop's RGBE (.hdr) bytes against hand-computed pixels, its
precision on a spread of values, and its downsizing keeping the light."""

import numpy as np
import pytest

from prt import envmap, rgbe


def _pixels(data: bytes, height: int, width: int) -> np.ndarray:
    """The (R, G, B, E) bytes of each pixel, the file's top row first, read by hand."""
    header = f"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y {height} +X {width}\n".encode()
    assert data.startswith(header)
    return np.frombuffer(data[len(header):], np.uint8).reshape(height, width, 4)


def test_hand_computed_pixels():
    # Row 0 is the bottom: the file writes it last.
    image = np.array([[[1.0, 0.0, 0.0], [0.5, 0.25, 0.0]],
                      [[3.0, 1.5, 0.75], [0.0, 0.0, 0.0]]])
    got = _pixels(rgbe.encode(image), 2, 2)
    # 3 = 0.75 2^2: E = 130, mantissas 3 x 2^6 = 192, 96, 48; 1 = 0.5 2^1: E = 129, 128;
    # 0.5 = 0.5 2^0: E = 128, mantissas 128, 64; black is all zero.
    assert got.tolist() == [[[192, 96, 48, 130], [0, 0, 0, 0]], [[128, 0, 0, 129], [128, 64, 0, 128]]]
    assert np.array_equal(rgbe.decode(rgbe.encode(image)), image)


def test_rounding_carries_and_bad_values():
    got = _pixels(rgbe.encode(np.array([[[0.99999, 0.0, 0.0], [np.nan, -1.0, np.inf], [1e-40, 0, 0]]])), 1, 3)
    assert got[0, 0].tolist() == [128, 0, 0, 129]  # 255.997 rounds to 256: the next exponent
    assert got[0, 1].tolist() == [0, 0, 0, 0] and got[0, 2].tolist() == [0, 0, 0, 0]


def test_precision_within_half_a_step():
    rng = np.random.default_rng(3)
    image = rng.lognormal(0.0, 3.0, (32, 64, 3))
    back = rgbe.decode(rgbe.encode(image))
    # half a step of the exponent: 1/256 of the largest channel, 1/255.5 where it rounded up to the next
    assert np.all(np.abs(back - image) <= image.max(axis=2, keepdims=True) / 255.5 * (1 + 1e-12))
    tie = rgbe.decode(rgbe.encode(np.array([[[0.0624389648, 0.048095703125, 0.0]]])))  # carried: 98.5 / 2048 -> 98
    assert abs(tie[0, 0, 1] - 0.048095703125) == pytest.approx(2.0 ** -12)


def _light(image):
    return float(np.einsum("hwc,h->", image.astype(np.float64), envmap.row_solid_angles(*image.shape[:2])))


@pytest.mark.parametrize("shape, want", [((2048, 4096), (512, 1024)), ((515, 1030), (512, 1024)),
                                         ((256, 2048), (256, 1024)), ((100, 200), (100, 200))])
def test_downsized_keeps_the_light(shape, want):
    rng = np.random.default_rng(5)
    image = rng.random(shape + (3,)).astype(np.float32) * np.linspace(0.2, 4.0, shape[0])[:, None, None]
    small = rgbe.downsized(image)
    assert small.shape[:2] == want
    assert _light(small) == pytest.approx(_light(image), rel=1e-5)
    flat = rgbe.downsized(np.full(shape + (3,), 0.7, np.float32))
    assert np.allclose(flat, 0.7, rtol=1e-5)


def test_downsized_is_reduce_equirect_for_whole_factors():
    image = np.random.default_rng(7).random((1024, 2048, 3)).astype(np.float32)
    assert np.array_equal(rgbe.downsized(image), envmap.reduce_equirect(image, 512))


def test_not_an_rgbe_file():
    with pytest.raises(ValueError):
        rgbe.decode(b"PNG")
