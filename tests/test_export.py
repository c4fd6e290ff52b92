"""``hdrvo export``: parity with PyTorch for every network and format, metadata, C++ pattern."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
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
from hdrvo_cli.tone.stream_onnx import STATE_SHAPE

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


@pytest.mark.parametrize("name", ["clahe", "denoised-clahe", "hybrid-feature"])
def test_export_refuses_enhancers_without_a_network(name: str, tmp_path) -> None:
    with pytest.raises(HdrvoError, match=f"'{name}' has no network to export"):
        export_model(name, tmp_path / "x.onnx")
    assert not (tmp_path / "x.onnx").exists()


def _tone_frames(count: int, height: int, width: int) -> list[np.ndarray]:
    """Dark, noisy frames of a moving ramp with texture: where tone-net's curves work hardest."""
    rng = np.random.default_rng(3)
    texture = rng.random((height, width + count), dtype=np.float32)
    ramp = np.linspace(0.02, 0.3, width + count, dtype=np.float32)
    scene = 0.6 * ramp + 0.2 * ramp * texture
    return [np.clip(scene[:, t:t + width] + rng.normal(0, 0.01, (height, width)), 0, 1)
            .astype(np.float32) for t in range(count)]


def _tone_run(path: Path, frames: list[np.ndarray], state: np.ndarray | None = None
              ) -> tuple[list[np.ndarray], np.ndarray]:
    run = _onnx_runner(path)
    state = np.zeros(STATE_SHAPE, np.float32) if state is None else state
    out = []
    for frame in frames:
        enhanced, state = run(frame[None, None], state)
        out.append(enhanced[0, 0])
    return out, state


@pytest.mark.parametrize("name", ["tone-net-direct", "tone-net-feature"])
def test_tone_export_streams_like_the_enhancer(name: str, tmp_path) -> None:
    from hdrvo_cli.tone.enhancer import tone_enhancer

    out = tmp_path / f"{name}.onnx"
    report = export_model(name, out)
    assert report.model == name and report.format == "onnx" and report.recurrent
    assert len(report.parity) == 2 and all(diff < 1e-5 for _, diff in report.parity)
    assert "parity vs hdrvo's tone-net" in report.summary()
    model = onnx.load(str(out))
    onnx.checker.check_model(model, full_check=True)
    inputs = {i.name: [d.dim_param or d.dim_value for d in i.type.tensor_type.shape.dim]
              for i in model.graph.input}
    assert inputs == {"image": [1, 1, "height", "width"], "state": list(STATE_SHAPE)}
    card, io = _metadata(out, "onnx")
    assert card["architecture"] == "tone-net" and io["profile"] == name.split("-")[-1]

    # the C++ pattern at a size that is no multiple of the 64 x 48 view: 6 chained frames
    # with an exposure step (x0.8) after the first and the light dimmed to a quarter after
    # the third, then a reset (zeros) mid-stream, which must start over like a fresh enhancer
    scale = (1.0, 0.8, 0.8, 0.25, 0.25, 0.25)
    frames = [f * s for f, s in zip(_tone_frames(6, 101, 131), scale, strict=True)]
    enhancer = tone_enhancer(name)
    got, state = _tone_run(out, frames)
    for frame, enhanced in zip(frames, got, strict=True):
        np.testing.assert_allclose(enhanced, enhancer(frame), atol=1e-5)
    assert state.shape == STATE_SHAPE and np.abs(state).max() > 0
    enhancer.reset()
    restarted, _ = _tone_run(out, frames[3:4])
    np.testing.assert_allclose(restarted[0], enhancer(frames[3]), atol=1e-5)
    carried, _ = _tone_run(out, frames[3:4], state)
    assert np.abs(carried[0] - restarted[0]).max() > 1e-3  # the state is really used


