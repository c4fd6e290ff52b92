"""Weights files: card, round trip, loading by name, refusal of missing names, the wheel."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
import torch

from hdrvo_cli.enhancers.registry import create_enhancer
from hdrvo_cli.errors import HdrvoError
from hdrvo_cli.nets import NETWORK_NAMES, build_network
from hdrvo_cli.nets.weights import (
    FORMAT,
    load_network,
    models_dir,
    read_card,
    save_weights,
    weights_path,
)

REPO = Path(__file__).resolve().parents[1]
CARD = {
    "training_data": {"manifest": "/data/aug/manifest.jsonl", "pairs": 12},
    "stages": [{"stage": "pretrain", "epochs": 1}],
    "validation": {"ssim": 0.5},
}


@pytest.fixture(scope="module")
def small_lstm_file(tmp_path_factory) -> tuple[Path, torch.nn.Module]:
    torch.manual_seed(5)
    net = build_network("small-lstm", widths=(4, 8, 12)).eval()
    path = tmp_path_factory.mktemp("w") / "mine.pt"
    save_weights(path, net, CARD)
    return path, net


def test_round_trip_and_card(small_lstm_file) -> None:
    path, net = small_lstm_file
    loaded, card = load_network(path)
    assert not loaded.training and loaded.config == net.config == card["config"]
    for key, tensor in net.state_dict().items():
        assert torch.equal(tensor, loaded.state_dict()[key])
    assert card["architecture"] == "small-lstm" and card["recurrent"] is True
    assert card["input_mode"] == "gray" and card["format"] == FORMAT
    assert card["training_data"] == CARD["training_data"] and card["validation"]["ssim"] == 0.5
    assert {"date", "hdrvo_version", "normalization", "stages"} <= set(card)
    assert read_card(path) == card
    raw = torch.load(path, weights_only=True)  # plain dict of str and tensors
    assert json.loads(raw["card_json"]) == card
    x = torch.rand(1, 1, 32, 40)
    with torch.no_grad():
        assert torch.equal(net(x)[0], loaded(x)[0])


def test_half_storage(tmp_path) -> None:
    torch.manual_seed(2)
    net = build_network("small-cnn").eval()
    card = save_weights(tmp_path / "half.pt", net, {}, half=True)
    assert card["storage_dtype"] == "float16"
    raw = torch.load(tmp_path / "half.pt", weights_only=True)["state_dict"]
    assert raw["encoder.0.weight"].dtype == torch.float16
    assert raw["encoder.1.num_batches_tracked"].dtype == torch.int64
    loaded, _ = load_network(tmp_path / "half.pt")
    assert loaded.encoder[0].weight.dtype == torch.float32
    torch.testing.assert_close(loaded.encoder[0].weight, net.encoder[0].weight, atol=1e-3,
                               rtol=1e-3)


def test_path_through_registry(small_lstm_file) -> None:
    path, net = small_lstm_file
    enhancer = create_enhancer(str(path))
    assert enhancer.name == "small-lstm" and enhancer.recurrent
    assert enhancer.card["validation"] == CARD["validation"]
    out = enhancer(np.full((20, 30), 0.2, np.float32))
    assert out.shape == (20, 30) and out.dtype == np.float32


def test_load_by_name(small_lstm_file, tmp_path, monkeypatch) -> None:
    path, _ = small_lstm_file
    monkeypatch.setenv("HDRVO_MODELS_DIR", str(tmp_path))
    assert models_dir() == tmp_path and weights_path("small-lstm") == tmp_path / "small-lstm.pt"
    with pytest.raises(HdrvoError, match="no trained weights for 'small-lstm' yet"):
        load_network("small-lstm")
    shutil.copy(path, tmp_path / "small-lstm.pt")
    net, card = load_network("small-lstm")
    assert net.name == "small-lstm" and card["config"]["widths"] == [4, 8, 12]


def test_bad_files_are_refused(tmp_path) -> None:
    with pytest.raises(HdrvoError, match="weights file not found"):
        load_network(tmp_path / "absent.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a torch file")
    with pytest.raises(HdrvoError, match="cannot read weights file"):
        load_network(tmp_path / "junk.pt")
    torch.save({"conv.weight": torch.zeros(2)}, tmp_path / "plain.pt")
    with pytest.raises(HdrvoError, match="not an hdrvo weights file"):
        load_network(tmp_path / "plain.pt")
    net = build_network("small-cnn")
    save_weights(tmp_path / "ok.pt", net, {})
    payload = torch.load(tmp_path / "ok.pt", weights_only=True)
    payload["card"]["config"] = {"widths": [8, 8, 8]}
    torch.save(payload, tmp_path / "mismatch.pt")
    with pytest.raises(HdrvoError, match="weights do not fit small-cnn"):
        load_network(tmp_path / "mismatch.pt")
    with pytest.raises(HdrvoError, match="not JSON-serializable"):
        save_weights(tmp_path / "x.pt", net, {"when": object()})
    assert not (tmp_path / "x.pt").exists()


def test_default_models_dir_is_the_repository_models_folder() -> None:
    if "HDRVO_MODELS_DIR" in os.environ:
        pytest.skip("HDRVO_MODELS_DIR overrides the shipped folder")
    assert models_dir() == (REPO / "models").resolve()


@pytest.mark.parametrize("name", NETWORK_NAMES)
def test_shipped_weights(name: str) -> None:
    path = REPO / "models" / f"{name}.pt"
    if not path.is_file():
        pytest.skip(f"models/{name}.pt not trained yet (hdrvo train writes it)")
    net, card = load_network(name)
    assert net.name == name == card["architecture"]
    assert {"training_data", "stages", "validation"} <= set(card), "card lacks training facts"
    image = np.linspace(0, 0.3, 48 * 64, dtype=np.float32).reshape(48, 64)
    out = create_enhancer(name)(image)
    assert out.shape == image.shape and 0.0 <= out.min() and out.max() <= 1.0


def _project_copy(dst: Path) -> Path:
    """The files a wheel is built from: pyproject, README, the package (with the weights
    symlink), models/ -- without the repository's own weights."""
    dst.mkdir()
    shutil.copy(REPO / "pyproject.toml", dst / "pyproject.toml")
    shutil.copy(REPO / "README.md", dst / "README.md")  # pyproject's readme
    shutil.copytree(
        REPO / "hdrvo_cli",
        dst / "hdrvo_cli",
        symlinks=True,
        ignore=shutil.ignore_patterns("__pycache__"),
    )
    (dst / "models").mkdir()
    return dst


