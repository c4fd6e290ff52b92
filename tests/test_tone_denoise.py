"""tone-net's pre-filters against reference implementations, and what they keep and remove."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from hdrvo_cli.tone.denoise import frame_noise, gaussian_denoise, guided_denoise, target_denoise
from hdrvo_cli.tone.enhancer import GUIDED, ToneEnhancer


def _windows(image: np.ndarray, radius: int) -> np.ndarray:
    """Every pixel's ``(2 r + 1)^2`` window, borders reflected without repeating the edge."""
    padded = np.pad(image, radius, mode="reflect")
    size = 2 * radius + 1
    return np.lib.stride_tricks.sliding_window_view(padded, (size, size))


def _reference_guided(image: np.ndarray, eps: float, radius: int) -> np.ndarray:
    """He et al.'s guided filter, guide = input, in float64 with explicit windows."""
    x = image.astype(np.float64)
    windows = _windows(x, radius)
    mean, var = windows.mean(axis=(-1, -2)), windows.var(axis=(-1, -2))
    a = var / (var + eps)
    b = (1 - a) * mean
    return _windows(a, radius).mean(axis=(-1, -2)) * x + _windows(b, radius).mean(axis=(-1, -2))


def _immerkaer(image: np.ndarray) -> float:
    """Immerkaer (1996): sigma = sqrt(pi / 2) / (6 N) * sum |I * N|, reflected borders."""
    x = np.pad(image.astype(np.float64), 1, mode="reflect")
    kernel = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float64)
    windows = np.lib.stride_tricks.sliding_window_view(x, (3, 3))
    return float(np.sqrt(np.pi / 2) / 6 * np.abs((windows * kernel).sum(axis=(-1, -2))).mean())


def _noisy_scene(sigma: float, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A 96 x 128 scene of flat squares (strong edges and corners) and its noisy capture."""
    rng = np.random.default_rng(seed)
    scene = np.kron(rng.choice([0.2, 0.5], size=(6, 8)), np.ones((16, 16))).astype(np.float32)
    noisy = np.clip(scene + rng.normal(0, sigma, scene.shape), 0, 1).astype(np.float32)
    return scene, noisy


@pytest.mark.parametrize("shape", [(48, 64), (37, 53)])
def test_frame_noise_is_immerkaers_estimator(shape):
    image = np.random.default_rng(1).random(shape, dtype=np.float32)
    assert frame_noise(image) == pytest.approx(_immerkaer(image), rel=1e-5)


def test_frame_noise_reads_the_noise_of_a_flat_frame():
    flat = np.clip(0.4 + np.random.default_rng(2).normal(0, 0.02, (96, 128)), 0, 1)
    assert frame_noise(flat.astype(np.float32)) == pytest.approx(0.02, rel=0.05)
    assert frame_noise(np.full((40, 40), 0.3, np.float32)) == 0


@pytest.mark.parametrize("strength", [0.5, 1.0, 2.0])
def test_guided_denoise_matches_the_reference_filter(strength):
    _, noisy = _noisy_scene(0.03, seed=3)
    eps = (strength * _immerkaer(noisy)) ** 2
    np.testing.assert_allclose(guided_denoise(noisy, strength),
                               _reference_guided(noisy, eps, 1), atol=2e-6)


def test_guided_denoise_flattens_noise_and_keeps_edges():
    scene, noisy = _noisy_scene(0.02, seed=4)
    guided = guided_denoise(noisy, 1.0)
    blurred = gaussian_denoise(noisy, 1.5)
    inside = cv2.erode((scene == 0.5).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    assert guided[inside].std() < 0.75 * noisy[inside].std()  # flat regions lose noise
    edges = cv2.dilate(cv2.Canny((scene * 255).astype(np.uint8), 50, 100), np.ones((3, 3))) > 0
    # where the scene has edges, the guided output stays close to the input; the blur does not
    assert np.abs(guided - scene)[edges].mean() < 0.5 * np.abs(blurred - scene)[edges].mean()
    np.testing.assert_allclose(guided_denoise(scene, 1.0), scene, atol=1e-5)  # no noise: kept


@pytest.mark.parametrize("target", [0.005, 0.01, 0.02])
def test_target_denoise_matches_the_reference_filter(target):
    _, noisy = _noisy_scene(0.03, seed=6)
    noise = _immerkaer(noisy)
    eps = noise ** 2 * (noise / target - 1)
    np.testing.assert_allclose(target_denoise(noisy, target),
                               _reference_guided(noisy, eps, 1), atol=2e-6)


@pytest.mark.parametrize("sigma", [0.02, 0.04])
def test_target_denoise_brings_flat_regions_down_to_the_target(sigma):
    scene, noisy = _noisy_scene(sigma, seed=7)
    target = 0.01
    out = target_denoise(noisy, target)
    inside = cv2.erode((scene == 0.5).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    # a window of pure noise keeps target / sigma of its deviation from the window's mean
    # (the means' own noise, about a quarter of sigma, stays): near the target
    assert 0.6 * target < out[inside].std() < 1.6 * target < noisy[inside].std()
    steps = np.abs(np.diff(scene, axis=1)) > 0  # the squares' vertical edges keep their height
    assert np.abs(np.diff(out, axis=1))[steps].mean() > 0.8 * 0.3


def test_target_denoise_passes_frames_at_or_below_the_target():
    _, noisy = _noisy_scene(0.01, seed=8)
    assert target_denoise(noisy, frame_noise(noisy) * 1.01) is noisy
    assert target_denoise(noisy, frame_noise(noisy) * 0.5) is not noisy


def test_the_feature_profile_prefilters_with_the_guided_filter():
    from test_tone import _random_net

    net = _random_net(profiles=True)
    _, noisy = _noisy_scene(0.02, seed=5)
    feature = ToneEnhancer(net.arrays(), profile="feature")
    assert feature.guided == GUIDED["feature"] > 0 and feature.denoise == 0
    np.testing.assert_array_equal(feature.prefiltered(noisy),
                                  guided_denoise(noisy, GUIDED["feature"]))
    plain = ToneEnhancer(net.arrays(), profile="feature", guided=0)
    np.testing.assert_array_equal(plain.prefiltered(noisy), noisy)
    assert feature.settings() != plain.settings()  # the evaluation cache tells them apart
