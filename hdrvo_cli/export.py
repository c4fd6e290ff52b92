"""``hdrvo export``: trained networks as TorchScript or ONNX graphs for C++ VO front-ends.

The exported graph has dynamic batch, height and width (the reflect padding to a multiple of
16 and the crop back are part of the graph). Inputs and outputs:

- ``image``: ``(B, C, H, W)`` float32 in [0, 1], C = 1 (small-*) or 3 (ft-*, RGB), H, W >= 16;
- ``enhanced``: ``(B, 1, H, W)`` float32 in (0, 1);
- recurrent networks only, ``state`` in and ``state_out`` out:
  ``(2 L, B, hidden, ceil(H / 16) * 16 / s, ceil(W / 16) * 16 / s)`` float32, the ConvLSTM
  ``(h_1, c_1, ..., h_L, c_L)`` stacked; zeros for the first frame (and after a reset or a
  resolution change), then the previous call's ``state_out``.

The graph is traced from :func:`hdrvo_cli.nets.fuse.inference_copy` (batch-norm folded,
sub-pixel upsampling convs) and checked against the unmodified network. The model card
(JSON) and this I/O description are embedded: TorchScript ``_extra_files``
``model_card.json`` and ``io.json``; ONNX ``metadata_props`` ``model_card`` and ``io``.

tone-net is not traced: :func:`export_tone` writes its whole streaming step as an ONNX graph
(:mod:`hdrvo_cli.tone.stream_onnx`, fixed ``(1, 5, 12, 16)`` state) and checks it against
hdrvo's NumPy/OpenCV enhancer.
"""

from __future__ import annotations

import io
import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import nn

from .enhancers.registry import available_enhancers
from .errors import HdrvoError
from .frames.atomic import atomic_path
from .modelfiles import VARIANTS
from .nets import NETWORK_NAMES
from .nets.base import MULTIPLE, EnhancementNet
from .nets.fuse import inference_copy
from .nets.weights import load_network
from .tone.enhancer import NAME as TONE_NAME
from .tone.enhancer import ToneEnhancer, tone_enhancer
from .tone.stream_onnx import STATE_SHAPE, stream_onnx
from .tone.stream_onnx import io_description as stream_io

FORMATS = ("torchscript", "onnx")
SUFFIXES = {".onnx": "onnx", ".pt": "torchscript", ".ts": "torchscript",
            ".torchscript": "torchscript"}
TRACE_SIZE = (48, 64)  # (H, W) traced at; parity is also checked at an odd size
CHECK_SIZE = (53, 75)
OPSET = 17
TONE_NAMES = (TONE_NAME, *VARIANTS)  # exported by export_tone, not traced from torch


class _Stateless(nn.Module):
    def __init__(self, net: EnhancementNet) -> None:
        super().__init__()
        self.net = net

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return self.net(image)[0]


