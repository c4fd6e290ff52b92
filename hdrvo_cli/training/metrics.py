"""Validation metrics for a training stage: LogRMSE, SSIM to the reference, gradient gain,
and the stage's consistency measure (invariance SSIM or temporal SSIM without structure)."""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

from ..gradstats import GainMeter
from ..nets.base import luma
from ..ssim import ssim
from .losses import log_rmse


def _per_image_log_rmse(y: torch.Tensor, ref: torch.Tensor) -> list[float]:
    return [float(log_rmse(y[i:i + 1], ref[i:i + 1])) for i in range(y.shape[0])]


def _add_gains(meter: GainMeter, y: torch.Tensor, x: torch.Tensor) -> None:
    gray = luma(x)
    for i in range(y.shape[0]):
        meter.add(gray[i, 0].cpu().numpy(), y[i, 0].cpu().numpy())


@torch.no_grad()
def validate(net: nn.Module, batches: list[dict[str, torch.Tensor]], kind: str) -> dict:
    """Mean metrics over validation ``batches`` of ``kind`` pair | triplet | recurrent.

    Batches hold (B, C, H, W) float32 [0, 1] tensors keyed as in the manifest's files. The
    network is called in eval mode, each input separately (recurrent: frame 1 gets frame
    0's state). Keys: ``val_log_rmse``, ``val_ssim`` (output vs reference), ``val_gain``
    (mean per-image gradient-information gain over the input), plus
    ``val_invariance_ssim`` (triplets) or ``val_temporal_ssim`` (recurrent pairs).
    """
    net.eval()
    rows: dict[str, list[float]] = {"val_log_rmse": [], "val_ssim": []}
    gains = GainMeter()
    extra = {"triplet": "val_invariance_ssim", "recurrent": "val_temporal_ssim"}.get(kind)
    if extra:
        rows[extra] = []
    for batch in batches:
        if kind == "pair":
            y, _ = net(batch["input"])
            pairs = [(y, batch["input"], batch["reference"])]
        elif kind == "triplet":
            y1, _ = net(batch["y1"])
            y2, _ = net(batch["y2"])
            pairs = [(y1, batch["y1"], batch["reference"]), (y2, batch["y2"], batch["reference"])]
            rows[extra] += ssim(y1, y2, reduction="none").tolist()
        else:
            y1, state = net(batch["input0"])
            y2, _ = net(batch["input1"], state)
            pairs = [(y1, batch["input0"], batch["reference0"]),
                     (y2, batch["input1"], batch["reference1"])]
            rows[extra] += ssim(y1, y2, structure=False, reduction="none").tolist()
        for y, x, ref in pairs:
            rows["val_log_rmse"] += _per_image_log_rmse(y, ref)
            rows["val_ssim"] += ssim(y, ref, reduction="none").tolist()
            _add_gains(gains, y, x)
    result = {key: float(np.mean(values)) for key, values in rows.items()}
    result["val_gain"] = gains.mean  # None if every input had g = 0
    return result
