"""Where named weights files live (no torch import, so NumPy-only models can use it)."""

from __future__ import annotations

import os
from pathlib import Path

MODELS_ENV = "HDRVO_MODELS_DIR"
# named models that are another's weights at a run-time profile: name -> (weights, profile)
VARIANTS = {"tone-net-direct": ("tone-net", "direct"), "tone-net-feature": ("tone-net", "feature")}


def models_dir() -> Path:
    """``$HDRVO_MODELS_DIR``, else the package's ``weights/`` folder (the repository's
    top-level ``models/``, shipped in the wheel as package data ``hdrvo_cli/weights``)."""
    override = os.environ.get(MODELS_ENV)
    if override:
        return Path(override)
    return (Path(__file__).resolve().parent / "weights").resolve()


def shipped_weights(name: str) -> Path | None:
    """The weights file a named network loads from (``models_dir() / <name>.pt`` or ``.npz``),
    or None when there is none; a :data:`VARIANTS` name loads its base's file."""
    name = VARIANTS.get(name, (name,))[0]
    return next((path for path in (models_dir() / f"{name}{suffix}" for suffix in (".pt", ".npz"))
                 if path.is_file()), None)
