"""Pinhole intrinsics from the calibration files VO datasets ship, with a default fallback.

Read: DSO ``camera.txt`` (``fx fy cx cy 0`` or ``RadTan fx fy cx cy k1 k2 p1 p2``, then
``W H``; values below 1 are relative to the image size), EuRoC ``sensor.yaml``
(``intrinsics: [fu, fv, cu, cv]``, ``distortion_coefficients``) and the RPG ``calib.txt``
(``fx fy cx cy k1 k2 p1 p2 k3``). Without any, :func:`default_intrinsics` assumes a focal
length of 1.2 x the larger image side (COLMAP's prior) and the principal point at the centre.
"""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np

from ..errors import HdrvoError

# file names looked for in a sequence folder, then in its parent, in this order
CALIB_NAMES = ("camera.txt", "calib.txt", "cam0/sensor.yaml", "sensor.yaml")
DEFAULT_FOCAL_FACTOR = 1.2


@dataclasses.dataclass(frozen=True)
class Intrinsics:
    """Pinhole camera: focal lengths and principal point in pixels, radtan distortion."""

    fx: float
    fy: float
    cx: float
    cy: float
    dist: tuple[float, ...] = ()
    size: tuple[int, int] | None = None  # (W, H) the intrinsics refer to
    source: str = "default"

    @property
    def matrix(self) -> np.ndarray:
        """The 3x3 camera matrix K (float64)."""
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1]], np.float64)

    def scaled_to(self, width: int, height: int) -> Intrinsics:
        """The same camera for an image resized to ``width`` x ``height``."""
        if self.size is None or self.size == (width, height):
            return dataclasses.replace(self, size=(width, height))
        sx, sy = width / self.size[0], height / self.size[1]
        return dataclasses.replace(
            self,
            fx=self.fx * sx,
            fy=self.fy * sy,
            cx=self.cx * sx,
            cy=self.cy * sy,
            size=(width, height),
        )

    def dso_camera_txt(self) -> str:
        """This camera in DSO's ``camera.txt`` format: pinhole passed through (``none``), or
        RadTan undistorted to the largest all-valid pinhole image (``crop``; with ``none`` DSO
        would ignore the distortion)."""
        w, h = self.size or (0, 0)
        k = list(self.dist[:4]) + [0.0] * (4 - len(self.dist[:4]))
        if any(k):
            line1 = f"RadTan {self.fx} {self.fy} {self.cx} {self.cy} " + " ".join(map(str, k))
            rectify = "crop"
        else:
            line1 = f"{self.fx} {self.fy} {self.cx} {self.cy} 0"
            rectify = "none"
        return f"{line1}\n{w} {h}\n{rectify}\n{w} {h}\n"

    def orbslam_yaml(self, fps: float) -> str:
        """ORB-SLAM2/3 monocular settings in the classic (pre-1.0) layout that both read:
        camera block (gray frames, ``Camera.RGB: 0``) plus the stock ORB extractor values
        (1000 features up to 640x480, 1500 above; scale 1.2, 8 levels, FAST 20/7) and viewer
        values."""
        k = list(self.dist[:5]) + [0.0] * (5 - len(self.dist[:5]))
        w, h = self.size or (0, 0)
        features = 1000 if w * h <= 640 * 480 else 1500
        return (
            "%YAML:1.0\n"
            'Camera.type: "PinHole"\n'
            f"Camera.width: {w}\nCamera.height: {h}\n"
            f"Camera.fx: {self.fx}\nCamera.fy: {self.fy}\n"
            f"Camera.cx: {self.cx}\nCamera.cy: {self.cy}\n"
            f"Camera.k1: {k[0]}\nCamera.k2: {k[1]}\nCamera.p1: {k[2]}\nCamera.p2: {k[3]}\n"
            f"Camera.k3: {k[4]}\n"
            f"Camera.fps: {fps:.3f}\nCamera.RGB: 0\n"
            f"ORBextractor.nFeatures: {features}\nORBextractor.scaleFactor: 1.2\n"
            "ORBextractor.nLevels: 8\nORBextractor.iniThFAST: 20\nORBextractor.minThFAST: 7\n"
            "Viewer.KeyFrameSize: 0.05\nViewer.KeyFrameLineWidth: 1\nViewer.GraphLineWidth: 0.9\n"
            "Viewer.PointSize: 2\nViewer.CameraSize: 0.08\nViewer.CameraLineWidth: 3\n"
            "Viewer.ViewpointX: 0\nViewer.ViewpointY: -0.7\nViewer.ViewpointZ: -1.8\n"
            "Viewer.ViewpointF: 500\n"
        )


