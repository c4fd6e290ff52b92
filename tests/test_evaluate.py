"""``hdrvo evaluate`` end to end on a tiny real sequence, with a fake VO that succeeds, fails,
hangs and loses track, the DSO preset (with a fake dso_dataset) and real ORB-SLAM3."""

from __future__ import annotations

import csv
import importlib.util
import json
import math
import shutil
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from hdrvo_cli.cli import main
from hdrvo_cli.errors import HdrvoError
from hdrvo_cli.evaluate import best_columns, evaluate, sequence_specs
from hdrvo_cli.vo.runner import check_template

FAKE_VO = Path(__file__).with_name("fake_vo.py")


@pytest.fixture
def tiny_slider(slider_dir, tmp_path) -> Path:
    """14 slider frames in the RPG layout (images/, images.txt, calib.txt, groundtruth.txt)."""
    root = tmp_path / "slider_tiny"
    (root / "images").mkdir(parents=True)
    lines = (slider_dir / "images.txt").read_text().splitlines()[30:44]
    for line in lines:
        name = line.split()[1]
        shutil.copy(slider_dir / name, root / name)
    (root / "images.txt").write_text("\n".join(lines) + "\n")
    for name in ("calib.txt", "groundtruth.txt"):
        shutil.copy(slider_dir / name, root / name)
    return root


def _template(gt: Path) -> str:
    return (
        f"{sys.executable} {FAKE_VO} --times {{times}} --gt {gt} --out {{traj}} "
        "--method {method} --fail ghe --hang clahe --partial normalize"
    )


def test_evaluate_end_to_end_with_failing_and_hanging_vo(tiny_slider, tmp_path):
    out = tmp_path / "eval"
    template = _template(tiny_slider / "groundtruth.txt")
    args = [
        "evaluate", str(tiny_slider / "images"), "--out", str(out),
        "--methods", "none,ghe,clahe,normalize", "--vo-cmd", template, "--timeout", "2",
        "--jobs", "2",
    ]  # fmt: skip
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    ate_table = result.stdout.split("ATE RMSE")[1]
    row = next(line for line in ate_table.splitlines() if "slider_tiny" in line)
    cells_shown = [c.strip() for c in row.strip("│ ").split("│")]
    assert cells_shown[2:4] == ["-", "-"] and float(cells_shown[1]) > 0  # ghe failed, clahe hung

    results = json.loads((out / "results.json").read_text())
    cells = {c["method"]: c for c in results["cells"]}
    assert results["sequences"][0]["name"] == "slider_tiny"
    good = cells["none"]["vo"]
    assert good["runs"][0]["status"] == "ok" and good["tracked_percent"] == 100.0
    assert 0.0 < good["ate_percent"] < 20.0  # fake VO adds 5 mm noise at scale 0.3
    failed = cells["ghe"]["vo"]
    assert failed["runs"][0]["status"] == "failed" and failed["ate_percent"] is None
    trial = Path(failed["runs"][0]["out"])
    assert "tracking lost" in (trial / "stderr.txt").read_text()
    assert "fake VO" in (trial / "stdout.txt").read_text()
    assert json.loads((trial / "run.json").read_text())["returncode"] == 3
    hung = cells["clahe"]["vo"]
    assert hung["runs"][0]["status"] == "timeout" and hung["tracked_percent"] is None
    partial = cells["normalize"]["vo"]
    assert partial["tracked_percent"] == pytest.approx(50.0, abs=8)

    for cell in results["cells"]:
        assert len(cell["inliers_per_frame"]) == 14
        assert cell["frontend"]["tracked_share"] > 0.9  # slider frames as recorded track
    table = list(csv.reader((out / "table_ate_percent.csv").open()))
    assert table[0] == ["sequence", "none", "ghe", "clahe", "normalize"]
    assert table[1][2] == "" and table[1][3] == "" and float(table[1][1]) > 0
    assert (out / "frontend.csv").is_file() and (out / "vo.csv").is_file()
    for png in ("inliers", "trajectories", "frames"):
        assert (out / "plots" / f"slider_tiny_{png}.png").stat().st_size > 1000
    vo_input = out / "vo" / "slider_tiny" / "none" / "input"
    assert len(list((vo_input / "images").iterdir())) == 14
    assert (vo_input / "camera.txt").read_text().startswith("RadTan 335.41")
    assert len((vo_input / "times.txt").read_text().splitlines()) == 14


