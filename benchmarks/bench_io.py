"""Frame I/O throughput: ``hdrvo enhance`` folder to folder vs a bare OpenCV loop.

Runs on the 95 EuRoC frames (752x480 8-bit gray PNG) in ../shared/data and prints frames/s
for ``none`` and ``clahe`` (clip 3.0, 8x8), each the best of ``--repeats`` runs taken round
robin: hdrvo with its gradient-information report (the default), hdrvo with ``stats=False``,
and a bare ``cv2.imread`` / ``cv2.imwrite`` loop with the same enhancement. The difference
is hdrvo's pipeline overhead (float32 conversion, atomic rename, per-frame objects, and the
optional report). Also times folder to lossless FFV1 video. Prints; asserts nothing.

    python benchmarks/bench_io.py [--repeats 3] [--data ../shared/data/euroc_v1_01_micro]
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import cv2

from hdrvo_cli.enhance import enhance_sequence

DEFAULT_DATA = Path(__file__).resolve().parents[1].parent / "shared/data/euroc_v1_01_micro"


def bare_loop(frames: list[Path], model: str) -> Callable[[Path], None]:
    """imread -> (CLAHE 3.0, 8x8) -> imwrite of every frame, OpenCV only."""
    clahe = cv2.createCLAHE(3.0, (8, 8))

    def run(out: Path) -> None:
        out.mkdir()
        for path in frames:
            image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
            if model == "clahe":
                image = clahe.apply(image)
            cv2.imwrite(str(out / path.name), image)

    return run


def hdrvo(src: Path, model: str, suffix: str = "", **options) -> Callable[[Path], None]:
    """``enhance_sequence(src, out, model)`` without a progress bar."""

    def run(out: Path) -> None:
        enhance_sequence(src, out.with_name(out.name + suffix), model, progress=False, **options)

    return run


def seconds(run: Callable[[Path], None], scratch: Path) -> float:
    """One timed run into a fresh output, removed afterwards."""
    out = Path(tempfile.mkdtemp(dir=scratch)) / "out"
    start = time.perf_counter()
    run(out)
    elapsed = time.perf_counter() - start
    shutil.rmtree(out.parent)
    return elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    src = args.data / "cam0" / "data"
    if not src.is_dir():
        raise SystemExit(f"benchmark data not found: {src} (see ../shared/data/README.md)")
    frames = sorted(src.glob("*.png"))
    h, w = cv2.imread(str(frames[0]), cv2.IMREAD_UNCHANGED).shape
    print(
        f"{len(frames)} frames {w}x{h} from {src}; {os.cpu_count()} CPUs, load average "
        f"{os.getloadavg()[0]:.1f}, OpenCV {cv2.__version__}, best of {args.repeats}"
    )
    pipelines = []
    for model in ("none", "clahe"):
        pipelines += [
            (f"hdrvo folder->folder {model}", hdrvo(src, model)),
            (f"hdrvo folder->folder {model} --no-stats", hdrvo(src, model, stats=False)),
            (f"bare OpenCV loop {model}", bare_loop(frames, model)),
        ]
    pipelines.append(("hdrvo folder->FFV1 .mkv none", hdrvo(src, "none", ".mkv")))
    times: dict[str, list[float]] = {label: [] for label, _ in pipelines}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeats):  # round robin, so load changes hit every pipeline alike
            for label, run in pipelines:
                times[label].append(seconds(run, Path(tmp)))
    n = len(frames)
    print(f"{'pipeline':<40}{'frames/s':>10}{'ms/frame':>10}")
    for label, runs in times.items():
        best = min(runs)
        print(f"{label:<40}{n / best:>10.1f}{1000 * best / n:>10.2f}")


if __name__ == "__main__":
    main()
