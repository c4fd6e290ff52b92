"""The paper's training losses (Gomez-Ojeda et al. 2018), one per stage.

All take (B, 1, H, W) float32 tensors in [0, 1] and return a scalar tensor.

- pretrain: :func:`log_rmse` of the output to the reference.
- invariance (siamese): LogRMSE of both outputs to the reference plus ``weight * (1 -
  SSIM(y1, y2))``: two illuminations of one pose should give the same image.
- recurrent: LogRMSE of both consecutive outputs to their references plus ``weight * (1 -
  SSIM_lc(y0, y1))``, SSIM without its structure term, so consecutive frames keep the same
  local brightness and contrast while the scene content may move.
"""

from __future__ import annotations

import torch

from ..ssim import ssim

# log(0) is undefined: intensities are offset by one 8-bit gray level before the log. A
# smaller epsilon makes the loss chase differences deep in the sensor noise of black pixels
# (log(1e-6) vs log(1e-3) is a huge error for an invisible difference).
LOG_EPSILON = 1.0 / 255.0


def log_rmse(output: torch.Tensor, reference: torch.Tensor,
             epsilon: float = LOG_EPSILON) -> torch.Tensor:
    """Root-mean-square difference of ``log(x + epsilon)``, per image, averaged over the batch.

    (B, C, H, W) float32 in [0, 1] -> scalar. A 1e-12 floor under the square root keeps the
    gradient finite when an output equals its reference.
    """
    diff = torch.log(output + epsilon) - torch.log(reference + epsilon)
    mse = diff.pow(2).flatten(1).mean(dim=1)
    return torch.sqrt(mse.clamp_min(1e-12)).mean()


def invariance_loss(y1: torch.Tensor, y2: torch.Tensor, reference: torch.Tensor,
                    weight: float = 1.0) -> torch.Tensor:
    """Siamese loss: ``log_rmse(y1, ref) + log_rmse(y2, ref) + weight * (1 - SSIM(y1, y2))``."""
    return (log_rmse(y1, reference) + log_rmse(y2, reference)
            + weight * (1.0 - ssim(y1, y2)))


def recurrent_loss(y0: torch.Tensor, y1: torch.Tensor, reference0: torch.Tensor,
                   reference1: torch.Tensor, weight: float = 1.0) -> torch.Tensor:
    """``log_rmse(y0, r0) + log_rmse(y1, r1) + weight * (1 - SSIM_lc(y0, y1))``.

    SSIM_lc is SSIM without the structure term (luminance x contrast).
    """
    return (log_rmse(y0, reference0) + log_rmse(y1, reference1)
            + weight * (1.0 - ssim(y0, y1, structure=False)))
