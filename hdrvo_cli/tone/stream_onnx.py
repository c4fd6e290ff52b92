"""tone-net's whole streaming step as one ONNX graph, for C++ VO front-ends (``hdrvo export``).

One call of the graph is one call of :class:`hdrvo_cli.tone.enhancer.ToneEnhancer`: the view
(area-downsampled frame, its log, the noise channel; exposure normalization and the profile's
noise tolerance where the weights have them), every member's network, the bounded and
averaged coefficient grid, the running average over frames, and the tone curve at full
resolution (one curve for the frame where the enhancer's ``spatial`` is 0), after the
profile's denoising pre-filters and before its output contrast maps
(:mod:`hdrvo_cli.tone.stretch`: the stretch, the gain for flat frames, the equalization of
clipped frames) where it has them.
Inputs and outputs:

- ``image``: ``(1, 1, H, W)`` float32 gray in [0, 1], ``H >= LOW_H``, ``W >= LOW_W``;
- ``state``: ``(1, 5, LOW_H / 4, LOW_W / 4)`` float32, the running grid and, each constant
  over its channel, the log of the last frame's mean brightness as the curves saw it and the
  log of the exposure compensation (0 where the profile has none): zeros for the first frame
  (and after a reset or a resolution change), then the previous ``state_out``;
- ``enhanced``: ``(1, 1, H, W)`` float32 in [0, 1]; ``state_out``: the new state.

The area downsampling is exact for any ``H, W`` (as OpenCV's ``INTER_AREA``), and so is the
bilinear upsampling of the grid (as ``INTER_LINEAR``): each is two matrix products with
weights built in the graph from the frame's size (faster in onnxruntime than its Resize).
Written with :mod:`hdrvo_cli.tone.onnx_writer` (ONNX opset 16, for ``ScatterElements``'
sums in the histogram of the equalization of clipped frames), so it needs neither torch nor
the onnx package.
"""

from __future__ import annotations

import cv2
import numpy as np

from .curve import (
    COEFFICIENTS,
    EPS_MAX,
    EPS_MIN,
    GAIN_MAX,
    GAIN_MIN,
    GAMMA_MAX,
    GAMMA_MIN,
    KEY,
    KEY_DELTA,
    LOW_H,
    LOW_W,
    NOISE_FLOOR,
    NOISE_SCALE,
    VIEW_EPS,
)
from .enhancer import MAX_COMPENSATION, PROFILES, ToneEnhancer
from .forward import GRID_H, GRID_W, member_nodes
from .onnx_writer import Node, model_bytes
from .stretch import CLIPPED, EQUALIZE_SPAN, MAX_GAIN, MIN_SPAN, PARTS, STEP, STRONG

_FLOAT, _INT64 = 1, 7  # TensorProto.FLOAT and INT64, for Cast
OPSET = 16  # ScatterElements with reduction="add" (the equalization's histogram)
LEVELS = 256  # 8-bit gray levels, as cv2.equalizeHist sees a frame
# the running grid, the log of the last frame's mean brightness (as the curves saw it) and the
# log of the exposure compensation, in and out
STATE_SHAPE = (1, COEFFICIENTS + 2, GRID_H, GRID_W)


class _Graph:
    """Nodes and initializers in the making: :meth:`op` appends one node and names its output."""

    def __init__(self) -> None:
        self.nodes: list[Node] = []
        self.initializers: dict[str, np.ndarray] = {}

    def const(self, name: str, value) -> str:
        array = np.asarray(value)
        self.initializers[name] = array.astype(np.int64 if array.dtype.kind == "i" else np.float32)
        return name

    def op(self, op: str, *inputs: str, out: str | None = None, **attributes) -> str:
        out = out or f"{op.lower()}{len(self.nodes)}"
        self.nodes.append(Node(op, inputs, [out], attributes))
        return out


def _pixels(g: _Graph, length: str) -> str:
    """``0, 1, ..., length - 1`` as float32 (``length``: an int64 scalar value)."""
    return g.op("Cast", g.op("Range", g.const("zero", 0), length, g.const("one", 1)), to=_FLOAT)


