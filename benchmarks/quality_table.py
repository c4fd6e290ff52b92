"""Quality table (issue 5, item 4): every enhancer on held-out synthetic and real frames.

Prints Markdown tables (gradient gain over the input, invariance SSIM, temporal SSIM
without structure) to stdout; ``--json FILE`` also writes the numbers. Networks without
shipped weights are left out with a note on stderr. Prints; asserts nothing.

    python benchmarks/quality_table.py --frames 40 --json /tmp/quality.json
    python benchmarks/quality_table.py --sequences /work/data/testseq --frames 60
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from hdrvo_cli.errors import HdrvoError
from hdrvo_cli.nets.weights import resolve_weights
from hdrvo_cli.progress import progress_bar, stderr_console
from hdrvo_cli.quality import (
    CLASSICAL,
    NETWORKS,
    euroc_views,
    exposure_stack_views,
    quality_table,
    render_markdown,
    results_json,
    sequence_views,
)

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def _available(names: list[str]) -> list[str]:
    kept = []
    for name in names:
        if name in CLASSICAL:
            kept.append(name)
            continue
        try:
            resolve_weights(name)
            kept.append(name)
        except HdrvoError as exc:
            stderr_console.print(f"skipping {name}: {exc}")
    return kept


def _sequence_sets(root: Path, frames: int) -> list:
    """Each subfolder of ``root`` is one condition of one path (DSO layout: images/)."""
    folders = {p.name: (p / "images" if (p / "images").is_dir() else p)
               for p in sorted(root.iterdir()) if p.is_dir()}
    if not folders:
        raise HdrvoError(f"no sequence folders in {root}")
    return [sequence_views(f"synthetic {name}", {name: path}, frames)
            for name, path in folders.items()]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--enhancers", default=",".join(CLASSICAL + NETWORKS),
                        help="comma list of enhancer names or weights paths")
    parser.add_argument("--frames", type=int, default=40,
                        help="frames per sequence (EuRoC, synthetic sequences)")
    parser.add_argument("--data", type=Path, default=DATA, help="the shared real data folder")
    parser.add_argument("--sequences", type=Path, action="append", default=[],
                        help="folder of synthetic test sequences (one subfolder each)")
    parser.add_argument("--same-path", type=Path, action="append", default=[],
                        help="folder whose subfolders are one path under several "
                             "conditions (frame i = same pose: adds invariance)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--json", type=Path, help="also write the results as JSON")
    args = parser.parse_args(argv)

    view_sets = []
    for root in args.same_path:
        folders = {p.name: (p / "images" if (p / "images").is_dir() else p)
                   for p in sorted(root.iterdir()) if p.is_dir()}
        view_sets.append(sequence_views(f"synthetic {root.name}", folders, args.frames))
    for root in args.sequences:
        view_sets += _sequence_sets(root, args.frames)
    view_sets.append(euroc_views(args.data / "euroc_v1_01_micro", frames=args.frames))
    view_sets.append(exposure_stack_views(args.data / "memorial_exposures"))
    enhancers = _available(args.enhancers.split(","))
    with progress_bar() as bar:
        results = quality_table(enhancers, view_sets, device=args.device, progress=bar)
    sys.stdout.write(render_markdown(results))
    if args.json:
        args.json.write_text(results_json(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