class _Stateful(nn.Module):
    """Stacks the tuple state into one tensor, so C++ carries a single ``state`` tensor."""

    def __init__(self, net: EnhancementNet) -> None:
        super().__init__()
        self.net = net

    def forward(self, image: torch.Tensor, state: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
        y, new_state = self.net(image, tuple(state.unbind(0)))
        return y, torch.stack(new_state)


def io_description(net: EnhancementNet) -> dict:
    """Input/output names, shapes, ranges and state layout of an exported ``net``."""
    channels = 3 if net.input_mode == "rgb" else 1
    desc: dict = {
        "inputs": {"image": f"(B, {channels}, H, W) float32 in [0, 1], H, W >= 16"},
        "outputs": {"enhanced": "(B, 1, H, W) float32 in (0, 1)"},
        "pad_multiple": MULTIPLE,
        "image_channels": channels,
    }
    if net.recurrent:
        layers = len(net.bottleneck.cells)
        hidden = net.bottleneck.hidden
        s = net.encoder.downsampling
        shape = (f"({2 * layers}, B, {hidden}, ceil(H / {MULTIPLE}) * {MULTIPLE // s}, "
                 f"ceil(W / {MULTIPLE}) * {MULTIPLE // s}) float32")
        desc["inputs"]["state"] = shape + ": zeros at the first frame, then state_out"
        desc["outputs"]["state_out"] = shape
        desc.update(state_layers=layers, state_hidden=hidden, state_stride=s)
    return desc


def initial_state(net: EnhancementNet, batch: int, height: int, width: int) -> torch.Tensor:
    """The zero ``state`` input of an exported recurrent ``net`` for ``(batch, H, W)`` frames."""
    x = torch.zeros(batch, 1, height, width)
    return torch.stack(net.initial_state(x))


@dataclass
class ExportReport:
    """What :func:`export_model` wrote and how well the export matches eager PyTorch."""

    path: Path
    format: str
    model: str
    recurrent: bool
    parity: list[tuple[tuple[int, int], float]] = field(default_factory=list)
    parity_note: str = ""
    reference: str = "PyTorch"  # what the exported file was checked against

    def summary(self) -> str:
        lines = [f"exported {self.model} ({'recurrent' if self.recurrent else 'per frame'}) "
                 f"as {self.format}: {self.path}"]
        for (h, w), diff in self.parity:
            lines.append(f"parity vs {self.reference} at {w}x{h}: max |diff| = {diff:.2e}")
        if self.parity_note:
            lines.append(self.parity_note)
        return "\n".join(lines)


def _example(net: EnhancementNet, size: tuple[int, int], seed: int) -> tuple[torch.Tensor, ...]:
    g = torch.Generator().manual_seed(seed)
    channels = 3 if net.input_mode == "rgb" else 1
    image = torch.rand(1, channels, *size, generator=g)
    if not net.recurrent:
        return (image,)
    return image, initial_state(net, 1, *size)


def exportable(net: EnhancementNet) -> nn.Module:
    """``net`` with the exported signature: ``image -> enhanced`` or
    ``(image, state) -> (enhanced, state_out)`` with the state stacked into one tensor."""
    return (_Stateful if net.recurrent else _Stateless)(net).eval()


def _trace(net: EnhancementNet) -> tuple[nn.Module, tuple[torch.Tensor, ...]]:
    """The fused inference copy of ``net`` with the export signature, and a trace input."""
    return exportable(inference_copy(net)), _example(net, TRACE_SIZE, 0)


def export_torchscript(net: EnhancementNet, path: Path, card: dict) -> None:
    """Trace ``net``'s fused copy (eval mode, CPU, fp32), freeze it (weights inlined) and
    save it as TorchScript at ``path``."""
    wrapper, example = _trace(net)
    extra = {"model_card.json": json.dumps(card), "io.json": json.dumps(io_description(net))}
    with torch.no_grad(), warnings.catch_warnings():
        # tracer warnings and TorchScript's deprecation notice (C++ still loads it with libtorch)
        warnings.simplefilter("ignore")
        traced = torch.jit.freeze(torch.jit.trace(wrapper, example, check_trace=False))
        torch.jit.save(traced, str(path), _extra_files=extra)


def export_onnx(net: EnhancementNet, path: Path, card: dict) -> None:
    """Export ``net``'s fused copy (eval mode, CPU, fp32) as ONNX (opset 17) at ``path``."""
    try:
        import onnx
    except ImportError:
        raise HdrvoError("ONNX export needs the onnx package: pip install 'hdrvo[onnx]'") from None
    wrapper, example = _trace(net)
    names_in, names_out = ["image"], ["enhanced"]
    dims = {0: "batch", 2: "height", 3: "width"}
    axes = {"image": dims, "enhanced": dims}
    if net.recurrent:
        names_in.append("state")
        names_out.append("state_out")
        state_dims = {1: "batch", 3: "state_height", 4: "state_width"}
        axes.update(state=state_dims, state_out=state_dims)
    buffer = io.BytesIO()
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # legacy-exporter deprecation and tracer warnings
        torch.onnx.export(wrapper, example, buffer, dynamo=False, input_names=names_in,
                          output_names=names_out, dynamic_axes=axes, opset_version=OPSET)
    proto = onnx.load_from_string(buffer.getvalue())
    onnx.helper.set_model_props(proto, {"model_card": json.dumps(card),
                                        "io": json.dumps(io_description(net))})
    onnx.save(proto, str(path))


def _runner(path: Path, fmt: str):
    """A callable running the exported file on numpy inputs, or None with a reason."""
    if fmt == "torchscript":
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecationWarning)
            module = torch.jit.load(str(path))

        def run(*inputs: np.ndarray) -> list[np.ndarray]:
            with torch.no_grad():
                out = module(*(torch.from_numpy(a) for a in inputs))
            return [t.numpy() for t in (out if isinstance(out, tuple) else (out,))]
        return run, ""
    try:
        import onnxruntime
    except ImportError:
        return None, "parity check skipped: onnxruntime not installed (pip install 'hdrvo[onnx]')"
    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    names = [i.name for i in session.get_inputs()]
    return (lambda *inputs: session.run(None, dict(zip(names, inputs, strict=True)))), ""