def _area_weights(g: _Graph, length: str, size: int) -> str:
    """``(size, length)`` box-overlap weights that average ``length`` pixels (an int64 scalar
    value) down to ``size`` cells, as ``INTER_AREA`` does."""
    step = g.op("Div", g.op("Cast", length, to=_FLOAT), g.const(f"cells{size}", float(size)))
    x = _pixels(g, length)
    cells = np.arange(size, dtype=np.float32)[:, None]
    low = g.op("Mul", g.const(f"low{size}", cells), step)
    high = g.op("Mul", g.const(f"high{size}", cells + 1), step)
    overlap = g.op("Sub", g.op("Min", g.op("Add", x, g.const("onef", 1.0)), high),
                   g.op("Max", x, low))
    return g.op("Div", g.op("Relu", overlap), step)


def _linear_weights(g: _Graph, length: str, size: int) -> str:
    """``(length, size)`` weights that upsample ``size`` cells to ``length`` pixels (an int64
    scalar value) bilinearly with half-pixel centres, clamped at the ends (as OpenCV's
    ``INTER_LINEAR`` and torch's ``align_corners=False``)."""
    scale = g.op("Div", g.const(f"cells{size}", float(size)), g.op("Cast", length, to=_FLOAT))
    source = g.op("Sub", g.op("Mul", g.op("Add", _pixels(g, length), g.const("half", 0.5)), scale),
                  g.const("half", 0.5))
    source = g.op("Clip", source, g.const("zerof", 0.0), g.const(f"last{size}", size - 1.0))
    offset = g.op("Sub", g.op("Unsqueeze", source, g.const("axis1", [1])),
                  g.const(f"cell_index{size}", np.arange(size, dtype=np.float32)[None]))
    return g.op("Relu", g.op("Sub", g.const("onef", 1.0), g.op("Abs", offset)))


def _second_difference(g: _Graph, value: str, axis: int) -> str:
    """``x[i] - 2 x[i + 1] + x[i + 2]`` along ``axis`` (two shorter): one factor of the
    separable noise kernel (:data:`curve.NOISE_KERNEL`), as three slices (in onnxruntime a
    one-channel Conv is slower)."""
    def shifted(start: int, end: int) -> str:
        return g.op("Slice", value, g.const(f"from{start}", [start]),
                    g.const(f"to{end}", [end]), g.const(f"axis{axis}s", [axis]))

    middle = g.op("Mul", shifted(1, -1), g.const("two", 2.0))
    return g.op("Add", g.op("Sub", shifted(0, -2), middle), shifted(2, np.iinfo(np.int64).max))


def _gaussian_blur(g: _Graph, image: str, sigma: float) -> str:
    """``image`` ``(1, 1, H, W)`` blurred as ``cv2.GaussianBlur(image, (0, 0), sigma)`` on
    float32 (kernel size ``8 sigma + 1``, reflected borders): one row and one column
    convolution."""
    size = int(round(sigma * 8 + 1)) | 1
    kernel = cv2.getGaussianKernel(size, sigma, cv2.CV_32F).ravel()
    half = size // 2
    padded = g.op("Pad", image, g.const("blur_pads", [0, 0, half, half, 0, 0, half, half]),
                  mode="reflect")
    rows = g.op("Conv", padded, g.const("blur_row", kernel.reshape(1, 1, 1, size)),
                kernel_shape=[1, size])
    return g.op("Conv", rows, g.const("blur_column", kernel.reshape(1, 1, size, 1)),
                kernel_shape=[size, 1])


def _reflect1(g: _Graph, image: str) -> str:
    """``(1, 1, H, W)`` padded by one reflected pixel on every side (``BORDER_REFLECT_101``)."""
    return g.op("Pad", image, g.const("pads", [0, 0, 1, 1, 0, 0, 1, 1]), mode="reflect")


def _box3(g: _Graph, image: str) -> str:
    """``(1, 1, H, W)`` -> its 3 x 3 box mean, reflected borders (``cv2.boxFilter``)."""
    return g.op("AveragePool", _reflect1(g, image), kernel_shape=[3, 3])


def _noise_response(g: _Graph, image: str) -> str:
    """``image`` convolved with :data:`curve.NOISE_KERNEL`, reflected borders, same size."""
    response = _reflect1(g, image)
    for axis in (2, 3):  # NOISE_KERNEL is [1, -2, 1] down the rows times across the columns
        response = _second_difference(g, response, axis)
    return g.op("Abs", response)


