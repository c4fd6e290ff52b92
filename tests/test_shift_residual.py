"""benchmarks/shift_residual.py: the residual against maps whose position dependence is known."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from benchmark_scripts import load_benchmark

from hdrvo_cli.enhancers.registry import create_enhancer

shift = load_benchmark("shift_residual")


@pytest.fixture(scope="module")
def frame() -> np.ndarray:
    noise = np.random.default_rng(4).random((24, 32)).astype(np.float32)
    return cv2.resize(noise, (160, 120), interpolation=cv2.INTER_CUBIC).clip(0.02, 0.98)


def test_a_global_map_leaves_no_residual_and_a_position_dependent_one_does(frame):
    assert shift.shift_residual(lambda x: x, frame, 16) < 1e-9
    assert shift.shift_residual(lambda x: 0.5 * x ** 2 + 0.1, frame, 16) < 0.5
    # a vignette fixed to the frame: the same scene point darkens as it moves off-centre
    def vignette(x: np.ndarray) -> np.ndarray:
        h, w = x.shape
        yy, xx = np.mgrid[:h, :w]
        return x * (1.0 - 0.5 * (((yy - h / 2) / h) ** 2 + ((xx - w / 2) / w) ** 2))
    assert shift.shift_residual(vignette, frame, 16) > 2.0
    assert shift.shift_residual(vignette, frame, 32) > shift.shift_residual(vignette, frame, 4)


def test_one_curve_per_frame_moves_less_with_the_crop_than_local_curves(frame):
    def run(**settings):
        return lambda x: create_enhancer("tone-net-feature", **settings)(x)
    local = shift.shift_residual(run(spatial=1.0), frame, 16)
    flat = shift.shift_residual(run(spatial=0.0), frame, 16)
    assert flat < 0.5 * local
