"""Training samples for tone-net, made on the fly from well-exposed images.

Each sample is a random crop of a clean image, *captured again* twice by a sensor model in
linear space (as :mod:`hdrvo_cli.degrade` does, but randomized and batched in torch), under
the same or under independent random hard lighting, always with fresh noise: global
exposure from 1/100 to 6x, and on part of the samples a spatially varying exposure (a light
going out around a random point, or a smooth random field), shot and read noise, a random
full well, clipping, a random camera response (gamma 1.8-2.6) and, on half of the samples,
one of the paper's 12 gamma x contrast conditions, then 8-bit quantization.
The target is the clean crop with a fixed local contrast enhancement (CLAHE, clip 2, 4 x 3
tiles): the look that feature VO likes, computed from the *clean* image, so every capture
of a crop shares one target (invariance to lighting is what direct VO needs) and noise is
never part of it.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from ..augment.conditions import CONDITIONS
from ..errors import HdrvoError
from ..imageconv import to_float, to_gray

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".pgm", ".ppm", ".bmp")
CROP = (192, 256)  # (h, w): 4x the network's view, so training sees it exactly
TARGET_CLIP, TARGET_TILES = 2.0, (4, 3)


def collect_images(root: Path, min_side: int = 120) -> list[np.ndarray]:
    """Every image under ``root`` (recursively, sorted) as ``(H, W)`` float32 [0, 1] gray,
    upscaled so that it covers :data:`CROP`; files smaller than ``min_side`` are skipped."""
    images = []
    for path in sorted(p for p in Path(root).rglob("*") if p.suffix.lower() in IMAGE_SUFFIXES):
        raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if raw is None or min(raw.shape[:2]) < min_side:
            continue
        image = to_gray(to_float(raw[..., ::-1] if raw.ndim == 3 else raw))
        scale = max(CROP[0] / image.shape[0], CROP[1] / image.shape[1], 1.0)
        if scale > 1.0:
            size = (math.ceil(image.shape[1] * scale), math.ceil(image.shape[0] * scale))
            image = cv2.resize(image, size, interpolation=cv2.INTER_CUBIC)
        images.append(np.clip(image, 0.0, 1.0).astype(np.float32))
    if not images:
        raise HdrvoError(f"no training images (>= {min_side} px) under {root}")
    return images


TargetLook = tuple[float, tuple[int, int]]  # a target's CLAHE (clip limit, (tiles x, tiles y))
TARGET_LOOK: TargetLook = (TARGET_CLIP, TARGET_TILES)


@functools.cache
def _target_clahe(look: TargetLook) -> cv2.CLAHE:
    return cv2.createCLAHE(*look)


def target(crop: np.ndarray, look: TargetLook = TARGET_LOOK) -> np.ndarray:
    """The training target for a clean ``(h, w)`` float32 [0, 1] crop (see module doc):
    CLAHE at ``look``'s clip limit and tile grid (default :data:`TARGET_LOOK`)."""
    levels = np.rint(crop * 255).astype(np.uint8)
    return _target_clahe(look).apply(levels).astype(np.float32) / 255.0


def random_crops(images: list[np.ndarray], count: int, rng: np.random.Generator) -> np.ndarray:
    """``(count, h, w)`` float32 crops at random scales (1/2 to 1 of the fitting size),
    positions and flips."""
    h, w = CROP
    out = np.empty((count, h, w), np.float32)
    for i in range(count):
        image = images[rng.integers(len(images))]
        fit = min(image.shape[0] / h, image.shape[1] / w)
        scale = rng.uniform(max(1.0, fit / 2.0), fit)  # source pixels per crop pixel
        sh, sw = int(round(h * scale)), int(round(w * scale))
        y, x = rng.integers(image.shape[0] - sh + 1), rng.integers(image.shape[1] - sw + 1)
        crop = cv2.resize(image[y : y + sh, x : x + sw], (w, h), interpolation=cv2.INTER_AREA)
        if rng.random() < 0.5:
            crop = crop[:, ::-1]
        out[i] = crop
    return out


def _smooth_field(count: int, h: int, w: int, gen: torch.Generator) -> torch.Tensor:
    """``(count, 1, h, w)`` smooth random log-exposure offsets (std ~0.7 stops per cell)."""
    cells = torch.randn(count, 1, 3, 4, generator=gen) * 0.5
    return F.interpolate(cells, size=(h, w), mode="bicubic", align_corners=False)


def _light_off(count: int, h: int, w: int, gen: torch.Generator) -> torch.Tensor:
    """``(count, 1, h, w)`` exposure factors of a light gone out near a random point."""
    u = torch.rand(count, 5, generator=gen)
    cy, cx = u[:, 0, None, None] * h, u[:, 1, None, None] * w
    sigma = (0.2 + 0.4 * u[:, 2, None, None]) * max(h, w)
    fraction, ambient = 0.5 + 0.45 * u[:, 3, None, None], u[:, 4, None, None]
    yy = torch.arange(h, dtype=torch.float32)[None, :, None]
    xx = torch.arange(w, dtype=torch.float32)[None, None, :]
    blob = torch.exp(-((yy - cy) ** 2 + (xx - cx) ** 2) / (2 * sigma**2))
    return (1 - fraction * (ambient + (1 - ambient) * blob))[:, None]