def _guided_denoise(g: _Graph, image: str, strength: float) -> str:
    """``image`` ``(1, 1, H, W)`` filtered as :func:`denoise.guided_denoise` (3 x 3 windows)."""
    noise = g.op("Mul", g.op("ReduceMean", _noise_response(g, image), keepdims=0),
                 g.const("guided_scale", NOISE_SCALE * strength))
    eps = g.op("Add", g.op("Mul", noise, noise), g.const("guided_floor", 1e-12))
    mean = _box3(g, image)
    var = g.op("Sub", _box3(g, g.op("Mul", image, image)), g.op("Mul", mean, mean))
    a = g.op("Div", var, g.op("Add", var, eps))
    b = g.op("Sub", mean, g.op("Mul", a, mean))
    return g.op("Add", g.op("Mul", _box3(g, a), image), _box3(g, b))


def _rank_count(g: _Graph, flat: str, share: float, name: str) -> str:
    """For a 1-D ``flat``: :func:`stretch.tail_rank` of its length at ``share``, plus one, as
    an int64 ``(1,)`` tensor: the ``k`` for which TopK's last value is the one at that rank."""
    parts = g.const(f"{name}_parts", [round(share * PARTS)])
    ranked = g.op("Div", g.op("Mul", g.op("Shape", flat), parts), g.const("parts", [PARTS]))
    return g.op("Add", ranked, g.const("one_int", [1]))


def _ranked_end(g: _Graph, flat: str, count: str, largest: int, name: str) -> str:
    """The value of ``flat`` at rank ``count - 1`` from its top (``largest`` 1) or its bottom
    (0), as a scalar: what ``np.partition`` picks in :mod:`hdrvo_cli.tone.stretch`."""
    values = f"{name}{largest}"
    g.nodes.append(Node("TopK", [flat, count], [values, f"{values}_at"], {"largest": largest}))
    return g.op("ReduceMin" if largest else "ReduceMax", values, keepdims=0)


def _contrast_stretch(g: _Graph, image: str, tail: float) -> str:
    """``image`` ``(1, 1, H, W)`` stretched as :func:`stretch.contrast_stretch`."""
    sample = g.op("Slice", image, g.const("stretch_from", [0, 0]),
                  g.const("stretch_to", [2 ** 62, 2 ** 62]), g.const("stretch_axes", [2, 3]),
                  g.const("stretch_steps", [STEP, STEP]))
    flat = g.op("Reshape", sample, g.const("flat", [-1]))
    count = _rank_count(g, flat, tail, "tail")
    low, high = (_ranked_end(g, flat, count, largest, "stretch_end") for largest in (0, 1))
    span = g.op("Sub", high, low)
    min_span = g.const("min_span", MIN_SPAN)
    wide = g.op("Not", g.op("Less", span, min_span))
    offset = g.op("Where", wide, low, g.const("zerof", 0.0))
    scale = g.op("Where", wide, g.op("Div", g.const("onef", 1.0), g.op("Max", span, min_span)),
                 "onef")
    return g.op("Clip", g.op("Mul", g.op("Sub", image, offset), scale), "zerof", "onef")


def _flat_gain(g: _Graph, image: str, min_gradient: float) -> str:
    """``image`` ``(1, 1, H, W)`` with its contrast raised as :func:`stretch.flat_gain`."""
    def grid(rows: tuple[int, int], cols: tuple[int, int]) -> str:  # image[r0:r1:STEP, c0:c1:STEP]
        key = f"{rows[0]}_{rows[1]}_{cols[0]}_{cols[1]}".replace("-", "m")
        return g.op("Slice", image, g.const(f"grid_from_{key}", [rows[0], cols[0]]),
                    g.const(f"grid_to_{key}", [rows[1], cols[1]]), g.const("grid_axes", [2, 3]),
                    g.const("grid_steps", [STEP, STEP]))

    far = 2 ** 62
    gx = g.op("Sub", grid((1, -1), (2, far)), grid((1, -1), (0, -2)))
    gy = g.op("Sub", grid((2, far), (1, -1)), grid((0, -2), (1, -1)))
    magnitude = g.op("Sqrt", g.op("Add", g.op("Mul", gx, gx), g.op("Mul", gy, gy)))
    flat = g.op("Reshape", magnitude, g.const("flat", [-1]))
    strong = _ranked_end(g, flat, _rank_count(g, flat, STRONG, "strong"), 1, "strong")
    strong = g.op("Mul", strong, g.const("half", 0.5))
    gain = g.op("Clip", g.op("Div", g.const("min_gradient", min_gradient),
                             g.op("Max", strong, g.const("tiny", 1e-9))),
                g.const("onef", 1.0), g.const("max_gain", MAX_GAIN))
    mean = g.op("ReduceMean", image, keepdims=0)
    raised = g.op("Add", g.op("Mul", g.op("Sub", image, mean), gain), mean)
    return g.op("Clip", raised, g.const("zerof", 0.0), "onef")


