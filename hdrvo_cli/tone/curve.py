"""tone-net's image side, in NumPy/OpenCV only (no torch): the low-resolution view the network
sees, the bounds of its coefficients, and the tone curve applied at full resolution (the
network itself runs in :mod:`hdrvo_cli.tone.forward`).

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

A network trained with exposure normalization first scales the frame by one global gain
(:func:`exposure_gain`: its view's log-average brightness to ``KEY``); the view and the curve
then see the scaled frame, so two exposures of a scene differ to the network only by their
noise and clipping.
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
# exposure normalization (networks trained with it): the frame is first scaled so that its
# view's log-average brightness is KEY, by a gain clamped to GAIN_MIN..GAIN_MAX
KEY = 0.25
KEY_DELTA = 1.0 / 255  # offset inside the log-average (black pixels)
GAIN_MIN, GAIN_MAX = 0.25, 32.0
LAYERS = ("conv1", "conv2", "conv3", "conv4", "conv5", "head")  # 3x3 convs, then 1x1 head
STRIDES = {"conv2": 2, "conv3": 2}
# how the 3x3 convolutions pad the view: torch's padding_mode; in the ONNX graph, zeros are
# the Conv's own pads and reflect a Pad node before it
PADDINGS = ("zeros", "reflect")


def layer_channels(width: int, view_channels: int) -> dict[str, tuple[int, int]]:
    """``(in, out)`` channels of every layer of a tone-net (``LAYERS`` and the global context
    ``glob``) whose first layer has ``width`` channels and sees ``view_channels``."""
    wide = 2 * width
    return {"conv1": (view_channels, width), "conv2": (width, wide), "conv3": (wide, wide),
            "conv4": (wide, wide), "conv5": (wide, wide), "glob": (wide, wide),
            "head": (wide, COEFFICIENTS)}


def noise_response(image: np.ndarray) -> np.ndarray:
    """``(H, W)`` float32 -> ``|image * NOISE_KERNEL|`` (reflected borders), whose mean over
    a region times ``NOISE_SCALE`` is Immerkaer's noise estimate there."""
    response = cv2.filter2D(image, -1, NOISE_KERNEL, borderType=cv2.BORDER_REFLECT_101)
    return np.abs(response, out=response)


def _area(image: np.ndarray) -> np.ndarray:
    """``(H, W)`` or ``(H, W, C)`` -> ``(LOW_H, LOW_W)`` or ``(LOW_H, LOW_W, C)``: the view's
    area average (each channel on its own: a C-channel image gives the same values as C
    single-channel resizes)."""
    return cv2.resize(image, (LOW_W, LOW_H), interpolation=cv2.INTER_AREA)


def noise_map(image: np.ndarray) -> np.ndarray:
    """``(H, W)`` float32 [0, 1] -> ``(LOW_H, LOW_W)`` float32 >= 0: the local noise standard
    deviation (Immerkaer's estimator, reflected borders, area-averaged to the view)."""
    return _area(noise_response(image)) * NOISE_SCALE


def exposure_gain(small: np.ndarray) -> float:
    """The exposure-normalizing gain for a frame whose area-downsampled view is ``small``
    (float32 [0, 1]): ``KEY`` over its log-average brightness, clamped to
    ``[GAIN_MIN, GAIN_MAX]``."""
    level = float(np.exp(np.log(small + KEY_DELTA).mean()))
    return float(np.clip(KEY / level, GAIN_MIN, GAIN_MAX))


