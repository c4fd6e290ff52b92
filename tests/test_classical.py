"""Classical enhancers against direct OpenCV calls on real frames, and their edge cases."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from hdrvo_cli.enhancers import create_enhancer
from hdrvo_cli.enhancers.classical import Clahe, GlobalHE, Normalize, Passthrough
from hdrvo_cli.errors import HdrvoError


def _euroc_frames(euroc_dir: Path, count: int = 3) -> list[np.ndarray]:
    files = sorted((euroc_dir / "cam0" / "data").glob("*.png"))[:count]
    return [cv2.imread(str(f), cv2.IMREAD_GRAYSCALE) for f in files]


def _as_float(frame8: np.ndarray) -> np.ndarray:
    return frame8.astype(np.float32) / 255.0


@pytest.mark.parametrize(
    ("name", "cls"),
    [("none", Passthrough), ("normalize", Normalize), ("ghe", GlobalHE), ("clahe", Clahe)],
)
def test_registry_creates_classical(name: str, cls: type) -> None:
    enhancer = create_enhancer(name)
    assert isinstance(enhancer, cls)
    assert enhancer.name == name
    assert enhancer.recurrent is False


def test_passthrough_is_identity(euroc_dir: Path) -> None:
    frame = _as_float(_euroc_frames(euroc_dir, 1)[0])
    out = Passthrough()(frame)
    assert out.dtype == np.float32 and out.shape == frame.shape
    np.testing.assert_array_equal(out, frame)


def test_ghe_matches_opencv(euroc_dir: Path) -> None:
    ghe = GlobalHE()
    for frame8 in _euroc_frames(euroc_dir):
        out = ghe(_as_float(frame8))
        assert out.dtype == np.float32 and out.shape == frame8.shape
        np.testing.assert_array_equal(np.rint(out * 255).astype(np.uint8), cv2.equalizeHist(frame8))


@pytest.mark.parametrize(("clip", "tiles"), [(3.0, 8), (10.0, (4, 6))])
def test_clahe_matches_opencv(euroc_dir: Path, clip: float, tiles) -> None:
    clahe = create_enhancer("clahe", clip_limit=clip, tiles=tiles)
    grid = (tiles, tiles) if isinstance(tiles, int) else tiles
    reference = cv2.createCLAHE(clipLimit=clip, tileGridSize=grid)
    for frame8 in _euroc_frames(euroc_dir):
        out = clahe(_as_float(frame8))
        assert out.dtype == np.float32 and 0.0 <= out.min() and out.max() <= 1.0
        np.testing.assert_array_equal(np.rint(out * 255).astype(np.uint8), reference.apply(frame8))


def test_clahe_defaults_are_vins_mono() -> None:
    clahe = Clahe()
    assert clahe.clip_limit == 3.0 and clahe.tiles == (8, 8)


@pytest.mark.parametrize("options", [{"clip_limit": 0.0}, {"tiles": 0}, {"tiles": (8, 0)}])
def test_clahe_rejects_bad_options(options: dict) -> None:
    with pytest.raises(HdrvoError):
        Clahe(**options)


def test_normalize_stretches_real_frame(euroc_dir: Path) -> None:
    frame8 = _euroc_frames(euroc_dir, 1)[0]
    dark = _as_float(frame8) * 0.3 + 0.1
    out = Normalize()(dark)
    assert out.min() == 0.0 and out.max() == pytest.approx(1.0, abs=1e-6)
    low, high = dark.min(), dark.max()
    np.testing.assert_allclose(out, (dark - low) / (high - low), atol=1e-6)


def test_normalize_hand_values() -> None:
    image = np.array([[0.2, 0.4], [0.6, 0.3]], dtype=np.float32)
    np.testing.assert_allclose(Normalize()(image), [[0.0, 0.5], [1.0, 0.25]], atol=1e-6)


def test_normalize_constant_image_unchanged() -> None:
    image = np.full((4, 5), 0.42, dtype=np.float32)
    out = Normalize()(image)
    np.testing.assert_array_equal(out, image)
    assert np.isfinite(out).all()


@pytest.mark.parametrize("name", ["ghe", "clahe"])
def test_histogram_methods_on_constant_image_stay_in_range(name: str) -> None:
    out = create_enhancer(name)(np.full((16, 16), 0.5, dtype=np.float32))
    assert out.shape == (16, 16) and 0.0 <= out.min() and out.max() <= 1.0


def test_inputs_are_not_modified(euroc_dir: Path) -> None:
    frame = _as_float(_euroc_frames(euroc_dir, 1)[0]) * 0.5
    before = frame.copy()
    for name in ("none", "normalize", "ghe", "clahe"):
        create_enhancer(name)(frame)
    np.testing.assert_array_equal(frame, before)


@pytest.mark.parametrize("name", ["none", "normalize", "ghe", "clahe"])
def test_rejects_color_frames(name: str) -> None:
    with pytest.raises(HdrvoError):
        create_enhancer(name)(np.zeros((4, 4, 3), dtype=np.float32))


def test_denoised_clahe_is_opencv_clahe_on_a_frame_no_noisier_than_its_target(euroc_dir: Path
                                                                              ) -> None:
    from hdrvo_cli.enhancers.denoised_clahe import CLIP_LIMIT, TILES, DenoisedClahe
    from hdrvo_cli.tone.denoise import frame_noise

    enhancer = create_enhancer("denoised-clahe")
    assert isinstance(enhancer, DenoisedClahe) and enhancer.recurrent is False
    reference = cv2.createCLAHE(clipLimit=CLIP_LIMIT, tileGridSize=TILES)
    for frame8 in _euroc_frames(euroc_dir, 2):
        frame = _as_float(frame8)
        assert frame_noise(frame) <= enhancer.noise_target  # EuRoC's frames are clean
        out = enhancer(frame)
        assert out.dtype == np.float32 and out.shape == frame.shape
        np.testing.assert_array_equal(np.rint(out * 255).astype(np.uint8),
                                      reference.apply(frame8))


def test_denoised_clahe_denoises_a_noisy_frame_before_equalizing() -> None:
    from hdrvo_cli.enhancers.denoised_clahe import DenoisedClahe
    from hdrvo_cli.tone.denoise import target_denoise

    rng = np.random.default_rng(0)
    scene = np.kron(rng.choice([0.3, 0.45], size=(6, 8)), np.ones((20, 20)))
    noisy = np.clip(scene + rng.normal(0, 0.03, scene.shape), 0, 1).astype(np.float32)
    enhancer = DenoisedClahe()
    expected = Clahe(enhancer.clip_limit, enhancer.tiles)(target_denoise(noisy, 3 / 255))
    out = enhancer(noisy)
    np.testing.assert_array_equal(out, expected)
    flat = (cv2.erode((scene == 0.45).astype(np.uint8), np.ones((7, 7), np.uint8)) > 0)
    # against CLAHE on the noisy frame, the equalized noise inside the squares is lower
    assert out[flat].std() < 0.6 * Clahe(2.0, (8, 6))(noisy)[flat].std()


@pytest.mark.parametrize("options", [{"noise_target": 0}, {"noise_target": -0.01},
                                     {"clip_limit": 0}, {"tiles": 0}])
def test_denoised_clahe_rejects_bad_options(options: dict) -> None:
    with pytest.raises(HdrvoError):
        create_enhancer("denoised-clahe", **options)