@dataclasses.dataclass
class Lighting:
    """Per-sample capture settings, tensors of leading size ``B``: ``exposure`` ``(B, 1, h, w)``
    factors, ``full_well`` and ``read_noise`` (electrons), ``response`` exponent, and the
    paper's condition ``gamma`` / ``contrast`` (1 / 1 where none was drawn)."""

    exposure: torch.Tensor
    full_well: torch.Tensor
    read_noise: torch.Tensor
    response: torch.Tensor
    gamma: torch.Tensor
    contrast: torch.Tensor

    def where(self, mask: torch.Tensor, other: Lighting) -> Lighting:
        """These settings, with ``other``'s where ``mask`` ``(B,)`` is true."""
        def pick(mine: torch.Tensor, theirs: torch.Tensor) -> torch.Tensor:
            return torch.where(mask.view(-1, *[1] * (mine.dim() - 1)), theirs, mine)

        return Lighting(**{f.name: pick(getattr(self, f.name), getattr(other, f.name))
                           for f in dataclasses.fields(self)})

    def cat(self, other: Lighting) -> Lighting:
        """These settings followed by ``other``'s (``B + B'`` samples)."""
        return Lighting(**{f.name: torch.cat([getattr(self, f.name), getattr(other, f.name)])
                           for f in dataclasses.fields(self)})


def random_lighting(b: int, h: int, w: int, gen: torch.Generator) -> Lighting:
    """``b`` random hard capture settings for ``(h, w)`` crops (see the module doc)."""
    u = torch.rand(b, 8, generator=gen)
    log_exposure = math.log(0.01) + (math.log(6.0) - math.log(0.01)) * u[:, 0]
    exposure = torch.exp(log_exposure)[:, None, None, None].expand(b, 1, h, w).clone()
    spatial = u[:, 1]
    off = spatial < 0.3
    field = (spatial >= 0.3) & (spatial < 0.55)
    if off.any():
        exposure[off] *= _light_off(int(off.sum()), h, w, gen)
    if field.any():
        exposure[field] *= torch.exp(_smooth_field(int(field.sum()), h, w, gen))
    gamma, contrast = torch.ones(b), torch.ones(b)
    conditioned = u[:, 5] < 0.5
    if conditioned.any():
        picks = (u[conditioned, 6] * len(CONDITIONS)).long().clamp(max=len(CONDITIONS) - 1)
        gamma[conditioned] = torch.tensor([CONDITIONS[i][0] for i in picks])
        contrast[conditioned] = torch.tensor([CONDITIONS[i][1] for i in picks])
    return Lighting(exposure=exposure,
                    full_well=10 ** (3.0 + u[:, 2]),  # 1,000-10,000 electrons
                    read_noise=1.0 + 5.0 * u[:, 3], response=1.0 / (1.8 + 0.8 * u[:, 4]),
                    gamma=gamma, contrast=contrast)


def capture(clean: torch.Tensor, lighting: Lighting, gen: torch.Generator) -> torch.Tensor:
    """Capture ``(B, 1, h, w)`` clean float32 [0, 1] crops under ``lighting``, with fresh
    noise from ``gen`` -> ``(B, 1, h, w)`` float32 8-bit levels in [0, 1]."""
    def per_sample(t: torch.Tensor) -> torch.Tensor:
        return t[:, None, None, None]

    full_well = per_sample(lighting.full_well)
    electrons = clean.clamp(0, 1) ** 2.2 * lighting.exposure * full_well
    noise = torch.randn(electrons.shape, generator=gen)
    electrons = electrons + noise * torch.sqrt(electrons + per_sample(lighting.read_noise) ** 2)
    value = (electrons / full_well).clamp(0, 1) ** per_sample(lighting.response)
    value = 0.5 + per_sample(lighting.contrast) * (value ** per_sample(lighting.gamma) - 0.5)
    return torch.round(value.clamp(0, 1) * 255.0) / 255.0


def training_batch(
    images: list[np.ndarray], pairs: int, rng: np.random.Generator, gen: torch.Generator,
    looks: tuple[TargetLook, ...] = (TARGET_LOOK,),
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(inputs, targets)``: ``(2 * pairs, 1, h, w)`` captures (two per crop, the second half
    pairing with the first) and ``(pairs, len(looks), h, w)`` targets (one per CLAHE
    look), float32 [0, 1]. The first ``pairs // 2`` pairs are *noise pairs* (the same
    lighting, fresh noise: their difference is the noise the output carries), the others
    *lighting pairs* (independent lighting)."""
    crops = random_crops(images, pairs, rng)
    targets = torch.from_numpy(np.stack([[target(c, look) for look in looks] for c in crops]))
    clean = torch.from_numpy(crops)[:, None]
    h, w = CROP
    first, second = random_lighting(pairs, h, w, gen), random_lighting(pairs, h, w, gen)
    second = second.where(torch.arange(pairs) < pairs // 2, first)
    return capture(torch.cat([clean, clean]), first.cat(second), gen), targets
