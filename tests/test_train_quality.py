"""The quality-table measures (hdrvo_cli.quality) on hand-made view sets and real frames."""

from __future__ import annotations

import numpy as np
import pytest

from hdrvo_cli.enhancers.registry import create_enhancer
from hdrvo_cli.quality import ViewSet, euroc_views, measure, render_markdown
from hdrvo_cli.ssim import ssim_images


def _frames(count: int = 3) -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    base = rng.random((40, 48)).astype(np.float32)
    return [np.roll(base, i, axis=1) for i in range(count)]


def test_measures_on_a_scaled_copy():
    frames = _frames()
    dim = [0.5 * f for f in frames]
    views = ViewSet("toy", {"bright": frames, "dim": dim},
                    [[("bright", i), ("dim", i)] for i in range(3)])
    none = measure(create_enhancer("none"), views)
    assert none.frames == 6
    # gain of the passthrough is exactly 1; invariance is SSIM(frame, frame / 2)
    assert none.gain == pytest.approx(1.0)
    assert none.invariance == pytest.approx(np.mean([ssim_images(a, b) for a, b in
                                                     zip(frames, dim, strict=True)]))
    expected_t = np.mean([ssim_images(a, b, structure=False) for seq in (frames, dim)
                          for a, b in zip(seq, seq[1:], strict=False)])
    assert none.temporal == pytest.approx(expected_t)
    # min-max normalization undoes the scale: outputs of both views agree
    norm = measure(create_enhancer("normalize"), views)
    assert norm.invariance > 0.99 > none.invariance
    table = render_markdown([none, norm])
    assert "| normalize |" in table and "**toy** (6 frames)" in table


def test_euroc_views_degrade_each_frame(euroc_dir):
    views = euroc_views(euroc_dir, frames=3, degradations=("dark",))
    assert list(views.views) == ["original", "dark"]
    assert views.views["dark"][0].mean() < 0.5 * views.views["original"][0].mean()
    assert views.groups[2] == [("original", 2), ("dark", 2)]


def test_heldout_views_use_the_validation_scenes(tmp_path):
    from test_train import make_manifest

    from hdrvo_cli.quality import heldout_views
    from hdrvo_cli.training.dataset import read_manifest, split_scenes

    data = make_manifest(tmp_path / "data")
    views = heldout_views(data, val_fraction=0.34)
    train_records = [r for r in read_manifest(data) if r.split == "train"]
    held = {r.scene for r in split_scenes(train_records, 0.34, 0)[1]}
    assert views.name.endswith(f"({', '.join(sorted(held))})")
    # 4 poses per held-out scene: triplets (2 single-frame views each) + recurrent pairs
    poses = 4 * len(held)
    assert len(views.groups) == poses and views.frames == poses * 2 + poses * 2
    quality = measure(create_enhancer("clahe"), views)
    assert quality.temporal is not None and quality.invariance is not None
