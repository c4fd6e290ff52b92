"""hybrid-feature: denoised-clahe on low-noise frames, tone-net-feature on noisy ones, a
convex blend by a running noise level between."""

from __future__ import annotations

import numpy as np
import pytest

from hdrvo_cli.enhancers.denoised_clahe import DenoisedClahe
from hdrvo_cli.enhancers.hybrid_feature import NOISE_SMOOTHING, HybridFeature
from hdrvo_cli.enhancers.registry import create_enhancer
from hdrvo_cli.errors import HdrvoError
from hdrvo_cli.tone.denoise import frame_noise
from hdrvo_cli.tone.enhancer import SMOOTHING

TARGET = 3.0 / 255.0


def _scene(seed: int = 0) -> np.ndarray:
    """A 120x160 frame of 20-pixel squares at two gray levels, float32 [0, 1]."""
    rng = np.random.default_rng(seed)
    return np.kron(rng.choice([0.3, 0.45], size=(6, 8)), np.ones((20, 20))).astype(np.float32)


def _noisy(sigma: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.clip(_scene() + rng.normal(0, sigma, (120, 160)), 0, 1).astype(np.float32)


def _stream(sigma: float, n: int = 4) -> list[np.ndarray]:
    return [_noisy(sigma, seed) for seed in range(n)]


def test_is_denoised_clahe_on_frames_no_noisier_than_its_target() -> None:
    hybrid = create_enhancer("hybrid-feature")
    assert isinstance(hybrid, HybridFeature) and hybrid.recurrent
    clahe = DenoisedClahe()
    for frame in _stream(1.0 / 255):
        assert frame_noise(frame) < TARGET
        np.testing.assert_array_equal(hybrid(frame), clahe(frame))
    assert hybrid.tone._grid is not None  # the network's state advanced all the same
    # its tone part is the feature profile as shipped, the profile's own running grid included
    assert hybrid.tone.profile == "feature" and hybrid.tone.smoothing == SMOOTHING["feature"]


def test_is_tone_net_feature_on_frames_twice_as_noisy_as_the_target() -> None:
    hybrid = create_enhancer("hybrid-feature")
    tone = create_enhancer("tone-net-feature")
    for frame in _stream(12.0 / 255):
        assert frame_noise(frame) > 2 * TARGET
        np.testing.assert_allclose(hybrid(frame), tone(frame), atol=1e-6)


def test_blends_between_by_a_running_noise_level() -> None:
    hybrid = create_enhancer("hybrid-feature")
    tone = create_enhancer("tone-net-feature")
    clahe = DenoisedClahe()
    level = None
    # the last frame is clean while the running level still blends: CLAHE takes it unfiltered
    frames = _stream(1.0 / 255, 2) + _stream(4.5 / 255, 6) + [_noisy(1.0 / 255, 9)]
    for frame in frames:
        noise = frame_noise(frame)
        level = noise if level is None else level + NOISE_SMOOTHING * (noise - level)
        weight = float(np.clip(2.0 - level / TARGET, 0.0, 1.0))
        expected = weight * clahe(frame) + (1 - weight) * tone(frame)
        np.testing.assert_array_equal(hybrid(frame), expected)
    # the noise rose from 1 to 4.5 levels: the weight moved towards 0.5, a step at a time,
    # and the clean last frame has not brought it back to 1
    assert 0.5 < weight < 1.0 and frame_noise(frames[-1]) < TARGET


def test_reset_restarts_the_noise_level_and_the_network_state() -> None:
    hybrid = create_enhancer("hybrid-feature")
    for frame in _stream(12.0 / 255):
        hybrid(frame)
    hybrid.reset()
    assert hybrid.tone._grid is None
    clean = _noisy(1.0 / 255, 9)
    np.testing.assert_array_equal(hybrid(clean), DenoisedClahe()(clean))


def test_rejects_unknown_options_and_color_frames() -> None:
    with pytest.raises(HdrvoError):
        create_enhancer("hybrid-feature", clip_limit=2.0)
    with pytest.raises(HdrvoError):
        create_enhancer("hybrid-feature")(np.zeros((4, 4, 3), np.float32))