def view_parts(image: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(H, W)`` float32 [0, 1] -> the ``(LOW_H, LOW_W)`` float32 area-downsampled frame and
    local noise level (as :func:`noise_map`), from which :func:`scaled_view` builds a view."""
    # the frame and its noise response as one two-channel resize: the values of two resizes
    # (and of noise_map) in about half the time, as a second channel costs OpenCV's area
    # resize little (docs/benchmarks.md)
    both = _area(cv2.merge([image, noise_response(image)]))
    return both[..., 0], both[..., 1] * NOISE_SCALE


def scaled_view(small: np.ndarray, noise: np.ndarray, normalize: bool = False,
                scale: float = 1.0) -> tuple[np.ndarray, float]:
    """:func:`view_parts`' output -> ``(view, gain)``: the ``(3, LOW_H, LOW_W)`` float32 view
    (the frame, its ``log(x + VIEW_EPS)`` and ``log(noise + NOISE_FLOOR)``) of the frame
    scaled by ``gain``: ``scale`` (> 0) times, with ``normalize``, the :func:`exposure_gain`
    of the frame so scaled."""
    gain = scale * (exposure_gain(small * scale) if normalize else 1.0)
    if gain != 1.0:
        small, noise = small * gain, noise * gain
    view = np.stack([small, np.log(small + VIEW_EPS), np.log(noise + NOISE_FLOOR)])
    return view.astype(np.float32), gain


def low_view(image: np.ndarray, normalize: bool = False) -> tuple[np.ndarray, float]:
    """``(H, W)`` float32 [0, 1] -> ``(view, gain)``: :func:`scaled_view` of the frame's
    :func:`view_parts` (``gain``: :func:`exposure_gain` with ``normalize``, else 1)."""
    return scaled_view(*view_parts(image), normalize)


def bound_coefficients(raw: np.ndarray) -> np.ndarray:
    """``(..., 3, h, w)`` raw head outputs -> float32 coefficients, in place where ``raw`` is
    float32: ``beta`` unbounded, ``gamma`` in ``[GAMMA_MIN, GAMMA_MAX]`` and ``eps`` in
    ``[EPS_MIN, EPS_MAX]`` (sigmoids, as :class:`hdrvo_cli.tone.model.ToneNet` does)."""
    grid = np.asarray(raw, np.float32)
    grid[..., 1, :, :] = GAMMA_MIN + (GAMMA_MAX - GAMMA_MIN) / (1.0 + np.exp(-grid[..., 1, :, :]))
    grid[..., 2, :, :] = EPS_MIN + (EPS_MAX - EPS_MIN) / (1.0 + np.exp(-grid[..., 2, :, :]))
    return grid


def flat_grid(grid: np.ndarray, spatial: float) -> np.ndarray:
    """A ``(3, h, w)`` coefficient grid with its variation over the frame scaled by
    ``spatial`` in [0, 1]: the grid itself at 1, its cells' mean (one curve for the whole
    frame) as a ``(3, 1, 1)`` grid at 0, ``mean + spatial * (grid - mean)`` between."""
    if spatial >= 1.0:
        return grid
    mean = grid.mean(axis=(1, 2), keepdims=True)
    return mean if spatial <= 0.0 else mean + np.float32(spatial) * (grid - mean)


def apply_curve(image: np.ndarray, grid: np.ndarray, gain: float = 1.0) -> np.ndarray:
    """Apply a ``(3, h, w)`` coefficient grid to an ``(H, W)`` float32 [0, 1] frame scaled by
    ``gain`` -> ``(H, W)`` float32 in (0, 1). The grid is upsampled bilinearly (half-pixel
    centres, like torch's ``interpolate(align_corners=False)``); a ``(3, 1, 1)`` grid is one
    curve for every pixel. Every step is one OpenCV call."""
    height, width = image.shape
    if grid.shape[1:] == (1, 1):
        beta, gamma, eps = (float(g[0, 0]) for g in grid)
        z = cv2.log(cv2.add(cv2.multiply(image, gain), eps))
        z = cv2.multiply(z, -gamma)
        cv2.add(z, -beta, dst=z)
    else:
        beta, gamma, eps = (cv2.resize(g, (width, height), interpolation=cv2.INTER_LINEAR)
                            for g in grid)
        z = cv2.multiply(gamma, cv2.log(cv2.scaleAdd(image, gain, eps)))
        cv2.add(z, beta, dst=z)
        cv2.multiply(z, -1.0, dst=z)
    cv2.exp(z, dst=z)
    cv2.add(z, 1.0, dst=z)
    return cv2.divide(1.0, z)
