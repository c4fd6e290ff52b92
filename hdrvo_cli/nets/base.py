"""The skeleton all enhancement networks share: stem, encoder, optional ConvLSTM, decoder, fusion.

Every network maps a ``(B, C, H, W)`` float32 batch in [0, 1] (C = 1 gray or 3 RGB) to a
``(B, 1, H, W)`` gray image in (0, 1). Inside, the stem's output is reflect-padded on the
bottom/right to a multiple of 16 (so any H, W >= 16 works), run through
encoder -> [recurrent bottleneck] -> decoder, cropped back to H x W and fused with the gray
input by a 1x1 convolution over ``concat(gray, decoder_output)`` (the paper's fusion step).

The output is ``sigmoid(fusion)``: strictly inside (0, 1) for finite logits, which the
LogRMSE training loss needs (it takes the log of the output); losses should still add a small
epsilon because float32 sigmoid saturates to exactly 0 / 1 for logits beyond about +-88 / +-17.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from ..errors import HdrvoError

MULTIPLE = 16  # the deepest encoders downsample by 16 (VGG19 without its last pool)
MIN_SIZE = 16  # reflect padding of up to 15 pixels needs at least 16 pixels per side

# ITU-R BT.601 luma, the weights of hdrvo_cli.imageconv.to_gray (OpenCV COLOR_RGB2GRAY)
_LUMA = (0.299, 0.587, 0.114)

State = tuple[torch.Tensor, ...]


def luma(x: torch.Tensor) -> torch.Tensor:
    """``(B, 3, H, W)`` RGB [0, 1] to ``(B, 1, H, W)`` BT.601 luma; ``(B, 1, H, W)`` unchanged."""
    if x.shape[1] == 1:
        return x
    return _LUMA[0] * x[:, 0:1] + _LUMA[1] * x[:, 1:2] + _LUMA[2] * x[:, 2:3]


def pad_to_multiple(x: torch.Tensor, multiple: int = MULTIPLE) -> torch.Tensor:
    """Reflect-pad ``(B, C, H, W)`` bottom/right so H and W become multiples of ``multiple``.

    The pad amounts are computed from the tensor's shape so traced/exported graphs stay
    dynamic in H and W.
    """
    h, w = x.shape[-2], x.shape[-1]
    pad_h, pad_w = (multiple - h % multiple) % multiple, (multiple - w % multiple) % multiple
    return F.pad(x, (0, pad_w, 0, pad_h), mode="reflect")


class GrayStem(nn.Module):
    """Network input for the gray networks: ``(B, 1|3, H, W)`` [0, 1] -> ``(B, 1, H, W)`` luma."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return luma(x)


class Fusion(nn.Module):
    """The paper's fusion: 1x1 conv over ``concat(gray, decoded)`` (2 channels) then sigmoid.

    ``gray`` and ``decoded`` are ``(B, 1, H, W)``; the result is ``(B, 1, H, W)`` in (0, 1).
    """

    def __init__(self) -> None:
        super().__init__()
        self.conv = nn.Conv2d(2, 1, kernel_size=1)

    def forward(self, gray: torch.Tensor, decoded: torch.Tensor) -> torch.Tensor:
        return torch.sigmoid(self.conv(torch.cat([gray, decoded], dim=1)))


class EnhancementNet(nn.Module):
    """stem -> pad -> encoder -> [ConvLSTM bottleneck] -> decoder -> crop -> fusion with gray.

    ``forward(x, state=None) -> (y, new_state)``: ``x`` is ``(B, C, H, W)`` float32 [0, 1]
    with C in {1, 3} and H, W >= 16; ``y`` is ``(B, 1, H, W)`` in (0, 1). For recurrent
    networks ``state`` is None (zeros, see :meth:`initial_state`) or the tuple returned by the
    previous call, ``(h_1, c_1, ..., h_L, c_L)``; non-recurrent networks ignore ``state`` and
    return ``new_state = None``.

    Attributes: ``name`` (registry name), ``recurrent`` (bool), ``config`` (the keyword
    arguments that rebuild it via :func:`hdrvo_cli.nets.build_network`), ``input_mode``
    ("gray" or "rgb": what the network was designed to see), ``normalization`` (text).
    """

    def __init__(self, name: str, config: dict, *, stem: nn.Module, encoder: nn.Module,
                 decoder: nn.Module, bottleneck: nn.Module | None = None,
                 input_mode: str, normalization: str) -> None:
        super().__init__()
        self.name = name
        self.config = dict(config)
        self.input_mode = input_mode
        self.normalization = normalization
        self.stem = stem
        self.encoder = encoder
        self.bottleneck = bottleneck
        self.decoder = decoder
        self.fusion = Fusion()

    @property
    def recurrent(self) -> bool:
        return self.bottleneck is not None

    def initial_state(self, x: torch.Tensor) -> State | None:
        """Zero state for input ``x`` ``(B, C, H, W)`` (None for non-recurrent networks).

        Each tensor is ``(B, hidden, ceil(H / 16) * 16 / s, ceil(W / 16) * 16 / s)`` with
        ``s`` the encoder's downsampling factor (8 for small-*, 16 for ft-*).
        """
        if self.bottleneck is None:
            return None
        b, _, h, w = x.shape
        hp, wp = -(-h // MULTIPLE) * MULTIPLE, -(-w // MULTIPLE) * MULTIPLE
        s = self.encoder.downsampling
        return self.bottleneck.zero_state(b, hp // s, wp // s, dtype=x.dtype, device=x.device)

    def forward(self, x: torch.Tensor, state: State | None = None
                ) -> tuple[torch.Tensor, State | None]:
        if x.dim() != 4 or x.shape[1] not in (1, 3):
            raise HdrvoError(f"network input must be (B, 1|3, H, W), got {tuple(x.shape)}")
        h, w = x.shape[-2], x.shape[-1]
        if not torch.jit.is_tracing() and min(h, w) < MIN_SIZE:
            raise HdrvoError(f"image {w}x{h} too small: networks need at least "
                             f"{MIN_SIZE}x{MIN_SIZE} pixels")
        z = self.encoder(pad_to_multiple(self.stem(x)))
        new_state = None
        if self.bottleneck is not None:
            if state is None:
                state = self.initial_state(x)
            z, new_state = self.bottleneck(z, state)
        decoded = self.decoder(z)[..., :h, :w]
        return self.fusion(luma(x), decoded), new_state


def run_sequence(model: EnhancementNet, frames: torch.Tensor, state: State | None = None
                 ) -> tuple[torch.Tensor, State | None]:
    """Run ``frames`` ``(T, B, C, H, W)`` [0, 1] through ``model`` in time order.

    Returns ``(T, B, 1, H, W)`` outputs in (0, 1) and the state after the last frame (None for
    non-recurrent networks, whose frames are independent). ``state`` continues a stream.
    """
    if frames.dim() != 5:
        raise HdrvoError(f"a sequence must be (T, B, C, H, W), got {tuple(frames.shape)}")
    outputs = []
    for frame in frames:
        y, state = model(frame, state)
        outputs.append(y)
    return torch.stack(outputs), state
