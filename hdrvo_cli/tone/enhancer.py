"""tone-net as a streaming :class:`Enhancer` (NumPy and OpenCV, the network through OpenCV's
DNN module: starts in well under a second, no torch import)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from ..enhancers.registry import Enhancer
from ..errors import HdrvoError
from ..modelfiles import VARIANTS, models_dir, shipped_weights
from .curve import (
    KEY_DELTA,
    LOW_H,
    LOW_W,
    VIEW_CHANNELS,
    apply_curve,
    flat_grid,
    low_view,
    scaled_view,
    view_parts,
)
from .denoise import gaussian_denoise, guided_denoise
from .forward import ToneForward
from .stretch import clip_equalize, clipped_share, contrast_stretch, flat_gain
from .weights import exposure_normalized, load_members, paddings

NAME = "tone-net"
# share of a new frame's coefficients in the running grid, per profile: ORB-SLAM3 tracked
# more of every held-out set with the feature profile's slower grid (docs/vo-benchmark.md)
SMOOTHING = {"direct": 0.5, "balanced": 0.5, "feature": 0.2}
# a change of the log of the view's mean brightness from one frame to the next at which
# the running grid takes the new frame's coefficients whole: a light switched, not noise
LIGHT_CHANGE = 0.4
# a network trained with profiles takes a noise tolerance: what the VO downstream wants
PROFILES = {"direct": 0.0, "balanced": 0.5, "feature": 1.0}
DEFAULT_PROFILE = "balanced"
# Gaussian pre-filter (sigma, pixels) applied before the view and the curve, per profile: direct
# VO wants the least noise, and a denoised frame lets the network keep contrast in the dark
DENOISE = {"direct": 1.5, "balanced": 0.0, "feature": 0.0}
# guided pre-filter (strength: its regularization in units of the frame's noise level) per
# profile: feature VO wants its corners kept and the noise between them gone
GUIDED = {"direct": 0.0, "balanced": 0.0, "feature": 1.0}
# output stretch (the share of pixels clipped at each end) per profile: a feature detector's
# fixed threshold wants the full gray range; direct VO wants the curves' steady brightness
STRETCH = {"direct": 0.0, "balanced": 0.0, "feature": 0.002}
# the strong gradient (stretch.strong_gradient) below which a frame's contrast is raised, per
# profile: DSO selects pixels 7 gray levels above their block's median gradient (near 1 level
# on a bare wall), and a frame without one strong edge leaves it too few
MIN_GRADIENT = {"direct": 8.0 / 255.0, "balanced": 0.0, "feature": 0.0}
# the share of clipped pixels in the input frame from which the output is blended towards its
# G-HE (stretch.clip_equalize), per profile (0: never): where a light comes on and clips most
# of the frame, DSO kept tracking after G-HE and lost the curved frame
# (docs/vo-experiments.md)
EQUALIZE = {"direct": 0.1, "balanced": 0.0, "feature": 0.0}
# the share per frame by which the exposure compensation of a brightness change decays, per
# profile (1: none; below 1 a light switch is first curved as the frame scaled back to the
# brightness before it, re-adapting over about 1 / adaptation frames). No profile ships with
# it: both ways (0.1) DSO tracked less of held-out seeds 25-26 with the direct profile, one
# way (max_raise 1) more of seeds 27-28 but no more of 24 earlier sets
# (docs/vo-experiments.md); a caller may still set it
ADAPTATION = {"direct": 1.0, "balanced": 1.0, "feature": 1.0}
MAX_COMPENSATION = 32.0  # the most the compensation scales a frame down, and by default up
# ToneEnhancer's settings that a caller may give by name (create_enhancer("tone-net", ...))
SETTINGS = ("smoothing", "denoise", "guided", "stretch", "min_gradient", "equalize",
            "light_change", "adaptation", "max_raise", "spatial")


class ToneEnhancer(Enhancer):
    """``__call__(image)``: ``(H, W)`` float32 [0, 1] -> ``(H, W)`` float32 in [0, 1].

    The recurrent state is the coefficient grid, an exponential moving average of each
    frame's prediction (``smoothing`` = weight of the new one; 1 = no memory; default: the
    profile's, :data:`SMOOTHING`). It is a
    convex combination of fresh predictions, so it cannot drift away from them; it restarts
    on :meth:`reset` (the caller resets on a resolution change and ``--reset-every``). Where
    the log of the frame's mean brightness jumps (a light switched), the new prediction's weight
    rises to 1 at a change of ``light_change``, so the output does not dip for frames.
    ``adaptation`` (in (0, 1]; default: the profile's, :data:`ADAPTATION`) below 1 first
    compensates a change of brightness: the view and the curve see the frame scaled by a
    gain whose log takes each frame's change of the log mean brightness, negated, and
    decays by ``adaptation`` per frame (it scales a frame down by at most
    :data:`MAX_COMPENSATION` and up by at most ``max_raise``, in [1, MAX_COMPENSATION]; 1:
    it only scales back a frame that brightened, never raising a darker frame's noise); the
    ``light_change`` rule then sees the compensated brightness.

    ``members``: one network's parameters, or several (an ensemble of seeds), whose fresh
    grids are averaged. ``profile`` (a :data:`PROFILES` key; default ``balanced``) applies to
    networks trained with profiles: ``direct`` passes on the least noise (DSO), ``feature``
    the most local contrast (ORB-SLAM). A network without profiles accepts only the default.
    A network trained with exposure normalization (its card says so) sees, and curves, each
    frame scaled to a fixed log-average brightness (:func:`curve.exposure_gain`).
    ``denoise``: the sigma (pixels) of a Gaussian pre-filter applied to the frame before the
    view and the curve (0: none; default: the profile's, :data:`DENOISE`); ``guided``: the
    strength of a noise-scaled guided pre-filter after it (:func:`denoise.guided_denoise`;
    0: none; default: the profile's, :data:`GUIDED`); ``stretch``: the share of pixels
    clipped at each end by a linear stretch of the output (:func:`stretch.contrast_stretch`;
    0: none; default: the profile's, :data:`STRETCH`); ``min_gradient``: the strong gradient
    below which the output's contrast is raised (:func:`stretch.flat_gain`; 0: never;
    default: the profile's, :data:`MIN_GRADIENT`); ``equalize``: the share of clipped
    pixels in the input frame from which the output is blended towards its global histogram
    equalization (:func:`stretch.clip_equalize`; 0: never; default: the profile's,
    :data:`EQUALIZE`); ``spatial``: the share in [0, 1] of the curves' variation over the
    frame that is applied (:func:`curve.flat_grid`; 1, the network's local curves, for every
    profile as shipped; 0: one curve per frame, the mean of the running grid's cells, which
    stays the state). With 0 ORB-SLAM3 tracked more of the dark and the ramped slider and of
    rooms where a light comes on, less of window rooms, and less of fresh held-out sets over
    all (docs/vo-experiments.md); a caller may set it.
    """

    name = NAME
    recurrent = True

    def __init__(self, members: dict[str, np.ndarray] | Sequence[dict[str, np.ndarray]],
                 card: dict | None = None,
                 smoothing: float | None = None, profile: str | None = None,
                 denoise: float | None = None, guided: float | None = None,
                 stretch: float | None = None, min_gradient: float | None = None,
                 equalize: float | None = None, light_change: float = LIGHT_CHANGE,
                 adaptation: float | None = None, max_raise: float = MAX_COMPENSATION,
                 spatial: float = 1.0) -> None:
        if profile is not None and profile not in PROFILES:
            raise HdrvoError(f"unknown tone-net profile '{profile}'; choose one of "
                             f"{', '.join(PROFILES)}")
        self.members = [members] if isinstance(members, dict) else list(members)
        channels = {params["conv1.weight"].shape[1] for params in self.members}
        if len(channels) != 1:
            raise HdrvoError("tone-net ensemble members take different inputs")
        channels = channels.pop()
        if channels not in (VIEW_CHANNELS, VIEW_CHANNELS + 1):
            raise HdrvoError(f"tone-net weights take {channels} view channels, not "
                             f"{VIEW_CHANNELS} or {VIEW_CHANNELS + 1}")
        self.has_profiles = channels == VIEW_CHANNELS + 1
        if not self.has_profiles and profile not in (None, DEFAULT_PROFILE):
            raise HdrvoError(f"these tone-net weights have no profiles (trained without "
                             f"--feature-noise-weight); profile '{profile}' needs them")
        self.profile = profile or DEFAULT_PROFILE
        if self.profile != DEFAULT_PROFILE:  # as the registry names it, for reports and logs
            self.name = f"{NAME}-{self.profile}"
        self.card = card or {}
        self.smoothing = SMOOTHING[self.profile] if smoothing is None else smoothing
        if not 0.0 < self.smoothing <= 1.0:
            raise HdrvoError(f"tone-net smoothing must be in (0, 1], got {self.smoothing}")
        self.denoise = DENOISE[self.profile] if denoise is None else denoise
        self.guided = GUIDED[self.profile] if guided is None else guided
        self.stretch = STRETCH[self.profile] if stretch is None else stretch
        self.min_gradient = MIN_GRADIENT[self.profile] if min_gradient is None else min_gradient
        self.equalize = EQUALIZE[self.profile] if equalize is None else equalize
        if not 0.0 <= self.equalize < 1.0:
            raise HdrvoError(f"tone-net equalize must be in [0, 1), got {self.equalize}")
        if min(self.denoise, self.guided, self.min_gradient) < 0 or light_change <= 0:
            raise HdrvoError("tone-net denoise, guided and min_gradient must be >= 0 and "
                             "light_change > 0")
        if not 0.0 <= self.stretch < 0.5:
            raise HdrvoError(f"tone-net stretch must be in [0, 0.5), got {self.stretch}")
        self.light_change = light_change
        self.adaptation = ADAPTATION[self.profile] if adaptation is None else adaptation
        if not 0.0 < self.adaptation <= 1.0:
            raise HdrvoError(f"tone-net adaptation must be in (0, 1], got {self.adaptation}")
        self.max_raise = max_raise
        if not 1.0 <= self.max_raise <= MAX_COMPENSATION:
            raise HdrvoError(f"tone-net max_raise must be in [1, {MAX_COMPENSATION:g}], got "
                             f"{self.max_raise}")
        self.spatial = spatial
        if not 0.0 <= self.spatial <= 1.0:
            raise HdrvoError(f"tone-net spatial must be in [0, 1], got {self.spatial}")
        self.normalized = exposure_normalized(self.card)
        self._tolerance = (np.full((1, LOW_H, LOW_W), PROFILES[self.profile], np.float32)
                           if self.has_profiles else None)
        pads = paddings(self.card)  # a single network's card covers every member given
        self.paddings = pads * len(self.members) if len(pads) == 1 else pads
        self._forward = ToneForward(self.members, self.paddings)
        self._grid: np.ndarray | None = None
        self._level = 0.0  # the log of the last frame's mean brightness, as the curves saw it
        self._raw: float | None = None  # the same before the compensation
        self._compensation = 0.0  # the log of the gain that compensates brightness changes

    def view(self, image: np.ndarray) -> tuple[np.ndarray, float]:
        """The network's input for ``image`` and the exposure gain applied to it
        (:func:`low_view`, normalizing where the network was trained so), plus, with
        profiles, the profile's tolerance as a constant channel."""
        return self._with_tolerance(*low_view(image, self.normalized))

    def _with_tolerance(self, view: np.ndarray, gain: float) -> tuple[np.ndarray, float]:
        if self._tolerance is not None:
            view = np.concatenate([view, self._tolerance])
        return view, gain

    def reset(self) -> None:
        self._grid = None
        self._raw, self._compensation = None, 0.0

    def settings(self) -> dict[str, float | str]:
        return {"profile": self.profile, **{name: getattr(self, name) for name in SETTINGS}}

    def prefiltered(self, image: np.ndarray, noise: float | None = None) -> np.ndarray:
        """``image`` after the :attr:`denoise` and :attr:`guided` pre-filters (``image``
        itself where both are 0). ``noise``: ``image``'s :func:`denoise.frame_noise`, where
        the caller has it (used where the guided filter sees ``image`` unblurred)."""
        if self.denoise:
            image, noise = gaussian_denoise(image, self.denoise), None
        if self.guided:
            image = guided_denoise(image, self.guided, noise)
        return image

    def compensation(self, raw: float) -> float:
        """Advance the log of the exposure compensation with a frame's ``raw`` level (the
        log of its view's mean brightness before any gain) and return it (0 where
        :attr:`adaptation` is 1)."""
        if self.adaptation < 1.0 and self._raw is not None:
            self._compensation = float(np.clip(
                (1.0 - self.adaptation) * (self._compensation + self._raw - raw),
                -np.log(MAX_COMPENSATION), np.log(self.max_raise)))
        self._raw = raw
        return self._compensation

    def _advance(self, view: np.ndarray, level: float) -> np.ndarray:
        """The running grid after a frame whose view is ``view`` and whose brightness as the
        curves see it has the log ``level``."""
        fresh = self._forward(view)
        if self._grid is None:
            self._grid = fresh
        else:
            weight = min(1.0, max(self.smoothing, abs(level - self._level) / self.light_change))
            self._grid += weight * (fresh - self._grid)
        self._level = level
        return self._grid

    def _step(self, image: np.ndarray, noise: float | None) -> tuple[np.ndarray, np.ndarray, float]:
        """Advance the state with ``image``: the pre-filtered frame, its grid and its gain."""
        image = self.prefiltered(image, noise)
        small, noise_level = view_parts(image)
        raw = float(np.log(small.mean() + KEY_DELTA))
        compensation = self.compensation(raw)
        scale = float(np.exp(compensation))
        view, gain = self._with_tolerance(*scaled_view(small, noise_level, self.normalized,
                                                        scale))
        return image, self._advance(view, raw + compensation), gain

    def grid(self, image: np.ndarray, noise: float | None = None) -> np.ndarray:
        """Advance the state with ``image`` and return the running grid (the curves applied
        are its :func:`curve.flat_grid` at :attr:`spatial`; ``noise`` as for
        :meth:`prefiltered`)."""
        return self._step(image, noise)[1]

    def __call__(self, image: np.ndarray, noise: float | None = None) -> np.ndarray:
        """``noise`` as for :meth:`prefiltered`."""
        if image.ndim != 2:
            raise HdrvoError(f"tone-net input must be (H, W) gray, got {image.shape}")
        filtered, grid, gain = self._step(image, noise)
        return self.finished(apply_curve(filtered, flat_grid(grid, self.spatial), gain), image)

    def finished(self, curved: np.ndarray, image: np.ndarray) -> np.ndarray:
        """The curved frame ``(H, W)`` float32 [0, 1] after the profile's output maps: the
        gain for flat frames (:attr:`min_gradient`), the equalization of clipped frames
        (:attr:`equalize`, by the clipped share of ``image``, the input frame), then the
        stretch (:attr:`stretch`)."""
        if self.min_gradient:
            curved = flat_gain(curved, self.min_gradient)
        if self.equalize:
            curved = clip_equalize(curved, clipped_share(image), self.equalize)
        return contrast_stretch(curved, self.stretch) if self.stretch else curved


# what the registry passes every network; the torch networks' device and precision do not
# apply to tone-net (NumPy and OpenCV) and are ignored
NETWORK_OPTIONS = ("device", "precision")


def tone_enhancer(model: str | Path = NAME, threads: int | None = None,
                  profile: str | None = None, **options) -> ToneEnhancer:
    """Registry factory: the shipped ``tone-net`` (``tone-net-<profile>``: at that profile)
    or a ``.npz`` weights path (a single network or an ensemble). ``threads`` sets OpenCV's
    threads for the whole process (1 is best beside a VO on 2 cores); ``options``: any of
    :data:`SETTINGS` (see :class:`ToneEnhancer`), which override the profile's; the torch
    networks' ``device`` and ``precision`` are accepted and ignored. Any other option is an
    error."""
    unknown = sorted(set(options) - set(SETTINGS) - set(NETWORK_OPTIONS))
    if unknown:
        raise HdrvoError(f"tone-net has no option {', '.join(unknown)}; it takes "
                         f"{', '.join(SETTINGS)}")
    settings = {k: v for k, v in options.items() if k in SETTINGS}
    if threads is not None:
        if threads < 1:
            raise HdrvoError(f"threads must be >= 1, got {threads}")
        cv2.setNumThreads(threads)
    if str(model) in VARIANTS:
        model, profile = VARIANTS[str(model)]
    if str(model) == NAME:
        path = shipped_weights(NAME)
        if path is None:
            raise HdrvoError(f"no trained weights for '{NAME}' yet: no {NAME}.npz in "
                             f"{models_dir()}")
    else:
        path = Path(model)
    members, card = load_members(path)
    return ToneEnhancer(members, card, profile=profile, **settings)
