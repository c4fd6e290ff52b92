"""A minimal ONNX writer: a small feed-forward graph as ONNX model bytes, without the onnx
package (protobuf written by hand, the ``onnx.proto`` fields a convolutional graph needs).

It exists so that inference can hand tone-net to OpenCV's DNN module
(``cv2.dnn.readNetFromONNX(buffer)``), which runs these tiny convolutions about twice as
fast as NumPy im2col products, while the weights stay plain ``.npz`` arrays; ``hdrvo export``
writes tone-net's whole streaming step with it (:mod:`hdrvo_cli.tone.stream_onnx`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

IR_VERSION = 8
OPSET = 13
_DATA_TYPES = {np.dtype(np.float32): 1, np.dtype(np.int64): 7}  # TensorProto.DataType
_ATTR_INT, _ATTR_STRING, _ATTR_INTS = 2, 3, 7  # AttributeProto.AttributeType


@dataclass
class Node:
    """One ONNX operator: ``op`` (e.g. ``"Conv"``), its input and output value names and its
    attributes: an ``int``, a sequence of them (e.g. ``strides=[2, 2]``) or a ``str``
    (``mode="reflect"``)."""

    op: str
    inputs: Sequence[str]
    outputs: Sequence[str]
    attributes: dict[str, int | Sequence[int] | str] = field(default_factory=dict)


def _varint(value: int) -> bytes:
    value &= (1 << 64) - 1  # negative int64 as two's complement, as protobuf does
    out = bytearray()
    while True:
        low, value = value & 0x7F, value >> 7
        out.append(low | (0x80 if value else 0))
        if not value:
            return bytes(out)


def _int(number: int, value: int) -> bytes:
    return _varint(number << 3) + _varint(value)


def _bytes(number: int, payload: bytes | str) -> bytes:
    if isinstance(payload, str):
        payload = payload.encode()
    return _varint(number << 3 | 2) + _varint(len(payload)) + payload


def _attribute(name: str, value: int | Sequence[int] | str) -> bytes:
    if isinstance(value, str):
        return _bytes(1, name) + _bytes(4, value) + _int(20, _ATTR_STRING)
    if isinstance(value, int):
        return _bytes(1, name) + _int(3, value) + _int(20, _ATTR_INT)
    return _bytes(1, name) + b"".join(_int(8, v) for v in value) + _int(20, _ATTR_INTS)


def _node(node: Node) -> bytes:
    return (b"".join(_bytes(1, name) for name in node.inputs)
            + b"".join(_bytes(2, name) for name in node.outputs)
            + _bytes(4, node.op)
            + b"".join(_bytes(5, _attribute(k, v)) for k, v in node.attributes.items()))


def _tensor(name: str, array: np.ndarray) -> bytes:
    dtype = np.dtype(array.dtype)
    if dtype not in _DATA_TYPES:
        raise ValueError(f"initializer '{name}': dtype {dtype} is not float32 or int64")
    data = np.ascontiguousarray(array, dtype.newbyteorder("<")).tobytes()
    return (b"".join(_int(1, d) for d in array.shape) + _int(2, _DATA_TYPES[dtype])
            + _bytes(8, name) + _bytes(9, data))


def _dimension(size: int | str) -> bytes:
    """A ``TensorShapeProto.Dimension``: ``dim_value`` or, for a name, ``dim_param``."""
    return _bytes(2, size) if isinstance(size, str) else _int(1, size)


def _value_info(name: str, shape: Sequence[int | str]) -> bytes:
    dims = b"".join(_bytes(1, _dimension(d)) for d in shape)
    tensor_type = _int(1, _DATA_TYPES[np.dtype(np.float32)]) + _bytes(2, dims)
    return _bytes(1, name) + _bytes(2, _bytes(1, tensor_type))


def model_bytes(nodes: Sequence[Node], initializers: dict[str, np.ndarray],
                inputs: dict[str, Sequence[int | str]], outputs: dict[str, Sequence[int | str]],
                name: str = "graph", metadata: dict[str, str] | None = None,
                opset: int = OPSET) -> bytes:
    """A serialized ONNX ``ModelProto`` (IR 8, the default domain at ``opset``) of ``nodes``
    in order, with ``initializers`` (float32 or int64 arrays), float32 ``inputs`` /
    ``outputs`` of the given shapes (an ``int`` per fixed dimension, a name per dynamic one)
    and ``metadata`` as the model's ``metadata_props``."""
    graph = (b"".join(_bytes(1, _node(node)) for node in nodes) + _bytes(2, name)
             + b"".join(_bytes(5, _tensor(k, v)) for k, v in initializers.items())
             + b"".join(_bytes(11, _value_info(k, v)) for k, v in inputs.items())
             + b"".join(_bytes(12, _value_info(k, v)) for k, v in outputs.items()))
    opset_import = _bytes(1, "") + _int(2, opset)
    props = b"".join(_bytes(14, _bytes(1, k) + _bytes(2, v)) for k, v in (metadata or {}).items())
    return (_int(1, IR_VERSION) + _bytes(2, "hdrvo") + _bytes(7, graph) + _bytes(8, opset_import)
            + props)

