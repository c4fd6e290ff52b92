"""The VO benchmark: every enhancement method x {DSO, ORB-SLAM3} on every visible sequence.

Rows come from ``benchmarks/vo_sequences.json`` (real sequences as recorded and with
photometric degradations, plus the ``hdrvo synth sequences`` test sequences where they have
been rendered). For each VO system it runs :func:`hdrvo_cli.evaluate.evaluate` into
``OUT/<vo>/`` (enhanced frames are cached once in ``OUT/cache`` and shared), then writes the
paper's Tables I/II side by side: ``OUT/vo_benchmark.md``, ``.csv`` and ``.json``, cells
``ATE % of path length / % frames tracked``, best of each in bold, "-" where VO failed.
With ``--judge MODEL`` it also checks MODEL against issue 10's goals and prints how far off
each one is, and how settled each verdict is over bootstrap copies of the cells' trials
(``--resamples``); ``--update MODEL`` re-runs one retrained method in an earlier run's OUT (its
cells replaced, the others kept; its trials and plots in
``OUT/<vo>/group_N/update/<methods>/``, so a later update keeps an earlier one's).

    python benchmarks/vo_benchmark.py --out /tmp/vo_bench \\
        --dso-bin ~/dso-build/dso/build/bin/dso_dataset \\
        --orb-vocabulary ../shared/vo/ORBvoc_generic_k10L5.txt --judge tone-net
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

import numpy as np

from hdrvo_cli.errors import HdrvoError
from hdrvo_cli.evaluate import evaluate, method_labels
from hdrvo_cli.frames.atomic import atomic_write, atomic_write_csv
from hdrvo_cli.progress import log_to_stderr
from hdrvo_cli.vo.dither import SHARE

REPO = Path(__file__).resolve().parents[1]
CLASSICAL = ("none", "normalize", "ghe", "clahe")
NETWORKS = ("small-cnn", "small-lstm", "ft-cnn", "ft-lstm", "tone-net")
SYSTEMS = ("dso", "orbslam3")
LABELS = {"dso": "DSO", "orbslam3": "ORB-SLAM3"}


def rows(spec_file: Path) -> list[tuple[Path, list[str], set[str]]]:
    """``(sequence path, degradations, methods to leave out)`` for every row group whose path
    exists."""
    spec = json.loads(spec_file.read_text())
    found = []
    for entry in spec["sequences"]:
        path = (REPO / entry["path"]).resolve()
        if path.exists():
            found.append((path, list(entry.get("degradations", [])),
                          set(entry.get("skip_methods", []))))
        else:
            print(f"skipping {entry['path']}: not found", file=sys.stderr)
    synthetic = spec.get("synthetic")
    if synthetic:
        root = (REPO / synthetic["root"]).resolve()
        for name in synthetic["names"]:
            if (root / name / "groundtruth.txt").is_file():
                found.append((root / name, [], set(synthetic.get("skip_methods", []))))
            else:
                print(f"skipping synthetic {name}: {root / name} not rendered "
                      "(see docs/vo-benchmark.md)", file=sys.stderr)
    return found


def check_earlier_run(out: Path, systems: list[str], flag: str) -> None:
    """For ``--resume`` / ``--update`` (``flag``): raise :class:`HdrvoError` unless ``out``
    holds a finished row group of one of ``systems``, so that a mistyped OUT does not start a
    whole benchmark."""
    if not any(next((out / system).glob("group_*/results.json"), None) for system in systems):
        raise HdrvoError(f"{flag}: {out} holds no earlier run of {', '.join(systems)} "
                         f"(no {out}/<vo>/group_N/results.json); leave {flag} out to start one")


def _share_cache(out: Path, folder: Path) -> Path:
    """``folder`` with ``enhanced/`` and ``inputs/`` linked to ``OUT/cache`` (one cache of
    degraded and enhanced frames for every VO system)."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in ("enhanced", "inputs"):
        target = out / "cache" / name
        target.mkdir(parents=True, exist_ok=True)
        link = folder / name
        if not link.is_symlink():
            link.symlink_to(target.resolve(), target_is_directory=True)
    return folder


def _merge(results: Path, update: Path, methods: list[str]) -> None:
    """Replace the cells of ``methods`` in ``results`` by those in ``update``."""
    data, new = json.loads(results.read_text()), json.loads(update.read_text())
    data["cells"] = [c for c in data["cells"] if c["method"] not in methods] + new["cells"]
    data.setdefault("updated", []).append(
        {"methods": methods, "date": datetime.now(timezone.utc).isoformat(timespec="seconds")})
    atomic_write(results, json.dumps(data, indent=1).encode())


