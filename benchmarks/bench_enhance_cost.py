"""What an enhancer adds to ``hdrvo enhance``, measured as a user's pipeline pays it.

Runs the real ``hdrvo enhance IN OUT -m MODEL --no-progress`` command (a fresh process:
imports, model load, every conversion and copy) on the same frames for ``none`` and each
model, once with the first frame only and once with all of them, round robin, and reports
per model the median over ``--repeats`` of, each from the four runs of one repeat:

- start-up added: ``T(model, 1 frame) - T(none, 1 frame)`` (imports, loading, first frame);
- per-frame added: ``[(T(model, N) - T(model, 1)) - (T(none, N) - T(none, 1))] / (N - 1)``,
  the steady-state cost per frame over ``none``,

and the range of the per-frame figure over the repeats (how noisy the run was).

Frames: the 95 EuRoC frames (752x480) in ../shared/data played ``--loops`` times, and the
same resized to 160x120 (INTER_AREA) played ``--small-loops`` times (a 160x120 frame costs
so little that a process's start-up noise would swamp it over a few hundred frames).
Prints; asserts nothing.

    python benchmarks/bench_enhance_cost.py --models tone-net,clahe,small-cnn --repeats 5
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import cv2

DEFAULT_DATA = Path(__file__).resolve().parents[1].parent / "shared/data/euroc_v1_01_micro"
HDRVO = shutil.which("hdrvo") or "hdrvo"  # the installed console script, as a user runs it


def prepare(frames: list[Path], root: Path, size: tuple[int, int] | None, loops: int
            ) -> tuple[Path, Path]:
    """Folders with ``frames`` repeated ``loops`` times (renamed in order) and with the first
    frame only, resized to ``size`` (w, h)."""
    tag = "native" if size is None else f"{size[0]}x{size[1]}"
    full, one = root / f"{tag}_all", root / f"{tag}_one"
    full.mkdir()
    one.mkdir()
    for i, path in enumerate(frames * loops):
        image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if size is not None:
            image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
        cv2.imwrite(str(full / f"{i:06d}.png"), image)
        if i == 0:
            cv2.imwrite(str(one / f"{i:06d}.png"), image)
    return full, one


def timed(src: Path, model: str, scratch: Path) -> float:
    """Wall-clock seconds of one ``hdrvo enhance`` process into a fresh output."""
    out = scratch / "out"
    command = [HDRVO, "enhance", str(src), str(out), "-m", model, "--no-progress"]
    start = time.perf_counter()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    elapsed = time.perf_counter() - start
    shutil.rmtree(out)
    return elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=DEFAULT_DATA)
    parser.add_argument("--models", default="tone-net,clahe")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--loops", type=int, default=4,
                        help="play the frames this many times at 752x480 (less noise)")
    parser.add_argument("--small-loops", type=int, default=20,
                        help="play the frames this many times at 160x120")
    args = parser.parse_args()
    src = args.data / "cam0" / "data"
    if not src.is_dir():
        raise SystemExit(f"benchmark data not found: {src} (see ../shared/data/README.md)")
    frames = sorted(src.glob("*.png"))
    models = ["none", *[m.strip() for m in args.models.split(",") if m.strip() != "none"]]
    print(f"{len(frames)} EuRoC frames x {args.loops} (752x480) and x {args.small_loops} "
          f"(160x120); {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}; median "
          f"of {args.repeats} round-robin repeats")
    print(f"{'resolution':<12}{'model':<18}{'start-up added (s)':>20}"
          f"{'per frame added (ms)':>22}{'range (ms)':>16}")
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        for size, loops in ((None, args.loops), ((160, 120), args.small_loops)):
            full, one = prepare(frames, root, size, loops)
            n = len(frames) * loops
            startup: dict[str, list[float]] = {model: [] for model in models}
            steady: dict[str, list[float]] = {model: [] for model in models}  # ms per frame
            for _ in range(args.repeats):
                for model in models:
                    first, every = timed(one, model, root), timed(full, model, root)
                    startup[model].append(first)
                    steady[model].append(1000 * (every - first) / (n - 1))
            label = "752x480" if size is None else f"{size[0]}x{size[1]}"
            for model in models[1:]:
                added = [s - b for s, b in zip(startup[model], startup["none"], strict=True)]
                ms = [s - b for s, b in zip(steady[model], steady["none"], strict=True)]
                print(f"{label:<12}{model:<18}{statistics.median(added):>20.3f}"
                      f"{statistics.median(ms):>22.2f}{f'{min(ms):.2f}-{max(ms):.2f}':>16}")
            base = steady["none"]
            print(f"{label:<12}{'(none itself)':<18}{'':>20}{statistics.median(base):>22.2f}"
                  f"{f'{min(base):.2f}-{max(base):.2f}':>16}   <- ms per frame")


if __name__ == "__main__":
    main()
