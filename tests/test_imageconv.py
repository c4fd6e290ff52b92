"""to_uint: OpenCV's one-pass conversion against NumPy's clip, scale and round."""

from __future__ import annotations

import numpy as np
import pytest

from hdrvo_cli.errors import HdrvoError
from hdrvo_cli.imageconv import to_uint


def _reference(image: np.ndarray, bit_depth: int) -> np.ndarray:
    peak = 255.0 if bit_depth == 8 else 65535.0
    dtype = np.uint8 if bit_depth == 8 else np.uint16
    return np.rint(np.clip(image, 0.0, 1.0) * peak).astype(dtype)


@pytest.mark.parametrize("bit_depth", [8, 16])
@pytest.mark.parametrize("shape", [(48, 64), (1, 9), (5, 7, 3), (4, 6, 4), (3, 3, 1)])
def test_to_uint_matches_clip_scale_and_round(shape: tuple[int, ...], bit_depth: int) -> None:
    rng = np.random.default_rng(0)
    image = (rng.random(shape, dtype=np.float32) * 1.4 - 0.2).astype(np.float32)
    peak = 255 if bit_depth == 8 else 65535
    halves = (np.arange(image.size, dtype=np.float32) % peak + 0.5) / np.float32(peak)
    mixed = np.where(rng.random(shape) < 0.5, image, halves.reshape(shape)).astype(np.float32)
    for frame in (image, mixed, np.full(shape, np.inf, np.float32), -np.ones(shape, np.float32)):
        out = to_uint(frame, bit_depth)
        expected = _reference(frame, bit_depth)
        assert out.shape == frame.shape and out.dtype == expected.dtype
        np.testing.assert_array_equal(out, expected)


def test_to_uint_of_views_and_other_float_types() -> None:
    rng = np.random.default_rng(1)
    rgb = rng.random((6, 8, 3), dtype=np.float32)
    for frame in (rgb[:, :, ::-1], rgb[::2], rgb.astype(np.float64)):
        np.testing.assert_array_equal(to_uint(frame, 8), _reference(frame, 8))


def test_to_uint_rejects_other_bit_depths() -> None:
    with pytest.raises(HdrvoError, match="bit depth"):
        to_uint(np.zeros((2, 2), np.float32), 12)
