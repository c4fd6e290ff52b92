"""One-gray-level dithers of a VO input (hdrvo_cli.vo.dither)."""

from __future__ import annotations

import numpy as np

from hdrvo_cli.imageconv import to_gray, to_uint
from hdrvo_cli.vo.dither import SHARE, dither, dither_rng


def _levels(image: np.ndarray) -> np.ndarray:
    return to_uint(image, 8).astype(int)


def test_a_dither_moves_a_share_of_the_pixels_by_one_level_either_way():
    image = np.random.default_rng(0).random((240, 320), dtype=np.float32)
    out = dither(image, dither_rng("seq", 1))
    assert out.dtype == np.float32 and out.shape == image.shape
    assert np.array_equal(out * 255, np.rint(out * 255))  # on the 8-bit grid
    step = _levels(out) - _levels(image)
    assert set(np.unique(step)) == {-1, 0, 1}
    assert abs(np.mean(step == 1) - SHARE / 2) < 0.003
    assert abs(np.mean(step == -1) - SHARE / 2) < 0.003


def test_dithers_are_reproducible_per_sequence_and_draw_and_clip_at_the_ends():
    image = np.full((120, 160), 0.5, np.float32)
    first = dither(image, dither_rng("seq", 1))
    assert np.array_equal(first, dither(image, dither_rng("seq", 1)))
    assert not np.array_equal(first, dither(image, dither_rng("seq", 2)))
    assert not np.array_equal(first, dither(image, dither_rng("other", 1)))
    black = dither(np.zeros((120, 160), np.float32), dither_rng("seq", 1))
    white = dither(np.ones((120, 160), np.float32), dither_rng("seq", 1))
    assert black.min() == 0.0 and 0.01 < np.mean(black > 0) < 0.04  # only the upward half
    assert white.max() == 1.0 and 0.01 < np.mean(white < 1) < 0.04


def test_color_frames_are_dithered_as_gray():
    rgb = np.random.default_rng(1).random((60, 80, 3), dtype=np.float32)
    out = dither(rgb, dither_rng("seq", 3))
    assert out.shape == (60, 80)
    assert np.abs(_levels(out) - _levels(to_gray(rgb))).max() == 1
