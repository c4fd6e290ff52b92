"""The unit every source yields and every sink writes, and the natural file-name order."""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np

# file extensions read as images (lower case, with the dot)
IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".pgm", ".ppm", ".bmp")

_DIGITS = re.compile(r"(\d+)")


@dataclass(frozen=True)
class Frame:
    """One camera frame.

    ``image``: float32 in [0, 1], ``(H, W)`` gray or ``(H, W, 3)`` RGB. ``name``: the file name
    a sink writes it under (e.g. ``frame_000010.png``). ``index``: position in the source
    (counting frames skipped as unreadable). ``timestamp``: seconds, or None where the source
    has none. ``bit_depth``: 8 or 16, the depth of the source pixels.
    """

    image: np.ndarray
    name: str
    index: int
    timestamp: float | None = None
    bit_depth: int = 8


def natural_key(name: str) -> tuple:
    """Sort key putting ``frame_2`` before ``frame_10`` (digit runs compare as numbers).

    Text compares case-insensitively; the name itself breaks ties so the order is total.
    """
    parts = _DIGITS.split(name)
    return tuple(int(p) if i % 2 else p.lower() for i, p in enumerate(parts)), name


def is_image_name(name: str) -> bool:
    """True for a visible file name with one of :data:`IMAGE_EXTENSIONS`."""
    return not name.startswith(".") and name.lower().endswith(IMAGE_EXTENSIONS)


def generated_name(index: int, extension: str = ".png") -> str:
    """File name for frame ``index`` of a source without names (video, y4m)."""
    return f"frame_{index:06d}{extension}"
