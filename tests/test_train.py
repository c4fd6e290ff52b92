"""hdrvo train: each stage lowers its loss on tiny data, resume is exact, CLI and DDP work."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from click.testing import CliRunner

from hdrvo_cli.cli import main
from hdrvo_cli.errors import HdrvoError
from hdrvo_cli.nets.weights import load_network
from hdrvo_cli.training.dataset import SampleSet, read_manifest, select, split_scenes
from hdrvo_cli.training.loop import StageOptions, train, transfer_weights

SIZE = 32


def _texture(rng: np.random.Generator) -> np.ndarray:
    noise = rng.random((SIZE // 4, SIZE // 4))
    return cv2.resize(noise, (SIZE, SIZE), interpolation=cv2.INTER_CUBIC).clip(0, 1)


def _png(root: Path, name: str, image: np.ndarray) -> str:
    cv2.imwrite(str(root / name), np.rint(np.clip(image, 0, 1) * 255).astype(np.uint8))
    return name


def make_manifest(root: Path, scenes: int = 3, poses: int = 4) -> Path:
    """A tiny augment set: per scene and pose a pair, a triplet and a recurrent pair.

    Inputs are the texture darkened (gamma 2.5, gain 0.3) or brightened; references are the
    texture itself, so a network can learn the inverse mapping in a few steps.
    """
    root.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    lines = []
    for s in range(scenes):
        for p in range(poses):
            ref = _texture(rng)
            ref1 = np.roll(ref, 1, axis=1)
            tag = f"s{s}p{p}"
            dark = lambda x: 0.3 * x**2.5  # noqa: E731
            bright = lambda x: np.sqrt(x)  # noqa: E731
            base = {"set": "small", "scene": f"scene{s}", "pose": p, "split": "train",
                    "condition": {}, "source": {}}
            lines.append({**base, "id": f"{tag}-pair", "kind": "pair", "files": {
                "input": _png(root, f"{tag}_in.png", dark(ref)),
                "reference": _png(root, f"{tag}_ref.png", ref)}})
            lines.append({**base, "id": f"{tag}-tri", "kind": "triplet", "files": {
                "reference": f"{tag}_ref.png",
                "y1": f"{tag}_in.png",
                "y2": _png(root, f"{tag}_bright.png", bright(ref))}})
            lines.append({**base, "id": f"{tag}-rec", "kind": "recurrent", "files": {
                "input0": f"{tag}_in.png",
                "input1": _png(root, f"{tag}_in1.png", 1.2 * dark(ref1)),
                "reference0": f"{tag}_ref.png",
                "reference1": _png(root, f"{tag}_ref1.png", ref1)}})
    # a test-split scene that must never be used for training
    lines.append({**lines[0], "id": "held", "scene": "testscene", "split": "test"})
    (root / "manifest.jsonl").write_text("\n".join(json.dumps(line) for line in lines) + "\n")
    return root


@pytest.fixture
def tiny_data(tmp_path: Path) -> Path:
    return make_manifest(tmp_path / "data")


FAST = dict(batch_size=4, lr=1e-2, steps_per_epoch=3, val_samples=4, val_fraction=0.34)


def _params(path: Path) -> dict[str, torch.Tensor]:
    model, _ = load_network(path)
    return model.state_dict()


def test_dataset_holds_out_whole_scenes_and_skips_test_split(tiny_data):
    records = read_manifest(tiny_data)
    pairs = select(records, "pair", "small")
    assert "testscene" not in {r.scene for r in pairs}
    train_part, val_part = split_scenes(pairs, 0.34, seed=0)
    assert {r.scene for r in train_part}.isdisjoint({r.scene for r in val_part})
    assert len(train_part) + len(val_part) == len(pairs) == 12
    sample = SampleSet(val_part, channels=1, crop=(16, 24)).load(0)
    assert sample["input"].shape == (1, 16, 24) and sample["input"].dtype == torch.float32
    with pytest.raises(HdrvoError, match="no training pair samples in set 'ft'"):
        select(records, "pair", "ft")


@pytest.mark.parametrize("model,stage", [("small-cnn", "pretrain"), ("small-cnn", "invariance"),
                                         ("small-lstm", "recurrent")])
def test_each_stage_lowers_its_loss(tiny_data, tmp_path, model, stage):
    out = tmp_path / "run"
    results = train(tiny_data, out, model, [stage],
                    options=StageOptions(epochs=4, **FAST), show_progress=False)
    log = json.loads((out / stage / "log.json").read_text())["epochs"]
    assert len(log) == 4
    assert log[-1]["train_loss"] < log[0]["train_loss"]
    assert {"val_log_rmse", "val_ssim", "val_gain"} <= set(log[-1])
    extra = {"invariance": "val_invariance_ssim", "recurrent": "val_temporal_ssim"}.get(stage)
    if extra:
        assert 0 < log[-1][extra] <= 1
    assert (out / stage / "log.csv").read_text().splitlines()[0].startswith("epoch,step")
    model_net, card = load_network(out / f"{model}.pt")
    assert card["architecture"] == model and card["stages"][0]["stage"] == stage
    assert card["validation"]["val_log_rmse"] == pytest.approx(log[-1]["val_log_rmse"])
    assert results[0].steps == 12


def test_resume_is_bit_identical(tiny_data, tmp_path):
    options = StageOptions(epochs=4, **FAST)
    train(tiny_data, tmp_path / "straight", "small-cnn", ["pretrain"], options=options,
          show_progress=False)
    half = StageOptions(epochs=2, **FAST)
    train(tiny_data, tmp_path / "halves", "small-cnn", ["pretrain"], options=half,
          show_progress=False)
    # disturb the global RNGs: a resumed run must not depend on them
    torch.manual_seed(123)
    np.random.seed(123)
    train(tiny_data, tmp_path / "halves", "small-cnn", ["pretrain"], options=options,
          resume=True, show_progress=False)
    a = _params(tmp_path / "straight" / "small-cnn.pt")
    b = _params(tmp_path / "halves" / "small-cnn.pt")
    assert a.keys() == b.keys()
    for key in a:
        assert torch.equal(a[key], b[key]), key
    log = json.loads((tmp_path / "halves" / "pretrain" / "log.json").read_text())["epochs"]
    assert [row["epoch"] for row in log] == [1, 2, 3, 4]


def test_bf16_training_lowers_the_loss_and_is_recorded(tiny_data, tmp_path):
    options = StageOptions(epochs=4, precision="bf16", **FAST)
    train(tiny_data, tmp_path / "bf16", "small-cnn", ["pretrain"], options=options,
          show_progress=False)
    log = json.loads((tmp_path / "bf16" / "pretrain" / "log.json").read_text())["epochs"]
    assert log[-1]["train_loss"] < log[0]["train_loss"]
    assert all(np.isfinite(row["val_log_rmse"]) for row in log)
    _, card = load_network(tmp_path / "bf16" / "small-cnn.pt")
    assert card["stages"][0]["precision"] == "bf16"
    with pytest.raises(HdrvoError, match="precision"):  # resuming needs the same precision
        train(tiny_data, tmp_path / "bf16", "small-cnn", ["pretrain"],
              options=StageOptions(epochs=5, **FAST), resume=True, show_progress=False)
    with pytest.raises(HdrvoError, match="unknown precision"):
        train(tiny_data, tmp_path / "bad", "small-cnn", ["pretrain"],
              options=StageOptions(epochs=1, precision="int8", **FAST), show_progress=False)


def test_existing_run_needs_resume_or_overwrite(tiny_data, tmp_path):
    options = StageOptions(epochs=1, **FAST)
    train(tiny_data, tmp_path / "r", "small-cnn", ["pretrain"], options=options,
          show_progress=False)
    with pytest.raises(HdrvoError, match="--resume"):
        train(tiny_data, tmp_path / "r", "small-cnn", ["pretrain"], options=options,
              show_progress=False)
    other = StageOptions(epochs=1, **{**FAST, "batch_size": 2})
    with pytest.raises(HdrvoError, match="batch_size"):
        train(tiny_data, tmp_path / "r", "small-cnn", ["pretrain"], options=other, resume=True,
              show_progress=False)


def test_transfer_small_cnn_into_small_lstm():
    from hdrvo_cli.nets import build_network

    torch.manual_seed(0)
    cnn, lstm = build_network("small-cnn"), build_network("small-lstm")
    copied, fresh = transfer_weights(cnn.state_dict(), lstm)
    assert copied > 0 and fresh > 0
    key = "fusion.conv.weight"
    assert torch.equal(lstm.state_dict()[key], cnn.state_dict()[key])


def test_cli_all_stages_with_init(tiny_data, tmp_path):
    runner = CliRunner()
    common = ["--batch-size", "4", "--steps-per-epoch", "2", "--val-samples", "4",
              "--val-fraction", "0.34", "--lr", "1e-3"]
    first = runner.invoke(main, ["train", str(tiny_data), "-m", "small-cnn", "--stage",
                                 "pretrain", "--epochs", "1", "-o", str(tmp_path / "cnn"),
                                 *common])
    assert first.exit_code == 0, first.output
    second = runner.invoke(main, ["train", str(tiny_data), "-m", "small-lstm", "--stages",
                                  "all", "--epochs", "1,1,1", "-o", str(tmp_path / "lstm"),
                                  "--init", str(tmp_path / "cnn" / "small-cnn.pt"), *common])
    assert second.exit_code == 0, second.output
    assert [line.split(":")[0] for line in second.stdout.splitlines()] == [
        "pretrain", "invariance", "recurrent"]
    _, card = load_network(tmp_path / "lstm" / "small-lstm.pt")
    # the card's history starts with the small-cnn stage behind --init
    assert [(s["model"], s["stage"]) for s in card["stages"]] == [
        ("small-cnn", "pretrain"), ("small-lstm", "pretrain"), ("small-lstm", "invariance"),
        ("small-lstm", "recurrent")]
    assert card["stages"][1]["init"]["from"].endswith("small-cnn.pt")
    bad = runner.invoke(main, ["train", str(tiny_data), "-m", "small-cnn", "--stage",
                               "recurrent", "-o", str(tmp_path / "x")])
    assert bad.exit_code == 2 and "recurrent network" in bad.output
    missing = runner.invoke(main, ["train", str(tmp_path), "-m", "small-cnn", "-o",
                                   str(tmp_path / "y")])
    assert missing.exit_code == 2 and "no training manifest" in missing.output


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_ddp_two_processes_gloo(tiny_data, tmp_path):
    out = tmp_path / "ddp"
    script = tmp_path / "hdrvo_main.py"
    script.write_text("from hdrvo_cli.cli import main\nmain()\n")
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc-per-node", "2",
           "--master-port", str(_free_port()), str(script), "train", str(tiny_data),
           "-m", "small-cnn", "--stage", "pretrain", "--epochs", "2", "--batch-size", "2",
           "--steps-per-epoch", "2", "--val-samples", "4", "--val-fraction", "0.34",
           "--threads", "1", "-o", str(out)]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    _, card = load_network(out / "small-cnn.pt")
    assert card["stages"][0]["world_size"] == 2
    assert card["stages"][0]["steps"] == 4
