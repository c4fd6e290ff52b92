"""Atomic PNG and JSON writing for generated data."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..frames.atomic import atomic_write
from ..frames.codec import encode_image


def write_png(path: Path, image: np.ndarray, bit_depth: int = 8) -> None:
    """Write ``(H, W)`` gray or ``(H, W, 3)`` RGB float32 [0, 1] as a PNG, atomically."""
    atomic_write(Path(path), encode_image(image, ".png", bit_depth))


def write_json(path: Path, payload) -> None:
    """Write ``payload`` as indented JSON, atomically."""
    atomic_write(Path(path), (json.dumps(payload, indent=1) + "\n").encode())
