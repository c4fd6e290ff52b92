"""Front-end metrics, calibration reading, trajectories and ATE."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from hdrvo_cli.errors import HdrvoError
from hdrvo_cli.imageconv import to_float
from hdrvo_cli.vo.ate import ate, evo_ate_rmse, tracked_fraction, umeyama
from hdrvo_cli.vo.calib import default_intrinsics, find_calibration, read_intrinsics
from hdrvo_cli.vo.frontend import MIN_INLIERS, frontend_metrics
from hdrvo_cli.vo.trajectory import (
    Trajectory,
    associate,
    find_ground_truth,
    read_euroc_csv,
    read_tum,
    write_tum,
)


def _rotation(rx: float, ry: float, rz: float) -> np.ndarray:
    cx, sx, cy, sy, cz, sz = (f(a) for a in (rx, ry, rz) for f in (math.cos, math.sin))
    rot_x = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    rot_y = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rot_z = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rot_z @ rot_y @ rot_x


def _helix(n: int = 300) -> Trajectory:
    t = np.linspace(0.0, 10.0, n)
    positions = np.c_[np.cos(t), np.sin(t), 0.2 * t]
    return Trajectory(t, positions, np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)))


def _transformed(gt: Trajectory, scale: float, noise: float, seed: int = 0) -> Trajectory:
    rng = np.random.default_rng(seed)
    rot = _rotation(0.3, -0.5, 1.2)
    # the estimate lives in its own frame and scale: est = scale * R^T (gt - t)
    est = scale * ((gt.positions - [1.0, -2.0, 0.5]) @ rot)
    est += rng.normal(0.0, noise, est.shape)
    return Trajectory(gt.times.copy(), est, gt.quats.copy())


def test_frontend_tracks_a_real_frame_pair(slider_dir):
    paths = sorted((slider_dir / "images").glob("*.png"))[10:12]
    frames = [to_float(cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)) for p in paths]
    intrinsics = read_intrinsics(find_calibration(slider_dir)).scaled_to(240, 180)
    metrics = frontend_metrics(frames, intrinsics)
    assert len(metrics.keypoints) == 2 and min(metrics.keypoints) > 200
    assert metrics.matches[0] == 0 and metrics.matches[1] > 100
    assert MIN_INLIERS < metrics.inliers[1] <= metrics.matches[1]
    assert metrics.klt_survival[1] > 0.8
    summary = metrics.summary()
    assert summary["tracked_share"] == 1.0 and summary["track_length"] > 1.5


def test_frontend_on_black_frames_reports_zero_tracking():
    black = np.zeros((120, 160), np.float32)
    summary = frontend_metrics([black, black, black]).summary()
    assert summary["keypoints"] == 0 and summary["inliers"] == 0
    assert summary["tracked_share"] == 0.0 and summary["klt_survival"] == 0.0


def test_frontend_drops_when_a_frame_goes_black(slider_dir):
    paths = sorted((slider_dir / "images").glob("*.png"))[20:23]
    frames = [to_float(cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)) for p in paths]
    frames[2] = np.zeros_like(frames[2])
    metrics = frontend_metrics(frames)
    assert metrics.inliers[1] >= MIN_INLIERS and metrics.inliers[2] == 0
    assert metrics.summary()["tracked_share"] == 0.5


def test_calibration_files_of_the_real_datasets(slider_dir, euroc_dir, tmp_path):
    rpg = read_intrinsics(slider_dir / "calib.txt")
    assert rpg.fx == pytest.approx(335.419462958) and len(rpg.dist) == 5
    euroc = read_intrinsics(find_calibration(euroc_dir))
    assert euroc.size == (752, 480) and euroc.cx == pytest.approx(367.215)
    half = euroc.scaled_to(376, 240)
    assert half.fx == pytest.approx(458.654 / 2) and half.size == (376, 240)
    (tmp_path / "camera.txt").write_text(euroc.dso_camera_txt())
    assert read_intrinsics(tmp_path / "camera.txt") == euroc.__class__(
        euroc.fx, euroc.fy, euroc.cx, euroc.cy, euroc.dist, (752, 480), str(tmp_path / "camera.txt")
    )
    (tmp_path / "rel.txt").write_text("0.5 0.6 0.5 0.5 0\n640 480\nnone\n640 480\n")
    rel = read_intrinsics(tmp_path / "rel.txt")
    assert rel.fx == pytest.approx(320) and rel.cy == pytest.approx(239.5)
    assert default_intrinsics(640, 480).fx == pytest.approx(768)


def test_ground_truth_files_of_the_real_datasets(slider_dir, euroc_dir, tmp_path):
    slider = read_tum(find_ground_truth(slider_dir))
    assert len(slider) == 339 and slider.path_length() == pytest.approx(0.9959, abs=1e-3)
    euroc = read_tum(find_ground_truth(euroc_dir))
    assert len(euroc) == 95
    write_tum(tmp_path / "copy.txt", euroc)
    again = read_tum(tmp_path / "copy.txt")
    np.testing.assert_allclose(again.positions, euroc.positions, atol=1e-9)
    csv = tmp_path / "data.csv"
    csv.write_text("#t,px,py,pz,qw,qx,qy,qz\n2000000000,1,2,3,1,0,0,0\n1000000000,0,0,0,0,1,0,0\n")
    gt = read_euroc_csv(csv)
    assert list(gt.times) == [1.0, 2.0] and list(gt.quats[0]) == [1.0, 0.0, 0.0, 0.0]


def test_bad_trajectory_file_is_a_one_line_error(tmp_path):
    bad = tmp_path / "traj.txt"
    bad.write_text("0 1 2 3\n")
    with pytest.raises(HdrvoError, match="traj.txt:1"):
        read_tum(bad)


def test_umeyama_recovers_a_known_similarity():
    rng = np.random.default_rng(1)
    src = rng.normal(size=(50, 3))
    rot, t, s = _rotation(0.1, 0.7, -0.4), np.array([3.0, -1.0, 2.0]), 2.5
    rot_est, t_est, s_est = umeyama(src, s * src @ rot.T + t)
    np.testing.assert_allclose(rot_est, rot, atol=1e-9)
    np.testing.assert_allclose(t_est, t, atol=1e-9)
    assert s_est == pytest.approx(s)


def test_ate_after_sim3_alignment_matches_the_added_noise():
    gt = _helix()
    noise = 0.01
    est = _transformed(gt, scale=0.25, noise=noise)
    result = ate(est, gt)
    assert result.scale == pytest.approx(4.0, rel=0.01)
    # isotropic noise of std sigma in the estimate frame is scaled by 4 into metres
    expected = 4.0 * noise * math.sqrt(3)
    assert result.rmse == pytest.approx(expected, rel=0.1)
    assert result.rmse_percent == pytest.approx(100 * result.rmse / gt.path_length(), rel=1e-6)
    exact = ate(_transformed(gt, scale=0.25, noise=0.0), gt)
    assert exact.rmse < 1e-9


def test_ate_of_a_straight_line_ground_truth_is_the_least_squares_optimum():
    """The slider case: with collinear ground truth the roll about the line is free (evo
    refuses the alignment as degenerate), yet Umeyama's closed form attains the least-squares
    residual, so the ATE is well defined."""
    t = np.linspace(0.0, 3.3, 330)
    gt = Trajectory(t, np.c_[0.3 * t, np.zeros((len(t), 2))], np.tile([0.0, 0, 0, 1], (len(t), 1)))
    wiggle = np.c_[np.zeros_like(t), 0.01 * np.sin(5 * t), 0.005 * np.cos(3 * t)]
    est = _transformed(Trajectory(t, gt.positions + wiggle, gt.quats), 2.0, 0.002, seed=3)
    result = ate(est, gt)
    assert 0.005 < result.rmse < 0.012 and result.scale == pytest.approx(0.5, rel=0.05)

    def rmse(points: np.ndarray) -> float:
        return float(np.sqrt(np.mean(np.sum((points - result.reference) ** 2, axis=1))))

    rng = np.random.default_rng(0)
    for angle in (0.4, 2.0, -1.1):  # any roll about the line: the same residual
        assert rmse(result.aligned @ _rotation(angle, 0, 0).T) == pytest.approx(result.rmse)
    centre = result.reference.mean(axis=0)
    for _ in range(50):  # no similarity near the optimum does better
        rot = _rotation(*rng.normal(0, 0.02, 3))
        moved = np.exp(rng.normal(0, 0.02)) * (result.aligned - centre) @ rot.T + centre
        assert rmse(moved + rng.normal(0, 0.002, 3)) >= result.rmse - 1e-12


def test_ate_agrees_with_evo():
    pytest.importorskip("evo")
    gt = _helix()
    est = _transformed(gt, scale=3.0, noise=0.02, seed=4)
    assert evo_ate_rmse(est, gt) == pytest.approx(ate(est, gt).rmse, rel=1e-6)


def test_association_and_tracked_fraction():
    first = np.array([0.0, 0.1, 0.2, 0.3])
    second = np.array([0.005, 0.102, 0.25, 0.31])
    i, j = associate(first, second, max_diff=0.02)
    assert list(i) == [0, 1, 3] and list(j) == [0, 1, 3]
    frames = np.arange(100) * 0.05
    assert tracked_fraction(frames, frames[:50]) == pytest.approx(0.5)
    keyframes = frames[::10]  # every 0.5 s: tracked in between, lost after the last one
    assert tracked_fraction(frames, keyframes) == pytest.approx(0.91)
    gap = np.r_[frames[:20], frames[60:]]  # a 2 s gap counts as lost
    assert tracked_fraction(frames, gap) == pytest.approx(0.6)
    assert tracked_fraction(frames, np.array([])) == 0.0


def test_ate_needs_matching_timestamps():
    gt = _helix()
    shifted = Trajectory(gt.times + 100.0, gt.positions, gt.quats)
    with pytest.raises(HdrvoError, match="match ground-truth"):
        ate(shifted, gt)
