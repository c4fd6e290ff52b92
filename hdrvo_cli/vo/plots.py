"""Evaluation plots drawn with OpenCV (no matplotlib): aligned trajectories, tracked-frame
timelines and contact sheets of frames."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import cv2
import numpy as np

from ..errors import HdrvoError
from ..imageconv import to_uint
from ..lineplot import COLORS, draw_legend, legend_size, nice_ticks, put_text, text_size

_INK = (40, 40, 40)
_LOST = (225, 225, 225)


def _plane(reference: np.ndarray, others: Sequence[np.ndarray] = ()) -> np.ndarray:
    """(3, 2) basis of the plane of ``reference``'s two largest principal axes (the top view).
    When ``reference`` is (nearly) a straight line its second axis is undefined; then the
    second axis is the direction in which ``others`` (N, 3) stray most from that line."""
    centred = reference - reference.mean(axis=0)
    _, sv, vt = np.linalg.svd(centred, full_matrices=False)
    if len(sv) < 2 or sv[1] > 1e-3 * sv[0] or not others:
        return vt[:2].T
    axis = vt[0]
    spread = np.concatenate([p - reference.mean(axis=0) for p in others])
    spread = spread - np.outer(spread @ axis, axis)
    _, sv2, vt2 = np.linalg.svd(spread, full_matrices=False)
    second = vt2[0] if sv2[0] > 0 else vt[1]
    return np.stack([axis, second], axis=1)


def trajectory_plot(
    reference: np.ndarray,
    estimates: Mapping[str, np.ndarray],
    size: tuple[int, int] = (640, 480),
    *,
    title: str = "",
) -> np.ndarray:
    """Top view of ground truth (black) and aligned estimates: (H, W, 3) float32 RGB [0, 1].

    ``reference`` and each estimate are (N, 3) positions in one frame (after alignment).
    The view is the ground truth's principal plane at equal scale on both axes (for a
    straight-line ground truth: the line and the estimates' largest deviation from it); a
    scale bar in metres (the ground truth's unit). ``size`` is (width, height); a flat view is
    drawn less high, with the legend above it.
    """
    if len(estimates) > len(COLORS):
        raise HdrvoError(f"trajectory_plot draws at most {len(COLORS)} estimates")
    width, height = size
    basis = _plane(reference, list(estimates.values()))
    origin = reference.mean(axis=0)
    flat = {name: (p - origin) @ basis for name, p in estimates.items()}
    ref2d = (reference - origin) @ basis
    everything = np.concatenate([ref2d, *flat.values()])
    low, high = everything.min(axis=0), everything.max(axis=0)
    span = max(float((high - low).max()), 1e-9)
    margin, top = 30, 40 if title else 20
    names = ["ground truth", *estimates]
    legend_h = legend_size(names)[1]
    area_h = height - top - margin - 20
    extent = np.maximum(high - low, 0.05 * span)
    scale = min((width - 2 * margin) / extent[0], area_h / extent[1])
    legend_top = top
    if extent[1] * scale + legend_h + 40 < area_h:  # flat: legend above, canvas shrunk
        top, area_h = top + legend_h + 10, int(extent[1] * scale) + 30
        height = top + area_h + margin + 20
    centre = (low + high) / 2.0

    def px(points: np.ndarray) -> np.ndarray:
        u = width / 2.0 + (points[:, 0] - centre[0]) * scale
        v = top + area_h / 2.0 - (points[:, 1] - centre[1]) * scale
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
    draw_legend(canvas, names, width - 8, legend_top, (_INK, *COLORS))
    return canvas.astype(np.float32) / np.float32(255.0)


def tracking_plot(
    times: np.ndarray,
    tracked: Mapping[str, Sequence[np.ndarray]],
    width: int = 900,
    *,
    title: str = "",
) -> np.ndarray:
    """Tracked/lost along the time axis: (H, width, 3) float32 RGB [0, 1].

    ``times``: (N,) frame times in seconds; ``tracked``: per method one (N,) bool mask per
    trial. One row per method (its colour where a trial had a pose, grey where not), split
    into one stripe per trial; the time axis in seconds from the first frame.
    """
    if len(tracked) > len(COLORS):
        raise HdrvoError(f"tracking_plot draws at most {len(COLORS)} methods")
    text_h = text_size("0")[1]
    left = 16 + max((text_size(name)[0] for name in tracked), default=0)
    right, top, row_h, gap = 20, 12 + (text_h + 10 if title else 0), 24, 6
    plot_w = width - left - right
    height = top + len(tracked) * (row_h + gap) + 2 * text_h + 40
    if plot_w < 40:
        raise HdrvoError(f"plot width {width} leaves no room for the timeline")
    canvas = np.full((height, width, 3), 255, np.uint8)
    t = np.asarray(times, np.float64) - (times[0] if len(times) else 0.0)
    span = float(t[-1]) if len(t) > 1 and t[-1] > 0 else 1.0
    # frame k covers [edges[k], edges[k + 1]): halfway to its neighbours
    mids = (t[1:] + t[:-1]) / 2.0
    edges = np.concatenate([[0.0], mids, [span]]) if len(t) else np.array([0.0])
    px = np.round(left + edges / span * plot_w).astype(int)
    for row, (name, masks) in enumerate(tracked.items()):
        y0 = top + row * (row_h + gap)
        put_text(canvas, name, 8, y0 + (row_h - text_h) // 2)
        stripe = max(2, row_h // max(1, len(masks)))
        for k, mask in enumerate(masks):
            ya, yb = y0 + k * stripe, min(y0 + (k + 1) * stripe, y0 + row_h) - 1
            cv2.rectangle(canvas, (left, ya), (left + plot_w, yb), _LOST, -1)
            color = COLORS[row]
            for i in np.flatnonzero(mask):
                cv2.rectangle(canvas, (px[i], ya), (max(px[i], px[i + 1] - 1), yb), color, -1)
    axis_y = top + len(tracked) * (row_h + gap)
    cv2.line(canvas, (left, axis_y), (left + plot_w, axis_y), _INK, 1)
    for tick in nice_ticks(0.0, span, 8):
        if 0.0 <= tick <= span:
            u = int(round(left + tick / span * plot_w))
            cv2.line(canvas, (u, axis_y), (u, axis_y + 4), _INK, 1)
            label = f"{tick:g}"
            put_text(canvas, label, u - text_size(label)[0] // 2, axis_y + 8)
    legend = "time (s); coloured: pose (one stripe per trial), grey: lost or not initialised"
    put_text(canvas, legend, left, axis_y + text_h + 16)
    if title:
        put_text(canvas, title, left, 10)
    return canvas.astype(np.float32) / np.float32(255.0)


def contact_sheet(
    images: Mapping[str, np.ndarray],
    *,
    columns: int = 4,
    title: str = "",
) -> np.ndarray:
    """The ``images`` side by side under their names, ``columns`` per row.

    Each image is (H, W) gray or (H, W, 3) RGB float32 [0, 1]; all are shown at the first
    one's size, its width brought into [240, 480] px. Returns (H', W', 3) float32 RGB [0, 1].
    """
    if not images:
        raise HdrvoError("contact_sheet needs at least one image")
    h0, w0 = next(iter(images.values())).shape[:2]
    tile_w = int(min(max(w0, 240), 480))
    tile_h = max(1, int(round(h0 * tile_w / w0)))
    text_h = text_size("0")[1]
    label_h, pad = text_h + 10, 8
    top = pad + (text_h + 10 if title else 0)
    cols = max(1, min(columns, len(images)))
    rows = -(-len(images) // cols)
    width = pad + cols * (tile_w + pad)
    height = top + rows * (label_h + tile_h + pad)
    canvas = np.full((height, width, 3), 255, np.uint8)
    for k, (name, image) in enumerate(images.items()):
        x = pad + (k % cols) * (tile_w + pad)
        y = top + (k // cols) * (label_h + tile_h + pad)
        tile = to_uint(np.clip(image, 0.0, 1.0), 8)
        tile = cv2.cvtColor(tile, cv2.COLOR_GRAY2RGB) if tile.ndim == 2 else tile
        shrink = tile_w < tile.shape[1]
        interpolation = cv2.INTER_AREA if shrink else cv2.INTER_LINEAR
        canvas[y + label_h : y + label_h + tile_h, x : x + tile_w] = cv2.resize(
            tile, (tile_w, tile_h), interpolation=interpolation
        )
        put_text(canvas, name, x, y + 4)
    if title:
        put_text(canvas, title, pad, pad)
    return canvas.astype(np.float32) / np.float32(255.0)
