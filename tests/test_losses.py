"""Training losses against values computed by hand."""

from __future__ import annotations

import math

import pytest
import torch

from hdrvo_cli.ssim import ssim
from hdrvo_cli.training.losses import LOG_EPSILON, invariance_loss, log_rmse, recurrent_loss


def test_log_rmse_hand_computed():
    # one 1x2 image: outputs (0, 1), references (1, 1)
    out = torch.tensor([[[[0.0, 1.0]]]])
    ref = torch.tensor([[[[1.0, 1.0]]]])
    eps = 1 / 255
    expected = math.sqrt((math.log(eps) - math.log(1 + eps)) ** 2 / 2)
    assert LOG_EPSILON == pytest.approx(eps)
    assert float(log_rmse(out, ref)) == pytest.approx(expected, rel=1e-6)


def test_log_rmse_is_per_image_then_averaged():
    out = torch.tensor([[[[0.5, 0.5]]], [[[0.25, 0.25]]]])
    ref = torch.full_like(out, 0.5)
    eps = LOG_EPSILON
    second = abs(math.log(0.25 + eps) - math.log(0.5 + eps))
    assert float(log_rmse(out, ref)) == pytest.approx((1e-6 + second) / 2, rel=1e-6)


def test_log_rmse_zero_error_has_finite_gradient():
    x = torch.full((1, 1, 4, 4), 0.3, requires_grad=True)
    loss = log_rmse(x, x.detach())
    assert float(loss.detach()) == pytest.approx(1e-6)
    (grad,) = torch.autograd.grad(loss, x)
    assert torch.isfinite(grad).all()


def _images(seed: int) -> list[torch.Tensor]:
    g = torch.Generator().manual_seed(seed)
    return [torch.rand(2, 1, 24, 24, generator=g) for _ in range(4)]


def test_invariance_loss_composition():
    y1, y2, ref, _ = _images(0)
    expected = (log_rmse(y1, ref) + log_rmse(y2, ref) + 0.5 * (1 - ssim(y1, y2)))
    assert float(invariance_loss(y1, y2, ref, weight=0.5)) == pytest.approx(float(expected))
    # identical outputs equal to the reference: only the sqrt floor remains
    assert float(invariance_loss(ref, ref, ref)) == pytest.approx(2e-6, abs=1e-6)


def test_recurrent_loss_uses_ssim_without_structure():
    y0, y1, r0, r1 = _images(1)
    expected = (log_rmse(y0, r0) + log_rmse(y1, r1)
                + 2.0 * (1 - ssim(y0, y1, structure=False)))
    got = recurrent_loss(y0, y1, r0, r1, weight=2.0)
    assert float(got) == pytest.approx(float(expected))
    with_structure = (log_rmse(y0, r0) + log_rmse(y1, r1) + 2.0 * (1 - ssim(y0, y1)))
    assert float(got) < float(with_structure)  # random images differ mostly in structure
