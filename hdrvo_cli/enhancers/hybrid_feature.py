"""``hybrid-feature``: for feature VO, ``denoised-clahe``'s look where the camera's noise is
low and ``tone-net-feature``'s where it is high, blended by the frame's noise level.

Measured on the VO benchmark (docs/vo-benchmark.md): ``denoised-clahe`` gives ORB-SLAM3 the
better maps on steady, low-noise frames (the real slider rows, noise 1-4 gray levels of 255),
``tone-net-feature`` keeps it tracking through a light switch in noisy rooms (noise 4-29
levels), where CLAHE's local gain turns what noise is left into corners that do not hold.
The blend's weight follows a running mean of the frame's noise, so the look does not flicker
with the noise estimate and moves over a few frames when the light changes. With the
feature profile's slower grid (2026-12-23) it meets ORB-SLAM3's tracking goal on 8 of the
benchmark's 9 rows and its ATE goal on 3 of 7 (tone-net-feature: 6 and 2); over every run
it tracks more of four held-out sets of seven and 3.5-7 points less of the other three; by
the rules set before those runs tone-net-feature stays the recommendation.
"""

from __future__ import annotations

import numpy as np

from ..errors import HdrvoError
from ..tone.denoise import frame_noise
from ..tone.enhancer import NETWORK_OPTIONS, ToneEnhancer, tone_enhancer
from .classical import gray_frame
from .denoised_clahe import DenoisedClahe
from .registry import Enhancer

NOISE_SMOOTHING = 0.25  # share of a new frame's noise in the running noise level


class HybridFeature(Enhancer):
    """``(H, W)`` float32 [0, 1] -> ``(H, W)`` float32 [0, 1]:
    ``w * clahe(frame) + (1 - w) * tone(frame)`` with ``clahe`` a :class:`DenoisedClahe`
    and ``tone`` a :class:`ToneEnhancer` (the feature profile as shipped). ``w`` is 1 at a
    running noise level (a standard deviation in [0, 1] units; an exponential moving average
    of :func:`tone.denoise.frame_noise`, weight ``NOISE_SMOOTHING`` for the new frame) up to
    ``clahe.noise_target`` (where ``denoised-clahe`` filters nothing), 0 from twice that,
    linear between. ``tone``'s state advances on every frame, also where its output is not
    used, so a rise in noise finds its grid current. Recurrent: :meth:`reset` restarts both
    the noise level and ``tone``'s state."""

    name = "hybrid-feature"
    recurrent = True

    def __init__(self, tone: ToneEnhancer, clahe: DenoisedClahe | None = None) -> None:
        self.tone = tone
        self.clahe = clahe or DenoisedClahe()
        self._noise: float | None = None

    def reset(self) -> None:
        self.tone.reset()
        self._noise = None

    def settings(self) -> dict[str, float | str]:
        return {**{f"clahe_{k}": v for k, v in self.clahe.settings().items()},
                **{f"tone_{k}": v for k, v in self.tone.settings().items()},
                "noise_smoothing": NOISE_SMOOTHING}

    def clahe_weight(self, noise: float) -> float:
        """Advance the running noise level with a frame's noise (:func:`tone.denoise.frame_noise`)
        and return the weight in [0, 1] of ``denoised-clahe``'s output for that frame."""
        self._noise = noise if self._noise is None else (
            self._noise + NOISE_SMOOTHING * (noise - self._noise))
        target = self.clahe.noise_target
        return float(np.clip(2.0 - self._noise / target, 0.0, 1.0))

    def __call__(self, image: np.ndarray) -> np.ndarray:
        image = gray_frame(image)
        noise = frame_noise(image)  # once a frame, for the weight and both parts' pre-filters
        weight = self.clahe_weight(noise)
        if weight >= 1.0:
            self.tone.grid(image, noise)  # keep the network's state current
            return self.clahe(image, noise)
        toned = self.tone(image, noise)
        if weight <= 0.0:
            return toned
        return weight * self.clahe(image, noise) + (1.0 - weight) * toned


def hybrid_feature(threads: int | None = None, **options) -> HybridFeature:
    """Registry factory: ``hybrid-feature`` over the shipped ``tone-net-feature``;
    ``threads`` as for :func:`tone.enhancer.tone_enhancer`; the torch networks' ``device``
    and ``precision`` are accepted and ignored, any other option is an error."""
    unknown = sorted(set(options) - set(NETWORK_OPTIONS))
    if unknown:
        raise HdrvoError(f"hybrid-feature has no option {', '.join(unknown)}")
    return HybridFeature(tone_enhancer("tone-net-feature", threads=threads))
