"""tone-net's global contrast maps after the curve: ``(H, W)`` float32 [0, 1] in and out.

The first two serve a VO that compares gray levels against fixed thresholds.

- :func:`contrast_stretch` (feature VO): a frame's tone curves keep its mid-tones at
  mid-gray and leave the output's range short of [0, 1]; a FAST corner test compares gray
  levels against a fixed threshold, so the feature profile stretches the curved frame
  linearly to the full range. The ends are order statistics of a 1-in-``STEP`` x
  1-in-``STEP`` sample of the pixels, ``tail`` of them beyond each end; integer arithmetic
  picks the same pixel in NumPy and in the ONNX export.
- :func:`flat_gain` (direct VO): DSO tracks pixels whose gradient exceeds the median of
  their block by a fixed margin (``setting_minGradHistAdd``, 7 gray levels), so on a frame
  without one strong edge (a bare wall after the direct profile's denoising) it finds
  almost none. Where the frame's :func:`strong_gradient` is below ``min_gradient``, its
  contrast about its mean is multiplied up to :data:`MAX_GAIN`: one affine map per frame,
  which DSO's brightness model absorbs.
- :func:`clip_equalize` (direct VO): where a light comes on and most of the frame clips at
  white, the curves map the clipped area to mid-gray and compress what is left of the
  scene; global histogram equalization (G-HE) spreads that rest over the range below the
  clipped mass, which keeps DSO through the switch. The curved frame is blended towards its
  G-HE by the frame's :func:`clipped_share`: not at all up to ``start``, wholly from
  ``start + EQUALIZE_SPAN``.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..enhancers.classical import global_equalization

STEP = 4  # the sample's stride in both directions
PARTS = 1_000_000  # tail shares are counted in parts per million
MIN_SPAN = 1e-3  # a frame whose ends are closer than this is left as it is
MAX_GAIN = 2.0  # the most contrast gain that flat_gain gives
STRONG = 0.01  # strong_gradient: the share of the sampled gradients at or above it
CLIPPED = 253.5 / 255.0  # clipped_share: a pixel at 254 or 255 of 255 is clipped
EQUALIZE_SPAN = 0.3  # clip_equalize: the rise of the clipped share from no G-HE to all of it


def tail_rank(samples: int, tail: float) -> int:
    """The 0-based rank of the low end among ``samples`` sorted values (``samples - 1 -``
    it for the high end): ``floor(samples * tail)``, in whole parts per million."""
    return samples * round(tail * PARTS) // PARTS


def contrast_stretch(image: np.ndarray, tail: float) -> np.ndarray:
    """``image`` ``(H, W)`` float32 [0, 1] mapped linearly so that the sample's values at
    rank :func:`tail_rank` from each end go to 0 and 1, clipped to [0, 1]; ``image`` itself
    where those are closer than :data:`MIN_SPAN`."""
    sample = image[::STEP, ::STEP].ravel()
    k = tail_rank(sample.size, tail)
    low, high = np.partition(sample, (k, sample.size - 1 - k))[[k, sample.size - 1 - k]]
    span = high - low
    if span < MIN_SPAN:
        return image
    stretched = (image - low) * np.float32(1.0 / span)
    return np.clip(stretched, 0.0, 1.0, out=stretched)


def strong_gradient(image: np.ndarray) -> float:
    """The gradient magnitude (DSO's: central differences, ``sqrt(gx**2 + gy**2)``, same
    units as ``image`` ``(H, W)`` float32 [0, 1]) that :data:`STRONG` of the pixels of a
    1-in-``STEP`` x 1-in-``STEP`` grid reach (by rank, as :func:`tail_rank`); 0 for a
    frame smaller than 3 x 3."""
    gx = image[1:-1:STEP, 2::STEP] - image[1:-1:STEP, :-2:STEP]
    gy = image[2::STEP, 1:-1:STEP] - image[:-2:STEP, 1:-1:STEP]
    magnitude = np.sqrt(gx * gx + gy * gy).ravel()
    if magnitude.size == 0:
        return 0.0
    rank = magnitude.size - 1 - tail_rank(magnitude.size, STRONG)
    return float(np.partition(magnitude, rank)[rank]) / 2.0


def flat_gain(image: np.ndarray, min_gradient: float) -> np.ndarray:
    """``image`` ``(H, W)`` float32 [0, 1] with its contrast about its mean multiplied by
    ``min_gradient / strong_gradient(image)``, clipped to [1, :data:`MAX_GAIN`], and the
    result to [0, 1]; ``image`` itself where its strong gradient reaches ``min_gradient``."""
    gain = min(max(min_gradient / max(strong_gradient(image), 1e-9), 1.0), MAX_GAIN)
    if gain == 1.0:
        return image
    mean = np.float32(image.mean())
    out = (image - mean) * np.float32(gain)
    out += mean
    return np.clip(out, 0.0, 1.0, out=out)


def clipped_share(image: np.ndarray) -> float:
    """The share of ``image``'s pixels (``(H, W)`` float32 [0, 1]) at or above
    :data:`CLIPPED`."""
    return float(np.count_nonzero(image >= CLIPPED)) / max(image.size, 1)


def clip_equalize(image: np.ndarray, clipped: float, start: float) -> np.ndarray:
    """``image`` ``(H, W)`` float32 [0, 1] blended towards its global histogram
    equalization (:func:`~hdrvo_cli.enhancers.classical.global_equalization`, as ``-m
    ghe``) with the weight ``(clipped - start) / EQUALIZE_SPAN`` clipped to [0, 1]
    (``clipped``: the input frame's :func:`clipped_share`); ``image`` itself where the weight
    is 0."""
    weight = min(max((clipped - start) / EQUALIZE_SPAN, 0.0), 1.0)
    if weight == 0.0:
        return image
    equalized = global_equalization(image)
    return cv2.addWeighted(image, 1.0 - weight, equalized, weight, 0.0)  # one pass