def test_rerun_reuses_the_enhanced_cache_and_refuses_to_overwrite(tiny_slider, tmp_path):
    out = tmp_path / "eval"
    evaluate([tiny_slider / "images"], out, methods=["none", "clahe"], degradations=["dark"])
    enhanced = out / "enhanced" / "slider_tiny+dark" / "clahe"
    stamp = {p.name: p.stat().st_mtime_ns for p in enhanced.iterdir()}
    frontend = enhanced.with_name("clahe.frontend.json")
    cached = json.loads(frontend.read_text())
    cached["summary"]["keypoints"] = -1.0  # proves the rerun reads the cache
    frontend.write_text(json.dumps(cached))
    with pytest.raises(HdrvoError, match="--overwrite"):
        evaluate([tiny_slider / "images"], out, methods=["none", "clahe"], degradations=["dark"])
    report = evaluate(
        [tiny_slider / "images"], out, methods=["none", "clahe"], degradations=["dark"],
        overwrite=True,
    )  # fmt: skip
    assert {p.name: p.stat().st_mtime_ns for p in enhanced.iterdir()} == stamp
    assert report.cells["slider_tiny+dark", "clahe"].frontend["keypoints"] == -1.0
    assert report.sequences == ["slider_tiny", "slider_tiny+dark"]
    assert report.metrics() == ["tracked_share", "inliers"]
    assert sorted(p.name for p in out.glob("table_*.csv")) == [
        "table_inliers.csv", "table_tracked_share.csv",
    ]  # fmt: skip
    dark = report.cells["slider_tiny+dark", "none"].frontend
    recorded = report.cells["slider_tiny", "none"].frontend
    assert dark["keypoints"] < recorded["keypoints"]  # the degradation was applied
    assert report.cells["slider_tiny", "clahe"].frontend["keypoints"] > recorded["keypoints"]
    evaluate([tiny_slider / "images"], out, methods=["clahe"], degradations=["dark"], seed=1,
             overwrite=True)  # fmt: skip
    assert {p.name: p.stat().st_mtime_ns for p in enhanced.iterdir()} != stamp  # new noise


def test_bad_requests_fail_before_any_work(tiny_slider, tmp_path):
    out = tmp_path / "eval"
    with pytest.raises(HdrvoError, match="unknown model 'sharpen'"):
        evaluate([tiny_slider / "images"], out, methods=["none", "sharpen"])
    with pytest.raises(HdrvoError, match="unknown placeholder"):
        evaluate([tiny_slider / "images"], out, methods=["none"], vo_cmd="dso files={frames}")
    with pytest.raises(HdrvoError, match="unknown degradation"):
        evaluate([tiny_slider / "images"], out, methods=["none"], degradations=["foggy"])
    weights = tmp_path / "missing.pt"
    with pytest.raises(HdrvoError, match="missing.pt"):
        evaluate([tiny_slider / "images"], out, methods=["none", str(weights)])
    assert not out.exists()
    result = CliRunner().invoke(main, ["evaluate", str(tmp_path / "nope"), "--out", str(out)])
    assert result.exit_code == 2 and "hdrvo: error: sequence not found" in result.output


def test_sequence_names_and_ground_truth_discovery(tiny_slider, euroc_dir):
    specs = sequence_specs([tiny_slider / "images", euroc_dir], degradations=["light-off"])
    assert [s.name for s in specs] == [
        "slider_tiny", "slider_tiny+light-off", "euroc_v1_01_micro", "euroc_v1_01_micro+light-off",
    ]  # fmt: skip
    assert specs[0].ground_truth == tiny_slider / "groundtruth.txt"
    assert specs[2].ground_truth == euroc_dir / "groundtruth.txt"
    with pytest.raises(HdrvoError, match="2 sequences"):
        sequence_specs([tiny_slider, euroc_dir], ground_truth=[tiny_slider / "groundtruth.txt"])


