"""The enhancement networks: small-cnn, small-lstm, ft-cnn, ft-lstm.

``build_network(name, **config)`` builds a fresh (random) network; trained ones come from
:func:`hdrvo_cli.nets.weights.load_network`. Every network follows the
:class:`~hdrvo_cli.nets.base.EnhancementNet` contract: ``forward(x, state=None) ->
(y, new_state)`` with ``x`` ``(B, 1|3, H, W)`` float32 [0, 1], ``y`` ``(B, 1, H, W)`` in
(0, 1), ``new_state`` None for non-recurrent networks.
"""

from __future__ import annotations

from functools import partial

from ..errors import HdrvoError
from .base import EnhancementNet, run_sequence
from .ft_cnn import build_ft
from .small_cnn import build_small

# name -> builder with the architecture's defaults; config keywords override them
_BUILDERS = {
    "small-cnn": partial(build_small, "small-cnn"),
    "small-lstm": partial(build_small, "small-lstm", lstm_layers=1),
    "ft-cnn": partial(build_ft, "ft-cnn"),
    "ft-lstm": partial(build_ft, "ft-lstm", lstm_layers=2),
}
NETWORK_NAMES = tuple(_BUILDERS)
RECURRENT_NAMES = ("small-lstm", "ft-lstm")


def build_network(name: str, **config) -> EnhancementNet:
    """A new network ``name`` (one of :data:`NETWORK_NAMES`) with random weights.

    ``config``: small-*: ``widths`` (3 ints), ``lstm_hidden``; ft-*: ``init_vgg19`` (torchvision
    VGG19 .pth), ``frozen_convs``, ``lstm_hidden``; ``lstm_layers`` for the recurrent ones.
    ``build_network(model.name, **model.config)`` rebuilds ``model``'s architecture.
    """
    if name not in _BUILDERS:
        raise HdrvoError(f"unknown network '{name}'; choose one of {', '.join(NETWORK_NAMES)}")
    if name in RECURRENT_NAMES and config.get("lstm_layers", 1) < 1:
        raise HdrvoError(f"{name} needs lstm_layers >= 1")
    if name not in RECURRENT_NAMES and config.get("lstm_layers"):
        raise HdrvoError(f"{name} is not recurrent; use {name.replace('cnn', 'lstm')}")
    try:
        return _BUILDERS[name](**config)
    except TypeError as exc:
        raise HdrvoError(f"bad configuration for {name}: {exc}") from None


__all__ = ["NETWORK_NAMES", "RECURRENT_NAMES", "EnhancementNet", "build_network", "run_sequence"]
