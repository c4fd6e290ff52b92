"""Streaming network inference: an :class:`Enhancer` that carries the recurrent state."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import numpy as np
import torch

from ..enhancers.registry import Enhancer
from ..errors import HdrvoError
from .base import EnhancementNet, State
from .fuse import inference_copy
from .weights import load_network

PRECISIONS = ("fp32", "bf16", "fp16")
DEVICES = ("cpu", "cuda", "auto")


def resolve_device(device: str) -> torch.device:
    """``cpu``, ``cuda`` (refused without a GPU) or ``auto`` (cuda when available); on CUDA
    under torchrun each process takes the GPU of its ``LOCAL_RANK``."""
    if device not in DEVICES:
        raise HdrvoError(f"unknown device '{device}'; choose one of {', '.join(DEVICES)}")
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    elif device == "cuda" and not torch.cuda.is_available():
        raise HdrvoError("--device cuda: no CUDA GPU available (use cpu or auto)")
    if device == "cuda" and "LOCAL_RANK" in os.environ:
        return torch.device(f"cuda:{os.environ['LOCAL_RANK']}")
    return torch.device(device)


def autocast_context(device: torch.device, precision: str) -> contextlib.AbstractContextManager:
    """The autocast context for ``precision`` on ``device`` (fp16 only on CUDA)."""
    if precision not in PRECISIONS:
        raise HdrvoError(f"unknown precision '{precision}'; choose one of {', '.join(PRECISIONS)}")
    if precision == "fp32":
        return contextlib.nullcontext()
    if precision == "fp16" and device.type != "cuda":
        raise HdrvoError("--precision fp16 needs --device cuda; on a CPU use bf16")
    dtype = torch.bfloat16 if precision == "bf16" else torch.float16
    return torch.autocast(device_type=device.type, dtype=dtype)


class NetworkEnhancer(Enhancer):
    """A trained network as a frame-by-frame enhancer.

    Runs :func:`hdrvo_cli.nets.fuse.inference_copy` of ``model``.
    ``__call__(image)``: ``(H, W)`` gray (or ``(H, W, 3)`` RGB, used as such by the RGB
    networks) float32 [0, 1] -> ``(H, W)`` float32 [0, 1]. Recurrent networks carry their
    state from call to call; it restarts from zeros on :meth:`reset` and whenever the frame
    size changes. Attributes: ``name``, ``recurrent``, ``card`` (the weights' model card),
    ``model``, ``device``, ``precision``.
    """

    def __init__(self, model: EnhancementNet, card: dict | None = None, *,
                 device: str = "cpu", precision: str = "fp32") -> None:
        self.device = resolve_device(device)
        self.precision = precision
        autocast_context(self.device, precision)  # validate now, not at the first frame
        # a fused copy (BN folded, sub-pixel upsampling convs): same outputs, faster; the
        # caller's model is left as it is
        self.model = inference_copy(model).to(self.device)
        if self.device.type == "cpu":  # channels_last is 1.5-4x faster for these convs on CPU
            self.model = self.model.to(memory_format=torch.channels_last)
        self.name = model.name
        self.recurrent = model.recurrent
        self.card = card or {}
        self._state: State | None = None
        self._shape: tuple[int, ...] | None = None

    def reset(self) -> None:
        self._state = None
        self._shape = None

    def __call__(self, image: np.ndarray) -> np.ndarray:
        if image.ndim == 3 and image.shape[2] == 3:
            x = torch.from_numpy(np.ascontiguousarray(image, dtype=np.float32)).permute(2, 0, 1)
        elif image.ndim == 2:
            x = torch.from_numpy(np.ascontiguousarray(image, dtype=np.float32))[None]
        else:
            raise HdrvoError(f"network input must be (H, W) or (H, W, 3), got {image.shape}")
        x = x[None].to(self.device).contiguous(memory_format=torch.channels_last)
        if image.shape[:2] != self._shape:
            self.reset()
            self._shape = image.shape[:2]
        with torch.inference_mode(), autocast_context(self.device, self.precision):
            y, state = self.model(x, self._state)
        self._state = state
        return np.clip(y[0, 0].float().cpu().numpy(), 0.0, 1.0)


def network_enhancer(model: str | Path | EnhancementNet, device: str = "cpu",
                     precision: str = "fp32", threads: int | None = None, **_
                     ) -> NetworkEnhancer:
    """The registry factory: a network name, weights path or in-memory network as an Enhancer.

    Names and paths load through :func:`hdrvo_cli.nets.weights.load_network` (a name without
    trained weights raises :class:`HdrvoError`); an in-memory network is copied, not
    modified. ``threads`` sets torch's intra-op threads
    for the whole process (None: torch's default, one per core); when the VO process shares
    the cores, 1 thread avoids OpenMP stalls (measured in benchmarks/bench_nets.py). Options
    meant for other enhancers are ignored.
    """
    if threads is not None:
        if threads < 1:
            raise HdrvoError(f"threads must be >= 1, got {threads}")
        torch.set_num_threads(threads)
    if isinstance(model, EnhancementNet):
        return NetworkEnhancer(model, device=device, precision=precision)
    net, card = load_network(model)
    return NetworkEnhancer(net, card, device=device, precision=precision)