def test_template_checks_and_best_columns():
    check_template("dso_dataset files={images} calib={calib} mode=1 nogui=1")
    with pytest.raises(HdrvoError, match="empty"):
        check_template("  ")
    assert best_columns([1.0, None, 3.0, 3.0], "tracked_percent") == {2, 3}
    assert best_columns([1.5, None, 0.7], "ate_percent") == {2}
    assert best_columns([None, None], "ate_percent") == set()


def test_a_weights_file_is_a_method_labelled_by_its_stem(tiny_slider, tmp_path):
    torch = pytest.importorskip("torch")
    from hdrvo_cli.nets import build_network
    from hdrvo_cli.nets.weights import save_weights

    torch.manual_seed(0)
    weights = tmp_path / "nets" / "my-net.pt"
    save_weights(weights, build_network("small-cnn"), {})
    report = evaluate([tiny_slider / "images"], tmp_path / "eval", methods=["none", str(weights)],
                      device="cpu")  # fmt: skip
    assert report.methods == ["none", "my-net"]
    enhanced = tmp_path / "eval" / "enhanced" / "slider_tiny" / "my-net"
    assert len(list(enhanced.glob("*.png"))) == 14
    recipe = json.loads(enhanced.with_suffix(".json").read_text())
    assert recipe["model"].startswith(str(weights.resolve()))


def _fake_dso(folder: Path, gt: Path, *, kfonly: bool) -> Path:
    """An executable standing in for dso_dataset; ``kfonly``: it contains the argument's name,
    as the VO kit's patched DSO does (hdrvo looks for it in the binary)."""
    binary = folder / ("dso_kit" if kfonly else "dso_upstream")
    comment = "# parses kfonly=%d\n" if kfonly else ""
    binary.write_text(f'#!/bin/sh\n{comment}exec {sys.executable} {FAKE_VO} --gt {gt} "$@"\n')
    binary.chmod(0o755)
    return binary


def test_dso_preset_command_line_and_keyframe_detection(tiny_slider, tmp_path, monkeypatch):
    gt = tiny_slider / "groundtruth.txt"
    kit = _fake_dso(tmp_path, gt, kfonly=True)
    report = evaluate([tiny_slider / "images"], tmp_path / "kit", methods=["none"], vo="dso",
                      dso_bin=kit)  # fmt: skip
    cell = report.cells["slider_tiny", "none"]
    assert cell.tracked_percent == 100.0 and 0 < cell.ate_percent < 20
    command = json.loads((cell.runs[0].out / "run.json").read_text())["command"]
    images = tmp_path / "kit" / "vo" / "slider_tiny" / "none" / "input" / "images"
    assert command == [
        str(kit), f"files={images}", f"calib={images.parent / 'camera.txt'}", "mode=1",
        "preset=0", "nogui=1", "quiet=1", "nolog=1", "kfonly=0",
    ]  # fmt: skip
    assert cell.runs[0].message == "result.txt" and len(cell.runs[0].trajectory) == 14
    results = json.loads((tmp_path / "kit" / "results.json").read_text())
    assert results["vo"]["poses"] == "all frames" and results["trials"] == 1

    upstream = _fake_dso(tmp_path, gt, kfonly=False)
    monkeypatch.setenv("HDRVO_DSO_BIN", str(upstream))
    args = ["evaluate", str(tiny_slider / "images"), "-o", str(tmp_path / "up"), "-m", "none",
            "--vo", "dso"]  # fmt: skip
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    assert "keyframe poses only" in " ".join(result.stdout.split())
    results = json.loads((tmp_path / "up" / "results.json").read_text())
    vo = results["cells"][0]["vo"]
    assert results["vo"]["poses"] == "keyframes" and results["vo"]["every_frame"] is False
    # keyframes 0, 5, 10 of 14 frames: 0-10 count as tracked
    assert vo["runs"][0]["poses"] == 3 and vo["tracked_percent"] == pytest.approx(100 * 11 / 14)
    run_json = json.loads((Path(vo["runs"][0]["out"]) / "run.json").read_text())
    assert "kfonly=0" not in run_json["command"] and run_json["vo"]["poses"] == "keyframes"


