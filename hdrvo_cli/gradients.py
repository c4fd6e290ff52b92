"""Gradient-information metrics for choosing references and judging enhancement.

Every metric takes a grayscale frame ``(H, W)`` float32 in [0, 1] and works on the 0-255
gray-level scale (the input times 255; 16-bit input keeps its fractional levels).

- ``paper`` (Gomez-Ojeda et al. 2018): g(y) = sum over pixels u of ||grad y(u)||^2, with a
  3x3 Sobel filter divided by 8 (a ramp rising one gray level per pixel has gradient 1),
  replicated borders. Units: (gray levels/pixel)^2 summed over the frame.
- ``shim`` (Shim et al. 2014, as in uzh-rpg/active_camera_exposure_control): 5x5 Gaussian
  blur, raw 3x3 Sobel magnitude divided by its maximum sqrt(2 * 16 * 255^2), so
  m in [0, 1]; M = sum over pixels with m >= delta of
  log10(lambda (m - delta) + 1) / log10(lambda (1 - delta) + 1). Defaults are the paper's
  delta = 0.06, lambda = 1000 (the uzh-rpg code uses delta = 0.11, lambda = 10).
- ``zhang`` (Zhang, Forster, Scaramuzza 2017, same repository): squared gradient norm per
  pixel with the 3x3 Scharr filter divided by 32, sorted ascending, weighted by sin^k weights
  that rise to 1 at percentile p and fall to 0 at the maximum, normalized to sum 1.
  Defaults k = 5, p = 0.7. Units: (gray levels/pixel)^2, a soft percentile.

Shim and Zhang use OpenCV's default border (reflect-101), as their reference code does; the
blur is computed in float, not rounded back to 8 bits as the reference code does in place.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache

import cv2
import numpy as np

from .errors import HdrvoError

_SCALE = np.float32(255.0)
# largest raw 3x3 Sobel magnitude on 0-255 images: sqrt((4 * 255)^2 + (4 * 255)^2)
_SHIM_MAX = math.sqrt(2 * 16 * 255.0**2)


def sobel_gradients(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(H, W)`` float32 in [0, 1] to (gx, gy), each ``(H, W)`` float32 in gray levels/pixel."""
    scaled = np.ascontiguousarray(image, dtype=np.float32) * np.float32(255.0 / 8.0)
    gx = cv2.Sobel(scaled, cv2.CV_32F, 1, 0, ksize=3, borderType=cv2.BORDER_REPLICATE)
    gy = cv2.Sobel(scaled, cv2.CV_32F, 0, 1, ksize=3, borderType=cv2.BORDER_REPLICATE)
    return gx, gy


def gradient_magnitude(image: np.ndarray) -> np.ndarray:
    """``(H, W)`` float32 [0, 1] to ||grad y|| of the paper's operator, float32 gray levels/px."""
    gx, gy = sobel_gradients(image)
    return np.sqrt(gx * gx + gy * gy)


def gradient_information(image: np.ndarray) -> float:
    """The paper's g(y): sum of squared Sobel gradient norms of ``(H, W)`` float32 [0, 1].

    Units: (gray levels per pixel)^2, summed over all pixels; the sums are accumulated in
    float64 by ``cv2.norm``.
    """
    gx, gy = sobel_gradients(image)
    return float(cv2.norm(gx, cv2.NORM_L2SQR) + cv2.norm(gy, cv2.NORM_L2SQR))


