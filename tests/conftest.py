"""Shared fixtures: the real data slices in ../shared/data (tests skip where absent)."""

from __future__ import annotations

from pathlib import Path

import pytest

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def _shared(sub: str) -> Path:
    path = SHARED_DATA / sub
    if not path.exists():
        pytest.skip(f"real data not available: {path} is absent (see ../shared/data/README.md)")
    return path


@pytest.fixture
def euroc_dir() -> Path:
    """EuRoC V1_01 slice: ``cam0/data/<ns>.png`` (95 frames, 752x480 8-bit gray)."""
    return _shared("euroc_v1_01_micro")


@pytest.fixture
def slider_dir() -> Path:
    """RPG slider_depth: ``images/frame_*.png`` (87 frames, 240x180 8-bit gray)."""
    return _shared("rpg_slider_depth")


@pytest.fixture
def memorial_dir() -> Path:
    """Debevec's Memorial Church exposure stack (16 frames, 512x768 RGB)."""
    return _shared("memorial_exposures")
