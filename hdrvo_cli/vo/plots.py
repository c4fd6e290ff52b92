"""Aligned-trajectory plots drawn with OpenCV (no matplotlib)."""

from __future__ import annotations

from collections.abc import Mapping

import cv2
import numpy as np

from ..errors import HdrvoError
from ..lineplot import COLORS, draw_legend, nice_ticks, put_text

_INK = (40, 40, 40)


def _plane(reference: np.ndarray) -> np.ndarray:
    """(3, 2) basis of the plane holding most of ``reference``'s motion (PCA)."""
    centred = reference - reference.mean(axis=0)
    _, _, vt = np.linalg.svd(centred, full_matrices=False)
    return vt[:2].T


def trajectory_plot(
    reference: np.ndarray,
    estimates: Mapping[str, np.ndarray],
    size: tuple[int, int] = (640, 480),
    *,
    title: str = "",
) -> np.ndarray:
    """Top view of ground truth (black) and aligned estimates: (H, W, 3) float32 RGB [0, 1].

    ``reference`` and each estimate are (N, 3) positions in one frame (after alignment).
    The view is the ground truth's principal plane at equal scale on both axes; a scale bar
    in metres (the ground truth's unit).
    """
    if len(estimates) > len(COLORS):
        raise HdrvoError(f"trajectory_plot draws at most {len(COLORS)} estimates")
    width, height = size
    basis = _plane(reference)
    origin = reference.mean(axis=0)
    flat = {name: (p - origin) @ basis for name, p in estimates.items()}
    ref2d = (reference - origin) @ basis
    everything = np.concatenate([ref2d, *flat.values()])
    low, high = everything.min(axis=0), everything.max(axis=0)
    span = max(float((high - low).max()), 1e-9)
    margin, top = 30, 40 if title else 20
    scale = min(
        (width - 2 * margin) / max(high[0] - low[0], 0.05 * span),
        (height - top - margin - 20) / max(high[1] - low[1], 0.05 * span),
    )
    centre = (low + high) / 2.0

    def px(points: np.ndarray) -> np.ndarray:
        u = width / 2.0 + (points[:, 0] - centre[0]) * scale
        v = top + (height - top - margin - 20) / 2.0 - (points[:, 1] - centre[1]) * scale
        return np.round(np.stack([u, v], axis=1)).astype(np.int32)

    canvas = np.full((height, width, 3), 255, np.uint8)
    cv2.polylines(canvas, [px(ref2d)], False, _INK, 2, cv2.LINE_AA)
    for points, color in zip(flat.values(), COLORS, strict=False):
        if len(points) == 1:
            cv2.circle(canvas, tuple(int(v) for v in px(points)[0]), 3, color, -1, cv2.LINE_AA)
        else:
            cv2.polylines(canvas, [px(points)], False, color, 2, cv2.LINE_AA)
    bar = max(t for t in nice_ticks(0.0, span / 4.0, 2) if t > 0) if span > 0 else 1.0
    x0, y0 = margin, height - margin
    cv2.line(canvas, (x0, y0), (x0 + int(round(bar * scale)), y0), _INK, 2)
    put_text(canvas, f"{bar:g} m", x0, y0 + 4)
    if title:
        put_text(canvas, title, margin, 10)
    draw_legend(canvas, ["ground truth", *estimates], width - 8, top, (_INK, *COLORS))
    return canvas.astype(np.float32) / np.float32(255.0)
