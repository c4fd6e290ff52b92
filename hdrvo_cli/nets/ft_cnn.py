"""ft-cnn and ft-lstm: the VGG19 encoder-decoder of Mancini et al., fine-tuned for enhancement.

Architecture (Gomez-Ojeda et al. 2018 Sec. III-B after Mancini et al. RA-L 2017; decoder as in
their public J-MOD2 code, ``models/DepthFCNModel.py``):

- stem: RGB in [0, 1] (a gray input is replicated to 3 channels) normalized with the ImageNet
  mean (0.485, 0.456, 0.406) and std (0.229, 0.224, 0.225), torchvision's convention;
- encoder: VGG19's 16 conv layers conv1_1 .. conv5_4 with their ReLUs and the first four
  max-pools, stored as ``encoder.features`` with torchvision's ``vgg19().features`` indices
  (``features.0`` .. ``features.34``; the fifth pool, index 36, is dropped), output 512
  channels at 1/16 resolution. ``init_vgg19=FILE`` loads a torchvision ``vgg19-*.pth`` state
  dict (nothing is downloaded) and then freezes the first 8 conv layers (conv1_1 .. conv3_4),
  as in the paper;
- ft-lstm only: two ConvLSTM layers (3x3 gates, 256 channels) at the 1/16 bottleneck. The
  paper's LSTM layers were fully connected over a flattened 752x480 feature map, binding the
  network to that size; convolutional cells keep the model resolution independent and cut
  the parameter count, at the price of a local (3x3 per layer) rather than global temporal
  receptive field. 256 hidden channels keep the two cells at 12 M parameters (512 would
  cost 38 M, more than the rest of the network); the recurrent stage can start from a trained
  ft-cnn (encoder and all of the decoder but its first deconv fit; with ``lstm_hidden=512``
  the whole decoder fits);
- decoder: 4 x [ConvTranspose2d(4x4, stride 2, padding 1) -> per-channel PReLU] with 128,
  64, 32, 16 channels back to full resolution, then a 5x5 conv to 1 channel;
- fusion with the luma of the input (1x1 conv, sigmoid), see :mod:`hdrvo_cli.nets.base`.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import torch
from torch import nn

from ..errors import HdrvoError
from .base import EnhancementNet
from .convlstm import ConvLSTM

IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
# torchvision's VGG19 "E" configuration; "M" is a 2x2 max-pool. The last pool is dropped.
VGG19_CFG = (64, 64, "M", 128, 128, "M", 256, 256, 256, 256, "M",
             512, 512, 512, 512, "M", 512, 512, 512, 512)
FROZEN_WITH_IMAGENET = 8
DECODER_WIDTHS = (128, 64, 32, 16)
FT_LSTM_HIDDEN = 256


class ImageNetStem(nn.Module):
    """``(B, 1|3, H, W)`` [0, 1] -> ``(B, 3, H, W)`` ImageNet-normalized RGB (gray replicated)."""

    def __init__(self) -> None:
        super().__init__()
        self.register_buffer("mean", torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1),
                             persistent=False)
        self.register_buffer("std", torch.tensor(IMAGENET_STD).view(1, 3, 1, 1),
                             persistent=False)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.shape[1] == 1:
            x = x.expand(-1, 3, -1, -1)
        return (x - self.mean) / self.std


class VGG19Encoder(nn.Module):
    """``(B, 3, H, W)`` normalized RGB -> ``(B, 512, H / 16, W / 16)``; torchvision layer names."""

    downsampling = 16
    out_channels = 512

    def __init__(self) -> None:
        super().__init__()
        layers: list[nn.Module] = []
        cin = 3
        for v in VGG19_CFG:
            if v == "M":
                layers.append(nn.MaxPool2d(kernel_size=2, stride=2))
            else:
                layers += [nn.Conv2d(cin, v, kernel_size=3, padding=1), nn.ReLU(inplace=True)]
                cin = v
        self.features = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.features(x)

    def conv_layers(self) -> list[nn.Conv2d]:
        """The 16 conv layers, conv1_1 first."""
        return [m for m in self.features if isinstance(m, nn.Conv2d)]

    def freeze(self, count: int) -> None:
        """Stop gradients through the first ``count`` conv layers (and only those)."""
        for k, conv in enumerate(self.conv_layers()):
            conv.requires_grad_(k >= count)

    def load_torchvision(self, path: str | Path) -> None:
        """Load the ``features.*`` tensors of a torchvision VGG19 state dict file (``.pth``)."""
        try:
            state = torch.load(path, map_location="cpu", weights_only=True)
        except (OSError, RuntimeError, ValueError, EOFError, pickle.UnpicklingError) as exc:
            raise HdrvoError(f"cannot read VGG19 weights {path}: {exc}") from None
        if isinstance(state, dict) and "state_dict" in state:
            state = state["state_dict"]
        features = {k: v for k, v in state.items() if k.startswith("features.")}
        own = self.state_dict()
        if set(features) != set(own):
            missing = sorted(set(own) - set(features))[:3]
            raise HdrvoError(f"{path} is not a torchvision VGG19 state dict "
                             f"(missing e.g. {', '.join(missing) or '-'})")
        for key, tensor in features.items():
            if tensor.shape != own[key].shape:
                raise HdrvoError(f"{path}: {key} has shape {tuple(tensor.shape)}, VGG19 needs "
                                 f"{tuple(own[key].shape)}")
        self.load_state_dict(features)


class DeconvDecoder(nn.Sequential):
    """``(B, in_channels, H / 16, W / 16)`` -> ``(B, 1, H, W)``: 4 x (deconv + PReLU), 5x5 conv."""

    def __init__(self, in_channels: int) -> None:
        layers: list[nn.Module] = []
        cin = in_channels
        for cout in DECODER_WIDTHS:
            layers += [nn.ConvTranspose2d(cin, cout, kernel_size=4, stride=2, padding=1),
                       nn.PReLU(cout)]
            cin = cout
        layers.append(nn.Conv2d(cin, 1, kernel_size=5, padding=2))
        super().__init__(*layers)


def build_ft(name: str, *, init_vgg19: str | Path | None = None, frozen_convs: int | None = None,
             lstm_layers: int = 0, lstm_hidden: int | None = None) -> EnhancementNet:
    """Build ft-cnn (``lstm_layers=0``) or ft-lstm (``lstm_layers=2``).

    ``init_vgg19``: torchvision VGG19 ``.pth`` to initialize the encoder from; then
    ``frozen_convs`` defaults to 8 (else 0). ``lstm_hidden`` defaults to 256.
    The path is not part of ``model.config`` (a trained file does not need it); it is kept as
    ``model.init_source`` for the model card.
    """
    encoder = VGG19Encoder()
    if init_vgg19 is not None:
        encoder.load_torchvision(init_vgg19)
    if frozen_convs is None:
        frozen_convs = FROZEN_WITH_IMAGENET if init_vgg19 is not None else 0
    encoder.freeze(int(frozen_convs))
    config: dict = {"frozen_convs": int(frozen_convs)}
    bottleneck = None
    dec_in = encoder.out_channels
    if lstm_layers:
        hidden = int(lstm_hidden or FT_LSTM_HIDDEN)
        bottleneck = ConvLSTM(encoder.out_channels, hidden, lstm_layers)
        dec_in = hidden
        config.update(lstm_layers=int(lstm_layers), lstm_hidden=hidden)
    model = EnhancementNet(name, config, stem=ImageNetStem(), encoder=encoder,
                           decoder=DeconvDecoder(dec_in), bottleneck=bottleneck,
                           input_mode="rgb", normalization="ImageNet mean/std on RGB [0, 1] "
                           f"(mean {IMAGENET_MEAN}, std {IMAGENET_STD}; gray replicated)")
    model.init_source = None if init_vgg19 is None else str(init_vgg19)
    return model
