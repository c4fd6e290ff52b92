"""hdrvo_cli.ssim against scikit-image and against its own definition."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from skimage.metrics import structural_similarity

from hdrvo_cli.ssim import gaussian_window, ssim, ssim_images, ssim_map


def _skimage(a: np.ndarray, b: np.ndarray) -> float:
    return structural_similarity(a, b, gaussian_weights=True, sigma=1.5,
                                 use_sample_covariance=False, data_range=1.0)


def _pair(seed: int, shape=(48, 64)) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    a = rng.random(shape)
    # a blurred, brightened, noisy version: partly similar
    b = np.clip(0.6 * a + 0.2 + 0.1 * rng.standard_normal(shape), 0, 1)
    return a, b


def test_window_is_skimage_11_taps():
    taps = gaussian_window()
    assert taps.numel() == 11
    assert float(taps.sum()) == pytest.approx(1.0)
    assert float(taps[5]) == pytest.approx(float(taps.max()))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_full_ssim_matches_skimage(seed):
    a, b = _pair(seed)
    ours = ssim(torch.from_numpy(a)[None, None], torch.from_numpy(b)[None, None])
    assert float(ours) == pytest.approx(_skimage(a, b), abs=1e-9)
    # the float32 path used in training agrees to float32 precision
    ours32 = ssim(torch.from_numpy(a).float()[None, None], torch.from_numpy(b).float()[None, None])
    assert float(ours32) == pytest.approx(_skimage(a, b), abs=1e-5)


def test_identical_images_score_one_and_batch_reduction():
    a, b = _pair(3)
    ta, tb = torch.from_numpy(a)[None, None], torch.from_numpy(b)[None, None]
    batch_a = torch.cat([ta, ta])
    batch_b = torch.cat([ta, tb])
    per = ssim(batch_a, batch_b, reduction="none")
    assert per.shape == (2,)
    assert float(per[0]) == pytest.approx(1.0)
    assert float(per[1]) == pytest.approx(_skimage(a, b), abs=1e-9)


def test_no_structure_equals_full_for_an_affine_copy():
    # y = 0.5 x + 0.3 has the same structure everywhere (s = 1 up to the C3 constant
    # whose effect vanishes where contrast is large), so l*c equals l*c*s there
    rng = np.random.default_rng(4)
    a = rng.random((40, 40))
    b = 0.5 * a + 0.3
    ta, tb = torch.from_numpy(a)[None, None], torch.from_numpy(b)[None, None]
    no_s = float(ssim(ta, tb, structure=False))
    assert no_s == pytest.approx(_skimage(a, b), abs=1e-4)
    assert no_s < 0.99  # luminance and contrast do differ


def test_no_structure_ignores_a_shuffled_pattern():
    # the same local statistics but a different pattern: full SSIM is low, l*c stays high
    rng = np.random.default_rng(5)
    a = rng.random((64, 64))
    b = rng.permutation(a.ravel()).reshape(a.shape)
    ta, tb = torch.from_numpy(a)[None, None], torch.from_numpy(b)[None, None]
    full = float(ssim(ta, tb))
    no_s = float(ssim(ta, tb, structure=False))
    assert full < 0.1
    assert no_s > 0.9
    assert ssim_map(ta, tb, structure=False).shape == (1, 1, 54, 54)


def test_hand_computed_no_structure_on_constant_patches():
    # constant images: variances 0, so c = 1 and l = (2 m1 m2 + C1) / (m1^2 + m2^2 + C1)
    a = np.full((11, 11), 0.2)
    b = np.full((11, 11), 0.6)
    c1 = 0.01**2
    expected = (2 * 0.2 * 0.6 + c1) / (0.2**2 + 0.6**2 + c1)
    assert ssim_images(a.astype(np.float32), b.astype(np.float32),
                       structure=False) == pytest.approx(expected, rel=1e-4)


def test_gradients_are_finite_on_flat_images():
    a = torch.full((1, 1, 16, 16), 0.5, requires_grad=True)
    b = torch.full((1, 1, 16, 16), 0.4)
    for structure in (True, False):
        loss = 1 - ssim(a, b, structure=structure)
        (grad,) = torch.autograd.grad(loss, a)
        assert torch.isfinite(grad).all()


def test_rejects_small_or_mismatched_input():
    with pytest.raises(ValueError):
        ssim(torch.zeros(1, 1, 8, 8), torch.zeros(1, 1, 8, 8))
    with pytest.raises(ValueError):
        ssim(torch.zeros(1, 1, 16, 16), torch.zeros(1, 1, 16, 17))
