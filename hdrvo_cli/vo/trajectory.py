"""Trajectories: TUM text files, EuRoC ground-truth csv, timestamp association.

TUM format: one pose per line, ``t tx ty tz qx qy qz qw`` (seconds, metres, unit quaternion),
``#`` comments. EuRoC ``state_groundtruth_estimate0/data.csv``: ``t_ns, px, py, pz, qw, qx,
qy, qz, ...`` (nanoseconds, quaternion scalar first).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from ..errors import HdrvoError
from ..frames.atomic import atomic_write


@dataclasses.dataclass
class Trajectory:
    """Timestamped poses: ``times`` (N,) s, ``positions`` (N, 3), ``quats`` (N, 4) xyzw."""

    times: np.ndarray
    positions: np.ndarray
    quats: np.ndarray

    def __len__(self) -> int:
        return len(self.times)

    def subset(self, index: np.ndarray) -> Trajectory:
        """The poses at ``index`` (an index or boolean array)."""
        return Trajectory(self.times[index], self.positions[index], self.quats[index])

    def path_length(self) -> float:
        """Sum of distances between consecutive positions (metres, or the VO's unit)."""
        if len(self) < 2:
            return 0.0
        return float(np.linalg.norm(np.diff(self.positions, axis=0), axis=1).sum())


def _sorted(times: np.ndarray, positions: np.ndarray, quats: np.ndarray) -> Trajectory:
    order = np.argsort(times, kind="stable")
    return Trajectory(times[order], positions[order], quats[order])


def read_tum(path: str | Path) -> Trajectory:
    """Read a TUM trajectory file (``t tx ty tz qx qy qz qw``; commas also accepted)."""
    path = Path(path)
    if not path.is_file():
        raise HdrvoError(f"trajectory file not found: {path}")
    rows = []
    for number, line in enumerate(path.read_text().splitlines(), 1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        try:
            values = [float(v) for v in line.replace(",", " ").split()]
        except ValueError as exc:
            raise HdrvoError(f"{path}:{number}: not a TUM pose line") from exc
        if len(values) != 8:
            raise HdrvoError(f"{path}:{number}: expected 8 values (t tx ty tz qx qy qz qw)")
        rows.append(values)
    data = np.array(rows, np.float64).reshape(-1, 8)
    if not np.all(np.isfinite(data)):
        raise HdrvoError(f"{path}: non-finite values in trajectory")
    return _sorted(data[:, 0], data[:, 1:4], data[:, 4:8])


def read_euroc_csv(path: str | Path) -> Trajectory:
    """Read EuRoC ground truth (``t_ns, p_x, p_y, p_z, q_w, q_x, q_y, q_z, ...``)."""
    path = Path(path)
    if not path.is_file():
        raise HdrvoError(f"ground-truth file not found: {path}")
    try:
        data = np.loadtxt(path, delimiter=",", comments="#", ndmin=2)
    except ValueError as exc:
        raise HdrvoError(f"cannot read EuRoC ground truth {path}") from exc
    if data.shape[1] < 8:
        raise HdrvoError(f"{path}: expected at least 8 columns (t_ns, p xyz, q wxyz)")
    quats = data[:, [5, 6, 7, 4]]
    return _sorted(data[:, 0] * 1e-9, data[:, 1:4], quats)


def read_trajectory(path: str | Path) -> Trajectory:
    """TUM text, or EuRoC csv when the file name ends in ``.csv``."""
    return read_euroc_csv(path) if str(path).endswith(".csv") else read_tum(path)


def write_tum(path: str | Path, trajectory: Trajectory) -> None:
    """Write ``trajectory`` as TUM text, atomically."""
    path = Path(path)
    lines = [
        " ".join(f"{v:.9f}" for v in (t, *p, *q))
        for t, p, q in zip(trajectory.times, trajectory.positions, trajectory.quats, strict=True)
    ]
    text = "# timestamp tx ty tz qx qy qz qw\n" + "".join(ln + "\n" for ln in lines)
    atomic_write(path, text.encode())


GT_NAMES = ("groundtruth.txt", "state_groundtruth_estimate0/data.csv", "groundtruth.csv")


def find_ground_truth(sequence: str | Path) -> Path | None:
    """A known ground-truth file in ``sequence`` (folder or file), its parent or grandparent."""
    sequence = Path(sequence)
    folder = sequence if sequence.is_dir() else sequence.parent
    for base in (folder, folder.parent, folder.parent.parent):
        for name in GT_NAMES:
            for candidate in (base / name, base / "mav0" / name):
                if candidate.is_file():
                    return candidate
    return None


def associate(
    first: np.ndarray, second: np.ndarray, max_diff: float = 0.02
) -> tuple[np.ndarray, np.ndarray]:
    """Match each time in sorted ``first`` to the nearest in sorted ``second`` within
    ``max_diff`` seconds, one-to-one. Returns index arrays ``(i_first, i_second)``."""
    if len(first) == 0 or len(second) == 0:
        return np.zeros(0, int), np.zeros(0, int)
    pos = np.clip(np.searchsorted(second, first), 1, len(second) - 1) if len(second) > 1 else None
    if pos is None:
        nearest = np.zeros(len(first), int)
    else:
        left, right = second[pos - 1], second[pos]
        nearest = np.where(np.abs(first - left) <= np.abs(first - right), pos - 1, pos)
    diff = np.abs(first - second[nearest])
    keep = diff <= max_diff
    i_first, i_second = np.nonzero(keep)[0], nearest[keep]
    # one-to-one: where several first-times chose the same second-time keep the closest
    order = np.lexsort((diff[keep], i_second))
    _, unique = np.unique(i_second[order], return_index=True)
    chosen = np.sort(order[unique])
    return i_first[chosen], i_second[chosen]
