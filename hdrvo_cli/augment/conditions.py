"""The paper's 12 camera conditions: gamma x contrast modifications of an image.

``apply_condition(x, gamma, contrast) = clip(0.5 + contrast * (x ** gamma - 0.5), 0, 1)``:
gamma < 1 brightens, > 1 darkens; contrast scales deviations from mid-gray (values < 1 wash
the image out, > 1 clip shadows and highlights).
"""

from __future__ import annotations

import itertools

import numpy as np

GAMMAS = (0.5, 0.8, 1.25, 2.0)
CONTRASTS = (0.6, 1.0, 1.5)
CONDITIONS: tuple[tuple[float, float], ...] = tuple(itertools.product(GAMMAS, CONTRASTS))
IDENTITY = (1.0, 1.0)  # the unmodified image, a reference candidate but never an input


def apply_condition(image: np.ndarray, gamma: float, contrast: float) -> np.ndarray:
    """``(H, W)`` or ``(H, W, 3)`` float32 [0, 1] -> same shape, float32 [0, 1]."""
    out = np.power(np.clip(image, 0.0, 1.0), np.float32(gamma))
    return np.clip(0.5 + np.float32(contrast) * (out - 0.5), 0.0, 1.0).astype(np.float32)


def condition_name(gamma: float, contrast: float) -> str:
    """Short label, e.g. ``g0.5-c1.5``."""
    return f"g{gamma:g}-c{contrast:g}"
