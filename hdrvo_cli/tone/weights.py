"""tone-net weights: a NumPy ``.npz`` of float32 parameters plus a JSON model card.

Read with ``numpy.load(..., allow_pickle=False)`` only, so loading a weights file cannot run
code and needs no torch. Keys: ``card`` (a 0-d string array, the JSON card) and one array
per parameter (``conv1.weight`` ...). An *ensemble* (:func:`save_ensemble`: networks trained
alike from different seeds, averaged at run time) holds each member's parameters under
``m<i>.`` (``m0.conv1.weight`` ...) and the members' cards in its card's ``members``.
"""

from __future__ import annotations

import io
import json
import zipfile
from collections.abc import Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .. import __version__
from ..errors import HdrvoError
from ..frames.atomic import atomic_write
from .curve import LAYERS, layer_channels

if TYPE_CHECKING:
    from .model import ToneNet

FORMAT = "hdrvo-tone/2"  # 2: three-channel view (noise), three coefficients (eps)
_KEYS = {f"{name}.{kind}" for name in (*LAYERS, "glob") for kind in ("weight", "bias")}


def save_weights(path: str | Path, net: ToneNet, card: dict | None = None) -> Path:
    """Write ``net``'s parameters and ``card`` (training facts) to ``path`` atomically."""
    from .model import ARCHITECTURE

    full = {"date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "hdrvo_version": __version__, **(card or {}), "format": FORMAT,
            "architecture": ARCHITECTURE, "config": net.config, "recurrent": True,
            "output": "(H, W) gray in (0, 1): a local Naka-Rushton curve of the input"}
    buffer = io.BytesIO()
    np.savez(buffer, card=np.array(json.dumps(full)), **net.arrays())
    atomic_write(Path(path), buffer.getvalue())
    return Path(path)


def _read(path: Path) -> tuple[dict[str, np.ndarray], dict]:
    """Every array and the card of a tone-net ``.npz``, after the format check."""
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise HdrvoError(f"weights file not found: {path}") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as exc:
        raise HdrvoError(f"cannot read weights file {path}: {exc}") from None
    try:
        card = json.loads(str(arrays.pop("card")))
    except (KeyError, ValueError):
        raise HdrvoError(f"{path} is not a tone-net weights file (no model card)") from None
    found = str(card.get("format", ""))
    if found.startswith("hdrvo-tone/") and found != FORMAT:
        raise HdrvoError(f"{path} is tone-net format {found!r}; this hdrvo reads {FORMAT!r} "
                         "(a three-channel view and a per-cell shadow offset): retrain it")
    if found != FORMAT:
        raise HdrvoError(f"{path} is not a tone-net weights file (no '{FORMAT}' header)")
    if any(a.dtype != np.float32 for a in arrays.values()):
        raise HdrvoError(f"{path}: parameters do not fit tone-net")
    return arrays, card


def _shapes_fit(params: dict[str, np.ndarray]) -> bool:
    """Whether one network's parameters have the shapes :class:`ToneNet` gives them, for the
    width and view channels of its first layer."""
    width, view_channels = params["conv1.weight"].shape[:2]
    for name, (cin, cout) in layer_channels(width, view_channels).items():
        kernel = () if name == "glob" else (1, 1) if name == "head" else (3, 3)
        if (params[f"{name}.weight"].shape != (cout, cin, *kernel)
                or params[f"{name}.bias"].shape != (cout,)):
            return False
    return True


def load_members(path: str | Path) -> tuple[list[dict[str, np.ndarray]], dict]:
    """``(members, card)`` from a tone-net ``.npz``: one parameter dict per network (one for a
    single network); a bad file raises :class:`HdrvoError`."""
    path = Path(path)
    arrays, card = _read(path)
    if "members" not in card:
        members = [arrays]
    else:
        prefixes = [f"m{i}." for i in range(len(card["members"]))]
        members = [{k[len(pre):]: v for k, v in arrays.items() if k.startswith(pre)}
                   for pre in prefixes]
        if sum(map(len, members)) != len(arrays):
            members = []
    if not members or any(set(m) != _KEYS or not _shapes_fit(m) for m in members):
        raise HdrvoError(f"{path}: parameters do not fit tone-net")
    return members, card


def member_configs(card: dict) -> list[dict]:
    """Each network's ``config`` (:class:`ToneNet`'s) from a weights file's ``card``, one per
    member (one for a single network); keys added since a file was written are absent."""
    return [member.get("config", {}) for member in card.get("members", [card])]


def paddings(card: dict) -> list[str]:
    """Each member's convolution padding (:data:`curve.PADDINGS`; ``zeros`` where the card
    predates the choice)."""
    return [config.get("padding", "zeros") for config in member_configs(card)]


def exposure_normalized(card: dict) -> bool:
    """Whether the network(s) of a weights file with this ``card`` were trained with exposure
    normalization (every member alike; :func:`save_ensemble` checks)."""
    return bool(member_configs(card)[0].get("normalized", False))


def load_weights(path: str | Path) -> tuple[dict[str, np.ndarray], dict]:
    """``(params, card)`` of a single tone-net (not an ensemble), e.g. to fine-tune it."""
    members, card = load_members(path)
    if len(members) > 1:
        raise HdrvoError(f"{path} is an ensemble of {len(members)} tone-nets; give one of "
                         "its members' weights")
    return members[0], card


def save_ensemble(path: str | Path, members: Sequence[str | Path]) -> Path:
    """Write the single networks ``members`` (weights files) to ``path`` as one ensemble:
    run time averages their coefficient grids. Returns ``path``."""
    if len(members) < 2:
        raise HdrvoError("an ensemble needs at least two members")
    loaded = [load_weights(member) for member in members]
    if len({params["conv1.weight"].shape for params, _ in loaded}) > 1:
        raise HdrvoError("ensemble members must take the same inputs (all with profiles, "
                         "or none)")
    if len({exposure_normalized(member_card) for _, member_card in loaded}) > 1:
        raise HdrvoError("ensemble members must all be trained with exposure normalization, "
                         "or none")
    first = loaded[0][1]
    card = {"date": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "hdrvo_version": __version__, "format": FORMAT,
            **{k: first[k] for k in ("architecture", "recurrent", "output") if k in first},
            "ensemble": "the mean of the members' coefficient grids",
            "members": [{"path": str(member), **member_card}
                        for member, (_, member_card) in zip(members, loaded, strict=True)]}
    arrays = {f"m{i}.{k}": v for i, (params, _) in enumerate(loaded) for k, v in params.items()}
    buffer = io.BytesIO()
    np.savez(buffer, card=np.array(json.dumps(card)), **arrays)
    atomic_write(Path(path), buffer.getvalue())
    return Path(path)
