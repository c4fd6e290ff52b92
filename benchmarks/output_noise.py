"""Output noise and FAST corners per method: what a front-end sees in the enhanced frames.

For every method and row of the VO benchmark (``benchmarks/vo_sequences.json``, the same
frames and degradations; ``--rows`` picks them by name), on every ``--every``-th frame:
the output's mean brightness (gray levels), its median noise level (Immerkaer's estimator,
the one tone-net reads, in gray levels) and its FAST corners at thresholds 20 and 7
(ORB-SLAM's initial and minimum thresholds; OpenCV FAST 9-16 with non-maximum suppression).
Many corners with a high noise level are corners on noise, which is what gives ORB-SLAM a
wrong map in the dark; few corners starve it. Methods start fresh on each row and are
streamed over the row's frames in order.

    python benchmarks/output_noise.py --methods tone-net,clahe,runs/m1/tone-net.npz

Prints; asserts nothing.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np
from vo_benchmark import REPO, rows

from hdrvo_cli.degrade import degrade_frames, parse_degradation
from hdrvo_cli.enhance import enhancer_options
from hdrvo_cli.enhancers.registry import create_enhancer
from hdrvo_cli.evaluate import SequenceSpec, sequence_specs
from hdrvo_cli.frames import open_source
from hdrvo_cli.tone.curve import noise_map

ROWS = ("rpg_slider_depth", "rpg_slider_depth+dark", "rpg_slider_depth+exposure-ramp",
        "switch", "bright-switch", "low-texture")


def benchmark_rows() -> dict[str, SequenceSpec]:
    """The VO benchmark's rows (``benchmarks/vo_sequences.json``, those present), by name."""
    specs = {}
    for path, degradations, _ in rows(REPO / "benchmarks" / "vo_sequences.json"):
        for spec in sequence_specs([path], degradations=degradations):
            specs[spec.name] = spec
    return specs


def row_images(spec: SequenceSpec) -> list[np.ndarray]:
    """The frames of a row as the benchmark feeds them (degradations with its seed, 0)."""
    with open_source(spec.origin) as source:
        frames = list(source)
    if spec.degradation:
        name, params = parse_degradation(spec.degradation)
        frames = list(degrade_frames(frames, name, count=len(frames), **params))
    return [f.image for f in frames]


def stats(model: str, images: list[np.ndarray], every: int) -> np.ndarray:
    """Mean over sampled frames of (mean, noise, FAST-20 corners, FAST-7 corners)."""
    enhancer = create_enhancer(model, **enhancer_options(model, device="cpu"))
    strict, loose = cv2.FastFeatureDetector_create(20), cv2.FastFeatureDetector_create(7)
    samples = []
    for i, image in enumerate(images):
        out = enhancer(image)
        if i % every:
            continue
        out8 = (np.clip(out, 0, 1) * 255 + 0.5).astype(np.uint8)
        samples.append((255 * float(out.mean()), 255 * float(np.median(noise_map(out))),
                     len(strict.detect(out8)), len(loose.detect(out8))))
    return np.mean(samples, axis=0)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--methods", default="none,clahe,tone-net")
    parser.add_argument("--rows", default=",".join(ROWS))
    parser.add_argument("--every", type=int, default=8, help="sample every N-th frame")
    args = parser.parse_args()
    specs = benchmark_rows()
    print(f"{'row':<32}{'method':<14}{'mean':>7}{'noise':>7}{'FAST20':>8}{'FAST7':>8}")
    for row in [r.strip() for r in args.rows.split(",") if r.strip()]:
        if row not in specs:
            print(f"{row:<32}skipped: not a present row of the VO benchmark "
                  "(see docs/vo-benchmark.md)")
            continue
        images = row_images(specs[row])
        for model in [m.strip() for m in args.methods.split(",") if m.strip()]:
            mean, noise, strict, loose = stats(model, images, args.every)
            label = Path(model).parent.name if model.endswith(".npz") else model
            print(f"{row:<32}{label:<14}{mean:>7.1f}{noise:>7.2f}{strict:>8.0f}{loose:>8.0f}")


if __name__ == "__main__":
    main()
