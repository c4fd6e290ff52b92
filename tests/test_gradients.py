"""Gradient metrics against hand-computed values on small arrays and reference pipelines."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from hdrvo_cli.errors import HdrvoError
from hdrvo_cli.gradients import (
    METRICS,
    get_metric,
    gradient_information,
    gradient_magnitude,
    percentile_weighted_sum,
    scharr_squared_norm,
    shim_gradient_information,
    shim_log_sum,
    shim_magnitude,
    sine_weights,
    sobel_gradients,
    zhang_gradient_information,
)


def _ramp(height: int, width: int, levels_per_px: float) -> np.ndarray:
    """Horizontal ramp rising ``levels_per_px`` gray levels (0-255 scale) per column."""
    row = np.arange(width, dtype=np.float32) * np.float32(levels_per_px / 255.0)
    return np.tile(row, (height, 1))


def _step(height: int, width: int, levels: float) -> np.ndarray:
    image = np.zeros((height, width), dtype=np.float32)
    image[:, width // 2 :] = levels / 255.0
    return image


# --- the paper's g(y): Sobel / 8, 0-255 scale, replicated borders -------------------------


def test_paper_ramp_gradient_is_levels_per_pixel() -> None:
    gx, gy = sobel_gradients(_ramp(5, 7, 3.0))
    np.testing.assert_allclose(gx[:, 1:-1], 3.0, rtol=1e-5)
    # replicated border: one-sided difference over two pixels -> half the slope
    np.testing.assert_allclose(gx[:, [0, -1]], 1.5, rtol=1e-5)
    np.testing.assert_allclose(gy, 0.0, atol=1e-5)


def test_paper_ramp_hand_value() -> None:
    # 5 rows x (5 interior columns at 3^2 + 2 border columns at 1.5^2)
    assert gradient_information(_ramp(5, 7, 3.0)) == pytest.approx(5 * (5 * 9 + 2 * 2.25))


def test_paper_step_edge_hand_value() -> None:
    # a 0 -> 100 step: the two columns beside the edge see (100 * 4) / 8 = 50 levels/px
    assert gradient_information(_step(4, 8, 100.0)) == pytest.approx(4 * 2 * 50.0**2)


def test_paper_vertical_step_is_symmetric() -> None:
    image = _step(4, 8, 100.0)
    assert gradient_information(image.T.copy()) == pytest.approx(gradient_information(image))


def test_paper_constant_image_is_zero() -> None:
    assert gradient_information(np.full((6, 9), 0.7, dtype=np.float32)) == 0.0


def test_gradient_magnitude_of_diagonal_ramp() -> None:
    yy, xx = np.mgrid[0:6, 0:6].astype(np.float32)
    magnitude = gradient_magnitude((3.0 * xx + 4.0 * yy) / 255.0)
    np.testing.assert_allclose(magnitude[1:-1, 1:-1], 5.0, rtol=1e-5)


# --- Shim et al. 2014 --------------------------------------------------------------------


def test_shim_log_sum_hand_values() -> None:
    delta, lam = 0.06, 1000.0
    m = np.array([0.0, 0.05, 0.06, 0.5, 1.0])
    expected = math.log10(lam * 0.44 + 1) / math.log10(lam * 0.94 + 1) + 1.0
    assert shim_log_sum(m, delta, lam) == pytest.approx(expected)


def test_shim_threshold_is_inclusive_and_counts_zero_at_delta() -> None:
    assert shim_log_sum(np.array([0.11, 0.1099]), 0.11, 10.0) == 0.0
    assert shim_log_sum(np.array([1.0, 1.0, 1.0]), 0.11, 10.0) == pytest.approx(3.0)


def test_shim_magnitude_of_ramp_interior() -> None:
    # a linear ramp survives the symmetric blur; raw Sobel of a ramp of s levels/px is 8 s
    m = shim_magnitude(_ramp(12, 12, 10.0))
    np.testing.assert_allclose(m[4:-4, 4:-4], 80.0 / math.sqrt(2 * 16 * 255**2), rtol=1e-4)


def test_shim_magnitude_maximum_edge_is_below_one() -> None:
    m = shim_magnitude(_step(9, 9, 255.0))
    assert 0.0 < m.max() <= 1.0


def test_shim_ramp_below_and_above_threshold() -> None:
    # interior m of a 10 levels/px ramp is 0.0555; the border pixels are smaller
    ramp = _ramp(12, 12, 10.0)
    assert shim_gradient_information(ramp, delta=0.06, lam=1000.0) == 0.0
    assert shim_gradient_information(ramp, delta=0.05, lam=1000.0) > 0.0
    m = shim_magnitude(ramp)
    assert shim_gradient_information(ramp, 0.05, 1000.0) == pytest.approx(
        shim_log_sum(m, 0.05, 1000.0)
    )


def test_shim_matches_uzh_pipeline_on_real_frame(euroc_dir: Path) -> None:
    """The reference code blurs the uint8 image in place; the float blur agrees within 0.1 %."""
    frame8 = cv2.imread(str(sorted((euroc_dir / "cam0" / "data").glob("*.png"))[0]), 0)
    for delta, lam in [(0.06, 1000.0), (0.11, 10.0)]:
        blurred = cv2.GaussianBlur(frame8, (5, 5), 0)
        gx = cv2.Sobel(blurred, cv2.CV_32F, 1, 0, ksize=3)
        gy = cv2.Sobel(blurred, cv2.CV_32F, 0, 1, ksize=3)
        top = math.sqrt(2 * 16 * 255**2)
        m = np.minimum(np.sqrt(gx * gx + gy * gy), top) / top
        m = m[m >= delta].astype(np.float64)
        reference = np.sum(np.log10(lam * (m - delta) + 1)) / math.log10(lam * (1 - delta) + 1)
        ours = shim_gradient_information(frame8.astype(np.float32) / 255.0, delta, lam)
        assert ours == pytest.approx(reference, rel=1e-3)


@pytest.mark.parametrize(("delta", "lam"), [(1.0, 10.0), (-0.1, 10.0), (0.1, 0.0)])
def test_shim_rejects_bad_parameters(delta: float, lam: float) -> None:
    with pytest.raises(HdrvoError):
        shim_log_sum(np.zeros(3), delta, lam)


# --- Zhang et al. 2017 -------------------------------------------------------------------


def test_sine_weights_hand_example() -> None:
    # 10 values, p = 0.7: 7 rising weights sin(i * pi/12)^5 (i = 0..6, the last set to 1),
    # then 3 falling ones sin(pi/2 - j * pi/6)^5 for j = 1, 2, 3
    raw = [math.sin(i * math.pi / 12) ** 5 for i in range(7)]
    raw[6] = 1.0
    raw += [math.sin(math.pi / 2 - j * math.pi / 6) ** 5 for j in (1, 2, 3)]
    expected = np.array(raw) / sum(raw)
    weights = sine_weights(10, order=5.0, percentile=0.7)
    np.testing.assert_allclose(weights, expected, rtol=1e-12)
    assert weights.sum() == pytest.approx(1.0)
    assert int(np.argmax(weights)) == 6 and weights[0] == 0.0 and weights[-1] == pytest.approx(0)


def test_sine_weights_reject_bad_parameters() -> None:
    for kwargs in ({"percentile": 0.0}, {"percentile": 1.0}, {"order": 0.0}):
        with pytest.raises(HdrvoError):
            sine_weights(100, **kwargs)
    with pytest.raises(HdrvoError):
        sine_weights(2, percentile=0.7)


def test_scharr_ramp_is_levels_per_pixel() -> None:
    squared = scharr_squared_norm(_ramp(3, 5, 2.0))
    np.testing.assert_allclose(squared[:, 1:-1], 4.0, rtol=1e-6)
    # reflect-101 border: the neighbours either side are equal -> zero gradient
    np.testing.assert_allclose(squared[:, [0, -1]], 0.0, atol=1e-12)


def test_zhang_hand_sorted_ramp() -> None:
    # 3 x 5 ramp of 2 levels/px: sorted squared norms are six 0s (border columns), nine 4s
    weights = sine_weights(15, 5.0, 0.7)
    expected = 4.0 * weights[6:].sum()
    assert zhang_gradient_information(_ramp(3, 5, 2.0)) == pytest.approx(expected, rel=1e-6)


def test_percentile_weighted_sum_sorts_by_hand() -> None:
    values = np.array([[5.0, 1.0, 3.0, 0.0, 2.0], [4.0, 9.0, 7.0, 8.0, 6.0]])
    weights = sine_weights(10, 5.0, 0.7)
    expected = sum(w * v for w, v in zip(weights, range(10), strict=True))  # sorted: 0, 1, ..., 9
    assert percentile_weighted_sum(values, 5.0, 0.7) == pytest.approx(expected, rel=1e-12)


def test_zhang_constant_is_zero_and_brighter_texture_scores_higher() -> None:
    assert zhang_gradient_information(np.full((8, 8), 0.3, dtype=np.float32)) == 0.0
    rng = np.random.default_rng(0)
    texture = rng.random((32, 32), dtype=np.float32)
    assert zhang_gradient_information(texture) > zhang_gradient_information(texture * 0.5)


# --- registry ----------------------------------------------------------------------------


def test_registry_names_and_defaults() -> None:
    assert list(METRICS) == ["paper", "shim", "zhang"]
    assert METRICS["shim"].defaults == {"delta": 0.06, "lam": 1000.0}
    assert METRICS["zhang"].defaults == {"order": 5.0, "percentile": 0.7}
    image = _ramp(12, 12, 20.0)
    assert get_metric("paper")(image) == gradient_information(image)
    assert get_metric("shim")(image, delta=0.11, lam=10.0) == shim_gradient_information(
        image, 0.11, 10.0
    )
    assert get_metric("zhang")(image, order=3.0) == zhang_gradient_information(image, 3.0, 0.7)


def test_registry_errors() -> None:
    with pytest.raises(HdrvoError, match="unknown metric"):
        get_metric("sharpness")
    with pytest.raises(HdrvoError, match="no option"):
        get_metric("paper")(np.zeros((4, 4), dtype=np.float32), delta=0.1)