def run(out: Path, methods: list[str], groups: list[tuple[Path, list[str], set[str]]],
        args) -> dict:
    """Evaluate every group with each VO system; returns ``{system: results.json dict}``."""
    results = {}
    for system in args.vo:
        folder = out / system
        options = {"dso_bin": args.dso_bin} if system == "dso" else {
            "orb_vocabulary": args.orb_vocabulary, "orb_speed": args.orb_speed}
        started = time.monotonic()
        for i, (path, degradations, skip) in enumerate(groups):
            sub = _share_cache(out, folder / f"group_{i}")
            done = (sub / "results.json").is_file()
            if args.resume and done and not args.update:
                continue
            update = bool(args.update) and done
            todo = [m for m in (args.update if update else methods) if m not in skip]
            target = _share_cache(out, sub / "update" / "+".join(todo)) if update else sub
            evaluate([path], target, methods=todo, degradations=degradations, vo=system,
                     trials=args.trials[system], dithers=args.dithers[system], jobs=args.jobs,
                     timeout=args.timeout, overwrite=True, **options)
            if target is not sub:
                _merge(sub / "results.json", target / "results.json", todo)
        merged: dict = {"cells": [], "sequences": [], "seconds": 0.0}
        for i in range(len(groups)):
            data = json.loads((folder / f"group_{i}" / "results.json").read_text())
            merged["cells"] += data["cells"]
            merged["sequences"] += data["sequences"]
            merged["vo"], merged["trials"] = data["vo"], data["trials"]
            merged["dithers"] = data.get("dithers", 0)
        merged["seconds"] = round(time.monotonic() - started, 1)
        results[system] = merged
    return results


def _cell_values(results: dict) -> dict[tuple[str, str, str], tuple[float | None, float]]:
    """``(system, sequence, method) -> (ATE %, tracked %)``; tracked 0 where VO failed."""
    values = {}
    for system, data in results.items():
        for cell in data["cells"]:
            vo = cell["vo"]
            values[system, cell["sequence"], cell["method"]] = (
                vo["ate_percent"], vo["tracked_percent"] or 0.0)
    return values


def _run_tracked(cell: dict) -> list[float]:
    """The tracked % of each of ``cell``'s trials (a failed trial counts 0); empty without
    per-trial runs."""
    return [run.get("tracked_percent") or 0.0 for run in cell["vo"].get("runs") or []]


def _trials(results: dict, system: str, sequence: str, method: str) -> list[float]:
    """:func:`_run_tracked` of the cell ``(system, sequence, method)``; empty without it."""
    cell = next((c for c in results[system]["cells"]
                 if c["sequence"] == sequence and c["method"] == method), None)
    return [] if cell is None else _run_tracked(cell)


def _ate_goal(ate_rows: int) -> int:
    """The ATE wins the goal asks for: two thirds of the ATE rows, rounded up."""
    return math.ceil(2 * ate_rows / 3)


def _trial_range(results: dict, system: str, sequence: str, method: str) -> str:
    """The lowest and highest tracked % over a cell's trials, e.g. ``"0-95 %"`` ("" without
    per-trial runs); a failed trial counts 0."""
    tracked = _trials(results, system, sequence, method)
    return f"{min(tracked):.0f}-{max(tracked):.0f} %" if tracked else ""


def _trial_mean(results: dict, system: str, sequence: str, method: str) -> float | None:
    """The mean tracked % over a cell's trials (a failed trial counts 0); None without
    per-trial runs."""
    tracked = _trials(results, system, sequence, method)
    return sum(tracked) / len(tracked) if tracked else None


def _fmt(ate: float | None, tracked: float | None, best_ate: bool, best_tracked: bool) -> str:
    if tracked is None:
        return "n/a"
    if ate is None and tracked == 0.0:
        return "-"
    a = "-" if ate is None or math.isnan(ate) else f"{ate:.2f}"
    t = f"{tracked:.0f}"
    return f"{'**' + a + '**' if best_ate else a}/{'**' + t + '**' if best_tracked else t}"


