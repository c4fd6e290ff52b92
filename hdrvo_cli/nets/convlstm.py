"""Convolutional LSTM layers for the recurrent bottlenecks (small-lstm, ft-lstm).

A ConvLSTM cell replaces the LSTM's matrix products by 3x3 convolutions (Shi et al. 2015), so
the recurrent layer works on a feature map of any size. The state is an explicit tuple
``(h_1, c_1, ..., h_L, c_L)`` of ``(B, hidden, h, w)`` tensors, zeros at the start of a stream,
so an exported graph can take it as an input and return it as an output.
"""

from __future__ import annotations

import torch
from torch import nn

from ..errors import HdrvoError


class ConvLSTMCell(nn.Module):
    """One ConvLSTM cell: gates = conv3x3(concat(x, h)); c' = f c + i g; h' = o tanh(c')."""

    def __init__(self, in_channels: int, hidden: int, kernel_size: int = 3) -> None:
        super().__init__()
        self.hidden = hidden
        self.gates = nn.Conv2d(in_channels + hidden, 4 * hidden, kernel_size,
                               padding=kernel_size // 2)
        with torch.no_grad():  # forget-gate bias 1: remember by default at the start of training
            self.gates.bias.zero_()
            self.gates.bias[hidden:2 * hidden].fill_(1.0)

    def forward(self, x: torch.Tensor, h: torch.Tensor, c: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
        i, f, o, g = torch.chunk(self.gates(torch.cat([x, h], dim=1)), 4, dim=1)
        c = torch.sigmoid(f) * c + torch.sigmoid(i) * torch.tanh(g)
        return torch.sigmoid(o) * torch.tanh(c), c


class ConvLSTM(nn.Module):
    """A stack of ``layers`` ConvLSTM cells with ``hidden`` channels each.

    ``forward(x (B, in_channels, h, w), state) -> (h_L (B, hidden, h, w), new_state)``.
    """

    def __init__(self, in_channels: int, hidden: int, layers: int = 1) -> None:
        super().__init__()
        self.hidden = hidden
        self.cells = nn.ModuleList(
            ConvLSTMCell(in_channels if k == 0 else hidden, hidden) for k in range(layers))

    def zero_state(self, batch: int, height: int, width: int, *,
                   dtype: torch.dtype = torch.float32, device: torch.device | str = "cpu"
                   ) -> tuple[torch.Tensor, ...]:
        """``2 * layers`` zero tensors ``(batch, hidden, height, width)``: (h_1, c_1, ...)."""
        return tuple(torch.zeros(batch, self.hidden, height, width, dtype=dtype, device=device)
                     for _ in range(2 * len(self.cells)))

    def forward(self, x: torch.Tensor, state: tuple[torch.Tensor, ...]
                ) -> tuple[torch.Tensor, tuple[torch.Tensor, ...]]:
        if len(state) != 2 * len(self.cells):
            raise HdrvoError(f"recurrent state needs {2 * len(self.cells)} tensors, "
                             f"got {len(state)}")
        if not torch.jit.is_tracing() and (state[0].shape[0] != x.shape[0]
                                           or state[0].shape[2:] != x.shape[2:]):
            raise HdrvoError(f"recurrent state {tuple(state[0].shape)} does not fit features "
                             f"{tuple(x.shape)}: reset the state after a resolution change")
        new_state: list[torch.Tensor] = []
        for k, cell in enumerate(self.cells):
            x, c = cell(x, state[2 * k], state[2 * k + 1])
            new_state += [x, c]
        return x, tuple(new_state)
