"""Quality table (issue 5, item 4): every enhancer on held-out synthetic and real frames.

Prints Markdown tables (gradient gain over the input, invariance SSIM, temporal SSIM
without structure) to stdout; ``--json FILE`` also writes the numbers. Networks without
shipped weights are left out with a note on stderr. Prints; asserts nothing.

    python benchmarks/quality_table.py --frames 40 --json /tmp/quality.json
    python benchmarks/quality_table.py --testseq /work/data/testseq --frames 60
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from hdrvo_cli.errors import HdrvoError
from hdrvo_cli.nets.weights import resolve_weights
from hdrvo_cli.progress import progress_bar, stderr_console
from hdrvo_cli.quality import (
    CLASSICAL,
    NETWORKS,
    Quality,
    euroc_views,
    exposure_stack_views,
    heldout_views,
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


def _test_sequence_sets(root: Path, frames: int, scale: float) -> list:
    """``hdrvo synth sequences`` output: the main-room conditions share one path (frame i is
    one pose in all of them: invariance across conditions); ``low-texture`` is another room."""
    folders = {p.name: p / "images" for p in sorted(root.iterdir()) if (p / "images").is_dir()}
    if not folders:
        raise HdrvoError(f"no test sequences (CONDITION/images/) in {root}")
    other = {k: v for k, v in folders.items() if k == "low-texture"}
    main_room = {k: v for k, v in folders.items() if k not in other}
    sets = [sequence_views("synthetic test sequences", main_room, frames, scale)] \
        if main_room else []
    return sets + [sequence_views(f"synthetic {k}", {k: v}, frames, scale)
                   for k, v in other.items()]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--enhancers", default=",".join(CLASSICAL + NETWORKS),
                        help="comma list of enhancer names or weights paths")
    parser.add_argument("--frames", type=int, default=40,
                        help="frames per sequence (EuRoC, synthetic sequences)")
    parser.add_argument("--data", type=Path, default=DATA, help="the shared real data folder")
    parser.add_argument("--testseq", type=Path,
                        help="output of `hdrvo synth sequences` (CONDITION/images/ folders)")
    parser.add_argument("--heldout", type=Path,
                        help="an `hdrvo augment` set: score its held-out scenes")
    parser.add_argument("--heldout-limit", type=int, default=48,
                        help="at most this many held-out triplets and recurrent pairs each")
    parser.add_argument("--unseen-by", type=Path,
                        help="with --heldout: score only scenes absent from this manifest "
                             "(the one the networks were trained on)")
    parser.add_argument("--scale", type=float, default=1.0,
                        help="resize the real frames (EuRoC, exposure stack) first")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--json", type=Path, help="also write the results as JSON")
    parser.add_argument("--merge", type=Path, nargs="+",
                        help="only render the tables of these --json files (e.g. one run per "
                             "enhancer group), in the order of --enhancers")
    args = parser.parse_args(argv)
    if args.merge:
        order = args.enhancers.split(",")
        rows = [Quality(**row) for path in args.merge for row in json.loads(path.read_text())]
        rows = sorted((r for r in rows if r.enhancer in order),
                      key=lambda r: order.index(r.enhancer))
        sys.stdout.write(render_markdown(rows))
        return 0

    view_sets = _test_sequence_sets(args.testseq, args.frames, 1.0) if args.testseq else []
    if args.heldout:
        view_sets.append(heldout_views(args.heldout, unseen_by=args.unseen_by,
                                       limit=args.heldout_limit))
    view_sets.append(euroc_views(args.data / "euroc_v1_01_micro", frames=args.frames,
                                 scale=args.scale))
    view_sets.append(exposure_stack_views(args.data / "memorial_exposures", scale=args.scale))
    enhancers = _available(args.enhancers.split(","))
    with progress_bar() as bar:
        results = quality_table(enhancers, view_sets, device=args.device, progress=bar)
    sys.stdout.write(render_markdown(results))
    if args.json:
        args.json.write_text(results_json(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
