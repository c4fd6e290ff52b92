"""Camera model: response, saturation, noise statistics, vignetting, auto-exposure."""

from __future__ import annotations

import numpy as np
import pytest

from hdrvo_cli.errors import HdrvoError
from hdrvo_cli.synth.camera import RESPONSES, AutoExposure, Camera, random_camera


@pytest.mark.parametrize("response", RESPONSES)
def test_response_is_monotonic_and_fixes_the_ends(response):
    cam = Camera(response=response, response_contrast=4.0)
    x = np.linspace(0, 1, 2001, dtype=np.float32)
    y = cam.response_curve(x)
    assert np.all(np.diff(y) >= 0)
    assert y[0] == pytest.approx(0, abs=1e-6) and y[-1] == pytest.approx(1, abs=1e-6)
    assert np.allclose(cam.inverse_response(y[::50]), x[::50], atol=2e-3)


def test_saturation_at_full_well():
    cam = Camera(full_well=5000, read_noise=3.0, gain=1.0)
    rng = np.random.default_rng(0)
    bright = np.full((50, 60), 1e3, np.float32)  # 1e7 electrons expected, far above the well
    signal = cam.sensor_signal(bright, None)
    assert np.all(signal == 1.0)
    assert np.all(cam.capture(bright, rng) == 1.0)
    # doubling the light beyond the well changes nothing; below it, the signal is linear
    dim = np.full((4, 4), 1e-4, np.float32)
    single = cam.sensor_signal(dim, None)[0, 0]
    assert cam.sensor_signal(2 * dim, None)[0, 0] == pytest.approx(2 * single)


def test_shot_and_read_noise_statistics():
    read = 5.0
    cam = Camera(full_well=1e6, read_noise=read, gain=1.0, vignetting=0.0, response="linear",
                 bits=0, exposure_time=0.01, electrons_per_unit=1e5)
    radiance = np.full((400, 400), 1.0, np.float32)  # lambda = 1000 electrons
    electrons = cam.sensor_signal(radiance, np.random.default_rng(1)) * cam.full_well
    assert electrons.mean() == pytest.approx(1000, rel=0.005)
    assert electrons.var() == pytest.approx(1000 + read**2, rel=0.03)
    cam0 = Camera(full_well=1e6, read_noise=0.0, vignetting=0.0, response="linear", bits=0,
                  electrons_per_unit=1e4)
    e0 = cam0.sensor_signal(radiance, np.random.default_rng(2)) * cam0.full_well  # lambda 100
    assert e0.var() == pytest.approx(100, rel=0.03)
    assert np.allclose(e0, np.round(e0), atol=1e-3)  # Poisson counts are integers


def test_quantization_and_vignetting():
    cam = Camera(vignetting=0.4)
    vig = cam.vignette(48, 64)
    assert vig.max() <= 1 and vig[0, 0] == pytest.approx(0.6, abs=0.01)
    frame = cam.capture(np.random.default_rng(0).random((48, 64, 3)).astype(np.float32) * 0.01,
                        np.random.default_rng(1))
    assert frame.shape == (48, 64, 3) and frame.dtype == np.float32
    assert np.allclose(frame * 255, np.round(frame * 255), atol=1e-4)


def test_auto_exposure_converges_with_lag():
    rng = np.random.default_rng(3)
    radiance = (rng.random((60, 80)) * 0.5 + 0.05).astype(np.float32)
    cam = Camera(exposure_time=1e-5)  # far too dark
    ae = AutoExposure(target=0.45, speed=0.4, delay=1)
    means = []
    for _ in range(40):
        frame = cam.capture(radiance, rng)
        means.append(frame.mean())
        cam = ae.update(cam, frame)
    assert means[0] < 0.1
    assert abs(means[-1] - 0.45) < 0.03
    assert means[3] < 0.4  # lag: it does not jump to the target at once
    # from far too bright it comes down too
    cam = Camera(exposure_time=0.03, gain=8.0)
    for _ in range(40):
        cam = ae.update(cam, cam.capture(radiance, rng))
    assert abs(cam.capture(radiance, None).mean() - 0.45) < 0.03


def test_bad_parameters_and_random_cameras():
    with pytest.raises(HdrvoError):
        Camera(response="log")
    with pytest.raises(HdrvoError):
        Camera(vignetting=1.5)
    a, b = random_camera(np.random.default_rng(5)), random_camera(np.random.default_rng(5))
    assert a == b and a.to_dict()["response"] in RESPONSES
