"""Photometric degradations of 8-bit camera frames, simulated in linear (irradiance) space.

Each frame is *linearized* with a documented camera response (a pure power law, the sRGB-like
``gamma = 2.2``: ``linear = value ** 2.2``), its irradiance is multiplied by an *exposure*
(a scalar or a per-pixel map), and the frame is *captured again* by a simple sensor model:
``electrons = Poisson(linear * exposure * full_well) + Normal(0, read_noise)``, clipped to
``[0, full_well]`` (saturation), mapped back through the response and re-quantized to 8 bits.
The input's own noise is small next to the re-added one and is treated as part of the scene.

Degradations (``DEGRADATIONS``, names used by the CLI and the benchmarks):

- ``dark``: exposure ``factor`` (default 0.1, about 3.3 stops under) on every frame.
- ``light-off``: from frame ``switch_frame`` on (default: the middle of the sequence) a light
  goes out: the exposure becomes ``1 - fraction * (ambient + (1 - ambient) * blob)`` where
  ``blob`` is a Gaussian centred on the light (``center`` as fractions of width and height,
  ``sigma`` as a fraction of the larger side). The drop is largest near the light, so it is
  not a global scale (defaults: fraction 0.85, ambient 0.5, centre (0.25, 0.3), sigma 0.35;
  ``ambient=1`` gives a uniform drop by ``fraction``).
- ``overexposed``: exposure ``gain`` (default 8, three stops over) with sensor clipping.
- ``exposure-ramp``: the exposure moves smoothly (cosine easing in log-exposure) from
  ``start`` (default 0.15) at the first frame to ``end`` (default 3.0) at the last.

Everything is deterministic given ``seed``: frame ``i`` draws its noise from
``numpy.random.default_rng((seed, i))``, so results do not depend on iteration order.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Iterator
from typing import Any

import numpy as np

from .errors import HdrvoError


@dataclasses.dataclass(frozen=True)
class Sensor:
    """Camera model for re-capture.

    ``gamma``: response exponent (``value = linear ** (1 / gamma)``); ``full_well``: electrons
    at linear value 1.0 (saturation); ``read_noise``: Gaussian read noise in electrons (std);
    ``bit_depth``: output quantization (8 or 16).
    """

    gamma: float = 2.2
    full_well: float = 4000.0
    read_noise: float = 3.0
    bit_depth: int = 8


DEFAULT_SENSOR = Sensor()


def linearize(image: np.ndarray, gamma: float = DEFAULT_SENSOR.gamma) -> np.ndarray:
    """Response-encoded float32 [0, 1] (any shape) to linear irradiance float32 [0, 1]."""
    return np.power(np.clip(image, 0.0, 1.0), np.float32(gamma), dtype=np.float32)


def encode(linear: np.ndarray, gamma: float = DEFAULT_SENSOR.gamma) -> np.ndarray:
    """Linear irradiance float32 [0, 1] (any shape) to response-encoded float32 [0, 1]."""
    return np.power(np.clip(linear, 0.0, 1.0), np.float32(1.0 / gamma), dtype=np.float32)


def capture(
    image: np.ndarray,
    exposure: float | np.ndarray,
    *,
    rng: np.random.Generator | None = None,
    sensor: Sensor = DEFAULT_SENSOR,
    noise: bool = True,
) -> np.ndarray:
    """Re-capture ``image`` with its irradiance scaled by ``exposure``.

    ``image``: (H, W) or (H, W, 3) float32 [0, 1], response-encoded (an 8-bit camera frame).
    ``exposure``: a scalar or an (H, W) map of non-negative factors. With ``noise`` the
    sensor's shot and read noise are drawn from ``rng`` (required then). Returns the same
    shape, float32 [0, 1], quantized to ``sensor.bit_depth`` levels.
    """
    exposure = np.asarray(exposure, dtype=np.float32)
    if np.any(exposure < 0):
        raise HdrvoError("exposure factors must be non-negative")
    if exposure.ndim == 2 and image.ndim == 3:
        exposure = exposure[:, :, None]
    electrons = linearize(image, sensor.gamma) * exposure * np.float32(sensor.full_well)
    if noise:
        if rng is None:
            raise HdrvoError("capture with noise needs a random generator")
        electrons = rng.poisson(electrons).astype(np.float32)
        electrons += rng.normal(0.0, sensor.read_noise, electrons.shape).astype(np.float32)
    linear = np.clip(electrons / np.float32(sensor.full_well), 0.0, 1.0)
    levels = np.float32(255.0 if sensor.bit_depth == 8 else 65535.0)
    return (np.rint(encode(linear, sensor.gamma) * levels) / levels).astype(np.float32)


# --- exposure schedules: (shape (H, W), frame index, frame count or None, **params) -> factor


def _dark(shape: tuple[int, int], index: int, count: int | None, factor: float = 0.1) -> float:
    return factor


def _overexposed(shape: tuple[int, int], index: int, count: int | None, gain: float = 8.0) -> float:
    return gain


def light_off_map(
    shape: tuple[int, int],
    fraction: float = 0.85,
    ambient: float = 0.5,
    center: tuple[float, float] = (0.25, 0.3),
    sigma: float = 0.35,
) -> np.ndarray:
    """(H, W) float32 exposure map after the light goes out, values in [1 - fraction, 1].

    ``center`` is (x, y) as fractions of width and height, ``sigma`` a fraction of the larger
    side; ``ambient`` is the share of the lost irradiance that is lost everywhere.
    """
    if not 0.0 <= fraction <= 1.0 or not 0.0 <= ambient <= 1.0:
        raise HdrvoError("light-off fraction and ambient must lie in [0, 1]")
    h, w = shape
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    s = sigma * max(h, w)
    blob = np.exp(-((x - center[0] * w) ** 2 + (y - center[1] * h) ** 2) / (2.0 * s * s))
    return (1.0 - fraction * (ambient + (1.0 - ambient) * blob)).astype(np.float32)


def _light_off(
    shape: tuple[int, int],
    index: int,
    count: int | None,
    switch_frame: int | None = None,
    **map_params: Any,
) -> float | np.ndarray:
    if switch_frame is None:
        if count is None:
            raise HdrvoError("light-off needs switch_frame or a known frame count")
        switch_frame = count // 2
    return 1.0 if index < switch_frame else light_off_map(shape, **map_params)


def ramp_exposure(index: int, count: int, start: float = 0.15, end: float = 3.0) -> float:
    """Exposure at frame ``index`` of ``count``: cosine easing in log space, start -> end."""
    if start <= 0 or end <= 0:
        raise HdrvoError("exposure-ramp start and end must be positive")
    t = 0.0 if count <= 1 else min(max(index / (count - 1), 0.0), 1.0)
    ease = 0.5 - 0.5 * math.cos(math.pi * t)
    return math.exp(math.log(start) + (math.log(end) - math.log(start)) * ease)


def _exposure_ramp(shape: tuple[int, int], index: int, count: int | None, **params: float) -> float:
    if count is None:
        raise HdrvoError("exposure-ramp needs a known frame count")
    return ramp_exposure(index, count, **params)


DEGRADATIONS: dict[str, Callable[..., float | np.ndarray]] = {
    "dark": _dark,
    "light-off": _light_off,
    "overexposed": _overexposed,
    "exposure-ramp": _exposure_ramp,
}


def _schedule(name: str) -> Callable[..., float | np.ndarray]:
    if name not in DEGRADATIONS:
        raise HdrvoError(f"unknown degradation '{name}'; choose one of {', '.join(DEGRADATIONS)}")
    return DEGRADATIONS[name]


def parse_degradation(text: str) -> tuple[str, dict[str, float]]:
    """``"name"`` or ``"name:key=value:key=value"`` (numbers) to ``(name, params)``.

    E.g. ``"overexposed:gain=24"``, ``"light-off:switch_frame=40:fraction=0.9"``.
    """
    name, *pairs = text.strip().split(":")
    _schedule(name)
    params: dict[str, float] = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        try:
            number = float(value)
        except ValueError:
            number = None
        if not sep or not key or number is None:
            raise HdrvoError(f"bad degradation parameter '{pair}' in '{text}'; use key=number")
        params[key] = int(number) if key == "switch_frame" else number
    return name, params


def degrade_image(
    image: np.ndarray,
    name: str,
    *,
    index: int = 0,
    count: int | None = None,
    seed: int = 0,
    sensor: Sensor = DEFAULT_SENSOR,
    noise: bool = True,
    **params: Any,
) -> np.ndarray:
    """Apply degradation ``name`` to frame ``index`` of a ``count``-frame sequence.

    ``image``: (H, W) or (H, W, 3) float32 [0, 1]; returns the same shape and range.
    ``params`` override the degradation's defaults (see the module docstring).
    """
    exposure = _schedule(name)(image.shape[:2], index, count, **params)
    rng = np.random.default_rng((seed, index)) if noise else None
    return capture(image, exposure, rng=rng, sensor=sensor, noise=noise)


def degrade_frames(
    frames: Iterable[Any],
    name: str,
    *,
    count: int | None = None,
    seed: int = 0,
    sensor: Sensor = DEFAULT_SENSOR,
    noise: bool = True,
    **params: Any,
) -> Iterator[Any]:
    """Lazily degrade a sequence of ``Frame`` dataclasses (``image``, ``index`` fields).

    Yields copies with the degraded image; ``count`` defaults to ``frames.count`` when the
    source has one. Frame indices (not positions) drive schedules and noise seeds.
    """
    _schedule(name)
    if count is None:
        count = getattr(frames, "count", None)
    for frame in frames:
        image = degrade_image(
            frame.image,
            name,
            index=frame.index,
            count=count,
            seed=seed,
            sensor=sensor,
            noise=noise,
            **params,
        )
        yield dataclasses.replace(frame, image=image)