def _clip_equalize(g: _Graph, image: str, frame: str, start: float) -> str:
    """``image`` blended towards its G-HE by the clipped share of ``frame`` (the input), as
    :func:`stretch.clip_equalize` does: the 8-bit levels (rounded half to even), their
    histogram, OpenCV's equalization table (0 at the lowest level present, its count off
    the cumulative sum, scaled to 255 and rounded; a one-level frame keeps its level)."""
    clipped = g.op("ReduceMean", g.op("Cast", g.op("GreaterOrEqual", frame,
                                                   g.const("clipped", CLIPPED)), to=_FLOAT),
                   keepdims=0)
    weight = g.op("Clip", g.op("Div", g.op("Sub", clipped, g.const("equalize_start", start)),
                               g.const("equalize_span", EQUALIZE_SPAN)), "zerof", "onef")
    peak = g.const("peak", 255.0)
    levels = g.op("Reshape", g.op("Clip", g.op("Round", g.op("Mul", image, peak)), "zerof", peak),
                  g.const("flat", [-1]))
    index = g.op("Cast", levels, to=_INT64)
    ones = g.op("Expand", g.const("one_count", [1.0]), g.op("Shape", index))
    hist = g.op("ScatterElements", g.const("empty_bins", np.zeros(LEVELS, np.float32)), index,
                ones, axis=0, reduction="add")
    cdf = g.op("CumSum", hist, g.const("axis0", 0))
    total = g.op("ReduceSum", hist, keepdims=0)
    lowest = g.op("Gather", cdf, g.op("ReduceMin", index, keepdims=0), axis=0)
    scale = g.op("Div", peak, g.op("Sub", total, lowest))
    table = g.op("Clip", g.op("Round", g.op("Mul", g.op("Sub", cdf, lowest), scale)), "zerof",
                 peak)
    one_level = g.op("Equal", total, lowest)
    mapped = g.op("Where", one_level, levels, g.op("Gather", table, index, axis=0))
    equalized = g.op("Div", g.op("Reshape", mapped, g.op("Shape", image)), peak)
    return g.op("Add", g.op("Mul", g.op("Sub", "onef", weight), image),
                g.op("Mul", weight, equalized))


def _bounded_mean(g: _Graph, raw: str, members: int) -> str:
    """``(1, 3 K, h, w)`` raw heads -> ``(1, 3, h, w)``: each member's ``gamma`` and ``eps``
    bounded by sigmoids (as :func:`curve.bound_coefficients`), then the members' mean."""
    stacked = g.op("Reshape", raw, g.const("members", [members, 3, GRID_H, GRID_W]))
    beta, gamma, eps = (f"coef{i}" for i in range(3))
    g.nodes.append(Node("Split", [stacked, g.const("thirds", [1, 1, 1])], [beta, gamma, eps],
                        {"axis": 1}))

    def bounded(value: str, low: float, high: float, name: str) -> str:
        scaled = g.op("Mul", g.op("Sigmoid", value), g.const(f"{name}_span", high - low))
        return g.op("Add", scaled, g.const(f"{name}_min", low))

    grid = g.op("Concat", beta, bounded(gamma, GAMMA_MIN, GAMMA_MAX, "gamma"),
                bounded(eps, EPS_MIN, EPS_MAX, "eps"), axis=1)
    return g.op("ReduceMean", grid, axes=[0], keepdims=1)


