"""Gradient-information metrics for choosing references and judging enhancement.

The paper's metric (Gomez-Ojeda et al. 2018) is g(y) = sum over pixels u of ||grad y(u)||^2.
hdrvo fixes the operator and scale: intensities in 0-255 gray levels, a 3x3 Sobel filter
divided by 8 (so a ramp rising one gray level per pixel has gradient 1), replicated borders.
"""

from __future__ import annotations

import cv2
import numpy as np


def sobel_gradients(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(H, W)`` float32 in [0, 1] to (gx, gy), each ``(H, W)`` float32 in gray levels/pixel."""
    scaled = np.ascontiguousarray(image, dtype=np.float32) * np.float32(255.0 / 8.0)
    gx = cv2.Sobel(scaled, cv2.CV_32F, 1, 0, ksize=3, borderType=cv2.BORDER_REPLICATE)
    gy = cv2.Sobel(scaled, cv2.CV_32F, 0, 1, ksize=3, borderType=cv2.BORDER_REPLICATE)
    return gx, gy


def gradient_information(image: np.ndarray) -> float:
    """The paper's g(y): sum of squared Sobel gradient norms of ``(H, W)`` float32 [0, 1].

    Units: (gray levels per pixel)^2, summed over all pixels; computed in float64.
    """
    gx, gy = sobel_gradients(image)
    return float(np.sum(gx.astype(np.float64) ** 2 + gy.astype(np.float64) ** 2))
