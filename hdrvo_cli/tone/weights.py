"""tone-net weights: a NumPy ``.npz`` of float32 parameters plus a JSON model card.

Read with ``numpy.load(..., allow_pickle=False)`` only, so loading a weights file cannot run
code and needs no torch. Keys: ``card`` (a 0-d string array, the JSON card) and one array
per parameter (``conv1.weight`` ...).
"""

from __future__ import annotations

import io
import json
import zipfile
from datetime import datetime, timezone
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .. import __version__
from ..errors import HdrvoError
from ..frames.atomic import atomic_write
from .curve import LAYERS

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


def load_weights(path: str | Path) -> tuple[dict[str, np.ndarray], dict]:
    """``(params, card)`` from a tone-net ``.npz``; a bad file raises :class:`HdrvoError`."""
    path = Path(path)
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
    if set(arrays) != _KEYS or any(a.dtype != np.float32 for a in arrays.values()):
        raise HdrvoError(f"{path}: parameters do not fit tone-net")
    return arrays, card