def test_tone_export_raises_flat_frames_like_the_enhancer(tmp_path) -> None:
    """The direct profile's contrast gain for flat frames (a bare wall) is in the graph."""
    from hdrvo_cli.tone.enhancer import MIN_GRADIENT, tone_enhancer
    from hdrvo_cli.tone.stretch import strong_gradient

    export_model("tone-net-direct", tmp_path / "direct.onnx", check=False)
    blobs = cv2.resize(np.random.default_rng(8).random((6, 8)).astype(np.float32), (150, 90),
                       interpolation=cv2.INTER_CUBIC)
    frames = [(0.4 + 0.04 * np.roll(blobs, 3 * t, axis=1)).astype(np.float32) for t in range(3)]
    enhancer, plain = tone_enhancer("tone-net-direct"), tone_enhancer("tone-net-direct")
    plain.min_gradient = 0.0
    for frame, enhanced in zip(frames, _tone_run(tmp_path / "direct.onnx", frames)[0],
                               strict=True):
        curved = plain(frame)
        assert strong_gradient(curved) < MIN_GRADIENT["direct"]  # the gain is at work here
        np.testing.assert_allclose(enhanced, enhancer(frame), atol=1e-5)
        assert enhanced.std() > 1.2 * curved.std()


def test_tone_export_equalizes_clipped_frames_like_the_enhancer(tmp_path) -> None:
    """The direct profile's G-HE of frames a light has clipped is in the graph. The graph's
    curved frame differs from the enhancer's by ~1e-6, which moves a pixel on a rounding
    boundary to the next 8-bit level before the equalization: a handful of pixels may be one
    table step apart, every other one within 1e-5."""
    from hdrvo_cli.tone.enhancer import tone_enhancer

    export_model("tone-net-direct", tmp_path / "direct.onnx", check=False)
    frames = [f * 0.6 for f in _tone_frames(4, 96, 128)]
    for frame, rows in zip(frames, (0, 30, 50, 70), strict=True):
        frame[:rows] = 1.0  # 0, 31, 52 and 73 % of the frame clipped
    enhancer, plain = tone_enhancer("tone-net-direct"), tone_enhancer("tone-net-direct")
    plain.equalize = 0.0
    got = _tone_run(tmp_path / "direct.onnx", frames)[0]
    for k, (frame, enhanced) in enumerate(zip(frames, got, strict=True)):
        expected, curved = enhancer(frame), plain(frame)
        off = np.abs(enhanced - expected) > 1e-5
        assert off.mean() < 1e-3 and np.abs(enhanced - expected).max() < 0.1
        assert (np.abs(expected - curved).mean() > 0.01) == (k > 0)  # G-HE where clipped


def test_tone_export_applies_one_curve_per_frame_like_the_enhancer(tmp_path) -> None:
    """A ``spatial`` a caller sets (no shipped profile has one below 1) is in the graph: at 0
    one curve per frame, broadcast; between, the grid's variation scaled."""
    from hdrvo_cli.tone.enhancer import ToneEnhancer, tone_enhancer
    from hdrvo_cli.tone.stream_onnx import stream_onnx

    shipped = tone_enhancer("tone-net-feature")
    frames = [f * s for f, s in zip(_tone_frames(3, 90, 120), (1.0, 0.9, 0.3), strict=True)]
    for spatial in (0.0, 0.5):
        enhancer = ToneEnhancer(shipped.members, shipped.card, profile="feature",
                                spatial=spatial)
        path = tmp_path / f"spatial{spatial}.onnx"
        path.write_bytes(stream_onnx(enhancer))
        for frame, enhanced in zip(frames, _tone_run(path, frames)[0], strict=True):
            np.testing.assert_allclose(enhanced, enhancer(frame), atol=1e-5)
            if spatial == 0.0:
                assert np.abs(enhanced - shipped(frame)).max() > 1e-3


