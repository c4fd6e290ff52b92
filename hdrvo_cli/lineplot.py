"""Line plots drawn with OpenCV (no matplotlib): axes, ticks, labels, legend."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import cv2
import numpy as np

from .errors import HdrvoError

# tab10's colours, RGB
COLORS = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
)
_FONT = cv2.FONT_HERSHEY_SIMPLEX
_SCALE = 0.45
_INK = (40, 40, 40)
_GRID = (225, 225, 225)
MIN_SIZE = (240, 160)


def check_size(size: tuple[int, int]) -> None:
    """Raise :class:`HdrvoError` unless ``size`` (width, height) is at least :data:`MIN_SIZE`."""
    if size[0] < MIN_SIZE[0] or size[1] < MIN_SIZE[1]:
        raise HdrvoError(f"plot size must be at least {MIN_SIZE[0]}x{MIN_SIZE[1]}, got {size}")


def nice_ticks(low: float, high: float, count: int = 6, integer: bool = False) -> list[float]:
    """About ``count`` round tick values (steps of 1, 2, 2.5 or 5 x 10^n) covering [low, high]."""
    if not high > low:
        low, high = low - 1.0, high + 1.0
    raw = (high - low) / count
    if integer:
        raw = max(raw, 1.0)
    magnitude = 10.0 ** math.floor(math.log10(raw))
    step = next(m * magnitude for m in (1.0, 2.0, 2.5, 5.0, 10.0) if m * magnitude >= raw)
    first = math.ceil(low / step - 1e-9)
    last = math.floor(high / step + 1e-9)
    return [k * step for k in range(first, last + 1)]


def _tick_labels(ticks: Sequence[float]) -> tuple[list[str], int]:
    """Labels for ``ticks`` and a common power of ten factored out (0 when none)."""
    top = max((abs(t) for t in ticks), default=0.0)
    exponent = math.floor(math.log10(top)) if top > 0 else 0
    exponent = exponent if exponent >= 5 or exponent <= -3 else 0
    scaled = [t / 10.0**exponent for t in ticks]
    step = min((abs(b - a) for a, b in zip(scaled, scaled[1:], strict=False)), default=1.0)
    decimals = 0
    while decimals < 6 and abs(round(step, decimals) - step) > 1e-9 * step:
        decimals += 1
    return [f"{v:.{decimals}f}" for v in scaled], exponent


def text_size(text: str) -> tuple[int, int]:
    """Width and height (baseline included) in pixels of ``text`` as :func:`put_text` draws it."""
    (width, height), baseline = cv2.getTextSize(text, _FONT, _SCALE, 1)
    return width, height + baseline


def put_text(canvas: np.ndarray, text: str, x: int, y: int) -> None:
    """Draw ``text`` with its top-left corner at (x, y)."""
    _, height = text_size(text)
    baseline = cv2.getTextSize(text, _FONT, _SCALE, 1)[1]
    cv2.putText(canvas, text, (x, y + height - baseline), _FONT, _SCALE, _INK, 1, cv2.LINE_AA)


def _put_vertical(canvas: np.ndarray, text: str, x: int, y_center: int) -> None:
    """Draw ``text`` rotated 90 degrees counter-clockwise, left edge at x, centred on y."""
    width, height = text_size(text)
    patch = np.full((height + 2, width + 2, 3), 255, dtype=np.uint8)
    put_text(patch, text, 1, 1)
    patch = cv2.rotate(patch, cv2.ROTATE_90_COUNTERCLOCKWISE)
    top = max(0, y_center - patch.shape[0] // 2)
    bottom = min(canvas.shape[0], top + patch.shape[0])
    canvas[top:bottom, x : x + patch.shape[1]] = patch[: bottom - top]


def line_plot(
    series: Mapping[str, Sequence[float]],
    size: tuple[int, int] = (800, 400),
    *,
    title: str = "",
    xlabel: str = "frame",
    ylabel: str = "",
) -> np.ndarray:
    """Plot each named series against its index 0..n-1: ``(H, W, 3)`` float32 RGB in [0, 1].

    ``size`` is (width, height) in pixels, at least 240x160. Non-finite values are skipped.
    """
    check_size(size)
    width, height = size
    if not series or len(series) > len(COLORS):
        raise HdrvoError(f"line_plot draws 1 to {len(COLORS)} series, got {len(series)}")
    arrays = {k: np.asarray(v, dtype=np.float64) for k, v in series.items()}
    finite = np.concatenate([a[np.isfinite(a)] for a in arrays.values()])
    y_low, y_high = (float(finite.min()), float(finite.max())) if finite.size else (0.0, 1.0)
    pad = 0.05 * (y_high - y_low) or 0.05 * abs(y_high) or 1.0
    y_low, y_high = y_low - pad, y_high + pad
    n = max(len(a) for a in arrays.values())
    x_low, x_high = 0.0, float(max(n - 1, 1))

    y_ticks = [t for t in nice_ticks(y_low, y_high) if y_low <= t <= y_high]
    x_ticks = [t for t in nice_ticks(x_low, x_high, 8, integer=True) if x_low <= t <= x_high]
    y_labels, exponent = _tick_labels(y_ticks)
    x_labels, _ = _tick_labels(x_ticks)
    if exponent:
        ylabel = f"{ylabel} (x 1e{exponent})".strip()

    text_h = text_size("0")[1]
    left = 12 + text_h + 8 + max(text_size(s)[0] for s in y_labels) + 8
    right, top, bottom = 20, 16 + (text_h + 10 if title else 0), 16 + 2 * text_h + 12
    plot_w, plot_h = width - left - right, height - top - bottom
    if plot_w < 40 or plot_h < 40:
        raise HdrvoError(f"plot size {width}x{height} leaves no room for the axes")

    def px(x: float, y: float) -> tuple[int, int]:
        u = left + (x - x_low) / (x_high - x_low) * plot_w
        v = top + (y_high - y) / (y_high - y_low) * plot_h
        return round(u), round(v)

    canvas = np.full((height, width, 3), 255, dtype=np.uint8)
    for tick, label in zip(y_ticks, y_labels, strict=True):
        u, v = px(x_low, tick)
        cv2.line(canvas, (left, v), (left + plot_w, v), _GRID, 1)
        cv2.line(canvas, (left - 4, v), (left, v), _INK, 1)
        w, h = text_size(label)
        put_text(canvas, label, left - 8 - w, v - h // 2)
    for tick, label in zip(x_ticks, x_labels, strict=True):
        u, v = px(tick, y_low)
        cv2.line(canvas, (u, top + plot_h), (u, top + plot_h + 4), _INK, 1)
        w, _ = text_size(label)
        put_text(canvas, label, u - w // 2, top + plot_h + 8)
    cv2.rectangle(canvas, (left, top), (left + plot_w, top + plot_h), _INK, 1)

    drawn = []
    for values, color in zip(arrays.values(), COLORS, strict=False):
        points = [px(i, y) for i, y in enumerate(values) if math.isfinite(y)]
        if len(points) == 1:
            cv2.circle(canvas, points[0], 3, color, -1, cv2.LINE_AA)
        elif points:
            cv2.polylines(canvas, [np.array(points, np.int32)], False, color, 2, cv2.LINE_AA)
        drawn.extend(points)

    put_text(canvas, xlabel, left + (plot_w - text_size(xlabel)[0]) // 2, height - text_h - 8)
    if ylabel:
        _put_vertical(canvas, ylabel, 8, top + plot_h // 2)
    if title:
        put_text(canvas, title, left + (plot_w - text_size(title)[0]) // 2, 10)
    right, legend_top = _free_corner(
        list(arrays), (left + 8, top + 8, left + plot_w - 8, top + plot_h - 8), drawn
    )
    draw_legend(canvas, list(arrays), right, legend_top)
    return canvas.astype(np.float32) / np.float32(255.0)


def legend_size(names: Sequence[str]) -> tuple[int, int]:
    """Width and height in pixels of the box :func:`draw_legend` draws for ``names``."""
    row = text_size("0")[1] + 6
    return 8 + 24 + 6 + max(text_size(n)[0] for n in names) + 8, 6 + row * len(names)


def _free_corner(
    names: Sequence[str], area: tuple[int, int, int, int], points: Sequence[tuple[int, int]]
) -> tuple[int, int]:
    """(right, top) of the legend in ``area`` (x0, y0, x1, y1): of its corners and the middles
    of its sides, the place hiding the fewest drawn ``points`` (top-right wins ties)."""
    box_w, box_h = legend_size(names)
    xy = np.array(points, dtype=np.int64).reshape(-1, 2)

    def hidden(corner: tuple[int, int]) -> int:
        right, top = corner
        inside_x = (xy[:, 0] >= right - box_w) & (xy[:, 0] <= right)
        return int((inside_x & (xy[:, 1] >= top) & (xy[:, 1] <= top + box_h)).sum())

    x0, y0, x1, y1 = area
    tops = (y0, y1 - box_h, (y0 + y1 - box_h) // 2)
    return min([(right, top) for top in tops for right in (x1, x0 + box_w)], key=hidden)


def draw_legend(
    canvas: np.ndarray, names: list[str], right: int, top: int, colors: Sequence = COLORS
) -> None:
    """A boxed legend with its top-right corner at (right, top), one ``colors`` entry per name."""
    text_h = text_size("0")[1]
    row = text_h + 6
    box_w, box_h = legend_size(names)
    x0 = max(0, right - box_w)
    cv2.rectangle(canvas, (x0, top), (right, top + box_h), (255, 255, 255), -1)
    cv2.rectangle(canvas, (x0, top), (right, top + box_h), _INK, 1)
    for i, (name, color) in enumerate(zip(names, colors, strict=False)):
        y = top + 6 + i * row
        cv2.line(canvas, (x0 + 8, y + text_h // 2), (x0 + 32, y + text_h // 2), color, 2)
        put_text(canvas, name, x0 + 38, y)
