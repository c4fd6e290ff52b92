"""tone-net's forward pass at inference: one network or an ensemble of them as one ONNX graph
run by OpenCV's DNN module (no torch).

Every member is its own branch of the graph from the shared view; their raw head outputs
are concatenated, bounded (:func:`hdrvo_cli.tone.curve.bound_coefficients`) and averaged in
NumPy. One ``forward`` call runs all members: three take about 0.9 ms per frame of any size
on one thread of this project's 2-core box, against 1.8 ms for the im2col matrix products in
NumPy that it replaced.
"""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from .curve import COEFFICIENTS, LAYERS, LOW_H, LOW_W, STRIDES, bound_coefficients
from .onnx_writer import Node, model_bytes

GRID_H, GRID_W = LOW_H // 4, LOW_W // 4


def _member(i: int, params: dict[str, np.ndarray], padding: str, nodes: list[Node],
            initializers: dict[str, np.ndarray]) -> str:
    """Append member ``i``'s branch from ``view`` (its 3x3 convolutions padded as
    ``padding``, a :data:`curve.PADDINGS` mode); return the name of its raw head output."""
    def conv(name: str, source: str, weight: np.ndarray, bias: np.ndarray, **attrs) -> str:
        initializers[f"m{i}.{name}.w"], initializers[f"m{i}.{name}.b"] = weight, bias
        nodes.append(Node("Conv", [source, f"m{i}.{name}.w", f"m{i}.{name}.b"],
                          [f"m{i}.{name}"], {"kernel_shape": [weight.shape[-1]] * 2, **attrs}))
        return f"m{i}.{name}"

    def conv3(name: str, source: str, stride: int = 1) -> str:
        weight, bias = params[f"{name}.weight"], params[f"{name}.bias"]
        if padding == "zeros":
            return conv(name, source, weight, bias, pads=[1, 1, 1, 1], strides=[stride] * 2)
        initializers["pads"] = np.array([0, 0, 1, 1, 0, 0, 1, 1], np.int64)
        nodes.append(Node("Pad", [source, "pads"], [f"m{i}.{name}.pad"], {"mode": padding}))
        return conv(name, f"m{i}.{name}.pad", weight, bias, strides=[stride] * 2)

    def relu(source: str) -> str:
        nodes.append(Node("Relu", [source], [f"{source}.relu"]))
        return f"{source}.relu"

    h = "view"
    for name in LAYERS[:4]:
        h = relu(conv3(name, h, STRIDES.get(name, 1)))
    # global context: a linear map of the mean feature, added to conv5 everywhere
    nodes.append(Node("GlobalAveragePool", [h], [f"m{i}.mean"]))
    context = conv("glob", f"m{i}.mean", params["glob.weight"][:, :, None, None],
                   params["glob.bias"])
    width = params["conv5.weight"].shape[0]
    initializers[f"m{i}.shape"] = np.array([1, width, GRID_H, GRID_W], np.int64)
    nodes.append(Node("Expand", [context, f"m{i}.shape"], [f"m{i}.context"]))
    local = conv3("conv5", h)
    nodes.append(Node("Add", [local, f"m{i}.context"], [f"m{i}.sum"]))
    head = params["head.weight"].reshape(COEFFICIENTS, -1, 1, 1)
    return conv("head", relu(f"m{i}.sum"), head, params["head.bias"])


def member_nodes(members: Sequence[dict[str, np.ndarray]], paddings: Sequence[str] | None,
                 nodes: list[Node], initializers: dict[str, np.ndarray]) -> str:
    """Append the branches of ``members`` (parameter dicts as written by
    :func:`hdrvo_cli.tone.weights.save_weights`, their convolutions padded as ``paddings``,
    one per member; default all ``zeros``) from the value ``view`` ``(1, C, LOW_H, LOW_W)``;
    return the name of their concatenated raw heads ``(1, K * 3, LOW_H / 4, LOW_W / 4)``."""
    paddings = paddings or ["zeros"] * len(members)
    heads = [_member(i, params, padding, nodes, initializers)
             for i, (params, padding) in enumerate(zip(members, paddings, strict=True))]
    nodes.append(Node("Concat", heads, ["raw"], {"axis": 1}))
    return "raw"


def ensemble_onnx(members: Sequence[dict[str, np.ndarray]],
                  paddings: Sequence[str] | None = None) -> bytes:
    """The ONNX model of :func:`member_nodes`: input ``view`` ``(1, C, LOW_H, LOW_W)``,
    output ``raw`` ``(1, K * 3, LOW_H / 4, LOW_W / 4)``, each member's unbounded head."""
    nodes: list[Node] = []
    initializers: dict[str, np.ndarray] = {}
    member_nodes(members, paddings, nodes, initializers)
    channels = members[0]["conv1.weight"].shape[1]
    return model_bytes(nodes, initializers, {"view": (1, channels, LOW_H, LOW_W)},
                       {"raw": (1, len(members) * COEFFICIENTS, GRID_H, GRID_W)}, "tone-net")


class ToneForward:
    """``__call__(view)``: ``(C, LOW_H, LOW_W)`` float32 view -> ``(3, LOW_H / 4, LOW_W / 4)``
    float32 grid (``beta``, ``gamma``, ``eps``), the mean of the members' bounded grids
    (``paddings``: each member's, as :func:`ensemble_onnx`)."""

    def __init__(self, members: Sequence[dict[str, np.ndarray]],
                 paddings: Sequence[str] | None = None) -> None:
        self.count = len(members)
        buffer = np.frombuffer(ensemble_onnx(members, paddings), np.uint8)
        self._net = cv2.dnn.readNetFromONNX(buffer)

    def __call__(self, view: np.ndarray) -> np.ndarray:
        self._net.setInput(np.ascontiguousarray(view, np.float32)[None])
        raw = self._net.forward().reshape(self.count, COEFFICIENTS, GRID_H, GRID_W)
        return bound_coefficients(raw).mean(axis=0, dtype=np.float32)
