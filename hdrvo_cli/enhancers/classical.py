"""The paper's classical baselines: passthrough, min-max normalization, global and adaptive HE.

All map one grayscale frame ``(H, W)`` float32 in [0, 1] to ``(H, W)`` float32 in [0, 1].
The histogram methods run on the 8-bit image, as VO front-ends apply them
(``cv2.equalizeHist`` in OpenVINS, ``cv2.createCLAHE(3.0, (8, 8))`` in VINS-Mono and
ORB-SLAM3's TUM-VI example), so their output has 256 levels whatever the input depth.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..errors import HdrvoError
from ..imageconv import to_float, to_uint
from .registry import Enhancer


def gray_frame(image: np.ndarray) -> np.ndarray:
    """Check for a ``(H, W)`` frame and return it as float32."""
    if image.ndim != 2:
        raise HdrvoError(f"enhancers take grayscale (H, W) frames, got shape {image.shape}")
    return np.asarray(image, dtype=np.float32)


def global_equalization(image: np.ndarray) -> np.ndarray:
    """``(H, W)`` float32 [0, 1] -> the same after ``cv2.equalizeHist`` of its 8-bit copy
    (256 levels), float32 [0, 1]: G-HE, as ``ghe`` and the direct profile's equalization of
    clipped frames apply it."""
    return to_float(cv2.equalizeHist(to_uint(image, 8)))


class Passthrough(Enhancer):
    """``none``: the frame unchanged (the paper's "original" baseline)."""

    name = "none"

    def __call__(self, image: np.ndarray) -> np.ndarray:
        return gray_frame(image)


class Normalize(Enhancer):
    """``normalize`` (the paper's N): stretch [min, max] of each frame linearly to [0, 1].

    Works in float (no 8-bit step). A constant frame has nothing to stretch and is returned
    unchanged.
    """

    name = "normalize"

    def __call__(self, image: np.ndarray) -> np.ndarray:
        image = gray_frame(image)
        low, high = float(image.min()), float(image.max())
        if high <= low:
            return image.copy()
        return ((image - np.float32(low)) / np.float32(high - low)).astype(np.float32)


class GlobalHE(Enhancer):
    """``ghe`` (the paper's G-HE): ``cv2.equalizeHist`` on the 8-bit frame."""

    name = "ghe"

    def __call__(self, image: np.ndarray) -> np.ndarray:
        return global_equalization(gray_frame(image))


class Clahe(Enhancer):
    """``clahe`` (the paper's A-HE): OpenCV CLAHE on the 8-bit frame.

    ``clip_limit`` (> 0, default 3.0) and ``tiles`` (grid of tiles: an int for a square grid
    or ``(columns, rows)``, default 8x8) are OpenCV's ``clipLimit`` and ``tileGridSize``; the
    defaults are VINS-Mono's and ORB-SLAM3's TUM-VI example's.
    """

    name = "clahe"

    def __init__(self, clip_limit: float = 3.0, tiles: int | tuple[int, int] = 8) -> None:
        grid = (tiles, tiles) if np.ndim(tiles) == 0 else tuple(tiles)
        if len(grid) != 2 or min(grid) < 1:
            raise HdrvoError(f"clahe tiles must be positive, got {tiles}")
        if not clip_limit > 0:
            raise HdrvoError(f"clahe clip limit must be > 0, got {clip_limit}")
        self.clip_limit = float(clip_limit)
        self.tiles = (int(grid[0]), int(grid[1]))
        self._clahe = cv2.createCLAHE(clipLimit=self.clip_limit, tileGridSize=self.tiles)

    def __call__(self, image: np.ndarray) -> np.ndarray:
        return to_float(self._clahe.apply(to_uint(gray_frame(image), 8)))
