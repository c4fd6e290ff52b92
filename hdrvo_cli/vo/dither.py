"""One-gray-level dithers of a VO input: how near a VO result sits to an edge.

Given the same frames, ORB-SLAM3 gives about the same answer in every trial, so trials do
not show how far a result would move on frames that differ by one rounding step (two
versions of one enhancer whose 8-bit outputs differed by one level on 6 % of the pixels
gave ORB-SLAM3 97 % and 9 % of a row; docs/vo-benchmark.md). A *dither* of a frame moves a
random ``share`` of its pixels by one 8-bit gray level, half of them up and half down: no
more than rounding differently would do. Running VO on a few dithers as well as on the
frames themselves gives a cell a spread that trials cannot.
"""

from __future__ import annotations

import zlib

import numpy as np

from ..imageconv import to_gray, to_uint

SHARE = 0.05


def dither(image: np.ndarray, rng: np.random.Generator, share: float = SHARE) -> np.ndarray:
    """``image`` (H, W) or (H, W, 3) float32 [0, 1] as 8-bit gray with a random ``share`` of
    its pixels one gray level up or down (half each; clipped to 0-255), as (H, W) float32
    [0, 1] on the 8-bit grid."""
    levels = to_uint(to_gray(image), 8).astype(np.float32)
    draw = rng.random(levels.shape, dtype=np.float32)
    step = (draw < share / 2).astype(np.float32) - ((draw >= share / 2) & (draw < share))
    return (np.clip(levels + step, 0.0, 255.0) / 255.0).astype(np.float32)


def dither_rng(sequence: str, draw: int) -> np.random.Generator:
    """The random source of dither ``draw`` (>= 1) of a sequence: it depends on the
    sequence's name and ``draw`` only, so every method of a row gets the same pixels moved,
    and a rerun the same frames."""
    return np.random.default_rng([zlib.crc32(sequence.encode()), draw])
