"""small-cnn and small-lstm: the paper's small gray-to-gray network, optionally recurrent.

Architecture (Gomez-Ojeda et al. 2018, Sec. III-B; widths are ours, the paper gives none):

- encoder: 3 x [5x5 conv -> batch-norm -> ReLU -> 2x2 max-pool], widths ``widths`` (1/8 res);
- small-lstm only: one ConvLSTM layer (3x3 gates, ``lstm_hidden`` channels, default the last
  encoder width) at the 1/8-resolution bottleneck;
- decoder: 3 x [nearest x2 upsampling -> 3x3 conv -> batch-norm (-> ReLU)], widths
  ``widths[1], widths[0], 1`` -- the last block has no ReLU so the 1-channel map it hands to
  the fusion can be signed;
- fusion: 1x1 conv over ``concat(gray input, decoder output)`` then sigmoid (see
  :mod:`hdrvo_cli.nets.base`).

Default widths (8, 16, 32): the issue's budget is 30 ms per 752x480 frame on a 2-core CPU.
That is about 1 GMAC per frame at what such a CPU sustains on these thin convolutions;
(8, 16, 32) costs 0.9 GMAC at 752x480, (16, 32, 64) 3.5 GMAC. Decoder convs are 3x3 rather
than 5x5 because they run at the higher resolutions, where 5x5 would triple their cost.
"""

from __future__ import annotations

from torch import nn

from .base import EnhancementNet, GrayStem
from .convlstm import ConvLSTM

DEFAULT_WIDTHS = (8, 16, 32)


def _conv_bn(cin: int, cout: int, kernel: int, relu: bool = True) -> list[nn.Module]:
    layers: list[nn.Module] = [nn.Conv2d(cin, cout, kernel, padding=kernel // 2, bias=False),
                               nn.BatchNorm2d(cout)]
    return layers + [nn.ReLU(inplace=True)] if relu else layers


class SmallEncoder(nn.Sequential):
    """``(B, 1, H, W)`` -> ``(B, widths[-1], H / 8, W / 8)``: three conv-BN-ReLU-pool blocks."""

    downsampling = 8

    def __init__(self, widths: tuple[int, int, int]) -> None:
        layers: list[nn.Module] = []
        for cin, cout in zip((1, *widths[:-1]), widths, strict=True):
            layers += [*_conv_bn(cin, cout, 5), nn.MaxPool2d(2)]
        super().__init__(*layers)
        self.out_channels = widths[-1]


class SmallDecoder(nn.Sequential):
    """``(B, in_channels, H / 8, W / 8)`` -> ``(B, 1, H, W)``: three upsample-conv-BN blocks."""

    def __init__(self, in_channels: int, widths: tuple[int, int, int]) -> None:
        outs = (widths[1], widths[0], 1)
        layers: list[nn.Module] = []
        for k, (cin, cout) in enumerate(zip((in_channels, *outs[:-1]), outs, strict=True)):
            layers += [nn.Upsample(scale_factor=2, mode="nearest"),
                       *_conv_bn(cin, cout, 3, relu=k < 2)]
        super().__init__(*layers)


def build_small(name: str, *, widths: tuple[int, int, int] | list[int] = DEFAULT_WIDTHS,
                lstm_layers: int = 0, lstm_hidden: int | None = None) -> EnhancementNet:
    """Build small-cnn (``lstm_layers=0``) or small-lstm (``lstm_layers >= 1``).

    ``widths``: the three encoder widths. ``lstm_hidden``: ConvLSTM channels (default
    ``widths[-1]``, so a small-cnn decoder's weights fit a small-lstm).
    """
    widths = tuple(int(c) for c in widths)
    if len(widths) != 3:
        raise ValueError(f"small networks need 3 widths, got {widths}")
    encoder = SmallEncoder(widths)
    bottleneck = None
    dec_in = encoder.out_channels
    config: dict = {"widths": list(widths)}
    if lstm_layers:
        hidden = int(lstm_hidden or encoder.out_channels)
        bottleneck = ConvLSTM(encoder.out_channels, hidden, lstm_layers)
        dec_in = hidden
        config.update(lstm_layers=int(lstm_layers), lstm_hidden=hidden)
    return EnhancementNet(name, config, stem=GrayStem(), encoder=encoder,
                          decoder=SmallDecoder(dec_in, widths), bottleneck=bottleneck,
                          input_mode="gray", normalization="none: gray [0, 1] (RGB input -> "
                          "BT.601 luma)")
