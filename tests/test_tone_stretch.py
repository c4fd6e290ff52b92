"""tone-net's output contrast maps (the feature profile's stretch, the direct profile's gain
for flat frames and its equalization of clipped frames) against references, and where each
applies."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from hdrvo_cli.enhancers.registry import create_enhancer
from hdrvo_cli.errors import HdrvoError
from hdrvo_cli.tone.enhancer import EQUALIZE, MIN_GRADIENT, STRETCH, ToneEnhancer
from hdrvo_cli.tone.stretch import (
    EQUALIZE_SPAN,
    MAX_GAIN,
    MIN_SPAN,
    STEP,
    STRONG,
    clip_equalize,
    clipped_share,
    contrast_stretch,
    flat_gain,
    strong_gradient,
    tail_rank,
)


def _reference(image: np.ndarray, tail: float) -> np.ndarray:
    """Sort the 1-in-STEP sample in float64, take the values ``floor(n * tail)`` from each end."""
    ordered = np.sort(image[::STEP, ::STEP].astype(np.float64), axis=None)
    k = int(np.floor(len(ordered) * tail + 1e-9))
    low, high = ordered[k], ordered[len(ordered) - 1 - k]
    return np.clip((image - low) / (high - low), 0.0, 1.0)


@pytest.mark.parametrize(("shape", "tail"), [((120, 160), 0.002), ((101, 131), 0.01),
                                             ((480, 752), 0.05)])
def test_contrast_stretch_matches_the_reference(shape, tail):
    image = 0.3 + 0.4 * np.random.default_rng(3).random(shape, dtype=np.float32)
    out = contrast_stretch(image, tail)
    assert out.dtype == np.float32 and out.shape == shape
    np.testing.assert_allclose(out, _reference(image, tail), atol=2e-6)
    assert out.min() == 0.0 and out.max() == 1.0
    # the share of the sample clipped at each end is the tail, to one pixel
    sample = out[::STEP, ::STEP]
    assert abs((sample == 0).sum() - tail_rank(sample.size, tail) - 1) <= 1


def test_tail_rank_counts_whole_parts_per_million():
    assert tail_rank(22560, 0.002) == 45
    assert tail_rank(500, 0.002) == 1 and tail_rank(499, 0.002) == 0
    assert tail_rank(1000, 0.0) == 0


def test_a_flat_frame_is_left_as_it_is():
    image = np.full((48, 64), 0.5, np.float32)
    image[10, 10] += MIN_SPAN / 2
    np.testing.assert_array_equal(contrast_stretch(image, 0.002), image)


def test_only_the_feature_profile_stretches():
    from test_tone import _random_net

    net = _random_net(profiles=True)
    image = 0.3 + 0.2 * np.random.default_rng(4).random((96, 128), dtype=np.float32)
    outputs = {}
    for profile in ("direct", "balanced", "feature"):
        enhancer = ToneEnhancer(net.arrays(), profile=profile)
        assert enhancer.stretch == STRETCH[profile]
        outputs[profile] = enhancer(image)
    assert STRETCH["feature"] > 0 == STRETCH["direct"] == STRETCH["balanced"]
    assert outputs["feature"].min() == 0.0 and outputs["feature"].max() == 1.0
    assert 0.0 < outputs["balanced"].min() and outputs["balanced"].max() < 1.0
    plain = ToneEnhancer(net.arrays(), profile="feature", stretch=0)
    assert plain.settings() != ToneEnhancer(net.arrays(), profile="feature").settings()
    with pytest.raises(HdrvoError, match="stretch"):
        ToneEnhancer(net.arrays(), profile="feature", stretch=0.5)


def _flat_wall(shape: tuple[int, int], amplitude: float, seed: int = 5) -> np.ndarray:
    """A smooth, dim-textured wall: a few wide blobs of ``amplitude`` on a 0.45 background."""
    h, w = shape
    small = np.random.default_rng(seed).random((6, 8)).astype(np.float32)
    blobs = cv2.resize(small, (w, h), interpolation=cv2.INTER_CUBIC)
    return (0.45 + amplitude * (blobs - 0.5)).astype(np.float32)


def test_strong_gradient_matches_the_reference():
    image = np.random.default_rng(6).random((37, 53), dtype=np.float32)
    magnitudes = sorted(
        np.hypot((float(image[y, x + 1]) - float(image[y, x - 1])) / 2,
                 (float(image[y + 1, x]) - float(image[y - 1, x])) / 2)
        for y in range(1, 36, STEP) for x in range(1, 52, STEP))
    strong = magnitudes[len(magnitudes) - 1 - int(len(magnitudes) * STRONG)]
    assert strong_gradient(image) == pytest.approx(strong, rel=1e-5)
    assert strong_gradient(np.zeros((2, 9), np.float32)) == 0.0


def test_flat_gain_raises_a_flat_frame_and_leaves_texture_alone():
    wall = _flat_wall((120, 160), 0.2)
    target = 4 * strong_gradient(wall) / 3  # asks for a gain of 1.33
    raised = flat_gain(wall, target)
    assert raised.dtype == np.float32 and raised.shape == wall.shape
    np.testing.assert_allclose(raised - raised.mean(), (wall - wall.mean()) * 4 / 3, atol=1e-5)
    assert raised.mean() == pytest.approx(wall.mean(), abs=1e-5)  # nothing clipped here
    assert flat_gain(wall, 100.0).std() == pytest.approx(MAX_GAIN * wall.std(), rel=1e-4)
    assert flat_gain(wall, strong_gradient(wall) / 2) is wall  # textured enough: untouched
    bright = flat_gain(wall + 0.4, 100.0)  # a bright wall, up to 0.95
    assert bright.max() == 1.0 and bright.min() >= 0.0  # clipped to the gray range


def test_only_the_direct_profile_raises_flat_frames():
    from test_tone import _random_net

    net = _random_net(profiles=True)
    wall = _flat_wall((96, 128), 0.05)
    assert MIN_GRADIENT["direct"] > 0 == MIN_GRADIENT["balanced"] == MIN_GRADIENT["feature"]
    direct = ToneEnhancer(net.arrays(), profile="direct")
    plain = ToneEnhancer(net.arrays(), profile="direct", min_gradient=0)
    raised, curved = direct(wall), plain(wall)
    assert strong_gradient(curved) < MIN_GRADIENT["direct"]
    assert raised.std() > 1.2 * curved.std()
    assert direct.settings()["min_gradient"] == MIN_GRADIENT["direct"]
    with pytest.raises(HdrvoError, match="min_gradient"):
        ToneEnhancer(net.arrays(), profile="direct", min_gradient=-1)


def _lit_room(shape: tuple[int, int], clipped: float) -> np.ndarray:
    """A textured frame with the top ``clipped`` share of its rows at white (a light come on)."""
    rng = np.random.default_rng(11)
    frame = cv2.resize(rng.random((12, 16), dtype=np.float32), shape[::-1]) * 0.5 + 0.3
    frame[:round(clipped * shape[0])] = 1.0
    return (np.round(frame * 255) / 255).astype(np.float32)


def test_clip_equalize_blends_towards_ghe_by_the_clipped_share():
    frame = _lit_room((120, 160), 0.5)
    assert clipped_share(frame) == pytest.approx(0.5)
    image = np.clip(frame * 0.6 + 0.1, 0, 1).astype(np.float32)  # a curved frame
    ghe = create_enhancer("ghe")(image)  # the classical G-HE, as -m ghe runs it
    assert clip_equalize(image, 0.05, 0.1) is image  # below the start: untouched
    np.testing.assert_allclose(clip_equalize(image, 0.1 + EQUALIZE_SPAN, 0.1), ghe, atol=1e-6)
    half = clip_equalize(image, 0.1 + EQUALIZE_SPAN / 2, 0.1)
    assert half.dtype == np.float32
    np.testing.assert_allclose(half, (image + ghe) / 2, atol=1e-6)


def test_only_the_direct_profile_equalizes_clipped_frames():
    from test_tone import _random_net

    net = _random_net(profiles=True)
    assert EQUALIZE["direct"] > 0 == EQUALIZE["balanced"] == EQUALIZE["feature"]
    direct = ToneEnhancer(net.arrays(), profile="direct")
    plain = ToneEnhancer(net.arrays(), profile="direct", equalize=0)
    lit = _lit_room((96, 128), 0.6)
    np.testing.assert_allclose(direct(lit), create_enhancer("ghe")(plain(lit)), atol=1e-6)
    unlit = _lit_room((96, 128), 0.0)
    np.testing.assert_array_equal(direct(unlit), plain(unlit))  # nothing clipped: no G-HE
    assert direct.settings()["equalize"] == EQUALIZE["direct"]
    with pytest.raises(HdrvoError, match="equalize"):
        ToneEnhancer(net.arrays(), profile="direct", equalize=1.5)
