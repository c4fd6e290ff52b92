"""Shift residual per method: how much a method's output for a scene point depends on where
the point is in the frame (docs/tone-net.md#shift-consistency).

Two crops of one frame, the second offset by ``d`` pixels down and right, each go through a
fresh enhancer; on their overlap the best affine map from the first output to the second is
fitted by least squares, and the mean absolute residual is printed in gray levels (0-255).
A per-pixel map (none, normalize) or one curve per frame leaves about nothing (a crop
changes a global curve only through what the crop adds or drops); a curve that depends on
the position in the frame (a local tone curve, CLAHE's tiles) leaves more, and so does a
camera moving over the scene under it. The frames: four of the VO benchmark's
``rpg_slider_depth`` row and three of its synthetic ``low-texture`` row
(``benchmarks/vo_sequences.json``; every 20th from the 10th and the 20th), crops 32 pixels
smaller than the frame; a row that is absent is skipped with a message.

    python benchmarks/shift_residual.py --methods none,clahe,tone-net,tone-net-feature:spatial=0

A method may carry settings for its factory after colons (``tone-net-feature:spatial=0``).

Prints; asserts nothing.
"""

from __future__ import annotations

import argparse
import functools
import sys
from collections.abc import Callable

import numpy as np
from output_noise import benchmark_rows, row_images

from hdrvo_cli.enhance import enhancer_options
from hdrvo_cli.enhancers.registry import create_enhancer

ROWS = {"rpg_slider_depth": (10, 4), "low-texture": (20, 3)}  # row: first frame, frames
MARGIN = 32  # a crop is this many pixels smaller than the frame on each axis
OFFSETS = (4, 16, 32)


def shift_residual(enhance: Callable[[np.ndarray], np.ndarray], frame: np.ndarray,
                   offset: int) -> float:
    """Mean absolute residual (gray levels) of the best affine map between ``enhance`` of two
    crops of ``frame`` ``(H, W)`` float32 [0, 1] ``offset`` pixels apart (``offset`` in
    [1, MARGIN]), on their overlap. ``enhance`` is called once per crop and must start fresh
    each time (a new enhancer, or one reset)."""
    height, width = frame.shape
    size = (height - MARGIN, width - MARGIN)
    first = enhance(np.ascontiguousarray(frame[:size[0], :size[1]]))[offset:, offset:]
    second = enhance(np.ascontiguousarray(
        frame[offset:offset + size[0], offset:offset + size[1]]))[:-offset, :-offset]
    x, y = 255.0 * first.ravel().astype(np.float64), 255.0 * second.ravel().astype(np.float64)
    design = np.stack([x, np.ones_like(x)], axis=1)
    coefficients = np.linalg.lstsq(design, y, rcond=None)[0]
    return float(np.abs(design @ coefficients - y).mean())


def fresh_enhance(method: str, options: dict, image: np.ndarray) -> np.ndarray:
    """``image`` through a new enhancer ``method`` (so each crop starts from a fresh state)."""
    return create_enhancer(method, **options)(image)


def sample_frames() -> list[np.ndarray]:
    """The frames the table uses, from the rows present."""
    specs, frames = benchmark_rows(), []
    for row, (start, count) in ROWS.items():
        if row not in specs:
            print(f"skipping {row}: not in this checkout's benchmark rows", file=sys.stderr)
            continue
        frames += row_images(specs[row])[start:start + 20 * count:20]
    return frames


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--methods", default="none,ghe,clahe,tone-net-direct,tone-net-feature")
    args = parser.parse_args()
    frames = sample_frames()
    if not frames:
        raise SystemExit("no frames: neither row is present")
    print(f"{'method':<30}" + "".join(f"{f'd = {d}':>9}" for d in OFFSETS))
    for method in [m.strip() for m in args.methods.split(",") if m.strip()]:
        name, *settings = method.split(":")
        options = {**enhancer_options(name, device="cpu"),
                   **{k: float(v) for k, v in (item.split("=", 1) for item in settings)}}
        enhance = functools.partial(fresh_enhance, name, options)
        cells = [np.mean([shift_residual(enhance, f, d) for f in frames]) for d in OFFSETS]
        print(f"{method:<30}" + "".join(f"{c:9.2f}" for c in cells))


if __name__ == "__main__":
    main()