def tables(results: dict, methods: list[str]) -> tuple[str, list[list]]:
    """The Markdown tables (one per VO system) and the CSV rows."""
    values = _cell_values(results)
    lines, csv_rows = [], [["vo", "sequence", "method", "ate_percent", "tracked_percent"]]
    for system, data in results.items():
        sequences = [s["name"] for s in data["sequences"]]
        inputs = (f" on the frames and {data['dithers']} one-level dither(s) of them"
                  if data.get("dithers") else "")
        lines += [f"**{LABELS[system]}** ({data['vo']['note']}; median of {data['trials']} "
                  f"trial(s){inputs}; cells ATE % of path length / % frames tracked)", "",
                  "| sequence | " + " | ".join(methods) + " |",
                  "|---|" + "---|" * len(methods)]
        for seq in sequences:
            row = [values.get((system, seq, m), (None, None)) for m in methods]
            ates = [a for a, t in row if a is not None and t]
            best_t = max(t or 0.0 for _, t in row)
            cells = [_fmt(a, t, a is not None and bool(t) and ates and a == min(ates),
                          bool(t) and t == best_t) for a, t in row]
            lines.append(f"| {seq} | " + " | ".join(cells) + " |")
            csv_rows += [[system, seq, m, a, t] for m, (a, t) in zip(methods, row, strict=True)
                         if t is not None]
        lines.append("")
    return "\n".join(lines), csv_rows


def _model(models: str | dict[str, str], system: str) -> str:
    return models if isinstance(models, str) else models[system]


def _verdicts(results: dict, values: dict, models: str | dict[str, str]
              ) -> tuple[list[tuple[str, str, list[str], str, bool | None]], int, int]:
    """Issue 10's goals on cell values ``(system, sequence, method) -> (ATE %, tracked %)``:
    per row ``(system, sequence, problems, best classical method, ATE won)`` (no problems:
    the tracking goal holds; ATE won None: not an ATE row), and the ATE wins and rows."""
    rows, ate_wins, ate_rows = [], 0, 0
    for system, data in results.items():
        model = _model(models, system)
        for seq in (s["name"] for s in data["sequences"]):
            mine_ate, mine_t = values[system, seq, model]
            best_any = max(t for (s, q, _), (_, t) in values.items() if s == system and q == seq)
            classical = {m: values[system, seq, m] for m in CLASSICAL
                         if (system, seq, m) in values}
            best_name = max(classical, key=lambda m: classical[m][1])
            best_classical = classical[best_name][1]
            problems = []
            if best_any >= 80 and mine_t < 80:
                problems.append(f"tracks {mine_t:.0f} % < 80 % (best method {best_any:.0f} %)")
            if mine_t < best_classical - 5:
                problems.append(f"{best_classical - mine_t:.0f} points below the best classical")
            tracked_classical = [a for a, t in classical.values() if a is not None and t >= 50]
            won = None
            if tracked_classical:
                won = mine_ate is not None and mine_t >= 50 and mine_ate <= min(tracked_classical)
                ate_rows += 1
                ate_wins += won
            rows.append((system, seq, problems, best_name, won))
    return rows, ate_wins, ate_rows


def _resampled_values(results: dict, resamples: int, seed: int) -> list[dict] | None:
    """``resamples`` bootstrap copies of :func:`_cell_values`: each cell's runs drawn again
    with replacement and their medians taken as the cell's are (tracked % over every run, a
    failed one 0; ATE % over the runs with one); None where a cell has no per-run results."""
    rng = np.random.default_rng(seed)
    drawn = {}
    for system, data in results.items():
        for cell in data["cells"]:
            runs = cell["vo"].get("runs") or []
            if not runs:
                return None
            tracked = np.array(_run_tracked(cell))
            ate = np.array([np.nan if run.get("ate_percent") is None else run["ate_percent"]
                            for run in runs])
            picks = rng.integers(0, len(runs), (resamples, len(runs)))
            ates = ate[picks]
            has_ate = ~np.isnan(ates).all(axis=1)
            ate_median = np.full(resamples, np.nan)
            ate_median[has_ate] = np.nanmedian(ates[has_ate], axis=1)
            drawn[system, cell["sequence"], cell["method"]] = (
                ate_median, np.median(tracked[picks], axis=1))
    return [{key: (None if np.isnan(ate[r]) else float(ate[r]), float(tracked[r]))
             for key, (ate, tracked) in drawn.items()} for r in range(resamples)]


