"""tone-net's pre-filters, applied to a frame before its view and its curve: every function
takes and returns an ``(H, W)`` float32 [0, 1] frame (OpenCV, reflected borders).

- :func:`gaussian_denoise` removes the most noise and the finest detail with it (for direct
  VO, which tracks on an image pyramid).
- :func:`guided_denoise` is a self-guided filter (He, Sun & Tang, *Guided Image Filtering*,
  ECCV 2010) whose regularization is set by the frame's own noise level: windows whose
  variance is near the noise variance are flattened, windows with stronger structure
  (edges, corners, texture above the noise) pass nearly unchanged. For feature VO, which
  needs the corners and not the noise.
- :func:`target_denoise` is the same filter with its regularization set so that a window
  of pure noise keeps a target noise level: frames at or below it pass unchanged, noisier
  ones are flattened the more, the noisier they are.
"""

from __future__ import annotations

import cv2
import numpy as np

from .curve import NOISE_SCALE, noise_response

BORDER = cv2.BORDER_REFLECT_101
WINDOW = (3, 3)  # the guided filter's windows (the ONNX export writes the same)


def frame_noise(image: np.ndarray) -> float:
    """``(H, W)`` float32 [0, 1] -> the frame's noise standard deviation in [0, 1] units
    (Immerkaer's estimator over the whole frame, reflected borders)."""
    return float(noise_response(image).mean()) * NOISE_SCALE


def gaussian_denoise(image: np.ndarray, sigma: float) -> np.ndarray:
    """``image`` blurred by a Gaussian of ``sigma`` pixels (kernel size ``8 sigma + 1``)."""
    return cv2.GaussianBlur(image, (0, 0), sigma, borderType=BORDER)


def _box(image: np.ndarray) -> np.ndarray:
    return cv2.boxFilter(image, -1, WINDOW, borderType=BORDER)


def _self_guided(image: np.ndarray, eps: float) -> np.ndarray:
    """``image`` filtered by itself as guide over :data:`WINDOW` windows with regularization
    ``eps``: per window ``a = var / (var + eps)`` keeps structure (``a`` near 1) and
    flattens noise, ``b = (1 - a) * mean``; the output is ``mean(a) * image + mean(b)``."""
    mean = _box(image)
    var = _box(image * image) - mean * mean
    a = var / (var + eps)
    b = mean - a * mean
    return _box(a) * image + _box(b)


def guided_denoise(image: np.ndarray, strength: float, noise: float | None = None
                   ) -> np.ndarray:
    """``image`` self-guided-filtered with regularization ``(strength * frame_noise(image))**2``:
    a window of pure noise keeps ``a = 1 / (1 + strength**2)`` of it. ``noise``:
    ``frame_noise(image)`` where the caller has it already."""
    noise = frame_noise(image) if noise is None else noise
    return _self_guided(image, (strength * noise) ** 2 + 1e-12)


def target_denoise(image: np.ndarray, target: float, noise: float | None = None
                   ) -> np.ndarray:
    """``image`` self-guided-filtered so that a window of pure noise keeps ``target`` (a
    noise standard deviation in [0, 1] units, > 0) of its deviation from the window's mean:
    with the frame's noise ``s`` (:func:`frame_noise`), ``eps = s**2 * (s / target - 1)``,
    so ``a = target / s`` (the window means' own noise, about ``s / 4``, stays). A frame with
    ``s <= target`` is returned unchanged (the same array). ``noise``: ``frame_noise(image)``
    where the caller has it already."""
    noise = frame_noise(image) if noise is None else noise
    if noise <= target:
        return image
    return _self_guided(image, noise * noise * (noise / target - 1.0))
