"""The external VO runner: input folder, placeholders, trials in parallel, failures kept."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from hdrvo_cli.errors import HdrvoError
from hdrvo_cli.vo.calib import default_intrinsics, read_intrinsics
from hdrvo_cli.vo.runner import VoJob, check_template, run_jobs, run_vo, write_vo_input
from hdrvo_cli.vo.trajectory import Trajectory, read_tum, write_tum

FAKE_VO = Path(__file__).with_name("fake_vo.py")


@pytest.fixture
def vo_input(tmp_path):
    rng = np.random.default_rng(0)
    frames = [(rng.random((48, 64), dtype=np.float32), 10.0 + 0.05 * i) for i in range(12)]
    return write_vo_input(frames, tmp_path / "input", default_intrinsics(64, 48))


@pytest.fixture
def ground_truth(tmp_path) -> Path:
    t = 10.0 + np.linspace(0, 0.6, 40)
    positions = np.c_[t, np.sin(t), np.zeros_like(t)]
    path = tmp_path / "gt.txt"
    write_tum(path, Trajectory(t, positions, np.tile([0.0, 0.0, 0.0, 1.0], (40, 1))))
    return path


def test_vo_input_folder_serves_dso_and_orbslam(vo_input):
    root = vo_input.root
    names = sorted(p.name for p in (root / "images").iterdir())
    assert names[0] == "0000000010000000000.png" and len(names) == 12
    assert (root / "times.txt").read_text().splitlines()[1] == "1 10.050000000"
    assert (root / "times_ns.txt").read_text().split()[:2] == [n[:-4] for n in names[:2]]
    rgb = (root / "rgb.txt").read_text().splitlines()
    assert len(rgb) == 15 and rgb[3] == f"10.000000000 images/{names[0]}"
    camera = read_intrinsics(root / "camera.txt")
    assert camera.size == (64, 48) and camera.fx == pytest.approx(1.2 * 64)
    assert "Camera.fps: 20.000" in (root / "settings.yaml").read_text()
    assert sorted(p.name for p in (root / "mav0" / "cam0" / "data").iterdir()) == names


def test_nanosecond_trajectories_are_read_in_seconds(vo_input, tmp_path):
    script = tmp_path / "orbslam3_like.py"
    script.write_text(
        "open('KeyFrameTrajectory.txt', 'w').write("
        "'10000000000 0 0 0 0 0 0 1\\n10050000000 1 0 0 0 0 0 1\\n')\n"
    )
    run = run_vo(f"{sys.executable} {script}", vo_input, tmp_path / "o", method="m")
    assert run.status == "ok" and "nanosecond" in run.message
    assert list(run.trajectory.times) == pytest.approx([10.0, 10.05])


def test_trials_run_in_parallel_and_keep_their_order(vo_input, ground_truth, tmp_path):
    template = f"{sys.executable} {FAKE_VO} --times {{times}} --gt {ground_truth} --out {{traj}}"
    jobs = [VoJob(template, vo_input, tmp_path / f"t{k}", "m", k) for k in range(3)]
    runs = run_jobs(jobs, workers=3, timeout=30)
    assert [r.trial for r in runs] == [0, 1, 2]
    assert all(r.status == "ok" and len(r.trajectory) == 12 for r in runs)
    assert read_tum(tmp_path / "t1" / "trajectory.txt").times[0] == pytest.approx(10.0)


def test_known_trajectory_name_and_relative_paths(vo_input, tmp_path, monkeypatch):
    script = tmp_path / "dso_like.py"
    script.write_text(
        "import sys\nopen('result.txt', 'w').write('10.0 0 0 0 0 0 0 1\\n10.05 1 0 0 0 0 0 1\\n')\n"
    )
    run = run_vo(f"{sys.executable} {script.name} files={{images}}", vo_input, tmp_path / "o",
                 method="m", timeout=30)  # fmt: skip
    assert run.status == "failed"  # the script name is relative to the caller's cwd, not tmp
    monkeypatch.chdir(tmp_path)
    run = run_vo(f"{sys.executable} {script.name} files={{images}}", vo_input, tmp_path / "o",
                 method="m", timeout=30)  # fmt: skip
    assert run.status == "ok" and run.message == "result.txt" and len(run.trajectory) == 2
    command = json.loads((tmp_path / "o" / "run.json").read_text())["command"]
    assert command[1] == str(script) and command[2] == f"files={vo_input.root / 'images'}"


def test_failures_are_recorded_not_raised(vo_input, tmp_path):
    missing = run_vo("no-such-vo-binary {images}", vo_input, tmp_path / "a", method="m")
    assert missing.status == "failed" and "cannot start" in missing.message
    silent = run_vo(f"{sys.executable} -c pass", vo_input, tmp_path / "b", method="m")
    assert silent.status == "no trajectory"
    hung = run_vo(f"{sys.executable} -c 'import time; time.sleep(60)'", vo_input,
                  tmp_path / "c", method="m", timeout=0.5)  # fmt: skip
    assert hung.status == "timeout" and hung.seconds < 10
    assert json.loads((tmp_path / "c" / "run.json").read_text())["status"] == "timeout"


def test_template_placeholders_are_checked():
    check_template("mono_tum voc.txt {settings} {seq}")
    with pytest.raises(HdrvoError, match="unknown placeholder"):
        check_template("dso files={image}")
    with pytest.raises(HdrvoError, match="cannot parse"):
        check_template("dso 'unterminated")
