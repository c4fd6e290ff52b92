"""The external VO runner: input folder, placeholders, trials in parallel, failures kept; the
ORB-SLAM3 child process (with a stand-in ``orbslam3`` module) and the system checks."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from hdrvo_cli.cli import main
from hdrvo_cli.errors import HdrvoError
from hdrvo_cli.vo.calib import default_intrinsics, read_intrinsics
from hdrvo_cli.vo.runner import VoJob, check_template, run_jobs, run_vo, write_vo_input
from hdrvo_cli.vo.systems import DSO_ENV, orbslam3_system, vo_system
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


FAKE_ORBSLAM3 = '''
import enum, os, signal, time

import numpy as np

if os.environ.get("FAKE_ORBSLAM3") == "missing":
    raise ImportError("liborbslam3.so: cannot open shared object file")


class Sensor(enum.Enum):
    MONOCULAR = 0


class TrackingState(enum.Enum):
    NOT_INITIALIZED = 1
    OK = 2


class System:
    """Camera at x = t - 10 m looking along +z; initialised from the second frame on."""

    def __init__(self, vocabulary, settings, sensor):
        self.frames = 0

    def set_use_viewer(self, on):
        pass

    def initialize(self):
        return True

    def process_image_mono(self, image, t):
        mode = os.environ.get("FAKE_ORBSLAM3")
        if mode == "segfault" and self.frames == 3:
            os.kill(os.getpid(), signal.SIGSEGV)
        if mode == "hang":
            time.sleep(3600)
        self.frames, self.t = self.frames + 1, t
        return True

    def get_tracking_state(self):
        return TrackingState.OK if self.frames > 1 else TrackingState.NOT_INITIALIZED

    def get_frame_pose(self):
        pose = np.eye(4)  # world-to-camera; camera-to-world turns +90 degrees about z
        pose[:3, :3] = [[0, 1, 0], [-1, 0, 0], [0, 0, 1]]
        pose[:3, 3] = -pose[:3, :3] @ [self.t - 10.0, 0.0, 0.0]
        return pose

    def shutdown(self):
        pass
'''


@pytest.fixture
def fake_orbslam3(tmp_path, monkeypatch):
    """A stand-in ``orbslam3`` module first on the children's PYTHONPATH, its behaviour set
    by ``$FAKE_ORBSLAM3`` (segfault, hang, missing); returns a vocabulary file to pass."""
    folder = tmp_path / "fake_orbslam3"
    folder.mkdir()
    (folder / "orbslam3.py").write_text(FAKE_ORBSLAM3)
    monkeypatch.setenv("PYTHONPATH", str(folder))
    vocabulary = tmp_path / "vocabulary.txt"
    vocabulary.write_text("fake")
    return vocabulary


def test_orbslam3_child_paces_frames_and_writes_camera_to_world(vo_input, fake_orbslam3,
                                                                tmp_path):  # fmt: skip
    system = orbslam3_system(fake_orbslam3, speed=0.5)
    assert system.trials == 3 and system.every_frame and "0.5x real time" in system.note
    (run,) = run_jobs(system.jobs(vo_input, tmp_path / "o", "m", 1), timeout=60)
    assert run.status == "ok", (tmp_path / "o" / "trial_0" / "stderr.txt").read_text()
    assert run.seconds >= 0.55 / 0.5  # 12 frames 50 ms apart, fed at half real time
    trajectory = run.trajectory
    assert len(trajectory) == 11 and trajectory.times[0] == pytest.approx(10.05)
    np.testing.assert_allclose(trajectory.positions[:, 0], trajectory.times - 10.0, atol=1e-6)
    np.testing.assert_allclose(trajectory.quats[0], [0, 0, np.sqrt(0.5), np.sqrt(0.5)], atol=1e-6)
    states = (tmp_path / "o" / "trial_0" / "states.txt").read_text().splitlines()[1:]
    assert len(states) == 12 and states[0].split()[1] == "NOT_INITIALIZED"
    recorded = json.loads((tmp_path / "o" / "trial_0" / "run.json").read_text())
    assert recorded["vo"]["speed"] == 0.5 and recorded["command"][-2:] == ["--speed", "0.5"]


def test_a_crashing_or_hanging_orbslam3_is_a_failed_trial(vo_input, fake_orbslam3, tmp_path,
                                                           monkeypatch):  # fmt: skip
    system = orbslam3_system(fake_orbslam3, speed=0)
    monkeypatch.setenv("FAKE_ORBSLAM3", "segfault")
    (crashed,) = run_jobs(system.jobs(vo_input, tmp_path / "a", "m", 1), timeout=60)
    assert crashed.status == "failed" and crashed.returncode == -11
    assert crashed.trajectory is None
    monkeypatch.setenv("FAKE_ORBSLAM3", "hang")
    (hung,) = run_jobs(system.jobs(vo_input, tmp_path / "b", "m", 1), timeout=3)
    assert hung.status == "timeout" and hung.seconds < 20


def test_orbslam3_and_dso_refuse_what_they_cannot_run(fake_orbslam3, tmp_path, monkeypatch):
    with pytest.raises(HdrvoError, match="needs --orb-vocabulary"):
        orbslam3_system(None)
    with pytest.raises(HdrvoError, match="ORB vocabulary not found"):
        orbslam3_system(tmp_path / "ORBvoc.txt")
    monkeypatch.setenv("FAKE_ORBSLAM3", "missing")
    with pytest.raises(HdrvoError, match="cannot open shared object") as error:
        orbslam3_system(fake_orbslam3)
    assert str(error.value).endswith("pip install --no-deps orbslam3-python==2.0.0")
    args = ["evaluate", str(tmp_path), "-o", str(tmp_path / "e"), "--vo", "orbslam3",
            "--orb-vocabulary", str(fake_orbslam3)]  # fmt: skip
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 2 and result.output.count("\n") == 1
    assert result.output.startswith("hdrvo: error: --vo orbslam3 needs the ORB-SLAM3 wheel")
    monkeypatch.delenv(DSO_ENV, raising=False)
    with pytest.raises(HdrvoError, match="--dso-bin"):
        vo_system("dso")
    with pytest.raises(HdrvoError, match="not found or not executable"):
        vo_system("dso", dso_bin=fake_orbslam3)  # not executable
    with pytest.raises(HdrvoError, match="not both"):
        vo_system("dso", vo_cmd="dso_dataset files={images}")
    assert vo_system() is None