def default_intrinsics(width: int, height: int) -> Intrinsics:
    """Focal length 1.2 x max(W, H), principal point at the image centre, no distortion."""
    f = DEFAULT_FOCAL_FACTOR * max(width, height)
    return Intrinsics(f, f, width / 2.0, height / 2.0, (), (width, height), "default")


def _numbers(text: str) -> list[float]:
    return [float(x) for x in re.findall(r"[-+]?\d*\.?\d+(?:[eE][-+]?\d+)?", text)]


def _read_dso(path: Path) -> Intrinsics:
    lines = [ln.split() for ln in path.read_text().splitlines() if ln.strip()]
    try:
        first = lines[0]
        model = first[0] if not _is_number(first[0]) else "Pinhole"
        values = [float(v) for v in (first[1:] if model != "Pinhole" else first)]
        w, h = int(lines[1][0]), int(lines[1][1])
    except (IndexError, ValueError) as exc:
        raise HdrvoError(f"cannot read DSO calibration {path}") from exc
    fx, fy, cx, cy = values[:4]
    if fx < 1 and fy < 1:  # relative to the image size (DSO convention)
        fx, fy, cx, cy = fx * w, fy * h, cx * w - 0.5, cy * h - 0.5
    dist = tuple(values[4:8]) if model.lower() == "radtan" else ()
    return Intrinsics(fx, fy, cx, cy, dist, (w, h), str(path))


def _read_rpg(path: Path) -> Intrinsics:
    values = _numbers(path.read_text())
    if len(values) < 4:
        raise HdrvoError(f"cannot read calibration {path}: expected 'fx fy cx cy [k1 k2 p1 p2 k3]'")
    return Intrinsics(*values[:4], tuple(values[4:9]), None, str(path))


def _read_euroc(path: Path) -> Intrinsics:
    text = path.read_text()
    intr = re.search(r"intrinsics:\s*\[([^\]]*)\]", text)
    if intr is None:
        raise HdrvoError(f"cannot read calibration {path}: no 'intrinsics: [...]'")
    values = _numbers(intr.group(1))
    dist = re.search(r"distortion_coefficients:\s*\[([^\]]*)\]", text)
    res = re.search(r"resolution:\s*\[([^\]]*)\]", text)
    size = tuple(int(v) for v in _numbers(res.group(1))[:2]) if res else None
    return Intrinsics(*values[:4], tuple(_numbers(dist.group(1))) if dist else (), size, str(path))


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def read_intrinsics(path: str | Path) -> Intrinsics:
    """Read a ``camera.txt`` (DSO), ``sensor.yaml`` (EuRoC) or ``calib.txt`` (RPG) file."""
    path = Path(path)
    if not path.is_file():
        raise HdrvoError(f"calibration file not found: {path}")
    if path.suffix in (".yaml", ".yml"):
        return _read_euroc(path)
    first = path.read_text().split()
    if first and not _is_number(first[0]):
        return _read_dso(path)
    lines = [ln for ln in path.read_text().splitlines() if ln.strip()]
    if path.name == "camera.txt" or (len(lines) >= 2 and len(lines[1].split()) == 2):
        return _read_dso(path)
    return _read_rpg(path)


def find_calibration(sequence: str | Path) -> Path | None:
    """The first known calibration file in ``sequence`` (a folder or file) or its parent."""
    sequence = Path(sequence)
    folder = sequence if sequence.is_dir() else sequence.parent
    for base in (folder, folder.parent):
        for name in CALIB_NAMES:
            if (base / name).is_file():
                return base / name
    return None


def sequence_intrinsics(
    sequence: str | Path, width: int, height: int, calib: str | Path | None = None
) -> Intrinsics:
    """Intrinsics for frames of ``width`` x ``height``: ``calib``, else found, else default."""
    path = Path(calib) if calib is not None else find_calibration(sequence)
    if path is None:
        return default_intrinsics(width, height)
    return read_intrinsics(path).scaled_to(width, height)
