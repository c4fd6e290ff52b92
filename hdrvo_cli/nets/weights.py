"""Weights files: a network's state dict plus an embedded JSON model card.

A weights file is ``torch.save`` of a plain dict (loadable with ``weights_only=True``)::

    {"format": "hdrvo-weights/1",
     "card": {...},          # JSON-serializable dict, see save_weights
     "card_json": "...",     # the same card as a JSON string, for non-Python readers
     "state_dict": {name: tensor}}

Named networks load from :func:`models_dir`: the repository's top-level ``models/`` folder,
shipped in the wheel as package data ``hdrvo_cli/weights/`` (``hdrvo_cli/weights`` is a
symlink to ``../models`` in the source tree), or the folder in ``$HDRVO_MODELS_DIR``.
A name without a trained file is refused; random weights are never used silently.
"""

from __future__ import annotations

import json
import pickle
from datetime import datetime, timezone
from pathlib import Path

import torch

from .. import __version__
from ..errors import HdrvoError
from ..frames.atomic import atomic_path
from ..modelfiles import models_dir
from . import NETWORK_NAMES, EnhancementNet, build_network

FORMAT = "hdrvo-weights/1"


def weights_path(name: str) -> Path:
    """The file a named network loads from: ``models_dir() / f"{name}.pt"``."""
    return models_dir() / f"{name}.pt"


def model_card(model: EnhancementNet, card: dict | None = None) -> dict:
    """The full card for ``model``: ``card``'s training facts plus the architecture fields.

    Fields always taken from the model: ``format``, ``architecture``, ``config``,
    ``recurrent``, ``input_mode``, ``normalization``, ``output``; ``date`` (UTC, ISO 8601)
    and ``hdrvo_version`` default to now and this version. ``card`` should carry
    ``training_data``, ``stages`` and ``validation`` (metrics); any JSON-serializable keys are
    kept.
    """
    full = {"date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "hdrvo_version": __version__}
    full.update(card or {})
    full.update(
        format=FORMAT,
        architecture=model.name,
        config=model.config,
        recurrent=model.recurrent,
        input_mode=model.input_mode,
        normalization=model.normalization,
        output="(B, 1, H, W) gray in (0, 1) (sigmoid), same H x W as the input",
    )
    if getattr(model, "init_source", None):
        full.setdefault("init", model.init_source)
    try:
        json.dumps(full, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise HdrvoError(f"model card is not JSON-serializable: {exc}") from None
    return full


def save_weights(path: str | Path, model: EnhancementNet, card: dict | None = None, *,
                 half: bool = False) -> dict:
    """Write ``model``'s weights and card to ``path`` atomically; returns the full card.

    ``half`` stores floating-point tensors as float16 (half the file: ft-cnn 81 -> 41 MiB,
    ft-lstm 124 -> 62 MiB); loading casts them back to float32. Parent folders are created;
    an existing file is replaced (callers guard overwrites).
    """
    path = Path(path)
    full = model_card(model, card)
    full["storage_dtype"] = "float16" if half else "float32"
    tensors = {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}
    if half:
        tensors = {k: v.half() if v.is_floating_point() else v for k, v in tensors.items()}
    payload = {
        "format": FORMAT,
        "card": full,
        "card_json": json.dumps(full, indent=1),
        "state_dict": tensors,
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)
    return full


def _read(path: Path, mmap: bool = False) -> dict:
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True, mmap=mmap)
    except FileNotFoundError:
        raise HdrvoError(f"weights file not found: {path}") from None
    except (OSError, RuntimeError, ValueError, EOFError, pickle.UnpicklingError) as exc:
        raise HdrvoError(f"cannot read weights file {path}: {str(exc).splitlines()[0]}") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise HdrvoError(f"{path} is not an hdrvo weights file (no '{FORMAT}' header)")
    return payload


def resolve_weights(name_or_path: str | Path) -> Path:
    """A network name's shipped file, or the given path; refuses names with no trained file."""
    name = str(name_or_path)
    if name in NETWORK_NAMES:
        path = weights_path(name)
        if not path.is_file():
            raise HdrvoError(f"no trained weights for '{name}' yet: {path} not found (train "
                             f"one with `hdrvo train`, or pass a weights file path)")
        return path
    path = Path(name_or_path)
    if not path.is_file():
        raise HdrvoError(f"weights file not found: {path}")
    return path


def read_card(name_or_path: str | Path) -> dict:
    """The model card of a named network or weights file, without loading its tensors."""
    return _read(resolve_weights(name_or_path), mmap=True)["card"]


def load_network(name_or_path: str | Path, device: str | torch.device = "cpu"
                 ) -> tuple[EnhancementNet, dict]:
    """Load a trained network by name (``small-cnn`` ...) or weights-file path.

    Returns ``(model, card)`` with ``model`` in eval mode on ``device``.
    """
    path = resolve_weights(name_or_path)
    payload = _read(path)
    card = payload["card"]
    try:
        model = build_network(card["architecture"], **card["config"])
    except (KeyError, TypeError) as exc:
        raise HdrvoError(f"{path}: model card lacks the architecture ({exc})") from None
    try:
        model.load_state_dict(payload["state_dict"])
    except RuntimeError as exc:
        raise HdrvoError(f"{path}: weights do not fit {card['architecture']} "
                         f"{card['config']}: {str(exc).splitlines()[0]}") from None
    return model.to(device).eval(), card
