"""Helpers shared by the frame I/O, enhance and error-path tests (real EuRoC frames)."""

from __future__ import annotations

import shutil
from pathlib import Path

import cv2
import numpy as np


def euroc_names(euroc_dir: Path, count: int) -> list[Path]:
    """The first ``count`` EuRoC cam0 frames (752x480 8-bit gray PNGs), in time order."""
    return sorted((euroc_dir / "cam0" / "data").glob("*.png"))[:count]


def copy_frames(euroc_dir: Path, dst: Path, count: int) -> list[Path]:
    """Copy the first ``count`` EuRoC frames into folder ``dst``; return the copies."""
    dst.mkdir(parents=True, exist_ok=True)
    return [Path(shutil.copy(p, dst / p.name)) for p in euroc_names(euroc_dir, count)]


def read_folder(folder: Path, pattern: str = "*.png") -> list[np.ndarray]:
    """Every image in ``folder`` as stored (cv2 IMREAD_UNCHANGED), in name order."""
    return [cv2.imread(str(p), cv2.IMREAD_UNCHANGED) for p in sorted(folder.glob(pattern))]


def make_dso(euroc_dir: Path, root: Path, count: int, *, zipped: bool = False) -> Path:
    """Build a DSO / TUM-monoVO sequence at ``root`` from EuRoC frames: images/ (or
    images.zip), times.txt with an exposure column, camera.txt, pcalib.txt, vignette.png."""
    import zipfile

    frames = euroc_names(euroc_dir, count)
    root.mkdir(parents=True)
    if zipped:
        with zipfile.ZipFile(root / "images.zip", "w") as archive:
            for i, p in enumerate(frames):
                archive.write(p, f"{i:05d}.png")
    else:
        (root / "images").mkdir()
        for i, p in enumerate(frames):
            shutil.copy(p, root / "images" / f"{i:05d}.png")
    lines = [f"{i:05d} {1403715273.262 + 0.05 * i:.6f} {8.0 + i:.3f}\n" for i in range(count)]
    (root / "times.txt").write_text("".join(lines))
    (root / "camera.txt").write_text(
        "RadTan 458.654 457.296 367.215 248.375 -0.2834 0.0740 0.0002 0.0000\n"
        "752 480\ncrop\n752 480\n"
    )
    (root / "pcalib.txt").write_text(" ".join(str(v) for v in range(256)) + "\n")
    cv2.imwrite(str(root / "vignette.png"), np.full((480, 752), 255, np.uint8))
    return root
