"""Image-quality measures for judging enhancers (training validation and the quality table).

- gradient-information gain: ``g(output) / g(input)`` with g the paper's metric
  (:func:`hdrvo_cli.gradients.gradient_information`); g(input) is floored at 1 (gray
  level^2 summed over the frame) so a black frame gives a large but finite gain.
- invariance: SSIM between the outputs for two illuminations/exposures of one pose.
- temporal consistency: SSIM without structure (luminance x contrast) between consecutive
  outputs.
"""

from __future__ import annotations

import numpy as np

from .gradients import gradient_information

GAIN_FLOOR = 1.0


def gradient_gain(output: np.ndarray, image: np.ndarray) -> float:
    """``g(output) / max(g(image), 1)`` for (H, W) float32 [0, 1] images."""
    return gradient_information(output) / max(gradient_information(image), GAIN_FLOOR)
