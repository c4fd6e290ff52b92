"""Real VO on several noise draws of one degradation: when tracking starts, and how much.

A degraded row of the VO benchmark is one draw of sensor noise. On the short slider
sequence, ORB-SLAM3's tracked % is mostly set by the frame at which its map initialises,
and that frame can move by ten frames from one noise draw to the next
(docs/vo-benchmark.md). This benchmark runs every method on each draw (``--seeds``) of the
same degradation, one VO run per draw, and prints per method the first tracked frame and
the tracked % of every draw, with their medians.

    python benchmarks/vo_draws.py ../shared/data/rpg_slider_depth --degrade dark \\
        --vo orbslam3 --methods normalize,clahe,tone-net-feature --seeds 1,2,3,4 \\
        --out /tmp/vo_draws
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from hdrvo_cli.errors import HdrvoError
from hdrvo_cli.evaluate import evaluate
from hdrvo_cli.frames.atomic import atomic_write
from hdrvo_cli.progress import log_to_stderr
from hdrvo_cli.vo.ate import tracked_mask
from hdrvo_cli.vo.orbslam3_child import read_times
from hdrvo_cli.vo.trajectory import read_trajectory

REPO = Path(__file__).resolve().parents[1]


def first_tracked_frame(run: dict) -> int | None:
    """The frame at which one VO run of ``results.json`` starts tracking: the first frame
    with a pose whose next frame has one too (DSO writes its reference frame 0 alone, long
    before it initialises). None: no pose."""
    trial = Path(run["out"])
    path = trial / run.get("message", "")
    if run.get("status") != "ok" or not path.is_file():
        return None
    times = read_times(trial.parent / "input" / "times.txt")
    # DSO (kfonly=0) and ORB-SLAM3 write a pose for every frame they track: no gaps bridged
    posed = np.flatnonzero(tracked_mask(times, read_trajectory(path).times, max_gap=0.0))
    if not len(posed):
        return None
    starts = posed[np.isin(posed + 1, posed)]
    return int(starts[0] if len(starts) else posed[0])


def draws(results: dict) -> dict[str, tuple[int | None, float]]:
    """method -> (first tracked frame, tracked %) of the one run per method in ``results``."""
    out = {}
    for cell in results["cells"]:
        runs = cell["vo"]["runs"]
        out[cell["method"]] = (first_tracked_frame(runs[0]) if runs else None,
                               cell["vo"]["tracked_percent"] or 0.0)
    return out


def table(per_seed: dict[int, dict[str, tuple[int | None, float]]], methods: list[str]) -> str:
    """Markdown: per method, every draw's first tracked frame and tracked %, and medians."""
    seeds = sorted(per_seed)
    lines = ["| method | first tracked frame (draws " + ", ".join(map(str, seeds)) +
             ") | median | tracked % | median |", "|---|---|---|---|---|"]
    for method in methods:
        cells = [per_seed[s].get(method, (None, 0.0)) for s in seeds]
        first = [c[0] for c in cells]
        # a run that never tracks starts "after the end": it sorts last for the median
        never = max((f for f in first if f is not None), default=0) + 1000
        median = statistics.median([never if f is None else f for f in first])
        lines.append(f"| {method} | " + ", ".join("-" if f is None else str(f) for f in first)
                     + f" | {'-' if median >= never else f'{median:g}'} | "
                     + ", ".join(f"{c[1]:.0f}" for c in cells)
                     + f" | {statistics.median(c[1] for c in cells):.0f} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sequence", type=Path)
    parser.add_argument("--degrade", required=True,
                        help="one degradation, e.g. dark or overexposed:gain=64")
    parser.add_argument("--vo", choices=("dso", "orbslam3"), required=True)
    parser.add_argument("--methods", default="none,normalize,ghe,clahe,tone-net")
    parser.add_argument("--seeds", default="0,1,2,3,4",
                        help="noise draws (the VO benchmark's rows are draw 0)")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--dso-bin", default=os.environ.get("HDRVO_DSO_BIN"))
    parser.add_argument("--orb-vocabulary", default=str(
        REPO.parent / "shared" / "vo" / "ORBvoc_generic_k10L5.txt"))
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--overwrite", action="store_true")
    args = parser.parse_args()
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    try:
        seeds = [int(s) for s in args.seeds.split(",") if s.strip()]
    except ValueError:
        sys.exit(f"vo_draws: error: --seeds must be integers, got {args.seeds!r}")
    log_to_stderr()
    per_seed = {}
    try:
        for seed in seeds:
            folder = args.out / f"seed-{seed}"
            evaluate([args.sequence], folder, methods=methods, degradations=[args.degrade],
                     recorded=False, vo=args.vo, dso_bin=args.dso_bin,
                     orb_vocabulary=args.orb_vocabulary, trials=1, jobs=args.jobs,
                     seed=seed, overwrite=args.overwrite)
            per_seed[seed] = draws(json.loads((folder / "results.json").read_text()))
    except HdrvoError as exc:
        sys.exit(f"vo_draws: error: {exc}")
    header = (f"Measured {datetime.now(timezone.utc):%Y-%m-%d} on {platform.node()} "
              f"({os.cpu_count()} CPU cores): `python benchmarks/vo_draws.py "
              f"{' '.join(sys.argv[1:])}`")
    text = f"{header}\n\n{args.vo}, {args.sequence.name}+{args.degrade}\n\n" + \
        table(per_seed, methods) + "\n"
    atomic_write(args.out / "vo_draws.md", text.encode())
    print(text)


if __name__ == "__main__":
    main()