def parity_check(net: EnhancementNet, path: Path, fmt: str
                 ) -> tuple[list[tuple[tuple[int, int], float]], str]:
    """Max |exported - eager| over two chained frames at the trace size and an odd size."""
    run, note = _runner(path, fmt)
    if run is None:
        return [], note
    wrapper = exportable(net)
    results = []
    for seed, size in enumerate((TRACE_SIZE, CHECK_SIZE), start=1):
        inputs = _example(net, size, seed)
        worst = 0.0
        for _ in range(2):  # two frames: the second one checks the carried state
            with torch.no_grad():
                expected = wrapper(*inputs)
            expected = expected if isinstance(expected, tuple) else (expected,)
            got = run(*(t.numpy() for t in inputs))
            worst = max(worst, *(float(np.abs(g - e.numpy()).max())
                                 for g, e in zip(got, expected, strict=True)))
            if net.recurrent:
                inputs = (inputs[0].flip(-1).contiguous(), expected[1])
        results.append((size, worst))
    return results, note


def tone_parity(enhancer: ToneEnhancer, path: Path
                ) -> tuple[list[tuple[tuple[int, int], float]], str]:
    """Max |exported - ``enhancer``| of an exported tone-net (:func:`stream_onnx`) over two
    chained frames at the trace size and an odd size, the state carried as a caller would."""
    run, note = _runner(path, "onnx")
    if run is None:
        return [], note
    results = []
    for seed, size in enumerate((TRACE_SIZE, CHECK_SIZE), start=1):
        frame = np.random.default_rng(seed).random(size, dtype=np.float32)
        enhancer.reset()
        state, worst = np.zeros(STATE_SHAPE, np.float32), 0.0
        for image in (frame, frame[:, ::-1].copy()):  # the second frame checks the state
            enhanced, state = run(image[None, None], state)
            worst = max(worst, float(np.abs(enhanced[0, 0] - enhancer(image)).max()))
        results.append((size, worst))
    enhancer.reset()
    return results, note


def export_tone(model: str | Path, out: Path, check: bool) -> ExportReport:
    """Write tone-net (a name of :data:`TONE_NAMES` or an ``.npz`` weights path) atomically
    as the ONNX graph of its streaming step (:func:`stream_onnx`) at ``out``, its model card
    and I/O description as metadata; with ``check``, compare it with hdrvo's own enhancer."""
    enhancer = tone_enhancer(model)
    metadata = {"model_card": json.dumps(enhancer.card),
                "io": json.dumps(stream_io(enhancer))}
    with atomic_path(out) as tmp:
        tmp.write_bytes(stream_onnx(enhancer, metadata))
        report = ExportReport(out, "onnx", enhancer.name, True, reference="hdrvo's tone-net")
        if check:
            report.parity, report.parity_note = tone_parity(enhancer, tmp)
    return report


def export_model(model: str | Path, out: str | Path, fmt: str | None = None, *,
                 overwrite: bool = False, check: bool = True) -> ExportReport:
    """Export a trained network (name or weights path) to ``out`` as TorchScript or ONNX.

    ``fmt`` defaults from the suffix of ``out`` (.onnx; .pt/.ts/.torchscript). The file is
    written atomically; an existing ``out`` is refused unless ``overwrite``. With ``check``
    the exported file is run against eager PyTorch (ONNX through onnxruntime); tone-net
    (ONNX only) is run against hdrvo's own NumPy/OpenCV enhancer.
    """
    out = Path(out)
    if fmt is None:
        fmt = SUFFIXES.get(out.suffix.lower())
        if fmt is None:
            raise HdrvoError(f"cannot tell the format of {out}: pass --format torchscript|onnx")
    if fmt not in FORMATS:
        raise HdrvoError(f"unknown export format '{fmt}'; choose one of {', '.join(FORMATS)}")
    if out.exists() and not overwrite:
        raise HdrvoError(f"{out} exists (use --overwrite to replace it)")
    if not out.parent.is_dir():
        raise HdrvoError(f"output folder does not exist: {out.parent}")
    if str(model) in available_enhancers() and str(model) not in (*TONE_NAMES, *NETWORK_NAMES):
        raise HdrvoError(f"'{model}' has no network to export; export takes "
                         f"{', '.join((*TONE_NAMES, *NETWORK_NAMES))} or a weights file")
    if str(model) in TONE_NAMES or Path(model).suffix.lower() == ".npz":
        if fmt != "onnx":
            raise HdrvoError("tone-net exports as ONNX only (it runs without torch): "
                             "give OUT the suffix .onnx")
        return export_tone(model, out, check)
    net, card = load_network(model)
    with atomic_path(out) as tmp:
        (export_onnx if fmt == "onnx" else export_torchscript)(net, tmp, card)
        report = ExportReport(out, fmt, net.name, net.recurrent)
        if check:
            report.parity, report.parity_note = parity_check(net, tmp, fmt)
    return report
