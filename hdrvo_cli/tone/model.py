"""tone-net in torch, for training: the same network as :mod:`hdrvo_cli.tone.forward` (which
runs it through OpenCV's DNN module for inference) with differentiable downsampling and
curve application."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from .curve import (
    EPS_MAX,
    EPS_MIN,
    GAIN_MAX,
    GAIN_MIN,
    GAMMA_MAX,
    GAMMA_MIN,
    KEY,
    KEY_DELTA,
    LAYERS,
    LOW_H,
    LOW_W,
    NOISE_FLOOR,
    NOISE_KERNEL,
    NOISE_SCALE,
    PADDINGS,
    STRIDES,
    VIEW_CHANNELS,
    VIEW_EPS,
    layer_channels,
)

ARCHITECTURE = "tone-net"


def apply_grid(x: torch.Tensor, grid: torch.Tensor) -> torch.Tensor:
    """``(B, 1, H, W)`` frames and ``(B, 3, h, w)`` grids -> ``(B, 1, H, W)`` in (0, 1): the
    curves upsampled bilinearly and applied per pixel (as :func:`curve.apply_curve`)."""
    up = F.interpolate(grid, size=x.shape[-2:], mode="bilinear", align_corners=False)
    return torch.sigmoid(up[:, :1] + up[:, 1:2] * torch.log(x.float() + up[:, 2:]))


class ToneNet(nn.Module):
    """``forward(x, tolerance)``: ``(B, 1, H, W)`` float32 [0, 1] -> ``(y, grid)`` with ``y``
    ``(B, 1, H, W)`` in (0, 1) and ``grid`` ``(B, 3, LOW_H / 4, LOW_W / 4)`` (beta, gamma,
    eps).

    ``width``: channels of the first layer (the others use twice as many); 33,987
    parameters at the default 16 (34,131 with profiles). ``profiles``: the network also sees
    a noise tolerance ``tolerance`` ``(B,)`` in [0, 1] (0: as little noise as possible, for
    direct VO; 1: more contrast at the price of noise, for feature VO) as a constant fourth
    view channel. ``normalized``: the frame is first scaled by its exposure gain
    (:meth:`exposure`, as :func:`curve.exposure_gain`), so the curves see every exposure of a
    noise-free scene alike; the curve applies to the scaled frame. ``padding``: how the
    3x3 convolutions see past the view's edge (:data:`curve.PADDINGS`): ``reflect`` gives a
    uniform frame one curve everywhere, ``zeros`` (the first networks) curves the border
    cells differently, an image-fixed pattern.
    """

    def __init__(self, width: int = 16, profiles: bool = False, normalized: bool = False,
                 padding: str = "zeros") -> None:
        super().__init__()
        if padding not in PADDINGS:
            raise ValueError(f"padding must be one of {PADDINGS}, got {padding!r}")
        self.config = {"width": width, "profiles": profiles, "normalized": normalized,
                       "padding": padding}
        channels = layer_channels(width, VIEW_CHANNELS + profiles)
        for name in LAYERS[:-1]:
            setattr(self, name, nn.Conv2d(*channels[name], 3, stride=STRIDES.get(name, 1),
                                          padding=1, padding_mode=padding))
        self.glob = nn.Linear(*channels["glob"])
        self.head = nn.Conv2d(*channels["head"], 1)
        with torch.no_grad():  # start as a mild global curve: gamma ~1.25, sigma ~0.4, eps 0.03
            self.head.weight.mul_(0.1)
            self.head.bias.copy_(torch.tensor([1.2, -0.6, -2.17]))

    def exposure(self, x: torch.Tensor) -> torch.Tensor:
        """``(B, 1, H, W)`` frames -> ``(B, 1, 1, 1)`` gains: ``KEY`` over the view's
        log-average brightness, clamped (all 1 for a network without normalization)."""
        if not self.config["normalized"]:
            return torch.ones(x.shape[0], 1, 1, 1, dtype=x.dtype)
        low = F.adaptive_avg_pool2d(x.detach(), (LOW_H, LOW_W))
        level = torch.log(low + KEY_DELTA).mean(dim=(1, 2, 3), keepdim=True).exp()
        return (KEY / level).clamp(GAIN_MIN, GAIN_MAX)

    def scaled(self, x: torch.Tensor) -> torch.Tensor:
        """``x`` times its :meth:`exposure` gain (``x`` itself without normalization)."""
        return x * self.exposure(x) if self.config["normalized"] else x

    def view(self, x: torch.Tensor, tolerance: torch.Tensor | None = None) -> torch.Tensor:
        """``(B, 1, H, W)`` frames (already scaled by :meth:`exposure`) -> ``(B, 3, LOW_H,
        LOW_W)`` view, as :func:`curve.low_view` (equal where ``H, W`` are multiples of
        ``LOW_H, LOW_W``), plus the ``(B,)`` ``tolerance`` as a constant fourth channel where
        the network has profiles."""
        low = F.adaptive_avg_pool2d(x, (LOW_H, LOW_W))
        kernel = torch.from_numpy(NOISE_KERNEL)[None, None].to(x.dtype)
        response = F.conv2d(F.pad(x, (1, 1, 1, 1), mode="reflect"), kernel).abs()
        noise = F.adaptive_avg_pool2d(response, (LOW_H, LOW_W)) * NOISE_SCALE
        parts = [low, torch.log(low + VIEW_EPS), torch.log(noise + NOISE_FLOOR)]
        if self.config["profiles"]:
            if tolerance is None:
                raise ValueError("this tone-net has profiles: give a tolerance per frame")
            parts.append(tolerance.to(x.dtype)[:, None, None, None].expand_as(low))
        return torch.cat(parts, 1)

    def features(self, view: torch.Tensor) -> torch.Tensor:
        """``(B, 3, LOW_H, LOW_W)`` view -> ``(B, 2 width, LOW_H / 4, LOW_W / 4)``: what the
        1x1 head reads (the convolutions and the global context)."""
        h = view
        for name in LAYERS[:4]:
            h = F.relu(getattr(self, name)(h))
        context = self.glob(h.mean(dim=(2, 3)))
        return F.relu(self.conv5(h) + context[:, :, None, None])

    def grid(self, view: torch.Tensor) -> torch.Tensor:
        """``(B, 3, LOW_H, LOW_W)`` view -> ``(B, 3, LOW_H / 4, LOW_W / 4)`` coefficients."""
        beta, gamma, eps = self.head(self.features(view)).float().unbind(1)
        gamma = GAMMA_MIN + (GAMMA_MAX - GAMMA_MIN) * torch.sigmoid(gamma)
        eps = EPS_MIN + (EPS_MAX - EPS_MIN) * torch.sigmoid(eps)
        return torch.stack([beta, gamma, eps], 1)

    def forward(self, x: torch.Tensor, tolerance: torch.Tensor | None = None
                ) -> tuple[torch.Tensor, torch.Tensor]:
        x = self.scaled(x)
        grid = self.grid(self.view(x, tolerance))
        return apply_grid(x, grid), grid

    def arrays(self) -> dict[str, np.ndarray]:
        """The parameters as float32 NumPy arrays, keyed as :class:`forward.ToneForward` reads."""
        return {k: v.detach().float().cpu().numpy().copy() for k, v in self.state_dict().items()}


class ToneEnsemble(nn.Module):
    """Networks whose grids are averaged (:class:`hdrvo_cli.tone.enhancer.ToneEnhancer` with
    several members, in torch): ``forward(x, tolerance)`` as :class:`ToneNet`'s."""

    def __init__(self, members: list[ToneNet]) -> None:
        super().__init__()
        if len({member.config["normalized"] for member in members}) > 1:
            raise ValueError("ensemble members differ in exposure normalization")
        self.members = nn.ModuleList(members)

    def forward(self, x: torch.Tensor, tolerance: torch.Tensor | None = None
                ) -> tuple[torch.Tensor, torch.Tensor]:
        x = self.members[0].scaled(x)
        view = self.members[0].view(x, tolerance)
        grid = torch.stack([member.grid(view) for member in self.members]).mean(0)
        return apply_grid(x, grid), grid
