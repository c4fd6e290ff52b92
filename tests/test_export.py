"""``hdrvo export``: parity with PyTorch for every network and format, metadata, C++ pattern."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import onnx
import onnxruntime
import pytest
import torch
from click.testing import CliRunner

from hdrvo_cli.cli import main
from hdrvo_cli.errors import HdrvoError
from hdrvo_cli.export import export_model
from hdrvo_cli.nets import NETWORK_NAMES, run_sequence
from hdrvo_cli.nets import build_network as build
from hdrvo_cli.nets.weights import load_network, save_weights

# torch.jit.load is deprecated in torch 2.x but is what a libtorch C++ front-end mirrors
pytestmark = pytest.mark.filterwarnings("ignore:`torch.jit:DeprecationWarning")


@pytest.fixture(scope="module")
def weights(tmp_path_factory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("weights")
    files = {}
    for k, name in enumerate(NETWORK_NAMES):
        torch.manual_seed(k)
        files[name] = folder / f"{name}.pt"
        save_weights(files[name], build(name).eval(), {"training_data": "export test"})
    return files


def _zero_state(io: dict, height: int, width: int) -> np.ndarray:
    """The state input for a first frame, computed from the embedded I/O description."""
    cells = io["pad_multiple"] // io["state_stride"]
    return np.zeros((2 * io["state_layers"], 1, io["state_hidden"],
                     math.ceil(height / io["pad_multiple"]) * cells,
                     math.ceil(width / io["pad_multiple"]) * cells), np.float32)


def _onnx_runner(path: Path):
    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    names = [i.name for i in session.get_inputs()]
    return lambda *a: session.run(None, dict(zip(names, a, strict=True)))


def _torchscript_runner(path: Path):
    module = torch.jit.load(str(path))

    def run(*a):
        with torch.no_grad():
            out = module(*(torch.from_numpy(x) for x in a))
        return [t.numpy() for t in (out if isinstance(out, tuple) else (out,))]
    return run


def _metadata(path: Path, fmt: str) -> tuple[dict, dict]:
    if fmt == "onnx":
        props = {p.key: p.value for p in onnx.load(str(path)).metadata_props}
        return json.loads(props["model_card"]), json.loads(props["io"])
    files = {"model_card.json": "", "io.json": ""}
    torch.jit.load(str(path), _extra_files=files)
    return json.loads(files["model_card.json"]), json.loads(files["io.json"])


@pytest.mark.parametrize("fmt", ["torchscript", "onnx"])
@pytest.mark.parametrize("name", NETWORK_NAMES)
def test_export_parity_and_call_pattern(name: str, fmt: str, weights, tmp_path) -> None:
    out = tmp_path / f"{name}.{'onnx' if fmt == 'onnx' else 'pt'}"
    report = export_model(weights[name], out, fmt)
    assert out.is_file() and report.format == fmt and report.model == name
    assert len(report.parity) == 2 and all(diff < 1e-4 for _, diff in report.parity)
    assert "parity vs PyTorch" in report.summary()
    card, io = _metadata(out, fmt)
    assert card["architecture"] == name and card["training_data"] == "export test"

    # the documented C++ pattern, at a third size, two frames, state carried by the caller
    net, _ = load_network(weights[name])
    height, width = 37, 29
    channels = io["image_channels"]
    assert channels == (3 if name.startswith("ft") else 1)
    frames = torch.rand(2, 1, channels, height, width, generator=torch.Generator().manual_seed(7))
    with torch.no_grad():
        expected, _ = run_sequence(net, frames)
    run = _onnx_runner(out) if fmt == "onnx" else _torchscript_runner(out)
    state = _zero_state(io, height, width) if net.recurrent else None
    assert ("state" in io["inputs"]) == net.recurrent
    for t in range(2):
        inputs = (frames[t].numpy(),) if state is None else (frames[t].numpy(), state)
        outputs = run(*inputs)
        assert outputs[0].shape == (1, 1, height, width)
        np.testing.assert_allclose(outputs[0], expected[t].numpy(), atol=1e-4)
        if state is not None:
            assert outputs[1].shape == state.shape
            state = outputs[1]


def test_onnx_graph_names_and_dynamic_axes(weights, tmp_path) -> None:
    export_model(weights["small-lstm"], tmp_path / "m.onnx", check=False)
    graph = onnx.load(str(tmp_path / "m.onnx")).graph
    inputs = {i.name: [d.dim_param or d.dim_value for d in i.type.tensor_type.shape.dim]
              for i in graph.input}
    outputs = {o.name for o in graph.output}
    assert inputs["image"] == ["batch", 1, "height", "width"]
    assert inputs["state"][0] == 2 and inputs["state"][2] == 32
    assert isinstance(inputs["state"][3], str) and outputs == {"enhanced", "state_out"}


def test_cli_export(weights, tmp_path) -> None:
    runner = CliRunner()
    out = tmp_path / "small.onnx"
    result = runner.invoke(main, ["export", "--model", str(weights["small-cnn"]), str(out)])
    assert result.exit_code == 0, result.output
    assert "as onnx" in result.output and "max |diff|" in result.output
    again = runner.invoke(main, ["export", "--model", str(weights["small-cnn"]), str(out)])
    assert again.exit_code == 2 and "exists" in again.output
    before = out.read_bytes()
    forced = runner.invoke(main, ["export", "--model", str(weights["small-cnn"]), "--format",
                                  "torchscript", "--overwrite", "--no-check", str(out)])
    assert forced.exit_code == 0 and out.read_bytes() != before
    bad = runner.invoke(main, ["export", "--model", str(weights["small-cnn"]),
                               str(tmp_path / "x.bin")])
    assert bad.exit_code == 2 and "--format" in bad.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["small.onnx"]


def test_export_refuses_untrained_names(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("HDRVO_MODELS_DIR", str(tmp_path))
    with pytest.raises(HdrvoError, match="no trained weights for 'ft-lstm'"):
        export_model("ft-lstm", tmp_path / "ft.onnx")
    assert not (tmp_path / "ft.onnx").exists()
