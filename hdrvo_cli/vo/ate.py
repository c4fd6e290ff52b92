"""Absolute trajectory error after Sim(3) alignment, and the share of a sequence tracked.

ATE: the estimate is associated to the ground truth by timestamp, aligned with the Umeyama
(1991) least-squares similarity (rotation, translation, scale; monocular VO has no scale),
and the RMSE of the position residuals is reported in metres and as a percentage of the
ground-truth path length over the time span the estimate covers (all ground-truth samples
in that span, so a sparse keyframe trajectory is not favoured).

Tracked: the share of the sequence's frames that fall inside the estimate, i.e. frames whose
timestamp has an estimated pose within ``max_diff`` or lies between two consecutive
estimated poses less than ``max_gap`` seconds apart (keyframe trajectories count as tracked
between keyframes; a gap longer than ``max_gap`` is a loss of tracking). For a VO that
writes a pose for every frame it tracks, ``max_gap=0`` counts only frames with a pose.

Straight-line ground truth (a slider): the similarity is then not unique (any rotation about
the line fits equally well) but the least-squares residual is, and Umeyama's closed form
attains it, so the ATE is well defined; only the aligned estimate's roll about the line is
arbitrary (:func:`hdrvo_cli.vo.plots.trajectory_plot` picks its view for that case).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import HdrvoError
from .trajectory import Trajectory, associate


def umeyama(
    source: np.ndarray, target: np.ndarray, with_scale: bool = True
) -> tuple[np.ndarray, np.ndarray, float]:
    """Least-squares ``R, t, s`` with ``target ~ s * R @ source + t`` for (N, 3) point sets."""
    if source.shape != target.shape or source.ndim != 2 or len(source) < 3:
        raise HdrvoError("alignment needs at least 3 matched positions")
    mu_s, mu_t = source.mean(axis=0), target.mean(axis=0)
    xs, xt = source - mu_s, target - mu_t
    cov = xt.T @ xs / len(source)
    u, d, vt = np.linalg.svd(cov)
    sign = np.eye(3)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        sign[2, 2] = -1.0
    rotation = u @ sign @ vt
    var_s = (xs**2).sum() / len(source)
    scale = float(np.trace(np.diag(d) @ sign) / var_s) if with_scale and var_s > 0 else 1.0
    translation = mu_t - scale * rotation @ mu_s
    return rotation, translation, scale


@dataclasses.dataclass
class AteResult:
    """ATE after Sim(3) alignment; ``aligned`` holds the estimate's matched poses, aligned."""

    rmse: float
    rmse_percent: float
    path_length: float
    matched: int
    scale: float
    aligned: np.ndarray
    reference: np.ndarray


def ate(
    estimate: Trajectory,
    ground_truth: Trajectory,
    *,
    max_diff: float = 0.02,
    with_scale: bool = True,
) -> AteResult:
    """ATE RMSE of ``estimate`` against ``ground_truth`` (see the module docstring)."""
    i_est, i_gt = associate(estimate.times, ground_truth.times, max_diff)
    if len(i_est) < 3:
        raise HdrvoError(
            f"only {len(i_est)} estimated poses match ground-truth timestamps within {max_diff}s"
        )
    est, ref = estimate.positions[i_est], ground_truth.positions[i_gt]
    rotation, translation, scale = umeyama(est, ref, with_scale)
    aligned = (scale * (rotation @ est.T)).T + translation
    rmse = float(np.sqrt(np.mean(np.sum((aligned - ref) ** 2, axis=1))))
    t0, t1 = ground_truth.times[i_gt[0]], ground_truth.times[i_gt[-1]]
    span = (ground_truth.times >= t0) & (ground_truth.times <= t1)
    length = ground_truth.subset(span).path_length()
    percent = 100.0 * rmse / length if length > 0 else float("nan")
    return AteResult(rmse, percent, length, len(i_est), scale, aligned, ref)


def tracked_mask(
    frame_times: np.ndarray,
    estimate_times: np.ndarray,
    *,
    max_diff: float = 0.02,
    max_gap: float = 1.0,
) -> np.ndarray:
    """Per frame of ``frame_times`` (N,): covered by the estimate? (N,) bool (module doc)."""
    frame_times = np.asarray(frame_times, np.float64)
    est = np.sort(np.asarray(estimate_times, np.float64))
    if len(est) == 0:
        return np.zeros(len(frame_times), bool)
    pos = np.searchsorted(est, frame_times)
    has_left, has_right = pos > 0, pos < len(est)
    left = np.where(has_left, est[np.maximum(pos - 1, 0)], -np.inf)
    right = np.where(has_right, est[np.minimum(pos, len(est) - 1)], np.inf)
    near = (np.abs(frame_times - left) <= max_diff) | (np.abs(right - frame_times) <= max_diff)
    inside = has_left & has_right & (right - left <= max_gap)
    return near | inside


def tracked_fraction(
    frame_times: np.ndarray,
    estimate_times: np.ndarray,
    *,
    max_diff: float = 0.02,
    max_gap: float = 1.0,
) -> float:
    """Share (0..1) of ``frame_times`` covered by the estimate (see the module docstring)."""
    mask = tracked_mask(frame_times, estimate_times, max_diff=max_diff, max_gap=max_gap)
    return float(mask.mean()) if len(mask) else 0.0


def evo_ate_rmse(estimate: Trajectory, ground_truth: Trajectory, max_diff: float = 0.02) -> float:
    """The same ATE RMSE (metres) computed with ``evo`` (optional extra ``[eval]``).

    Raises :class:`HdrvoError` when evo is not installed.
    """
    try:
        from evo.core import metrics, sync
        from evo.core.trajectory import PoseTrajectory3D
    except ImportError as exc:
        raise HdrvoError("evo is not installed (pip install 'hdrvo[eval]')") from exc

    def _evo(traj: Trajectory) -> PoseTrajectory3D:
        wxyz = traj.quats[:, [3, 0, 1, 2]]
        return PoseTrajectory3D(traj.positions, wxyz, traj.times)

    ref, est = sync.associate_trajectories(_evo(ground_truth), _evo(estimate), max_diff=max_diff)
    est.align(ref, correct_scale=True)
    metric = metrics.APE(metrics.PoseRelation.translation_part)
    metric.process_data((ref, est))
    return float(metric.get_statistic(metrics.StatisticsType.rmse))
