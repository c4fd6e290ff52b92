"""tone-net's image side, in NumPy/OpenCV only (no torch): the low-resolution view the network
sees, its forward pass from plain arrays, and the tone curve applied at full resolution.

The network looks at a ``LOW_H x LOW_W`` area-downsampled copy of the frame and predicts a
coarse grid (``LOW_H / 4 x LOW_W / 4``) of two coefficients per cell, ``beta`` and
``gamma``. They are bilinearly upsampled to the frame's size and applied per pixel as a
local Naka-Rushton (photoreceptor) curve::

    y = sigmoid(beta + gamma * log(x + EPS)) = (x + EPS)^gamma / ((x + EPS)^gamma + sigma^gamma)

with the semi-saturation ``sigma = exp(-beta / gamma)`` acting as the local adaptation
level and ``gamma`` as the local contrast. The curve is monotone in ``x`` and smooth in
space, so the output keeps every edge and corner of the input (it cannot blur), lifts dark
regions and compresses bright ones without hard clipping.
"""

from __future__ import annotations

import cv2
import numpy as np

LOW_H, LOW_W = 48, 64  # the network's view of any frame
GRID_STRIDE = 4  # coefficient grid = view / 4: 12 x 16 cells
EPS = 0.03  # offset inside the log: bounds the curve's slope at black (shadow noise gain)
GAMMA_MIN, GAMMA_MAX = 0.3, 3.0
LAYERS = ("conv1", "conv2", "conv3", "conv4", "conv5", "head")  # 3x3 convs, then 1x1 head
STRIDES = {"conv2": 2, "conv3": 2}


def low_view(image: np.ndarray) -> np.ndarray:
    """``(H, W)`` float32 [0, 1] -> ``(2, LOW_H, LOW_W)`` float32: the area-downsampled frame
    and its ``log(x + EPS)``."""
    small = cv2.resize(image, (LOW_W, LOW_H), interpolation=cv2.INTER_AREA)
    return np.stack([small, np.log(small + EPS)]).astype(np.float32)


def _conv3x3(x: np.ndarray, weight: np.ndarray, bias: np.ndarray, stride: int) -> np.ndarray:
    """``(C, H, W)`` -> ``(O, H', W')``: zero-padded 3x3 convolution as one matrix product."""
    c, h, w = x.shape
    padded = np.zeros((c, h + 2, w + 2), np.float32)
    padded[:, 1:-1, 1:-1] = x
    oh, ow = (h - 1) // stride + 1, (w - 1) // stride + 1
    cols = np.empty((c, 3, 3, oh, ow), np.float32)
    for dy in range(3):
        for dx in range(3):
            rows = slice(dy, dy + stride * oh, stride)
            cols[:, dy, dx] = padded[:, rows, dx : dx + stride * ow : stride]
    out = _matmul(weight.reshape(weight.shape[0], -1), cols.reshape(c * 9, oh * ow))
    return (out + bias[:, None]).reshape(-1, oh, ow)


def _matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a @ b`` for float32 matrices through OpenCV's gemm: NumPy's threaded OpenBLAS spins
    its threads after every call, which costs 10x on these tiny products when the cores are
    shared (with a VO beside it, or any other process)."""
    return cv2.gemm(np.ascontiguousarray(a), np.ascontiguousarray(b), 1.0, None, 0.0)


def coefficients(params: dict[str, np.ndarray], view: np.ndarray) -> np.ndarray:
    """The network's forward pass: ``(2, LOW_H, LOW_W)`` view -> ``(2, LOW_H / 4, LOW_W / 4)``
    float32 grid of ``beta`` (unbounded) and ``gamma`` (in ``[GAMMA_MIN, GAMMA_MAX]``).

    ``params`` maps ``<layer>.weight`` / ``<layer>.bias`` (and ``glob.*`` for the global
    context vector) to float32 arrays, as written by :func:`hdrvo_cli.tone.weights.save`.
    """
    h = view
    for name in LAYERS[:4]:
        h = np.maximum(_conv3x3(h, params[f"{name}.weight"], params[f"{name}.bias"],
                                STRIDES.get(name, 1)), 0.0)
    context = _matmul(params["glob.weight"], h.mean(axis=(1, 2))[:, None])[:, 0]
    context += params["glob.bias"]
    h = _conv3x3(h, params["conv5.weight"], params["conv5.bias"], 1) + context[:, None, None]
    h = np.maximum(h, 0.0)
    head = params["head.weight"].reshape(2, -1)
    grid = _matmul(head, h.reshape(h.shape[0], -1)) + params["head.bias"][:, None]
    grid = grid.reshape(2, *h.shape[1:])
    grid[1] = GAMMA_MIN + (GAMMA_MAX - GAMMA_MIN) / (1.0 + np.exp(-grid[1]))
    return grid.astype(np.float32)


def apply_curve(image: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Apply a ``(2, h, w)`` coefficient grid to an ``(H, W)`` float32 [0, 1] frame -> ``(H, W)``
    float32 in (0, 1). The grid is upsampled bilinearly (half-pixel centres, like torch's
    ``interpolate(align_corners=False)``); every step is one OpenCV call (about 2 ms at
    752x480)."""
    height, width = image.shape
    beta = cv2.resize(grid[0], (width, height), interpolation=cv2.INTER_LINEAR)
    gamma = cv2.resize(grid[1], (width, height), interpolation=cv2.INTER_LINEAR)
    z = cv2.multiply(gamma, cv2.log(cv2.add(image, EPS)))
    cv2.add(z, beta, dst=z)
    cv2.exp(cv2.multiply(z, -1.0), dst=z)
    cv2.add(z, 1.0, dst=z)
    return cv2.divide(1.0, z)
