"""The README's picture: one hard row of the VO benchmark for none, CLAHE and tone-net — the
middle frame each method produced, and what DSO made of each (trajectory over ground truth
and tracked/lost over time). Runs ``hdrvo evaluate`` for that row, stacks its two plots into
``docs/img/frontpage.png``.

    python benchmarks/frontpage.py --dso-bin ~/dso-build/dso/build/bin/dso_dataset \\
        [--degrade dark] [--out /tmp/frontpage]
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import cv2
import numpy as np

from hdrvo_cli.evaluate import evaluate
from hdrvo_cli.frames.atomic import atomic_write
from hdrvo_cli.progress import log_to_stderr

REPO = Path(__file__).resolve().parents[1]
SEQUENCE = REPO.parent / "shared" / "data" / "rpg_slider_depth"


def stack(paths: list[Path]) -> np.ndarray:
    """The images one above the other on white, left-aligned."""
    images = [cv2.imread(str(p), cv2.IMREAD_COLOR) for p in paths]
    width = max(im.shape[1] for im in images)
    padded = [cv2.copyMakeBorder(im, 0, 0, 0, width - im.shape[1], cv2.BORDER_CONSTANT,
                                 value=(255, 255, 255)) for im in images]
    return np.vstack(padded)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--dso-bin", default=os.environ.get("HDRVO_DSO_BIN"))
    parser.add_argument("--degrade", default="dark")
    parser.add_argument("--methods", default="none,clahe,tone-net")
    parser.add_argument("--out", type=Path, default=Path("/tmp/hdrvo_frontpage"))
    args = parser.parse_args()
    log_to_stderr()
    report = evaluate([SEQUENCE], args.out, methods=args.methods.split(","),
                      degradations=[args.degrade], recorded=False, vo="dso",
                      dso_bin=args.dso_bin, overwrite=True)
    row = report.sequences[0]
    image = stack([args.out / "plots" / f"{row}_frames.png",
                   args.out / "plots" / f"{row}_trajectories.png"])
    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise SystemExit("frontpage: cannot encode the picture")
    target = REPO / "docs" / "img" / "frontpage.png"
    target.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(target, data.tobytes())
    print(f"wrote {target} ({image.shape[1]}x{image.shape[0]}) from {args.out}")


if __name__ == "__main__":
    main()
