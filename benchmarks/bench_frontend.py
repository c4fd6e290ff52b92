"""Front-end benchmark (issue 6, item 3): how trackable each enhancer makes hard sequences.

Runs :func:`hdrvo_cli.evaluate.evaluate` without VO (front-end metrics only, see
:mod:`hdrvo_cli.vo.frontend`) on

- the synthetic condition sequences (every sub-folder of ``--synthetic`` that
  :func:`hdrvo_cli.frames.open_source` reads; skipped with a note when absent), and
- the real RPG ``slider_depth`` sequence as recorded and with the four photometric
  degradations of :mod:`hdrvo_cli.degrade` applied in linear space (dark, also with
  factor 0.03, light-off, overexposed with gain 24, exposure-ramp; otherwise default
  parameters, seed 0),

for every method in ``--methods`` whose enhancer can be created (networks without weights
are left out with a note on stderr). Prints Markdown tables (best per row in bold) to
stdout; results and the cached enhanced frames stay in ``--out``. Prints; asserts nothing.

    python benchmarks/bench_frontend.py --out /tmp/hdrvo_bench_frontend
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

from hdrvo_cli.enhance import enhancer_options
from hdrvo_cli.enhancers.registry import available_enhancers, create_enhancer
from hdrvo_cli.errors import HdrvoError
from hdrvo_cli.evaluate import METRICS, EvaluationReport, best_columns, evaluate, format_value
from hdrvo_cli.frames import open_source
from hdrvo_cli.synth.sequences import CONDITIONS

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_SLIDER = ROOT.parent / "shared/data/rpg_slider_depth/images"
DEFAULT_SYNTHETIC = Path("/work/data/testseq")
TABLES = ("tracked_share", "inliers", "keypoints", "track_length")
# the slider is recorded dim (mean 58/255): the default gain 8 clips only ~16 % of its pixels,
# gain 24 about 44 %, which is what over-exposure means here; dark:factor=0.03 (5 stops
# under) is a harder darkening next to the default 0.1
SLIDER_DEGRADATIONS = (
    "dark", "dark:factor=0.03", "light-off", "overexposed:gain=24", "exposure-ramp",
)  # fmt: skip


def cpu_name() -> str:
    """The CPU model from /proc/cpuinfo where there is one."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def usable_methods(methods: list[str]) -> list[str]:
    """The methods whose enhancer can be created here; the others are reported on stderr."""
    usable = []
    for method in methods:
        try:
            create_enhancer(method, **enhancer_options(method, device="cpu"))
        except HdrvoError as exc:
            print(f"bench_frontend: leaving out {method}: {exc}", file=sys.stderr)
            continue
        usable.append(method)
    return usable


def synthetic_sequences(folder: Path) -> list[Path]:
    """Sub-folders of ``folder`` that open as frame sources, in name order."""
    if not folder.is_dir():
        print(f"bench_frontend: no synthetic sequences at {folder}", file=sys.stderr)
        return []
    order = {name: i for i, name in enumerate(CONDITIONS)}  # the paper's order first
    subs = [p for p in folder.iterdir() if p.is_dir() and not p.name.startswith(".")]
    found = []
    for sub in sorted(subs, key=lambda p: (order.get(p.name, len(order)), p.name)):
        try:
            with open_source(sub):
                found.append(sub)
        except HdrvoError as exc:
            print(f"bench_frontend: skipping {sub}: {exc}", file=sys.stderr)
    return found


def markdown(report: EvaluationReport, metric: str) -> str:
    """One Markdown table: sequences as rows, methods as columns, best in bold."""
    lines = [
        f"**{METRICS[metric][0]}**",
        "",
        "| sequence | " + " | ".join(report.methods) + " |",
        "|---|" + "---:|" * len(report.methods),
    ]
    for seq, row in zip(report.sequences, report.table(metric), strict=True):
        best = best_columns(row, metric)
        cells = [
            f"**{format_value(v, metric)}**" if i in best else format_value(v, metric)
            for i, v in enumerate(row)
        ]
        lines.append(f"| {seq} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=Path("/tmp/hdrvo_bench_frontend"))
    parser.add_argument("--synthetic", type=Path, default=DEFAULT_SYNTHETIC)
    parser.add_argument("--slider", type=Path, default=DEFAULT_SLIDER)
    parser.add_argument("--methods", default=",".join(available_enhancers()))
    args = parser.parse_args()
    methods = usable_methods([m for m in args.methods.split(",") if m])
    print(
        f"machine: {cpu_name()}, {os.cpu_count()} CPU cores; "
        f"methods: {', '.join(methods)}\n"
    )
    runs = []
    synthetic = synthetic_sequences(args.synthetic)
    if synthetic:
        runs.append(("synthetic condition sequences", synthetic, (), args.out / "synthetic"))
    if args.slider.exists():
        runs.append(("RPG slider_depth", [args.slider], SLIDER_DEGRADATIONS, args.out / "slider"))
    for title, sequences, degradations, out in runs:
        started = time.perf_counter()
        report = evaluate(sequences, out, methods=methods, degradations=degradations,
                          device="cpu", overwrite=True)  # fmt: skip
        seconds = time.perf_counter() - started
        print(f"### {title} ({seconds:.0f} s including enhancement; results in {out})\n")
        for metric in TABLES:
            print(markdown(report, metric))


if __name__ == "__main__":
    main()
