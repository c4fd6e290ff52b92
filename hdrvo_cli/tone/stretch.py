"""tone-net's output stretch for feature VO: ``(H, W)`` float32 [0, 1] in and out.

A frame's tone curves keep its mid-tones at mid-gray and leave the output's range short of
[0, 1]; a FAST corner test compares gray levels against a fixed threshold, so the feature
profile stretches the curved frame linearly to the full range. The ends are order
statistics of a 1-in-``STEP`` x 1-in-``STEP`` sample of the pixels, ``tail`` of them beyond
each end; integer arithmetic picks the same pixel in NumPy and in the ONNX export.
"""

from __future__ import annotations

import numpy as np

STEP = 4  # the sample's stride in both directions
PARTS = 1_000_000  # tail shares are counted in parts per million
MIN_SPAN = 1e-3  # a frame whose ends are closer than this is left as it is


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