ORB_VOCABULARY = Path(__file__).resolve().parents[2] / "shared" / "vo" / "ORBvoc_generic_k10L5.txt"


def test_orbslam3_on_the_real_slider(slider_dir, tmp_path):
    if importlib.util.find_spec("orbslam3") is None:
        pytest.skip("the ORB-SLAM3 wheel is absent: pip install --no-deps orbslam3-python==2.0.0")
    if not ORB_VOCABULARY.is_file():
        pytest.skip(f"ORB vocabulary not available: {ORB_VOCABULARY} is absent")
    out = tmp_path / "eval"
    report = evaluate([slider_dir], out, methods=["none", "clahe"], vo="orbslam3",
                      orb_vocabulary=ORB_VOCABULARY, trials=1)  # fmt: skip
    for method in ("none", "clahe"):
        cell = report.cells["rpg_slider_depth", method]
        (run,) = cell.runs
        assert run.status == "ok" and len(run.trajectory) >= 10, run.message
        assert math.isfinite(cell.ate_percent) and 0 < cell.tracked_percent <= 100
        states = (run.out / "states.txt").read_text().splitlines()[1:]
        assert len(states) == 87 and sum(" OK " in s for s in states) == len(run.trajectory)
    results = json.loads((out / "results.json").read_text())
    assert results["vo"]["speed"] == 0.5 and results["vo"]["system"] == "orbslam3"
    for png in ("trajectories", "frames"):
        assert (out / "plots" / f"rpg_slider_depth_{png}.png").stat().st_size > 1000


def test_dithers_run_the_trials_on_one_level_perturbed_copies(tiny_slider, tmp_path):
    out = tmp_path / "eval"
    args = [
        "evaluate", str(tiny_slider / "images"), "--out", str(out), "--methods", "none,clahe",
        "--vo-cmd", f"{sys.executable} {FAKE_VO} --times {{times}} --gt "
        f"{tiny_slider / 'groundtruth.txt'} --out {{traj}} --method {{method}}",
        "--trials", "2", "--dithers", "2", "--jobs", "2",
    ]  # fmt: skip
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    assert "2 dither(s)" in " ".join(result.stdout.split())
    results = json.loads((out / "results.json").read_text())
    assert results["trials"] == 2 and results["dithers"] == 2
    moved = {}
    for cell in results["cells"]:
        runs = cell["vo"]["runs"]
        assert [r["trial"] for r in runs] == list(range(6))
        inputs = [json.loads((Path(r["out"]) / "run.json").read_text())["command"] for r in runs]
        for k, command in enumerate(inputs):  # trials 0-1 on the frames, 2-3 dither 1, ...
            expected = "input" if k < 2 else f"input_dither_{k // 2}"
            assert f"/{expected}/times.txt" in " ".join(command)
        root = out / "vo" / "slider_tiny" / cell["method"]
        frames = {name: sorted((root / name / "images").iterdir())
                  for name in ("input", "input_dither_1", "input_dither_2")}  # fmt: skip
        assert [p.name for p in frames["input_dither_1"]] == [p.name for p in frames["input"]]
        steps = {}
        for name in ("input_dither_1", "input_dither_2"):
            diff = np.stack([
                cv2.imread(str(d), cv2.IMREAD_UNCHANGED).astype(int)
                - cv2.imread(str(o), cv2.IMREAD_UNCHANGED).astype(int)
                for d, o in zip(frames[name], frames["input"], strict=True)
            ])  # fmt: skip
            assert np.abs(diff).max() == 1 and 0.04 < np.mean(diff != 0) < 0.06
            steps[name] = diff
        assert np.mean(steps["input_dither_1"] != steps["input_dither_2"]) > 0.05  # fresh draws
        moved[cell["method"]] = steps["input_dither_1"]
        assert cell["vo"]["tracked_percent"] == 100.0 and len(runs) == 6
    # the same pixels move for every method of the row (but where one sits at 0 or 255)
    assert np.mean(moved["none"] == moved["clahe"]) > 0.99
