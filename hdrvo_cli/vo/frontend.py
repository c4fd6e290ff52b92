"""Front-end metrics that need no ground truth: how well a VO front-end could track.

Per frame (8-bit gray, as VO reads it):
- ``keypoints``: ORB keypoints (OpenCV ``ORB_create(nfeatures=1000)``, FAST threshold 20,
  8 levels, scale 1.2: ORB-SLAM's extractor settings).
- ``matches``: brute-force Hamming matches to the previous frame passing Lowe's ratio test
  (best / second best < 0.8).
- ``inliers``: RANSAC essential-matrix inliers among those matches (points undistorted with
  the sequence intrinsics, threshold 1 px, confidence 0.999; 0 with fewer than 8 matches;
  see :func:`essential_inliers` for the no-motion and degenerate cases).
- ``klt_survival``: share of KLT tracks (Shi-Tomasi corners, pyramidal Lucas-Kanade 21x21,
  3 levels, forward-backward check < 1 px) alive in the previous frame that survive into
  this one. Corners are re-detected when fewer than half of ``max_corners`` are alive.

Summary: means of the above, mean KLT track length in frames (every track ever started,
counted until it is lost or the sequence ends), and ``tracked_share``: the share of
consecutive frame pairs with at least ``min_inliers`` essential-matrix inliers. The default
30 is ORB-SLAM2's own threshold: its ``Tracking::TrackLocalMap`` declares tracking lost
below 30 matched inliers.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable

import cv2
import numpy as np

from ..imageconv import to_gray, to_uint
from .calib import Intrinsics, default_intrinsics

MIN_INLIERS = 30
RATIO = 0.8
MAX_CORNERS = 300
_LK = dict(
    winSize=(21, 21),
    maxLevel=3,
    criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01),
)


@dataclasses.dataclass
class FrontendMetrics:
    """Per-frame lists (index 0 has no predecessor: matches/inliers 0, survival NaN)."""

    keypoints: list[int] = dataclasses.field(default_factory=list)
    matches: list[int] = dataclasses.field(default_factory=list)
    inliers: list[int] = dataclasses.field(default_factory=list)
    klt_survival: list[float] = dataclasses.field(default_factory=list)
    track_lengths: list[int] = dataclasses.field(default_factory=list)
    min_inliers: int = MIN_INLIERS

    def summary(self) -> dict[str, float]:
        """Scalar summary (means over frames / frame pairs; see the module docstring)."""
        pairs = np.asarray(self.inliers[1:], np.float64)
        survival = np.asarray(self.klt_survival[1:], np.float64)
        return {
            "frames": len(self.keypoints),
            "keypoints": _mean(self.keypoints),
            "matches": _mean(self.matches[1:]),
            "inliers": _mean(self.inliers[1:]),
            "klt_survival": float(np.nanmean(survival)) if np.any(~np.isnan(survival)) else 0.0,
            "track_length": _mean(self.track_lengths),
            "tracked_share": float(np.mean(pairs >= self.min_inliers)) if len(pairs) else 0.0,
        }


def _mean(values: list[int] | list[float]) -> float:
    return float(np.mean(values)) if len(values) else 0.0


class _KltTracker:
    """KLT tracks over a sequence, with re-detection and track-length bookkeeping."""

    def __init__(self, max_corners: int) -> None:
        self.max_corners = max_corners
        self.points = np.zeros((0, 1, 2), np.float32)
        self.ages = np.zeros(0, int)
        self.finished: list[int] = []
        self.previous: np.ndarray | None = None

    def step(self, image: np.ndarray) -> float:
        survival = float("nan")
        if self.previous is not None and len(self.points):
            nxt, ok, _ = cv2.calcOpticalFlowPyrLK(self.previous, image, self.points, None, **_LK)
            back, ok_back, _ = cv2.calcOpticalFlowPyrLK(image, self.previous, nxt, None, **_LK)
            fb = np.linalg.norm((back - self.points).reshape(-1, 2), axis=1)
            h, w = image.shape
            inside = (nxt[:, 0, 0] >= 0) & (nxt[:, 0, 0] < w) & (nxt[:, 0, 1] >= 0)
            inside &= nxt[:, 0, 1] < h
            alive = (ok[:, 0] == 1) & (ok_back[:, 0] == 1) & (fb < 1.0) & inside
            survival = float(alive.mean())
            self.finished.extend(self.ages[~alive].tolist())
            self.points, self.ages = nxt[alive], self.ages[alive] + 1
        elif self.previous is not None:
            survival = 0.0
        if len(self.points) < self.max_corners // 2:
            self._detect(image)
        self.previous = image
        return survival

    def _detect(self, image: np.ndarray) -> None:
        mask = np.full(image.shape, 255, np.uint8)
        for x, y in self.points.reshape(-1, 2):
            cv2.circle(mask, (int(x), int(y)), 7, 0, -1)
        wanted = self.max_corners - len(self.points)
        new = cv2.goodFeaturesToTrack(image, wanted, 0.01, 7, mask=mask)
        if new is not None:
            self.points = np.concatenate([self.points, new.astype(np.float32)])
            self.ages = np.concatenate([self.ages, np.ones(len(new), int)])

    def lengths(self) -> list[int]:
        return self.finished + self.ages.tolist()


def _undistort(points: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    if not any(intrinsics.dist):
        return points
    dist = np.asarray(intrinsics.dist, np.float64)
    k = intrinsics.matrix
    return cv2.undistortPoints(points.reshape(-1, 1, 2), k, dist, P=k).reshape(-1, 2)


def essential_inliers(points1: np.ndarray, points2: np.ndarray, intrinsics: Intrinsics) -> int:
    """RANSAC essential-matrix inliers between matched (N, 2) pixel coordinates.

    Without camera motion (median displacement under 0.5 px) E is undefined: the inliers are
    then the matches that moved less than 1 px. Where OpenCV's solver rejects a degenerate
    sample set, a RANSAC homography (1 px) gives the inliers instead.
    """
    if len(points1) < 8:
        return 0
    moved = np.linalg.norm(points2 - points1, axis=1)
    if np.median(moved) < 0.5:
        return int((moved < 1.0).sum())
    p1, p2 = _undistort(points1, intrinsics), _undistort(points2, intrinsics)
    try:
        e, mask = cv2.findEssentialMat(p1, p2, intrinsics.matrix, cv2.RANSAC, 0.999, 1.0)
    except cv2.error:
        e, mask = cv2.findHomography(p1, p2, cv2.RANSAC, 1.0)
    return 0 if e is None or mask is None else int(mask.sum())


def frontend_metrics(
    images: Iterable[np.ndarray],
    intrinsics: Intrinsics | None = None,
    *,
    min_inliers: int = MIN_INLIERS,
    max_corners: int = MAX_CORNERS,
) -> FrontendMetrics:
    """Front-end metrics over a sequence of (H, W) or (H, W, 3) float32 [0, 1] frames.

    ``intrinsics`` defaults to :func:`default_intrinsics` for the first frame's size.
    """
    orb = cv2.ORB_create(nfeatures=1000, scaleFactor=1.2, nlevels=8, fastThreshold=20)
    matcher = cv2.BFMatcher(cv2.NORM_HAMMING)
    klt = _KltTracker(max_corners)
    result = FrontendMetrics(min_inliers=min_inliers)
    previous: tuple[list, np.ndarray | None] | None = None
    for image in images:
        gray = to_uint(to_gray(image), 8)
        if intrinsics is None:
            intrinsics = default_intrinsics(gray.shape[1], gray.shape[0])
        keypoints, descriptors = orb.detectAndCompute(gray, None)
        matches = inliers = 0
        if previous is not None and previous[1] is not None and descriptors is not None:
            good = [
                pair[0]
                for pair in matcher.knnMatch(previous[1], descriptors, k=2)
                if len(pair) == 2 and pair[0].distance < RATIO * pair[1].distance
            ]
            matches = len(good)
            p1 = np.float32([previous[0][m.queryIdx].pt for m in good]).reshape(-1, 2)
            p2 = np.float32([keypoints[m.trainIdx].pt for m in good]).reshape(-1, 2)
            inliers = essential_inliers(p1, p2, intrinsics)
        result.keypoints.append(len(keypoints))
        result.matches.append(matches)
        result.inliers.append(inliers)
        result.klt_survival.append(klt.step(gray))
        previous = (keypoints, descriptors)
    result.track_lengths = klt.lengths()
    return result