def _robustness(results: dict, models: str | dict[str, str], resamples: int,
                seed: int) -> list[str]:
    """How far the judge's counts move when every cell's runs are drawn again: over
    ``resamples`` bootstrap copies (:func:`_resampled_values`), the 5-95 % range of the rows
    meeting the tracking goal and of the ATE wins, the share of copies meeting the ATE goal,
    and each row whose tracking verdict holds, or whose ATE is won, in more than 5 % and
    less than 95 % of them; nothing where a cell has no per-run results."""
    copies = _resampled_values(results, resamples, seed)
    if copies is None:
        return []
    verdicts = [_verdicts(results, values, models) for values in copies]
    met = np.array([sum(not row[2] for row in rows) for rows, _, _ in verdicts])
    wins = np.array([w for _, w, _ in verdicts])
    holds: dict[tuple[str, str], int] = {}
    won: dict[tuple[str, str], int] = {}
    for rows, _, _ in verdicts:
        for system, seq, problems, _, ate_won in rows:
            holds[system, seq] = holds.get((system, seq), 0) + (not problems)
            won[system, seq] = won.get((system, seq), 0) + bool(ate_won)
    ate_rows = np.array([r for _, _, r in verdicts])
    goal = sum(w >= _ate_goal(r) for _, w, r in verdicts)

    def span(counts: np.ndarray) -> str:
        low, high = (f"{q:.0f}" for q in np.percentile(counts, (5, 95)))
        return low if low == high else f"{low}-{high}"

    def unsettled(counts: dict[tuple[str, str], int]) -> str:
        rows = [f"{LABELS[s]} {q} {100 * n / resamples:.0f} %" for (s, q), n in counts.items()
                if 0.05 < n / resamples < 0.95]
        return ", ".join(rows) if rows else "none"

    return [f"Over {resamples} resamples of every cell's runs (drawn with replacement; 5-95 %): "
            f"the tracking goal on {span(met)} of {len(holds)} rows; ATE on {span(wins)} of "
            f"{span(ate_rows)} rows, the ATE goal met in {goal} of the {resamples}",
            f"Rows whose tracking verdict holds in only some resamples: {unsettled(holds)}",
            f"Rows whose ATE is won in only some resamples: {unsettled(won)}"]


def judge(results: dict, models: str | dict[str, str], resamples: int = 0,
          seed: int = 0) -> list[str]:
    """Issue 10's goals for a method against the classical methods, one line each;
    ``models``: one method, or the method to judge per VO system (a model's profiles:
    ``{"dso": "tone-net-direct", "orbslam3": "tone-net-feature"}``). With ``resamples``,
    also how settled the verdicts are (:func:`_robustness`)."""
    values = _cell_values(results)
    rows, ate_wins, ate_rows = _verdicts(results, values, models)
    report = []
    for system, seq, problems, best_name, _ in rows:
        model = _model(models, system)
        verdict = "ok" if not problems else "; ".join(problems)
        spread = {m: _trial_range(results, system, seq, m) for m in (model, best_name)}
        if problems and all(spread.values()):  # is the miss within the run-to-run spread?
            verdict += " (runs: " + ", ".join(f"{m} {r}" for m, r in spread.items()) + ")"
        report.append(f"{LABELS[system]:9s} {seq}: {model} "
                      f"{_fmt(*values[system, seq, model], 0, 0)} -> {verdict}")
    report.append(f"ATE no worse than the best classical method on {ate_wins} of {ate_rows} "
                  f"rows (goal: >= {_ate_goal(ate_rows)})")
    means = []
    for system, data in results.items():
        model = _model(models, system)
        pairs = [(_trial_mean(results, system, seq, model),
                  max((m for m in (_trial_mean(results, system, seq, c) for c in CLASSICAL)
                       if m is not None), default=None))
                 for seq in (s["name"] for s in data["sequences"])]
        pairs = [(mine, best) for mine, best in pairs if mine is not None and best is not None]
        if pairs:
            means.append(f"{LABELS[system]}: {model} "
                         f"{sum(m for m, _ in pairs) / len(pairs):.1f} %, the best classical "
                         f"method per row {sum(b for _, b in pairs) / len(pairs):.1f} %")
    if means:  # less at the mercy of one median than the counts (not a goal)
        report.append("Tracked % averaged over every trial of every row (a failed trial 0): "
                      + "; ".join(means))
    return report + (_robustness(results, models, resamples, seed) if resamples else [])


def _judged(text: str) -> str | dict[str, str]:
    """``--judge``: ``METHOD`` or ``VO=METHOD,...`` naming every VO system."""
    if "=" not in text:
        return text
    pairs = dict(item.split("=", 1) for item in text.split(",") if item.strip())
    if set(pairs) != set(SYSTEMS):
        raise argparse.ArgumentTypeError(f"name a method for each of {', '.join(SYSTEMS)}")
    return pairs


