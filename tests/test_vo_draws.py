"""benchmarks/vo_draws.py: when a VO run starts tracking, and the per-draw table."""

from __future__ import annotations

from pathlib import Path

import pytest
from benchmark_scripts import load_benchmark


@pytest.fixture(scope="module")
def draws():
    return load_benchmark("vo_draws")


def _run(tmp_path: Path, name: str, posed: list[int], status: str = "ok") -> dict:
    """A VO trial folder as evaluate leaves it: ``input/times.txt`` and a TUM trajectory
    with a pose at each frame of ``posed`` (20 frames at 25 Hz)."""
    method = tmp_path / name
    (method / "input").mkdir(parents=True)
    (method / "input" / "times.txt").write_text(
        "".join(f"{i} {i * 0.04:.9f}\n" for i in range(20)))
    trial = method / "trial_0"
    trial.mkdir()
    (trial / "trajectory.txt").write_text(
        "".join(f"{i * 0.04:.6f} {i} 0 0 0 0 0 1\n" for i in posed))
    return {"out": str(trial), "message": "trajectory.txt", "status": status}


def test_first_tracked_frame_skips_a_lone_reference_pose(draws, tmp_path):
    assert draws.first_tracked_frame(_run(tmp_path, "orb", list(range(6, 20)))) == 6
    dso = _run(tmp_path, "dso", [0, *range(9, 20)])  # DSO: frame 0, then from its init
    assert draws.first_tracked_frame(dso) == 9
    assert draws.first_tracked_frame(_run(tmp_path, "bad", [3, 4], status="failed")) is None


def test_table_gives_every_draw_and_the_medians(draws):
    per_seed = {0: {"a": (3, 97.0), "b": (None, 0.0)},
                1: {"a": (5, 90.0), "b": (10, 80.0)},
                2: {"a": (4, 95.0), "b": (None, 0.0)}}
    lines = draws.table(per_seed, ["a", "b"]).splitlines()
    assert lines[2] == "| a | 3, 5, 4 | 4 | 97, 90, 95 | 95 |"
    assert lines[3] == "| b | -, 10, - | - | 0, 80, 0 | 0 |"  # never tracked twice of three
