"""The example scripts' helpers (examples/make_tone_data.py)."""

from __future__ import annotations

import cv2
import numpy as np
from benchmark_scripts import load_benchmark

make_tone_data = load_benchmark("make_tone_data", "examples")


def _frame(path, mean: float, clipped: float) -> None:
    image = np.full((60, 80), round(255 * mean), np.uint8)
    image.flat[: round(clipped * image.size)] = 255
    path.parent.mkdir(parents=True)
    cv2.imwrite(str(path), image)


def test_a_room_gives_its_least_clipped_well_exposed_first_frame(tmp_path):
    _frame(tmp_path / "illum_00" / "frame_000000.png", 0.4, 0.02)
    _frame(tmp_path / "illum_01" / "frame_000000.png", 0.5, 0.01)
    _frame(tmp_path / "illum_02" / "frame_000000.png", 0.1, 0.0)  # too dark
    _frame(tmp_path / "illum_03" / "frame_000000.png", 0.5, 0.05)  # too clipped
    assert make_tone_data.room_frame(tmp_path) == tmp_path / "illum_01" / "frame_000000.png"
    (tmp_path / "illum_00" / "frame_000000.png").unlink()
    (tmp_path / "illum_01" / "frame_000000.png").unlink()
    assert make_tone_data.room_frame(tmp_path) is None
