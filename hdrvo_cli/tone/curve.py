"""tone-net's image side, in NumPy/OpenCV only (no torch): the low-resolution view the network
sees, its forward pass from plain arrays, and the tone curve applied at full resolution.

The network looks at a ``LOW_H x LOW_W`` view of the frame: its area-downsampled copy, that
copy's log, and the log of the local noise level (:func:`noise_map`: the frame's pixel noise,
which downsampling averages away, so the network could not see it otherwise). It predicts a
coarse grid (``LOW_H / 4 x LOW_W / 4``) of three coefficients per cell, ``beta``, ``gamma``
and the shadow offset ``eps``. They are bilinearly upsampled to the frame's size and applied
per pixel as a local Naka-Rushton (photoreceptor) curve::

    y = sigmoid(beta + gamma * log(x + eps)) = (x + eps)^gamma / ((x + eps)^gamma + sigma^gamma)

with the semi-saturation ``sigma = exp(-beta / gamma)`` acting as the local adaptation
level, ``gamma`` as the local contrast and ``eps`` bounding the slope at black (where the
noise is, a larger ``eps`` lifts shadows without amplifying their noise). The curve is
monotone in ``x`` and smooth in space, so the output keeps every edge and corner of the
input (it cannot blur), lifts dark regions and compresses bright ones without hard clipping.
"""

from __future__ import annotations

import cv2
import numpy as np

LOW_H, LOW_W = 48, 64  # the network's view of any frame; its coefficient grid is 12 x 16
VIEW_EPS = 0.03  # offset inside the view's log
NOISE_FLOOR = 1.0 / 512  # offset inside the noise channel's log (8-bit quantization noise)
# Immerkaer's noise estimator: a kernel blind to linear structure; sigma ~ NOISE_SCALE * |I * K|
NOISE_KERNEL = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)
NOISE_SCALE = float(np.sqrt(np.pi / 2) / 6)
GAMMA_MIN, GAMMA_MAX = 0.3, 3.0
EPS_MIN, EPS_MAX = 0.005, 0.25  # range of the shadow offset eps
COEFFICIENTS = 3  # beta, gamma, eps
VIEW_CHANNELS = 3  # frame, its log, log noise (a fourth, the noise tolerance, with profiles)
LAYERS = ("conv1", "conv2", "conv3", "conv4", "conv5", "head")  # 3x3 convs, then 1x1 head
STRIDES = {"conv2": 2, "conv3": 2}


def noise_map(image: np.ndarray) -> np.ndarray:
    """``(H, W)`` float32 [0, 1] -> ``(LOW_H, LOW_W)`` float32 >= 0: the local noise standard
    deviation (Immerkaer's estimator, reflected borders, area-averaged to the view)."""
    response = cv2.filter2D(image, -1, NOISE_KERNEL, borderType=cv2.BORDER_REFLECT_101)
    np.abs(response, out=response)
    return cv2.resize(response, (LOW_W, LOW_H), interpolation=cv2.INTER_AREA) * NOISE_SCALE


def low_view(image: np.ndarray) -> np.ndarray:
    """``(H, W)`` float32 [0, 1] -> ``(3, LOW_H, LOW_W)`` float32: the area-downsampled frame,
    its ``log(x + VIEW_EPS)`` and ``log(noise + NOISE_FLOOR)``."""
    small = cv2.resize(image, (LOW_W, LOW_H), interpolation=cv2.INTER_AREA)
    noise = noise_map(image)
    return np.stack([small, np.log(small + VIEW_EPS), np.log(noise + NOISE_FLOOR)]
                    ).astype(np.float32)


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
    """The network's forward pass: ``(3, LOW_H, LOW_W)`` view -> ``(3, LOW_H / 4, LOW_W / 4)``
    float32 grid of ``beta`` (unbounded), ``gamma`` (in ``[GAMMA_MIN, GAMMA_MAX]``) and
    ``eps`` (in ``[EPS_MIN, EPS_MAX]``).

    ``params`` maps ``<layer>.weight`` / ``<layer>.bias`` (and ``glob.*`` for the global
    context vector) to float32 arrays, as written by :func:`hdrvo_cli.tone.weights.save_weights`.
    """
    h = view
    for name in LAYERS[:4]:
        h = np.maximum(_conv3x3(h, params[f"{name}.weight"], params[f"{name}.bias"],
                                STRIDES.get(name, 1)), 0.0)
    context = _matmul(params["glob.weight"], h.mean(axis=(1, 2))[:, None])[:, 0]
    context += params["glob.bias"]
    h = _conv3x3(h, params["conv5.weight"], params["conv5.bias"], 1) + context[:, None, None]
    h = np.maximum(h, 0.0)
    head = params["head.weight"].reshape(COEFFICIENTS, -1)
    grid = _matmul(head, h.reshape(h.shape[0], -1)) + params["head.bias"][:, None]
    grid = grid.reshape(COEFFICIENTS, *h.shape[1:])
    grid[1] = GAMMA_MIN + (GAMMA_MAX - GAMMA_MIN) / (1.0 + np.exp(-grid[1]))
    grid[2] = EPS_MIN + (EPS_MAX - EPS_MIN) / (1.0 + np.exp(-grid[2]))
    return grid.astype(np.float32)


def apply_curve(image: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Apply a ``(3, h, w)`` coefficient grid to an ``(H, W)`` float32 [0, 1] frame -> ``(H, W)``
    float32 in (0, 1). The grid is upsampled bilinearly (half-pixel centres, like torch's
    ``interpolate(align_corners=False)``); every step is one OpenCV call."""
    height, width = image.shape
    beta, gamma, eps = (cv2.resize(g, (width, height), interpolation=cv2.INTER_LINEAR)
                        for g in grid)
    z = cv2.multiply(gamma, cv2.log(cv2.add(image, eps)))
    cv2.add(z, beta, dst=z)
    cv2.exp(cv2.multiply(z, -1.0), dst=z)
    cv2.add(z, 1.0, dst=z)
    return cv2.divide(1.0, z)
