"""The feature profile's output stretch against a reference, and where it applies."""

from __future__ import annotations

import numpy as np
import pytest

from hdrvo_cli.errors import HdrvoError
from hdrvo_cli.tone.enhancer import STRETCH, ToneEnhancer
from hdrvo_cli.tone.stretch import MIN_SPAN, STEP, contrast_stretch, tail_rank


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
