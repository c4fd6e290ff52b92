"""tone-net in torch, for training: the same network as :mod:`hdrvo_cli.tone.curve` (which
runs it in NumPy for inference) with differentiable downsampling and curve application."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from .curve import EPS, GAMMA_MAX, GAMMA_MIN, LAYERS, LOW_H, LOW_W, STRIDES

ARCHITECTURE = "tone-net"


class ToneNet(nn.Module):
    """``forward(x)``: ``(B, 1, H, W)`` float32 [0, 1] -> ``(y, grid)`` with ``y``
    ``(B, 1, H, W)`` in (0, 1) and ``grid`` ``(B, 2, LOW_H / 4, LOW_W / 4)`` (beta, gamma).

    ``width``: channels of the first layer (the others use twice as many); about 39k
    parameters at the default 16.
    """

    def __init__(self, width: int = 16) -> None:
        super().__init__()
        self.config = {"width": width}
        c, c2 = width, 2 * width
        channels = {"conv1": (2, c), "conv2": (c, c2), "conv3": (c2, c2), "conv4": (c2, c2),
                    "conv5": (c2, c2)}
        for name, (cin, cout) in channels.items():
            setattr(self, name, nn.Conv2d(cin, cout, 3, stride=STRIDES.get(name, 1), padding=1))
        self.glob = nn.Linear(c2, c2)
        self.head = nn.Conv2d(c2, 2, 1)
        with torch.no_grad():  # start as a mild global curve: gamma ~1.25, sigma ~0.4
            self.head.weight.mul_(0.1)
            self.head.bias.copy_(torch.tensor([1.2, -0.6]))

    def grid(self, low: torch.Tensor) -> torch.Tensor:
        """``(B, 1, LOW_H, LOW_W)`` view -> ``(B, 2, LOW_H / 4, LOW_W / 4)`` coefficients."""
        h = torch.cat([low, torch.log(low + EPS)], 1)
        for name in LAYERS[:4]:
            h = F.relu(getattr(self, name)(h))
        context = self.glob(h.mean(dim=(2, 3)))
        h = F.relu(self.conv5(h) + context[:, :, None, None])
        beta, gamma = self.head(h).float().unbind(1)
        gamma = GAMMA_MIN + (GAMMA_MAX - GAMMA_MIN) * torch.sigmoid(gamma)
        return torch.stack([beta, gamma], 1)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        low = F.adaptive_avg_pool2d(x, (LOW_H, LOW_W))
        grid = self.grid(low)
        up = F.interpolate(grid, size=x.shape[-2:], mode="bilinear", align_corners=False)
        y = torch.sigmoid(up[:, :1] + up[:, 1:] * torch.log(x.float() + EPS))
        return y, grid

    def arrays(self) -> dict[str, np.ndarray]:
        """The parameters as float32 NumPy arrays, keyed as :func:`curve.coefficients` reads."""
        return {k: v.detach().float().cpu().numpy().copy() for k, v in self.state_dict().items()}
