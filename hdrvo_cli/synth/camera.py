"""A numpy camera model: linear radiance in, 8-bit frames out, every parameter recorded.

Pipeline per frame (per colour channel, no demosaicing):
radiance -> vignetting -> electrons (radiance x exposure x ``electrons_per_unit``) -> Poisson
shot noise -> clip at the full well -> Gaussian read noise -> x gain / full well -> clip [0, 1]
(ADC saturation) -> response curve -> quantization to ``bits``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass, replace

import numpy as np

from ..errors import HdrvoError

RESPONSES = ("linear", "gamma", "srgb", "sigmoid")


@dataclass(frozen=True)
class Camera:
    """Sensor, optics and processing parameters (all JSON-serializable via ``to_dict``)."""

    exposure_time: float = 0.01  # seconds
    gain: float = 1.0  # analog gain (1 = unity: full well maps to the top code)
    electrons_per_unit: float = 1.0e6  # e- per (radiance unit x second) at the image centre
    full_well: float = 10000.0  # e-, saturation
    read_noise: float = 3.0  # e- rms, Gaussian
    response: str = "gamma"  # one of RESPONSES
    response_gamma: float = 2.2  # exponent of "gamma" and "sigmoid" (output = signal^(1/g))
    response_contrast: float = 0.0  # S-curve strength of "sigmoid" (0 = plain gamma)
    vignetting: float = 0.3  # fraction of light lost at the image corner (radial r^2 falloff)
    bits: int = 8  # quantization; 0 = none (float output)

    def __post_init__(self) -> None:
        if self.response not in RESPONSES:
            raise HdrvoError(f"unknown camera response {self.response!r}; use one of {RESPONSES}")
        if self.exposure_time <= 0 or self.gain <= 0 or self.full_well <= 0:
            raise HdrvoError("camera exposure_time, gain and full_well must be positive")
        if not 0.0 <= self.vignetting < 1.0:
            raise HdrvoError(f"vignetting must be in [0, 1), not {self.vignetting}")

    def to_dict(self) -> dict:
        return asdict(self)

    @property
    def exposure(self) -> float:
        """Exposure time x gain (what auto-exposure controls)."""
        return self.exposure_time * self.gain

    def response_curve(self, signal: np.ndarray) -> np.ndarray:
        """Monotonic map of linear signal in [0, 1] to output in [0, 1], f(0)=0, f(1)=1."""
        s = np.clip(signal, 0.0, 1.0)
        if self.response == "linear":
            return s.astype(np.float32)
        if self.response == "srgb":
            return np.where(s <= 0.0031308, 12.92 * s, 1.055 * s ** (1 / 2.4) - 0.055).astype(
                np.float32
            )
        out = s ** (1.0 / self.response_gamma)
        if self.response == "sigmoid" and self.response_contrast > 0:
            k = self.response_contrast
            lo, hi = _sigmoid(-k / 2), _sigmoid(k / 2)
            out = (_sigmoid(k * (out - 0.5)) - lo) / (hi - lo)
        return out.astype(np.float32)

    def inverse_response(self, value: np.ndarray) -> np.ndarray:
        """Inverse of ``response_curve`` on [0, 1] (table interpolation), float32."""
        grid = np.linspace(0.0, 1.0, 4097, dtype=np.float64) ** 3
        return np.interp(value, self.response_curve(grid).astype(np.float64), grid).astype(
            np.float32
        )

    def vignette(self, height: int, width: int) -> np.ndarray:
        """``(H, W)`` float32 relative illumination, 1 at the centre, 1 - vignetting at corners."""
        y = np.linspace(-1.0, 1.0, height, dtype=np.float32) if height > 1 else np.zeros(1)
        x = np.linspace(-1.0, 1.0, width, dtype=np.float32) if width > 1 else np.zeros(1)
        r2 = (x[None, :] ** 2 + y[:, None] ** 2) / 2.0
        return (1.0 - self.vignetting * r2).astype(np.float32)

    def sensor_signal(self, radiance: np.ndarray, rng: np.random.Generator | None) -> np.ndarray:
        """Linear normalized sensor signal in [0, 1] before the response curve.

        ``radiance``: ``(H, W)`` or ``(H, W, C)`` float32 >= 0, linear scene radiance.
        ``rng`` None gives the noise-free expectation (still clipped at the full well).
        """
        radiance = np.asarray(radiance, dtype=np.float32)
        vig = self.vignette(*radiance.shape[:2])
        if radiance.ndim == 3:
            vig = vig[:, :, None]
        electrons = np.maximum(radiance, 0.0) * vig * (self.exposure_time * self.electrons_per_unit)
        if rng is not None:
            electrons = rng.poisson(np.minimum(electrons, 1e9)).astype(np.float32)
        electrons = np.minimum(electrons, self.full_well)
        if rng is not None and self.read_noise > 0:
            electrons = electrons + rng.normal(0.0, self.read_noise, electrons.shape)
        return np.clip(electrons * (self.gain / self.full_well), 0.0, 1.0).astype(np.float32)

    def capture(self, radiance: np.ndarray, rng: np.random.Generator | None) -> np.ndarray:
        """Radiance ``(H, W[, C])`` float32 >= 0 to a frame of the same shape, float32 [0, 1].

        The output is quantized to ``bits`` (values k / (2^bits - 1)), ready for ``to_uint``.
        """
        out = self.response_curve(self.sensor_signal(radiance, rng))
        if self.bits:
            peak = float(2**self.bits - 1)
            out = np.rint(out * peak) / peak
        return out.astype(np.float32)


def _sigmoid(x):
    return 1.0 / (1.0 + np.exp(-x))


@dataclass
class AutoExposure:
    """Mean-brightness auto-exposure with lag, like a real camera's AE loop.

    After each frame it meters the mean linearized output, computes the exposure that would
    hit ``target`` and moves ``speed`` of the way there in log space; the change takes effect
    ``delay`` frames later. Exposure time is raised first (up to ``max_exposure_time``), then
    gain (up to ``max_gain``).
    """

    target: float = 0.45  # desired mean output in [0, 1]
    speed: float = 0.4  # fraction of the log-exposure error corrected per frame, (0, 1]
    delay: int = 1  # frames between metering and the new exposure
    min_exposure_time: float = 1e-5
    max_exposure_time: float = 0.03
    max_gain: float = 8.0

    def __post_init__(self) -> None:
        self._pending: deque[float] = deque()

    def to_dict(self) -> dict:
        return {k: v for k, v in asdict(self).items() if not k.startswith("_")}

    def metered_exposure(self, camera: Camera, frame: np.ndarray) -> float:
        """The exposure (time x gain) that would bring ``frame``'s mean to ``target``."""
        linear = float(np.mean(camera.inverse_response(frame)))
        goal = float(camera.inverse_response(np.float32(self.target)))
        saturated = float(np.mean(frame >= 0.999))
        ratio = goal / max(linear, 1e-4)
        if saturated > 0.5:  # mostly clipped: the mean underestimates, step down hard
            ratio = min(ratio, 0.25)
        return camera.exposure * ratio

    def split(self, camera: Camera, exposure: float) -> Camera:
        """A camera with ``exposure`` split into time (first) and gain, within limits."""
        exposure = max(exposure, self.min_exposure_time)
        time = min(exposure, self.max_exposure_time)
        gain = float(np.clip(exposure / time, 1.0, self.max_gain))
        return replace(camera, exposure_time=float(time), gain=gain)

    def update(self, camera: Camera, frame: np.ndarray) -> Camera:
        """Camera for the next frame, given the frame ``(H, W[, C])`` [0, 1] just captured."""
        wanted = self.metered_exposure(camera, frame)
        step = math.exp(self.speed * math.log(wanted / camera.exposure))
        self._pending.append(camera.exposure * step)
        if len(self._pending) <= self.delay:
            return camera
        return self.split(camera, self._pending.popleft())

    def converge(self, camera: Camera, radiance: np.ndarray, iterations: int = 12) -> Camera:
        """Camera with a settled exposure for a static ``radiance`` (noise-free metering)."""
        for _ in range(iterations):
            frame = camera.capture(radiance, None)
            camera = self.split(camera, self.metered_exposure(camera, frame))
        self._pending.clear()
        return camera


def random_camera(rng: np.random.Generator) -> Camera:
    """A camera with randomized response, noise, full well and vignetting (exposure unset)."""
    response = str(rng.choice(["gamma", "srgb", "sigmoid", "sigmoid"]))
    return Camera(
        full_well=float(rng.uniform(4000, 20000)),
        read_noise=float(rng.uniform(1.0, 8.0)),
        response=response,
        response_gamma=float(rng.uniform(1.6, 2.6)),
        response_contrast=float(rng.uniform(2.0, 6.0)) if response == "sigmoid" else 0.0,
        vignetting=float(rng.uniform(0.0, 0.5)),
    )