def test_wheel_ships_weights_and_loads_them_by_name(tmp_path) -> None:
    """Build a real wheel with a real small-cnn.pt, install it into a fresh venv, load it by
    name from the installed location."""
    project = _project_copy(tmp_path / "src")
    torch.manual_seed(9)
    save_weights(
        project / "models" / "small-cnn.pt",
        build_network("small-cnn").eval(),
        {"training_data": "wheel test"},
    )
    wheels = tmp_path / "wheels"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            str(project),
            "--no-deps",
            "--no-build-isolation",
            "-q",
            "-w",
            str(wheels),
        ],
        check=True,
    )
    (wheel,) = wheels.glob("hdrvo-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    assert "hdrvo_cli/weights/small-cnn.pt" in names
    assert "hdrvo_cli/nets/weights.py" in names
    assert not any(n.startswith("models/") for n in names)  # no top-level 'models' package

    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)], check=True)
    python = venv / "bin" / "python"
    subprocess.run(
        [str(python), "-m", "pip", "install", "-q", "--no-deps", "--no-index", str(wheel)],
        check=True,
    )
    script = (
        "import hdrvo_cli, json; from hdrvo_cli.nets.weights import load_network, "
        "models_dir; net, card = load_network('small-cnn'); "
        "print(json.dumps([hdrvo_cli.__file__, str(models_dir()), card['training_data'],"
        " net.name]))"
    )
    env = {k: v for k, v in os.environ.items() if k not in ("HDRVO_MODELS_DIR", "PYTHONPATH")}
    result = subprocess.run(
        [str(python), "-c", script],
        check=True,
        capture_output=True,
        text=True,
        cwd=tmp_path,
        env=env,
    )
    module, folder, data, name = json.loads(result.stdout)
    site = str(venv / "lib")
    assert module.startswith(site) and folder.startswith(site), (module, folder)
    assert data == "wheel test" and name == "small-cnn"
