"""Inference-only rewrites of a trained network that compute the same function faster.

:func:`inference_copy` returns a deep copy in eval mode with

- every ``Conv2d -> BatchNorm2d`` pair fused into one convolution (BN folded into the
  weights and bias);
- every ``Upsample(nearest, x2) -> Conv2d(3x3, padding 1)`` pair replaced by
  :class:`SubPixelUpConv`, the same arithmetic done at the low resolution: a 3x3 conv with 4x
  the output channels followed by a 2x pixel shuffle. Nearest upsampling repeats each pixel,
  so each of the four output phases sees a fixed 3x3 low-resolution neighbourhood whose
  weights are sums of the original taps; zero padding maps to zero padding, so the result is
  exact (up to float rounding). It skips writing and reading the 4x larger upsampled tensor,
  the most expensive step of small-* at full resolution.

The original module, its parameter names and its weights files are untouched; the copy is for
``hdrvo enhance`` and ``hdrvo export``, not for training.
"""

from __future__ import annotations

import copy

import torch
import torch.nn.functional as F
from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

# _PHASE_TAPS[a][j][t]: weight of original tap t (offset t - 1) in low-res tap j (offset
# j - 1) for output phase a (even a = 0, odd a = 1) of a nearest x2 upsampled signal
_PHASE_TAPS = torch.tensor([[[1.0, 0.0, 0.0], [0.0, 1.0, 1.0], [0.0, 0.0, 0.0]],
                            [[0.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 0.0, 1.0]]])


class SubPixelUpConv(nn.Module):
    """``conv(upsample_nearest_x2(x))`` for a 3x3, padding-1, stride-1 ``conv``, computed as
    ``pixel_shuffle(conv3x3(x, 4 * out_channels), 2)``: ``(B, I, h, w) -> (B, O, 2h, 2w)``."""

    def __init__(self, conv: nn.Conv2d) -> None:
        super().__init__()
        w = conv.weight.detach()
        out_channels, in_channels = w.shape[:2]
        taps = _PHASE_TAPS.to(w)
        kernel = torch.einsum("ajt,oits,bls->oabijl", taps, w, taps)
        self.register_buffer("weight", kernel.reshape(4 * out_channels, in_channels, 3, 3)
                             .contiguous())
        bias = None if conv.bias is None else conv.bias.detach().repeat_interleave(4)
        self.register_buffer("bias", bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.pixel_shuffle(F.conv2d(x, self.weight, self.bias, padding=1), 2)


def _is_nearest_x2(m: nn.Module) -> bool:
    return (isinstance(m, nn.Upsample) and m.mode == "nearest"
            and m.scale_factor in (2, 2.0, (2, 2), (2.0, 2.0)))


def _is_plain_3x3(m: nn.Module) -> bool:
    return (isinstance(m, nn.Conv2d) and m.kernel_size == (3, 3) and m.stride == (1, 1)
            and m.padding == (1, 1) and m.dilation == (1, 1) and m.groups == 1
            and m.padding_mode == "zeros")


def _rewrite(seq: nn.Sequential) -> None:
    layers = list(seq)
    for k in range(len(layers) - 1):
        a, b = layers[k], layers[k + 1]
        if isinstance(a, nn.Conv2d) and isinstance(b, nn.BatchNorm2d):
            layers[k], layers[k + 1] = fuse_conv_bn_eval(a, b), nn.Identity()
    for k in range(len(layers) - 1):
        if _is_nearest_x2(layers[k]) and _is_plain_3x3(layers[k + 1]):
            layers[k], layers[k + 1] = nn.Identity(), SubPixelUpConv(layers[k + 1])
    for k, layer in enumerate(layers):
        seq[k] = layer


def inference_copy(model: nn.Module) -> nn.Module:
    """An eval-mode deep copy of ``model`` with the rewrites above applied to every
    ``nn.Sequential`` inside it; same inputs, same outputs."""
    fast = copy.deepcopy(model).eval()
    for module in list(fast.modules()):
        if isinstance(module, nn.Sequential):
            _rewrite(module)
    return fast
