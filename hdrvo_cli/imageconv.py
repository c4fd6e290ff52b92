"""Conversions between file pixel formats and the library convention (float32 in [0, 1])."""

from __future__ import annotations

import cv2
import numpy as np

from .errors import HdrvoError


def to_float(image: np.ndarray) -> np.ndarray:
    """Integer or float pixels to float32 in [0, 1].

    uint8 is divided by 255, uint16 by 65535 (full range kept); float input is clipped to [0, 1].
    Shape is unchanged: ``(H, W)`` or ``(H, W, C)``.
    """
    if image.dtype == np.uint8:
        return image.astype(np.float32) / np.float32(255.0)
    if image.dtype == np.uint16:
        return image.astype(np.float32) / np.float32(65535.0)
    if np.issubdtype(image.dtype, np.floating):
        return np.clip(image, 0.0, 1.0).astype(np.float32, copy=False)
    raise HdrvoError(f"unsupported pixel type {image.dtype}")


def to_gray(image: np.ndarray) -> np.ndarray:
    """``(H, W)`` or ``(H, W, 3|4)`` RGB(A) float32 in [0, 1] to ``(H, W)`` BT.601 luma.

    Uses OpenCV's ``COLOR_RGB2GRAY`` (Y = 0.299 R + 0.587 G + 0.114 B), the conversion VO
    front-ends (ORB-SLAM, DSO via OpenCV readers) apply.
    """
    if image.ndim == 2:
        return image
    if image.ndim == 3 and image.shape[2] == 1:
        return image[:, :, 0]
    if image.ndim == 3 and image.shape[2] == 4:
        image = image[:, :, :3]
    if image.ndim != 3 or image.shape[2] != 3:
        raise HdrvoError(f"unsupported image shape {image.shape}")
    return cv2.cvtColor(np.ascontiguousarray(image, dtype=np.float32), cv2.COLOR_RGB2GRAY)


def to_uint(image: np.ndarray, bit_depth: int = 8) -> np.ndarray:
    """float32 in [0, 1] to uint8 (``bit_depth=8``) or uint16 (``bit_depth=16``): scaled,
    rounded half to even, values outside [0, 1] clipped (a float32 NaN becomes the top level);
    same shape."""
    if bit_depth not in (8, 16):
        raise HdrvoError(f"bit depth must be 8 or 16, not {bit_depth}")
    peak = 255.0 if bit_depth == 8 else 65535.0
    if (image.dtype == np.float32 and image.size and image.flags.c_contiguous
            and (image.ndim == 2 or (image.ndim == 3 and 2 <= image.shape[2] <= 4))):
        # one pass (half the time of NumPy's four): OpenCV scales, rounds half to even and
        # saturates, as np.rint and np.clip do
        depth = cv2.CV_8U if bit_depth == 8 else cv2.CV_16U
        return cv2.multiply(image, (peak,) * 4, dtype=depth)
    dtype = np.uint8 if bit_depth == 8 else np.uint16
    return np.rint(np.clip(image, 0.0, 1.0) * peak).astype(dtype)