def _state_channel(g: _Graph, channel: int) -> str:
    """Channel ``channel`` of the state (constant over the cells) as a scalar."""
    sliced = g.op("Slice", "state", g.const(f"from{channel}", [channel]),
                  g.const(f"to{channel + 1}", [channel + 1]), g.const("axis1", [1]))
    return g.op("ReduceMax", sliced, keepdims=0)


def _compensation(g: _Graph, raw: str, started: str, adaptation: float,
                  max_raise: float) -> str:
    """The log of the exposure compensation for a frame whose view's mean brightness has the
    log ``raw``, as :meth:`ToneEnhancer.compensation` advances it: 0 for a fresh state."""
    before = _state_channel(g, COEFFICIENTS + 1)
    last_raw = g.op("Sub", _state_channel(g, COEFFICIENTS), before)
    change = g.op("Add", before, g.op("Sub", last_raw, raw))
    decayed = g.op("Clip", g.op("Mul", change, g.const("keep", 1.0 - adaptation)),
                   g.const("compensation_min", -float(np.log(MAX_COMPENSATION))),
                   g.const("compensation_max", float(np.log(max_raise))))
    return g.op("Mul", started, decayed)


def _applied_grid(g: _Graph, grid: str, spatial: float, height: str, width: str) -> str:
    """The coefficients applied to each pixel, as :func:`curve.flat_grid` at ``spatial`` then
    :func:`curve.apply_curve` take ``grid`` ``(1, 3, GRID_H, GRID_W)``: upsampled to
    ``(1, 3, H, W)``, or ``(1, 3, 1, 1)`` (one curve, broadcast) at ``spatial`` 0."""
    if spatial < 1.0:
        mean = g.op("ReduceMean", grid, axes=[2, 3], keepdims=1)
        if spatial <= 0.0:
            return mean
        grid = g.op("Add", mean, g.op("Mul", g.op("Sub", grid, mean),
                                      g.const("spatial", spatial)))
    return g.op("MatMul", g.op("MatMul", _linear_weights(g, height, GRID_H), grid),
                g.op("Transpose", _linear_weights(g, width, GRID_W), perm=[1, 0]))


