"""Temporal stability of an enhancer over a long stream (issue 10's two stability measures).

1. **Streamed vs fresh**: a >= 300-frame real stream (rpg_slider_depth played forward and
   back until it is ``--frames`` long, so the camera keeps moving; optionally degraded, e.g.
   ``--degrade light-off`` switches the light off half-way) is enhanced once as a stream,
   state carried; every frame is also enhanced from a fresh state. Prints the SSIM of the
   two outputs per frame after ``--warmup`` frames (min / 5th percentile / median): a
   recurrent state that drifts or ghosts shows up as low SSIM.
2. **Static camera, constant light**: one EuRoC frame re-captured 100 times with fresh
   sensor noise (``dark:factor=1``: same exposure, new shot and read noise per frame) and
   the 95 real EuRoC frames (camera still within ~2 mm, but auto-exposure moves the input's
   own brightness); prints the frame-to-frame change of the output's mean brightness in
   gray levels (max and median), next to the input's own.

    python benchmarks/stability.py --methods tone-net,small-lstm,clahe [--degrade light-off]

Prints; asserts nothing.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from hdrvo_cli.degrade import degrade_frames, parse_degradation
from hdrvo_cli.enhance import enhancer_options
from hdrvo_cli.enhancers.registry import create_enhancer
from hdrvo_cli.frames import open_source
from hdrvo_cli.ssim import ssim_images

SHARED = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def ping_pong(frames: list, count: int) -> list:
    """``frames`` forward, backward, forward ... until ``count`` long (indices renumbered)."""
    order = list(range(len(frames))) + list(range(len(frames) - 2, 0, -1))
    return [dataclasses.replace(frames[order[i % len(order)]], index=i) for i in range(count)]


def stream_vs_fresh(model: str, images: list[np.ndarray], warmup: int) -> np.ndarray:
    """SSIM between streamed and fresh-state output, per frame after ``warmup``."""
    streamed = create_enhancer(model, **enhancer_options(model, device="cpu"))
    fresh = create_enhancer(model, **enhancer_options(model, device="cpu"))
    scores = []
    for i, image in enumerate(images):
        out = streamed(image)
        fresh.reset()
        if i >= warmup:
            scores.append(ssim_images(out, fresh(image)))
    return np.asarray(scores)


def brightness_steps(model: str, images: list[np.ndarray]) -> np.ndarray:
    """|change of the mean output brightness| between consecutive frames, in gray levels."""
    enhancer = create_enhancer(model, **enhancer_options(model, device="cpu"))
    means = [255.0 * float(enhancer(image).mean()) for image in images]
    return np.abs(np.diff(means))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--methods", default="tone-net,small-cnn,small-lstm,clahe")
    parser.add_argument("--frames", type=int, default=320)
    parser.add_argument("--warmup", type=int, default=10)
    parser.add_argument("--degrade", help="a degradation of the moving stream, e.g. light-off")
    args = parser.parse_args()
    with open_source(SHARED / "rpg_slider_depth") as source:
        frames = ping_pong(list(source), args.frames)
    if args.degrade:
        name, params = parse_degradation(args.degrade)
        frames = list(degrade_frames(frames, name, count=len(frames), **params))
    moving = [f.image for f in frames]
    with open_source(SHARED / "euroc_v1_01_micro") as source:
        euroc = list(source)
    still = [dataclasses.replace(euroc[40], index=i) for i in range(100)]
    statics = {"noise only": [f.image for f in degrade_frames(still, "dark", factor=1.0)],
               "EuRoC": [f.image for f in euroc]}
    print(f"moving: rpg_slider_depth ping-pong, {len(moving)} frames"
          f"{' + ' + args.degrade if args.degrade else ''}; SSIM(streamed, fresh) after "
          f"{args.warmup} frames")
    for label, images in statics.items():
        steps = np.abs(np.diff([255.0 * float(im.mean()) for im in images]))
        print(f"static '{label}': input's mean brightness step max {steps.max():.2f}, "
              f"median {np.median(steps):.2f} gray levels")
    print(f"{'method':<14}{'SSIM min':>9}{'p5':>7}{'median':>7}"
          + "".join(f"{label + ' max':>16}{'median':>7}" for label in statics))
    for model in [m.strip() for m in args.methods.split(",") if m.strip()]:
        scores = stream_vs_fresh(model, moving, args.warmup)
        cells = ""
        for images in statics.values():
            steps = brightness_steps(model, images)
            cells += f"{steps.max():>16.2f}{np.median(steps):>7.2f}"
        print(f"{Path(model).stem:<14}{scores.min():>9.3f}{np.percentile(scores, 5):>7.3f}"
              f"{np.median(scores):>7.3f}{cells}")


if __name__ == "__main__":
    main()
