"""The enhancer registry: names (and weight-file paths) to :class:`Enhancer` instances."""

from __future__ import annotations

import importlib
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..errors import HdrvoError
from ..modelfiles import VARIANTS
from .heap import keep_freed_buffers


class Enhancer:
    """Base class: a callable from ``(H, W)`` float32 [0, 1] to ``(H, W)`` float32 [0, 1].

    Subclasses implement :meth:`__call__`; recurrent ones also override :meth:`reset`
    (called by the caller on a resolution change or every ``--reset-every`` frames).
    """

    name: str = "enhancer"
    recurrent: bool = False

    def __call__(self, image: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def reset(self) -> None:
        """Forget any state carried from earlier frames (no-op for per-frame enhancers)."""

    def settings(self) -> dict[str, float | str]:
        """What decides the output besides the model's name and weights (part of the
        evaluation cache's key); none for most enhancers."""
        return {}


# name -> "module:factory" inside hdrvo_cli, imported on first use so that listing names or
# running a classical enhancer does not import torch.
_FACTORIES: dict[str, str] = {
    "none": "enhancers.classical:Passthrough",
    "normalize": "enhancers.classical:Normalize",
    "ghe": "enhancers.classical:GlobalHE",
    "clahe": "enhancers.classical:Clahe",
    "denoised-clahe": "enhancers.denoised_clahe:DenoisedClahe",
    "small-cnn": "nets.enhancer:network_enhancer",
    "small-lstm": "nets.enhancer:network_enhancer",
    "ft-cnn": "nets.enhancer:network_enhancer",
    "ft-lstm": "nets.enhancer:network_enhancer",
    "tone-net": "tone.enhancer:tone_enhancer",
    **{name: "tone.enhancer:tone_enhancer" for name in VARIANTS},  # tone-net at a profile
    "hybrid-feature": "enhancers.hybrid_feature:hybrid_feature",
}
# factory for a path to a weights file
_PATH_FACTORY = "nets.enhancer:network_enhancer"
_NPZ_FACTORY = "tone.enhancer:tone_enhancer"  # tone-net weights are NumPy .npz files
_WEIGHT_SUFFIXES = (".pt", ".pth", ".npz")


def register_enhancer(name: str, factory: str | Callable[..., Enhancer]) -> None:
    """Add (or replace) a named enhancer; ``factory`` is a callable or ``"module:attr"``."""
    _FACTORIES[name] = factory  # type: ignore[assignment]


def available_enhancers() -> list[str]:
    """The registered enhancer names, classical ones first."""
    return list(_FACTORIES)


def _resolve(spec: str | Callable[..., Enhancer]) -> Callable[..., Enhancer]:
    if callable(spec):
        return spec
    module, attr = spec.split(":")
    return getattr(importlib.import_module(f"hdrvo_cli.{module}"), attr)


def create_enhancer(model: str, **options) -> Enhancer:
    """Create the enhancer named ``model`` (or load the weights file at path ``model``).

    ``options`` are passed to the factory (e.g. ``clip_limit`` and ``tiles`` for ``clahe``,
    ``device`` and ``precision`` for networks). Network factories receive ``model`` as their
    first argument. Unknown names raise :class:`HdrvoError` listing the valid ones. Sets the
    process's allocator to keep freed frame-sized buffers (:func:`heap.keep_freed_buffers`).
    """
    keep_freed_buffers()
    if model in _FACTORIES:
        factory = _resolve(_FACTORIES[model])
        if _FACTORIES[model] in (_PATH_FACTORY, _NPZ_FACTORY):  # named networks
            return factory(model, **options)
        return factory(**options)
    if model.endswith(_WEIGHT_SUFFIXES) or Path(model).is_file():
        if not Path(model).is_file():
            raise HdrvoError(f"weights file not found: {model}")
        factory = _NPZ_FACTORY if model.endswith(".npz") else _PATH_FACTORY
        return _resolve(factory)(model, **options)
    raise HdrvoError(
        f"unknown model '{model}'; choose one of {', '.join(_FACTORIES)} or a weights file path"
    )