def stream_onnx(enhancer: ToneEnhancer, metadata: dict[str, str] | None = None) -> bytes:
    """The ONNX model of one streaming step of ``enhancer`` (its members, profile, exposure
    normalization, pre-filter and smoothing; see the module docstring), with ``metadata`` as
    its ``metadata_props``."""
    g = _Graph()
    image = _gaussian_blur(g, "image", enhancer.denoise) if enhancer.denoise else "image"
    if enhancer.guided:
        image = _guided_denoise(g, image, enhancer.guided)
    shape = g.op("Shape", "image")
    height = g.op("Gather", shape, g.const("axis2", 2), axis=0)
    width = g.op("Gather", shape, g.const("axis3", 3), axis=0)
    rows, cols = _area_weights(g, height, LOW_H), _area_weights(g, width, LOW_W)
    cols_t = g.op("Transpose", cols, perm=[1, 0])

    def area(image: str) -> str:
        return g.op("MatMul", g.op("MatMul", rows, image), cols_t)

    small = area(image)
    noise = g.op("Mul", area(_noise_response(g, image)), g.const("noise_scale", NOISE_SCALE))
    frame = image
    key_delta = g.const("key_delta", KEY_DELTA)
    started = g.op("Cast", g.op("Greater", g.op("ReduceMax", g.op("Abs", "state"), keepdims=0),
                                g.const("zerof", 0.0)), to=_FLOAT)
    level = g.op("Log", g.op("Add", g.op("ReduceMean", small, keepdims=0), key_delta))
    if enhancer.adaptation < 1.0:
        compensation = _compensation(g, level, started, enhancer.adaptation,
                                     enhancer.max_raise)
        scale = g.op("Exp", compensation)
        small, noise, frame = (g.op("Mul", v, scale) for v in (small, noise, frame))
        level = g.op("Add", level, compensation)
    else:
        compensation = g.const("no_compensation", 0.0)
    if enhancer.normalized:
        log_mean = g.op("ReduceMean", g.op("Log", g.op("Add", small, key_delta)),
                        axes=[2, 3], keepdims=1)
        gain = g.op("Clip", g.op("Div", g.const("key", KEY), g.op("Exp", log_mean)),
                    g.const("gain_min", GAIN_MIN), g.const("gain_max", GAIN_MAX))
        small, noise, frame = (g.op("Mul", v, gain) for v in (small, noise, frame))
    parts = [small, g.op("Log", g.op("Add", small, g.const("view_eps", VIEW_EPS))),
             g.op("Log", g.op("Add", noise, g.const("noise_floor", NOISE_FLOOR)))]
    if enhancer.has_profiles:
        parts.append(g.const("tolerance", np.full((1, 1, LOW_H, LOW_W),
                                                  PROFILES[enhancer.profile], np.float32)))
    g.op("Concat", *parts, axis=1, out="view")
    raw = member_nodes(enhancer.members, enhancer.paddings, g.nodes, g.initializers)
    fresh = _bounded_mean(g, raw, len(enhancer.members))

    # the running grid: the fresh one where the state is all zeros, else the moving average,
    # whose share of the fresh grid rises to 1 with the change of brightness (a light switch)
    old = g.op("Slice", "state", g.const("from0", [0]), g.const("to3", [COEFFICIENTS]),
               g.const("axis1", [1]))
    last = _state_channel(g, COEFFICIENTS)
    change = g.op("Div", g.op("Abs", g.op("Sub", level, last)),
                  g.const("light_change", enhancer.light_change))
    weight = g.op("Clip", change, g.const("smoothing", enhancer.smoothing), "onef")
    share = g.op("Sub", g.const("onef", 1.0),
                 g.op("Mul", started, g.op("Sub", "onef", weight)))
    grid = g.op("Add", old, g.op("Mul", share, g.op("Sub", fresh, old)))
    cells = g.const("level_shape", [1, 1, GRID_H, GRID_W])
    g.op("Concat", grid, g.op("Expand", level, cells), g.op("Expand", compensation, cells),
         axis=1, out="state_out")

    up = _applied_grid(g, grid, enhancer.spatial, height, width)
    beta, gamma, eps = "beta", "gamma", "eps"
    g.nodes.append(Node("Split", [up, g.const("thirds", [1, 1, 1])], [beta, gamma, eps],
                        {"axis": 1}))
    curve = g.op("Add", beta, g.op("Mul", gamma, g.op("Log", g.op("Add", frame, eps))))
    enhanced = g.op("Sigmoid", curve)
    if enhancer.min_gradient:
        enhanced = _flat_gain(g, enhanced, enhancer.min_gradient)
    if enhancer.equalize:
        enhanced = _clip_equalize(g, enhanced, "image", enhancer.equalize)
    if enhancer.stretch:
        enhanced = _contrast_stretch(g, enhanced, enhancer.stretch)
    g.op("Identity", enhanced, out="enhanced")
    frame_shape = (1, 1, "height", "width")
    return model_bytes(g.nodes, g.initializers,
                       {"image": frame_shape, "state": STATE_SHAPE},
                       {"enhanced": frame_shape, "state_out": STATE_SHAPE},
                       enhancer.name, metadata, OPSET)


def io_description(enhancer: ToneEnhancer) -> dict:
    """Names, shapes and ranges of :func:`stream_onnx`'s inputs and outputs, for its metadata."""
    state = f"{STATE_SHAPE} float32"
    return {
        "inputs": {"image": f"(1, 1, H, W) float32 gray in [0, 1], H >= {LOW_H}, W >= {LOW_W}",
                   "state": f"{state}: zeros at the first frame, after a reset and when the "
                            "frame size changes, else the previous state_out"},
        "outputs": {"enhanced": "(1, 1, H, W) float32 in [0, 1]",
                    "state_out": f"{state}: the running coefficient grid (beta, gamma, eps), "
                                 "the log of the frame's mean brightness as the curves saw "
                                 "it and the log of the exposure compensation"},
        "state_shape": list(STATE_SHAPE),
        "profile": enhancer.profile,
        "smoothing": enhancer.smoothing,
        "light_change": enhancer.light_change,
        "adaptation": enhancer.adaptation,
        "max_raise": enhancer.max_raise,
        "denoise_sigma": enhancer.denoise,
        "guided_strength": enhancer.guided,
        "stretch_tail": enhancer.stretch,
        "min_gradient": enhancer.min_gradient,
        "equalize_clipped": enhancer.equalize,
        "spatial": enhancer.spatial,
        "members": len(enhancer.members),
    }