def test_tone_export_bakes_the_profile_in(tmp_path) -> None:
    frames = _tone_frames(1, 60, 80)
    outputs = {}
    for name in ("tone-net-direct", "tone-net-feature"):
        export_model(name, tmp_path / f"{name}.onnx", check=False)
        outputs[name] = _tone_run(tmp_path / f"{name}.onnx", frames)[0][0]
    # feature VO's profile passes on the fine detail that direct VO's pre-filter blurs away
    detail = {name: cv2.Laplacian(out, -1).std() for name, out in outputs.items()}
    assert detail["tone-net-feature"] > 4 * detail["tone-net-direct"]


@pytest.mark.parametrize("max_raise", [1.0, 32.0])
def test_tone_export_compensates_exposure_like_the_enhancer(tmp_path, max_raise) -> None:
    """An exposure compensation a caller sets (no shipped profile has one) is in the graph,
    one way (``max_raise`` 1: a brightening only) and both ways."""
    from hdrvo_cli.tone.enhancer import ToneEnhancer, tone_enhancer
    from hdrvo_cli.tone.stream_onnx import stream_onnx

    shipped = tone_enhancer("tone-net-direct")
    enhancer = ToneEnhancer(shipped.members, shipped.card, profile="direct", adaptation=0.1,
                            max_raise=max_raise)
    path = tmp_path / "compensated.onnx"
    path.write_bytes(stream_onnx(enhancer))
    # the light drops to a quarter after two frames and comes back after four
    scale = (1.0, 1.0, 0.25, 0.25, 1.0, 1.0)
    frames = [f * s for f, s in zip(_tone_frames(6, 90, 120), scale, strict=True)]
    uncompensated = ToneEnhancer(shipped.members, shipped.card, profile="direct", adaptation=1.0)
    plain = [uncompensated(frame) for frame in frames]
    for count in (3, 6):  # the compensation carried in the state after the drop, the return
        got, state = _tone_run(path, frames[:count])
        enhancer.reset()
        for frame, enhanced in zip(frames[:count], got, strict=True):
            np.testing.assert_allclose(enhanced, enhancer(frame), atol=1e-5)
        raised = count == 3 and max_raise > 1  # only two-way compensation raises the drop
        assert (np.abs(state[0, 4]).max() > 0.1) == (raised or count == 6)
    assert np.abs(got[4] - plain[4]).max() > 1e-2  # the return is compensated either way


def test_tone_export_of_a_weights_file(tmp_path) -> None:
    """A user's weights: exposure normalization and reflect padding go into the graph too."""
    from hdrvo_cli.tone.enhancer import ToneEnhancer
    from hdrvo_cli.tone.model import ToneNet
    from hdrvo_cli.tone.weights import load_members
    from hdrvo_cli.tone.weights import save_weights as save_tone

    torch.manual_seed(5)
    net = ToneNet(normalized=True, padding="reflect")
    with torch.no_grad():
        net.head.weight.normal_(0, 0.3)
    weights = save_tone(tmp_path / "mine.npz", net, {"training_data": "export test"})
    report = export_model(weights, tmp_path / "mine.onnx")
    assert report.model == "tone-net" and all(diff < 1e-5 for _, diff in report.parity)
    frames = [np.clip(4.0 * f, 0, 1) for f in _tone_frames(3, 70, 90)]  # another exposure gain
    enhancer = ToneEnhancer(*load_members(weights))
    for frame, enhanced in zip(frames, _tone_run(tmp_path / "mine.onnx", frames)[0],
                               strict=True):
        np.testing.assert_allclose(enhanced, enhancer(frame), atol=1e-5)


def test_cli_tone_export_is_onnx_only(tmp_path) -> None:
    runner = CliRunner()
    bad = runner.invoke(main, ["export", "--model", "tone-net", str(tmp_path / "t.pt")])
    assert bad.exit_code == 2 and "ONNX only" in bad.output
    good = runner.invoke(main, ["export", "--model", "tone-net", str(tmp_path / "t.onnx")])
    assert good.exit_code == 0 and "max |diff|" in good.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.onnx"]
