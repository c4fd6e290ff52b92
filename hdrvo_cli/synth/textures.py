"""Textures: photographs shipped inside scikit-image plus procedural patterns.

A texture is named by a JSON-serializable spec, e.g. ``{"kind": "photo", "name": "camera"}``
or ``{"kind": "checker", "seed": 7}``; ``make_texture(spec)`` rebuilds it deterministically.
Photos are split once and for all between training and test scenes (held-out split).
"""

from __future__ import annotations

import functools

import cv2
import numpy as np

from ..errors import HdrvoError
from ..imageconv import to_float

# skimage.data images that load offline (no pooch download). ``cat`` is ``chelsea`` again and
# is left out so the same photo cannot land on both sides of the split.
PHOTOS = {
    "train": (
        "camera", "astronaut", "rocket", "grass", "gravel", "coins", "moon", "page", "horse",
        "hubble_deep_field", "immunohistochemistry", "retina", "colorwheel", "cell", "logo",
        "shepp_logan_phantom",
    ),
    "test": ("coffee", "chelsea", "brick", "text", "clock"),
}
PROCEDURAL = ("noise", "checker", "stripes", "blocks")
SIZE = 256  # textures are at most SIZE x SIZE pixels


@functools.lru_cache(maxsize=64)
def _photo(name: str) -> np.ndarray:
    import skimage.data

    loader = getattr(skimage.data, name, None)
    if loader is None:
        raise HdrvoError(f"scikit-image has no data image {name!r}")
    try:
        image = np.asarray(loader())
    except Exception as exc:  # skimage raises various errors for images that need a download
        raise HdrvoError(f"scikit-image data image {name!r} is not available offline") from exc
    if image.dtype == bool:
        image = image.astype(np.float32)
    image = to_float(image) if image.dtype != np.float64 else np.clip(image, 0, 1)
    image = image.astype(np.float32)
    if image.ndim == 2:
        image = np.repeat(image[:, :, None], 3, axis=2)
    image = image[:, :, :3]
    scale = SIZE / max(image.shape[:2])
    if scale < 1:
        size = (max(1, round(image.shape[1] * scale)), max(1, round(image.shape[0] * scale)))
        image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(image)


def _colors(rng: np.random.Generator, n: int) -> np.ndarray:
    base = rng.uniform(0.05, 0.95, size=(n, 1))
    tint = rng.uniform(-0.15, 0.15, size=(n, 3))
    return np.clip(base + tint, 0.02, 0.98).astype(np.float32)


def _procedural(kind: str, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:SIZE, 0:SIZE].astype(np.float32)
    if kind == "noise":  # multi-octave value noise
        acc = np.zeros((SIZE, SIZE), np.float32)
        for octave in range(1, 6):
            cells = 2 ** (octave + 1)
            grid = rng.random((cells, cells)).astype(np.float32)
            acc += cv2.resize(grid, (SIZE, SIZE), interpolation=cv2.INTER_CUBIC) / octave
        acc = (acc - acc.min()) / max(float(acc.max() - acc.min()), 1e-6)
        c = _colors(rng, 2)
        return c[0] + acc[:, :, None] * (c[1] - c[0])
    if kind == "checker":
        period = int(rng.integers(8, 64))
        mask = ((xx // period + yy // period) % 2).astype(np.float32)
    elif kind == "stripes":
        angle = rng.uniform(0, np.pi)
        period = rng.uniform(6, 40)
        phase = xx * np.cos(angle) + yy * np.sin(angle)
        mask = (np.sin(2 * np.pi * phase / period) > 0).astype(np.float32)
    elif kind == "blocks":  # random rectangles, like shelves or tiles
        mask = np.zeros((SIZE, SIZE), np.float32)
        for _ in range(int(rng.integers(10, 40))):
            x0, y0 = rng.integers(0, SIZE, 2)
            w, h = rng.integers(8, 96, 2)
            mask[y0 : y0 + h, x0 : x0 + w] = rng.random()
    else:
        raise HdrvoError(f"unknown procedural texture {kind!r}; use one of {PROCEDURAL}")
    c = _colors(rng, 2)
    return (c[0] + mask[:, :, None] * (c[1] - c[0])).astype(np.float32)


def make_texture(spec: dict) -> np.ndarray:
    """``(S, S', 3)`` float32 sRGB-encoded reflectance texture in [0, 1] for a texture spec."""
    kind = spec.get("kind")
    if kind == "photo":
        return _photo(spec["name"])
    if kind == "flat":
        return np.ones((4, 4, 3), np.float32) * np.asarray(spec["color"], np.float32)
    return _procedural(kind, int(spec["seed"]))


def random_texture(rng: np.random.Generator, split: str, photo_share: float = 0.5) -> dict:
    """A random texture spec from ``split``'s photos (``photo_share`` of the time) or patterns.

    Procedural seeds are drawn from disjoint ranges per split (train < 2^30 <= test).
    """
    if split not in PHOTOS:
        raise HdrvoError(f"split must be 'train' or 'test', not {split!r}")
    if rng.random() < photo_share:
        return {"kind": "photo", "name": str(rng.choice(PHOTOS[split]))}
    offset = 0 if split == "train" else 2**30
    return {"kind": str(rng.choice(PROCEDURAL)), "seed": int(offset + rng.integers(0, 2**30))}


def srgb_to_linear(image: np.ndarray) -> np.ndarray:
    """sRGB-encoded ``(..., 3)`` float32 [0, 1] to linear float32 [0, 1]."""
    image = np.asarray(image, np.float32)
    return np.where(image <= 0.04045, image / 12.92, ((image + 0.055) / 1.055) ** 2.4).astype(
        np.float32
    )
