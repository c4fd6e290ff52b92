"""benchmarks/vo_benchmark.py: the combined tables and the goal check, on hand-made results."""

from __future__ import annotations

import pytest
from benchmark_scripts import load_benchmark

from hdrvo_cli.errors import HdrvoError


@pytest.fixture(scope="module")
def bench():
    return load_benchmark("vo_benchmark")


def _results(cells: dict[str, dict[str, tuple[float | None, float | None]]]) -> dict:
    """``{sequence: {method: (ate, tracked)}}`` -> one system's merged results dict."""
    return {
        "sequences": [{"name": s} for s in cells],
        "vo": {"note": "VO: test"},
        "trials": 1,
        "cells": [{"sequence": s, "method": m, "vo": {"ate_percent": a, "tracked_percent": t}}
                  for s, row in cells.items() for m, (a, t) in row.items()],
    }


def test_tables_bold_the_best_and_dash_failures(bench):
    results = {"dso": _results({"seq": {"none": (6.0, 93.0), "clahe": (0.5, 93.0),
                                        "tone-net": (None, None)}})}
    markdown, rows = bench.tables(results, ["none", "clahe", "tone-net"])
    line = next(row for row in markdown.splitlines() if row.startswith("| seq |"))
    assert line == "| seq | 6.00/**93** | **0.50**/**93** | - |"
    assert ["dso", "seq", "tone-net", None, 0.0] in rows


def test_judge_reports_each_goal(bench):
    results = {"orbslam3": _results({
        "easy": {"none": (4.0, 78.0), "clahe": (1.8, 98.0), "tone-net": (1.5, 95.0)},
        "dark": {"none": (None, None), "clahe": (5.0, 93.0), "tone-net": (6.0, 60.0)},
    })}
    lines = bench.judge(results, "tone-net")
    assert lines[0].endswith("-> ok")
    assert "tracks 60 % < 80 %" in lines[1] and "33 points below the best classical" in lines[1]
    assert lines[-1].startswith("ATE no worse than the best classical method on 1 of 2 rows")


def test_judge_takes_a_method_per_vo_system(bench):
    row = {"none": (4.0, 90.0), "a": (9.0, 40.0), "b": (2.0, 95.0)}
    results = {"dso": _results({"seq": row}), "orbslam3": _results({"seq": dict(row)})}
    lines = bench.judge(results, {"dso": "b", "orbslam3": "a"})
    assert "b 2.00/95 -> ok" in lines[0] and "a 9.00/40" in lines[1]
    assert "50 points below" in lines[1]
    assert lines[-1].startswith("ATE no worse than the best classical method on 1 of 2 rows")
    assert bench._judged("dso=b,orbslam3=a") == {"dso": "b", "orbslam3": "a"}
    assert bench._judged("tone-net") == "tone-net"
    with pytest.raises(Exception, match="orbslam3"):
        bench._judged("dso=b")


def test_judge_shows_the_trial_spread_of_a_miss(bench):
    results = {"dso": _results({"seq": {"none": (4.0, 46.0), "tone-net": (None, 0.0)}})}
    cells = results["dso"]["cells"]
    cells[0]["vo"]["runs"] = [{"tracked_percent": 46.0}] * 3
    cells[1]["vo"]["runs"] = [{"tracked_percent": t} for t in (0.0, 95.3, None)]
    lines = bench.judge(results, "tone-net")
    assert lines[0].endswith("46 points below the best classical "
                             "(runs: tone-net 0-95 %, none 46-46 %)")
    # every trial counts in the average, a failed one as 0: (0 + 95.3 + 0) / 3
    assert lines[-1] == ("Tracked % averaged over every trial of every row (a failed trial 0): "
                         "DSO: tone-net 31.8 %, the best classical method per row 46.0 %")


def test_judge_resamples_the_runs_to_show_unsettled_rows(bench):
    def runs(*tracked: float) -> list[dict]:
        return [{"tracked_percent": t, "ate_percent": 1.0 if t else None} for t in tracked]

    results = {"dso": _results({"steady": {"none": (1.0, 90.0), "tone-net": (1.0, 95.0)},
                                "doubtful": {"none": (1.0, 90.0), "tone-net": (1.0, 95.0)}})}
    per_cell = {("steady", "none"): runs(90, 90, 90), ("steady", "tone-net"): runs(95, 95, 95),
                ("doubtful", "none"): runs(90, 90, 90),
                ("doubtful", "tone-net"): runs(0, 95, 95)}
    for cell in results["dso"]["cells"]:
        cell["vo"]["runs"] = per_cell[cell["sequence"], cell["method"]]
    lines = bench.judge(results, "tone-net", resamples=2000, seed=1)
    assert lines[0].endswith("-> ok") and lines[1].endswith("-> ok")
    spread, unsettled, ate = lines[-3:]
    # the median of three runs drawn from (0, 95, 95) is 0 with probability 7/27
    assert "the tracking goal on 1-2 of 2 rows" in spread
    # a tone-net median of 0 % also loses that row's ATE (a row tracked < 50 % cannot win it)
    assert "ATE on 1-2 of 2 rows, the ATE goal met in " in spread
    assert 1400 <= int(spread.split("met in ")[1].split()[0]) <= 1560  # 20/27 of 2000
    assert unsettled.startswith("Rows whose tracking verdict holds in only some resamples: "
                                "DSO doubtful ")
    share = float(unsettled.rsplit(" ", 2)[-2])
    assert 70 <= share <= 78
    assert ate.startswith("Rows whose ATE is won in only some resamples: DSO doubtful ")
    assert bench.judge(results, "tone-net") == lines[:-3]  # resampling only adds lines


def test_judge_needs_its_method_and_a_classical_one_before_any_run(bench):
    bench.check_judged("tone-net", ["none", "tone-net"])
    bench.check_judged({"dso": "b", "orbslam3": "a"}, ["ghe", "a", "b"])
    bench.check_judged("mine", ["clahe", "runs/mine.npz"])  # a weights file by its stem
    with pytest.raises(HdrvoError, match="needs a classical method"):
        bench.check_judged("tone-net", ["tone-net", "small-cnn"])
    with pytest.raises(HdrvoError, match="names b, which --methods does not run"):
        bench.check_judged({"dso": "b", "orbslam3": "a"}, ["none", "a"])


def test_resume_and_update_need_an_earlier_run(bench, tmp_path):
    """A mistyped OUT with --resume or --update is an error, not a whole new benchmark."""
    with pytest.raises(HdrvoError, match="holds no earlier run of dso, orbslam3"):
        bench.check_earlier_run(tmp_path / "typo", ["dso", "orbslam3"], "--resume")
    unfinished = tmp_path / "out" / "orbslam3" / "group_0"
    unfinished.mkdir(parents=True)
    with pytest.raises(HdrvoError, match="--update"):
        bench.check_earlier_run(tmp_path / "out", ["orbslam3"], "--update")
    (unfinished / "results.json").write_text("{}")
    bench.check_earlier_run(tmp_path / "out", ["dso", "orbslam3"], "--resume")