def shim_magnitude(image: np.ndarray) -> np.ndarray:
    """Shim's normalized gradient magnitude m of ``(H, W)`` float32 [0, 1]: float32 in [0, 1].

    5x5 Gaussian blur (sigma 0: OpenCV's binomial [1 4 6 4 1] / 16), raw 3x3 Sobel on 0-255,
    magnitude divided by sqrt(2 * 16 * 255^2) and clamped at 1.
    """
    scaled = np.ascontiguousarray(image, dtype=np.float32) * _SCALE
    blurred = cv2.GaussianBlur(scaled, (5, 5), 0)
    gx = cv2.Sobel(blurred, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(blurred, cv2.CV_32F, 0, 1, ksize=3)
    return np.minimum(np.sqrt(gx * gx + gy * gy) / np.float32(_SHIM_MAX), np.float32(1.0))


def shim_log_sum(magnitude: np.ndarray, delta: float = 0.06, lam: float = 1000.0) -> float:
    """Shim's M from magnitudes m in [0, 1] (any shape): the thresholded, log-mapped sum.

    Pixels with m < delta count 0; the others log10(lam (m - delta) + 1), normalized so that
    m = 1 counts 1. Computed in float64.
    """
    if not 0.0 <= delta < 1.0:
        raise HdrvoError(f"shim delta must be in [0, 1), got {delta}")
    if not lam > 0.0:
        raise HdrvoError(f"shim lambda must be > 0, got {lam}")
    m = magnitude.astype(np.float64).ravel()
    m = m[m >= delta]
    return float(np.sum(np.log10(lam * (m - delta) + 1.0)) / math.log10(lam * (1.0 - delta) + 1.0))


def shim_gradient_information(image: np.ndarray, delta: float = 0.06, lam: float = 1000.0) -> float:
    """Shim et al. 2014's gradient information M of ``(H, W)`` float32 [0, 1]; M in [0, H*W]."""
    return shim_log_sum(shim_magnitude(image), delta, lam)


@lru_cache(maxsize=8)
def _sine_weights_cached(num: int, order: float, percentile: float) -> np.ndarray:
    first = int(num * percentile)
    second = num - first
    if first < 2 or second < 1:
        raise HdrvoError(
            f"zhang metric needs an image with more pixels ({num}) for percentile {percentile}"
        )
    weights = np.empty(num, dtype=np.float64)
    weights[:first] = np.sin(np.arange(first) * (math.pi / 2 / (first - 1))) ** order
    weights[first - 1] = 1.0
    steps = np.arange(1, second + 1) * (math.pi / 2 / second)
    weights[first:] = np.sin(math.pi / 2 - steps) ** order
    weights /= weights.sum()
    weights.setflags(write=False)
    return weights


def sine_weights(num: int, order: float = 5.0, percentile: float = 0.7) -> np.ndarray:
    """Zhang's weights for ``num`` ascending-sorted values: float64 ``(num,)``, summing to 1.

    The first ``int(num * percentile)`` weights rise as sin^order from 0 to 1 (reached at
    that index minus one); the rest fall as sin^order to 0 at the last index, following
    ``createSineWeights`` in uzh-rpg/active_camera_exposure_control.
    """
    if not 0.0 < percentile < 1.0:
        raise HdrvoError(f"zhang percentile must be in (0, 1), got {percentile}")
    if not order > 0.0:
        raise HdrvoError(f"zhang order must be > 0, got {order}")
    return _sine_weights_cached(int(num), float(order), float(percentile))


def scharr_squared_norm(image: np.ndarray) -> np.ndarray:
    """``(H, W)`` float32 [0, 1] to the squared Scharr/32 gradient norm, float32 (levels/px)^2."""
    scaled = np.ascontiguousarray(image, dtype=np.float32) * np.float32(255.0 / 32.0)
    gx = cv2.Scharr(scaled, cv2.CV_32F, 1, 0)
    gy = cv2.Scharr(scaled, cv2.CV_32F, 0, 1)
    return gx * gx + gy * gy


def percentile_weighted_sum(
    values: np.ndarray, order: float = 5.0, percentile: float = 0.7
) -> float:
    """Sort ``values`` (any shape) ascending and sum them with :func:`sine_weights` (float64)."""
    ordered = np.sort(np.asarray(values).ravel())
    return float(np.dot(ordered, sine_weights(ordered.size, order, percentile)))


def zhang_gradient_information(
    image: np.ndarray, order: float = 5.0, percentile: float = 0.7
) -> float:
    """Zhang et al. 2017's percentile-weighted squared gradient of ``(H, W)`` float32 [0, 1].

    Units: (gray levels/pixel)^2 (a weighted mean, since the weights sum to 1).
    """
    return percentile_weighted_sum(scharr_squared_norm(image), order, percentile)


@dataclass(frozen=True)
class Metric:
    """A named per-frame metric: ``function(image, **params) -> float`` and its description."""

    name: str
    function: Callable[..., float]
    description: str
    unit: str
    defaults: dict[str, float] = field(default_factory=dict)

    def __call__(self, image: np.ndarray, **params: float) -> float:
        unknown = set(params) - set(self.defaults)
        if unknown:
            raise HdrvoError(f"metric '{self.name}' has no option {', '.join(sorted(unknown))}")
        return self.function(image, **{**self.defaults, **params})


METRICS: dict[str, Metric] = {
    "paper": Metric(
        "paper",
        gradient_information,
        "g(y) = sum of ||grad y||^2, Sobel 3x3 / 8, 0-255 scale",
        "(gray levels/px)^2 summed over pixels",
    ),
    "shim": Metric(
        "shim",
        shim_gradient_information,
        "Shim 2014: sum of log-mapped Sobel magnitudes above delta (5x5 Gaussian blur first)",
        "pixels (each counts 0 to 1)",
        {"delta": 0.06, "lam": 1000.0},
    ),
    "zhang": Metric(
        "zhang",
        zhang_gradient_information,
        "Zhang 2017: sin^k-weighted percentile of sorted ||grad y||^2, Scharr 3x3 / 32",
        "(gray levels/px)^2",
        {"order": 5.0, "percentile": 0.7},
    ),
}


def get_metric(name: str) -> Metric:
    """The metric registered as ``name``; unknown names raise :class:`HdrvoError`."""
    try:
        return METRICS[name]
    except KeyError:
        raise HdrvoError(f"unknown metric '{name}'; choose one of {', '.join(METRICS)}") from None
