"""Photometric degradations: linear-space arithmetic, monotonicity, determinism."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from hdrvo_cli.degrade import (
    DEGRADATIONS,
    Sensor,
    degrade_frames,
    degrade_image,
    encode,
    light_off_map,
    linearize,
    parse_degradation,
    ramp_exposure,
)
from hdrvo_cli.errors import HdrvoError
from hdrvo_cli.imageconv import to_float


@dataclasses.dataclass
class _Frame:
    image: np.ndarray
    name: str
    index: int


def _slider_frame(slider_dir) -> np.ndarray:
    path = sorted((slider_dir / "images").glob("*.png"))[0]
    return to_float(cv2.imread(str(path), cv2.IMREAD_GRAYSCALE))


def test_darken_half_in_linear_space_maps_mid_gray_exactly():
    gray = np.full((8, 8), 128 / 255, np.float32)
    out = degrade_image(gray, "dark", factor=0.5, noise=False)
    expected = 255 * (0.5 * (128 / 255) ** 2.2) ** (1 / 2.2)  # 93.5, not 64 (gamma-space half)
    assert np.all(np.abs(out * 255 - expected) <= 0.5)


def test_noisy_darken_is_unbiased_around_the_linear_value():
    gray = np.full((200, 200), 128 / 255, np.float32)
    out = degrade_image(gray, "dark", factor=0.5, seed=3)
    assert out.std() > 0.5 / 255  # noise was re-added
    assert abs(float(out.mean()) * 255 - 93.5) < 1.0


def test_linearize_encode_round_trip():
    x = np.linspace(0, 1, 256, dtype=np.float32)
    np.testing.assert_allclose(encode(linearize(x)), x, atol=1e-5)


def test_darkening_is_monotone_in_factor(slider_dir):
    image = _slider_frame(slider_dir)
    means = [degrade_image(image, "dark", factor=f, seed=1).mean() for f in (1.0, 0.5, 0.2, 0.05)]
    assert all(a > b for a, b in zip(means, means[1:], strict=False))


def test_lower_exposure_is_noisier_relative_to_signal():
    flat = np.full((100, 100), 0.6, np.float32)
    sensor = Sensor(full_well=1000.0)
    snr = []
    for factor in (1.0, 0.1, 0.01):
        lin = linearize(degrade_image(flat, "dark", factor=factor, sensor=sensor, seed=0))
        snr.append(lin.mean() / lin.std())
    assert snr[0] > snr[1] > snr[2]


def test_overexposure_clips_and_saturates(slider_dir):
    image = _slider_frame(slider_dir)
    out = degrade_image(image, "overexposed", seed=0)
    assert (out >= 1.0).mean() > (image >= 1.0).mean() + 0.05
    assert out.max() <= 1.0 and out.mean() > image.mean()


def test_deterministic_with_seed_and_different_across_seeds(slider_dir):
    image = _slider_frame(slider_dir)
    a = degrade_image(image, "dark", seed=7, index=3)
    b = degrade_image(image, "dark", seed=7, index=3)
    c = degrade_image(image, "dark", seed=8, index=3)
    np.testing.assert_array_equal(a, b)
    assert np.any(a != c)


def test_light_off_is_sudden_and_spatially_varying():
    flat = np.full((60, 80), 0.7, np.float32)
    frames = [_Frame(flat, f"f{i}.png", i) for i in range(6)]
    out = list(degrade_frames(frames, "light-off", count=6, switch_frame=3, noise=False))
    assert [f.name for f in out] == [f.name for f in frames]
    before, after = out[2].image, out[3].image
    np.testing.assert_array_equal(out[0].image, before)
    assert after.mean() < before.mean() - 0.1
    ratio = linearize(after) / linearize(before)
    assert ratio.max() - ratio.min() > 0.2  # not a global scale
    gain = light_off_map((60, 80), fraction=0.85, ambient=0.5, center=(0.25, 0.3))
    assert gain.argmin() == np.ravel_multi_index((18, 20), gain.shape)
    assert 0.15 - 1e-6 <= gain.min() and gain.max() <= 1.0
    np.testing.assert_allclose(light_off_map((6, 8), fraction=0.6, ambient=1.0), 0.4, atol=1e-6)


def test_exposure_ramp_is_smooth_and_monotone():
    values = [ramp_exposure(i, 50, start=0.2, end=3.0) for i in range(50)]
    assert values[0] == pytest.approx(0.2) and values[-1] == pytest.approx(3.0)
    steps = np.diff(np.log(values))
    assert np.all(steps >= 0) and steps.max() < 0.1
    flat = np.full((10, 10), 0.5, np.float32)
    frames = [_Frame(flat, "x", i) for i in range(5)]
    means = [f.image.mean() for f in degrade_frames(frames, "exposure-ramp", count=5, noise=False)]
    assert all(a <= b for a, b in zip(means, means[1:], strict=False))


def test_unknown_degradation_and_missing_count_are_clear_errors():
    flat = np.zeros((4, 4), np.float32)
    with pytest.raises(HdrvoError, match="unknown degradation"):
        degrade_image(flat, "blurry")
    with pytest.raises(HdrvoError, match="frame count"):
        degrade_image(flat, "exposure-ramp")
    assert set(DEGRADATIONS) == {"dark", "light-off", "overexposed", "exposure-ramp"}


def test_rgb_frames_keep_their_shape():
    rgb = np.full((6, 5, 3), 0.5, np.float32)
    out = degrade_image(rgb, "light-off", index=2, count=2, switch_frame=1, noise=False)
    assert out.shape == rgb.shape and out.dtype == np.float32


def test_degradation_specs_with_parameters():
    assert parse_degradation("dark") == ("dark", {})
    assert parse_degradation("overexposed:gain=24") == ("overexposed", {"gain": 24.0})
    name, params = parse_degradation("light-off:switch_frame=40:fraction=0.9")
    assert name == "light-off" and params == {"switch_frame": 40, "fraction": 0.9}
    with pytest.raises(HdrvoError, match="key=number"):
        parse_degradation("dark:factor")
    with pytest.raises(HdrvoError, match="unknown degradation"):
        parse_degradation("fog:density=2")