def check_judged(judged: str | dict[str, str], methods: list[str]) -> None:
    """Before any run: the ``--judge`` method(s) must be among ``methods``' column labels
    (a weights file: its stem), and a classical method to judge them against (an
    :class:`HdrvoError` otherwise)."""
    labels = method_labels(methods)
    named = {judged} if isinstance(judged, str) else set(judged.values())
    missing = sorted(m for m in named if m not in labels)
    if missing:
        raise HdrvoError(f"--judge names {', '.join(missing)}, which --methods does not run")
    if not set(CLASSICAL) & set(methods):
        raise HdrvoError(f"--judge needs a classical method in --methods "
                         f"({', '.join(CLASSICAL)}) to judge against")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--sequences", type=Path,
                        default=REPO / "benchmarks" / "vo_sequences.json")
    parser.add_argument("--methods", default=",".join(CLASSICAL + NETWORKS))
    parser.add_argument("--vo", default=",".join(SYSTEMS))
    parser.add_argument("--dso-bin", default=os.environ.get("HDRVO_DSO_BIN"))
    parser.add_argument("--orb-vocabulary", default=str(
        REPO.parent / "shared" / "vo" / "ORBvoc_generic_k10L5.txt"))
    parser.add_argument("--orb-speed", type=float, default=0.5)
    parser.add_argument("--dso-trials", type=int, default=9,
                        help="DSO runs per cell, median taken (DSO's threads make a hard row's "
                             "tracked %% vary from run to run)")
    parser.add_argument("--orb-trials", type=int, default=1,
                        help="ORB-SLAM3 runs per cell and input, median taken (given the same "
                             "frames it often varies little: --orb-dithers shows more)")
    for system, flag, default in (("dso", "--dso-dithers", 0), ("orbslam3", "--orb-dithers", 14)):
        parser.add_argument(flag, type=int, default=default, dest=f"dithers_{system}",
                            metavar="N",
                            help=f"also run the {LABELS[system]} trials on N copies of each "
                                 f"cell's frames with a random {100 * SHARE:.0f} %% of the "
                                 "pixels one gray level up or down (hdrvo_cli.vo.dither)")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--timeout", type=float, default=300.0)
    parser.add_argument("--judge", type=_judged, metavar="METHOD|VO=METHOD,...",
                        help="check this method (or one per VO system, e.g. "
                             "dso=tone-net-direct,orbslam3=tone-net-feature) against issue "
                             "10's goals")
    parser.add_argument("--resamples", type=int, default=1000, metavar="N",
                        help="with --judge: also judge N bootstrap copies of the cells (each "
                             "cell's runs drawn again with replacement) and print how far the "
                             "counts move and which rows' verdicts are not settled (0: off)")
    parser.add_argument("--resume", action="store_true",
                        help="keep row groups an earlier run finished (OUT/<vo>/group_N)")
    parser.add_argument("--update", type=lambda text: text.split(","),
                        help="re-run only these methods (e.g. a retrained model) in an earlier "
                             "run's OUT and replace their cells")
    args = parser.parse_args()
    if args.resamples < 0:
        parser.error(f"--resamples must be >= 0, got {args.resamples}")
    args.vo = [v.strip() for v in args.vo.split(",") if v.strip()]
    args.trials = {"dso": args.dso_trials, "orbslam3": args.orb_trials}
    args.dithers = {system: getattr(args, f"dithers_{system}") for system in SYSTEMS}
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    log_to_stderr()
    started = time.monotonic()
    try:
        if args.judge:
            check_judged(args.judge, methods)
        for flag, given in (("--resume", args.resume), ("--update", args.update)):
            if given:
                check_earlier_run(args.out, args.vo, flag)
        groups = rows(args.sequences)
        if not groups:
            raise HdrvoError(f"no sequence of {args.sequences} is present")
        results = run(args.out, methods, groups, args)
    except HdrvoError as exc:
        sys.exit(f"vo_benchmark: error: {exc}")
    # columns by the labels evaluate gives cells (a weights file: its stem)
    markdown, csv_rows = tables(results, list(method_labels(methods)))
    verdict = judge(results, args.judge, args.resamples) if args.judge else []
    header = (f"Measured {datetime.now(timezone.utc):%Y-%m-%d} on {platform.node()} "
              f"({os.cpu_count()} CPU cores, {platform.processor() or platform.machine()}), "
              f"{time.monotonic() - started:.0f} s: `python benchmarks/vo_benchmark.py "
              f"{' '.join(sys.argv[1:])}`")
    text = header + "\n\n" + markdown + ("\n```\n" + "\n".join(verdict) + "\n```\n"
                                         if verdict else "")
    atomic_write(args.out / "vo_benchmark.md", text.encode())
    atomic_write_csv(args.out / "vo_benchmark.csv", csv_rows[0], csv_rows[1:])
    payload = {"header": header, "methods": methods, "results": results, "judge": verdict}
    atomic_write(args.out / "vo_benchmark.json", json.dumps(payload, indent=1).encode())
    print(text)


if __name__ == "__main__":
    main()
