"""SSIM in torch (Wang et al. 2004), full and without its structure term.

One implementation for training losses and evaluation. It matches
``skimage.metrics.structural_similarity(a, b, gaussian_weights=True, sigma=1.5,
use_sample_covariance=False, data_range=1.0)``: an 11x11 Gaussian window (sigma 1.5, the
filter truncated at 3.5 sigma), population (co)variances, K1 = 0.01, K2 = 0.03, and the mean
taken over the "valid" part of the map (a 5-pixel border, where the window leaves the
image, is not scored).

SSIM = l * c * s with luminance l = (2 mx my + C1) / (mx^2 + my^2 + C1), contrast
c = (2 sx sy + C2) / (sx^2 + sy^2 + C2) and structure s = (sxy + C3) / (sx sy + C3),
C3 = C2 / 2. The "no-structure" variant is l * c: it compares local brightness and contrast
but not the pattern, which is what consecutive frames of a moving camera should share
(the paper's temporal-consistency term).
"""

from __future__ import annotations

import math

import numpy as np
import torch
import torch.nn.functional as F

SIGMA = 1.5
TRUNCATE = 3.5
K1 = 0.01
K2 = 0.03


def gaussian_window(sigma: float = SIGMA, truncate: float = TRUNCATE) -> torch.Tensor:
    """The normalized 1-D Gaussian taps (as scipy.ndimage uses them): (2r+1,) float64."""
    radius = int(truncate * sigma + 0.5)
    x = torch.arange(-radius, radius + 1, dtype=torch.float64)
    taps = torch.exp(-0.5 * (x / sigma) ** 2)
    return taps / taps.sum()


def _filter(x: torch.Tensor, taps: torch.Tensor) -> torch.Tensor:
    """Separable 'valid' Gaussian filtering of (N, 1, H, W) -> (N, 1, H-2r, W-2r)."""
    k = taps.numel()
    x = F.conv2d(x, taps.view(1, 1, 1, k))
    return F.conv2d(x, taps.view(1, 1, k, 1))


def ssim_map(
    a: torch.Tensor,
    b: torch.Tensor,
    *,
    structure: bool = True,
    data_range: float = 1.0,
) -> torch.Tensor:
    """Per-pixel SSIM of two (B, C, H, W) float32 tensors in [0, data_range].

    Returns (B, C, H - 10, W - 10): the valid part of the map (each channel separately).
    ``structure=False`` drops the structure term (luminance x contrast). H and W must be at
    least 11. Differentiable in both arguments.
    """
    if a.shape != b.shape or a.dim() != 4:
        raise ValueError(f"ssim needs two (B, C, H, W) tensors of one shape, got {a.shape}, "
                         f"{b.shape}")
    taps = gaussian_window().to(device=a.device, dtype=a.dtype)
    if min(a.shape[-2:]) < taps.numel():
        raise ValueError(f"ssim needs images of at least {taps.numel()}x{taps.numel()} pixels")
    n, c, h, w = a.shape
    stack = torch.cat([a, b, a * a, b * b, a * b], dim=1).reshape(n * 5 * c, 1, h, w)
    filtered = _filter(stack, taps)
    mx, my, mxx, myy, mxy = filtered.reshape(n, 5, c, *filtered.shape[-2:]).unbind(1)
    vx = mxx - mx * mx
    vy = myy - my * my
    c1 = (K1 * data_range) ** 2
    c2 = (K2 * data_range) ** 2
    luminance = (2 * mx * my + c1) / (mx * mx + my * my + c1)
    if structure:
        return luminance * (2 * (mxy - mx * my) + c2) / (vx + vy + c2)
    # sqrt(vx * vy) with a tiny floor: variances can be -1e-9 from rounding, and the
    # gradient of sqrt at 0 is infinite
    sxsy = torch.sqrt(vx.clamp_min(0) * vy.clamp_min(0) + 1e-16)
    return luminance * (2 * sxsy + c2) / (vx + vy + c2)


def ssim(
    a: torch.Tensor,
    b: torch.Tensor,
    *,
    structure: bool = True,
    data_range: float = 1.0,
    reduction: str = "mean",
) -> torch.Tensor:
    """Mean SSIM of (B, C, H, W) float32 tensors in [0, data_range].

    ``reduction="mean"`` gives a scalar over the batch, ``"none"`` one value per image (B,).
    See :func:`ssim_map` for ``structure``.
    """
    per_image = ssim_map(a, b, structure=structure, data_range=data_range).mean(dim=(1, 2, 3))
    if reduction == "none":
        return per_image
    if reduction == "mean":
        return per_image.mean()
    raise ValueError(f"unknown reduction {reduction!r}")


def ssim_images(a: np.ndarray, b: np.ndarray, *, structure: bool = True) -> float:
    """SSIM of two (H, W) float32 images in [0, 1] (numpy convenience for evaluation)."""
    if a.shape != b.shape or a.ndim != 2:
        raise ValueError(f"ssim_images needs two (H, W) images of one shape, got {a.shape}, "
                         f"{b.shape}")
    ta = torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32))[None, None]
    tb = torch.from_numpy(np.ascontiguousarray(b, dtype=np.float32))[None, None]
    with torch.no_grad():
        value = ssim(ta.double(), tb.double(), structure=structure)
    result = float(value)
    if math.isnan(result):
        raise ValueError("ssim is NaN (non-finite input)")
    return result
