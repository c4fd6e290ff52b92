"""Smooth hand-held-like camera paths and pose conventions.

Poses are camera-to-world 4x4 matrices in the OpenCV/TUM camera convention (x right, y down,
z forward), world y up. ``to_tum_line`` writes ``t tx ty tz qx qy qz qw``.
"""

from __future__ import annotations

import numpy as np


def look_at(position, target, up=(0.0, 1.0, 0.0), roll: float = 0.0) -> np.ndarray:
    """4x4 float64 camera-to-world pose at ``position`` looking at ``target`` (roll in rad)."""
    position = np.asarray(position, float)
    z = np.asarray(target, float) - position
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, float))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = np.cos(roll), np.sin(roll)
    x, y = c * x + s * y, -s * x + c * y
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = x, y, z, position
    return pose


def _smooth_curve(rng, n: int, dims: int, cycles: float, terms: int = 3) -> np.ndarray:
    """``(n, dims)`` sum of random low-frequency sinusoids, roughly in [-1, 1]."""
    t = np.linspace(0.0, 1.0, n)[:, None]
    out = np.zeros((n, dims))
    for k in range(terms):
        freq = rng.uniform(0.3, 1.0) * cycles * (k + 1) / terms
        phase = rng.uniform(0, 2 * np.pi, dims)
        out += np.sin(2 * np.pi * freq * t + phase) / (k + 1)
    return out / sum(1.0 / (k + 1) for k in range(terms))


def _jitter(rng, n: int, dims: int, width: int = 9) -> np.ndarray:
    """``(n, dims)`` smoothed white noise with unit-ish amplitude (hand shake)."""
    noise = rng.normal(size=(n + 2 * width, dims))
    kernel = np.hanning(2 * width + 1)
    kernel /= kernel.sum()
    smooth = np.stack([np.convolve(noise[:, i], kernel, mode="same") for i in range(dims)], 1)
    return smooth[width : width + n] / max(float(smooth.std()), 1e-9)


def handheld_path(
    rng: np.random.Generator,
    n: int,
    low: np.ndarray,
    high: np.ndarray,
    look_target: np.ndarray,
    *,
    sweep: float = 1.0,
    cycles: float = 1.0,
    shake: float = 0.004,
    target_sweep: float = 1.0,
) -> np.ndarray:
    """``(n, 4, 4)`` smooth camera-to-world poses translating inside the box [low, high].

    The camera moves on a smooth curve (``sweep`` scales its extent relative to the box) and
    looks at a point wandering around ``look_target`` (``target_sweep`` metres), with hand
    shake of ``shake`` metres and small roll.
    """
    low, high = np.asarray(low, float), np.asarray(high, float)
    centre, half = (low + high) / 2, (high - low) / 2
    pos = centre + half * sweep * _smooth_curve(rng, n, 3, cycles) + shake * _jitter(rng, n, 3)
    pos = np.clip(pos, low, high)
    target = np.asarray(look_target, float) + target_sweep * _smooth_curve(rng, n, 3, cycles)
    roll = 0.03 * _jitter(rng, n, 1)[:, 0]
    return np.stack([look_at(p, t, roll=r) for p, t, r in zip(pos, target, roll, strict=True)])


def rotation_to_quaternion(rot: np.ndarray) -> np.ndarray:
    """3x3 rotation to a unit quaternion (qx, qy, qz, qw) with qw >= 0."""
    m = np.asarray(rot, float)
    tr = np.trace(m)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [(m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, s / 4]
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k])
        q = [0.0] * 4
        q[i] = s / 4
        q[j] = (m[j, i] + m[i, j]) / s
        q[k] = (m[k, i] + m[i, k]) / s
        q[3] = (m[k, j] - m[j, k]) / s
    q = np.asarray(q)
    q /= np.linalg.norm(q)
    return -q if q[3] < 0 else q


def to_tum_line(timestamp: float, pose: np.ndarray) -> str:
    """One TUM trajectory line ``t tx ty tz qx qy qz qw`` for a camera-to-world pose."""
    q = rotation_to_quaternion(pose[:3, :3])
    t = pose[:3, 3]
    return f"{timestamp:.6f} " + " ".join(f"{v:.6f}" for v in (*t, *q))
