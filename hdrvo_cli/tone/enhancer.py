"""tone-net as a streaming :class:`Enhancer` (NumPy and OpenCV only: starts in well under
a second, no torch import)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ..enhancers.registry import Enhancer
from ..errors import HdrvoError
from ..modelfiles import models_dir, shipped_weights
from .curve import apply_curve, coefficients, low_view
from .weights import load_weights

NAME = "tone-net"
SMOOTHING = 0.5  # share of a new frame's coefficients in the running grid


class ToneEnhancer(Enhancer):
    """``__call__(image)``: ``(H, W)`` float32 [0, 1] -> ``(H, W)`` float32 in (0, 1).

    The recurrent state is the coefficient grid, an exponential moving average of each
    frame's prediction (``smoothing`` = weight of the new one; 1 = no memory). It is a
    convex combination of fresh predictions, so it cannot drift away from them; it restarts
    on :meth:`reset` (the caller resets on a resolution change and ``--reset-every``).
    """

    name = NAME
    recurrent = True

    def __init__(self, params: dict[str, np.ndarray], card: dict | None = None,
                 smoothing: float = SMOOTHING) -> None:
        if not 0.0 < smoothing <= 1.0:
            raise HdrvoError(f"tone-net smoothing must be in (0, 1], got {smoothing}")
        self.params, self.card, self.smoothing = params, card or {}, smoothing
        self._grid: np.ndarray | None = None

    def reset(self) -> None:
        self._grid = None

    def grid(self, image: np.ndarray) -> np.ndarray:
        """Advance the state with ``image`` and return the grid applied to it."""
        fresh = coefficients(self.params, low_view(image))
        if self._grid is None:
            self._grid = fresh
        else:
            self._grid += self.smoothing * (fresh - self._grid)
        return self._grid

    def __call__(self, image: np.ndarray) -> np.ndarray:
        if image.ndim != 2:
            raise HdrvoError(f"tone-net input must be (H, W) gray, got {image.shape}")
        return apply_curve(image, self.grid(image))


def tone_enhancer(model: str | Path = NAME, threads: int | None = None, **_) -> ToneEnhancer:
    """Registry factory: the shipped ``tone-net`` or a ``.npz`` weights path. ``threads``
    sets OpenCV's threads for the whole process (1 is best beside a VO on 2 cores); the
    torch networks' device and precision options do not apply and are ignored."""
    if threads is not None:
        if threads < 1:
            raise HdrvoError(f"threads must be >= 1, got {threads}")
        cv2.setNumThreads(threads)
    if str(model) == NAME:
        path = shipped_weights(NAME)
        if path is None:
            raise HdrvoError(f"no trained weights for '{NAME}' yet: no {NAME}.npz in "
                             f"{models_dir()}")
    else:
        path = Path(model)
    params, card = load_weights(path)
    return ToneEnhancer(params, card)
