"""tone-net: inference (OpenCV DNN over a hand-written ONNX graph) against the torch model,
the curve's guarantees, weights files, the streaming state, training (resume is
bit-identical) and the shipped weights."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from click.testing import CliRunner

from hdrvo_cli.cli import main
from hdrvo_cli.degrade import degrade_image
from hdrvo_cli.enhancers.registry import create_enhancer
from hdrvo_cli.errors import HdrvoError
from hdrvo_cli.modelfiles import VARIANTS, models_dir
from hdrvo_cli.tone import train as tone_train
from hdrvo_cli.tone.curve import (
    KEY_DELTA,
    LOW_H,
    LOW_W,
    NOISE_FLOOR,
    VIEW_EPS,
    apply_curve,
    flat_grid,
    low_view,
    noise_map,
    scaled_view,
    view_parts,
)
from hdrvo_cli.tone.data import CROP, collect_images, target, training_batch
from hdrvo_cli.tone.enhancer import (
    DEFAULT_PROFILE,
    DENOISE,
    MAX_COMPENSATION,
    PROFILES,
    SMOOTHING,
    ToneEnhancer,
    tone_enhancer,
)
from hdrvo_cli.tone.forward import ToneForward, ensemble_onnx
from hdrvo_cli.tone.model import ToneNet
from hdrvo_cli.tone.train import ToneOptions, train_tone
from hdrvo_cli.tone.weights import FORMAT, load_members, load_weights, save_ensemble, save_weights

SHIPPED = models_dir() / "tone-net.npz"


def _random_net(seed: int = 0, profiles: bool = False, normalized: bool = False,
                padding: str = "zeros") -> ToneNet:
    torch.manual_seed(seed)
    net = ToneNet(profiles=profiles, normalized=normalized, padding=padding)
    with torch.no_grad():  # a non-trivial grid: spread the head's outputs
        net.head.weight.normal_(0, 0.3)
    return net


class _Echo(torch.nn.Module):
    """Outputs its input as tone-net would its output: the loss terms see the captures."""

    def forward(self, x, tolerance=None):
        return x, torch.zeros(x.shape[0], 3, 2, 2)


@pytest.mark.parametrize("padding", ["zeros", "reflect"])
@pytest.mark.parametrize("normalized", [False, True])
@pytest.mark.parametrize("shape", [(192, 256), (480, 752), (180, 240)])
def test_inference_matches_the_torch_model(shape, normalized, padding):
    net = _random_net(normalized=normalized, padding=padding)
    image = np.random.default_rng(1).random(shape, dtype=np.float32) * 0.2  # gain ~2.3
    view, gain = low_view(image, normalize=normalized)
    assert (gain > 1.5) == normalized
    with torch.no_grad():
        grid = net.grid(torch.from_numpy(view)[None])[0].numpy()
        y_torch, _ = net(torch.from_numpy(image)[None, None])
    ours = ToneForward([net.arrays()], [padding])(view)
    assert ours.shape == (3, LOW_H // 4, LOW_W // 4)
    np.testing.assert_allclose(ours, grid, atol=2e-5)
    if shape[0] % LOW_H == 0 and shape[1] % LOW_W == 0:  # torch's pooling == INTER_AREA here
        assert float(net.exposure(torch.from_numpy(image)[None, None])) == pytest.approx(gain)
        np.testing.assert_allclose(apply_curve(image, ours, gain), y_torch[0, 0].numpy(),
                                   atol=2e-5)


def test_reflect_padding_gives_a_uniform_frame_one_curve_everywhere(tmp_path):
    flat = np.full((120, 160), 0.3, np.float32)
    spreads = {}
    for padding in ("zeros", "reflect"):
        path = save_weights(tmp_path / f"{padding}.npz", _random_net(3, padding=padding))
        enhancer = tone_enhancer(str(path))  # the padding comes from the card
        out = enhancer(flat)
        spreads[padding] = float(out.max() - out.min())
    assert spreads["reflect"] < 1e-6 < 0.005 < spreads["zeros"]
    with pytest.raises(ValueError, match="padding"):
        ToneNet(padding="replicate")


def test_exposure_normalization_makes_the_output_exposure_invariant(tmp_path):
    image = cv2.GaussianBlur(np.random.default_rng(7).random((96, 128), np.float32), (0, 0), 2)
    image = 0.2 + 0.6 * (image - image.min()) / (image.max() - image.min())
    plain = ToneEnhancer(_random_net(8).arrays())
    path = save_weights(tmp_path / "n.npz", _random_net(8, normalized=True))
    normalized = tone_enhancer(str(path))
    assert normalized.normalized and not plain.normalized
    changes = {}
    for enhancer in (normalized, plain):
        bright = enhancer(image)
        enhancer.reset()
        changes[enhancer.normalized] = np.abs(enhancer(image / 4) - bright).max()
    assert changes[True] < 0.01 < 0.05 < changes[False]


@pytest.mark.parametrize("profile", PROFILES)
def test_inference_matches_the_torch_model_with_profiles(profile):
    net = _random_net(2, profiles=True)
    with torch.no_grad():
        net.conv1.weight[:, 3].normal_(0, 1.0)  # make the tolerance channel matter
    image = np.random.default_rng(2).random((192, 256), dtype=np.float32)
    enhancer = ToneEnhancer(net.arrays(), profile=profile)
    tolerance = torch.tensor([PROFILES[profile]])
    seen = enhancer.prefiltered(image)  # the profile's pre-filter comes before the network
    with torch.no_grad():
        y_torch, grid = net(torch.from_numpy(seen)[None, None], tolerance)
    np.testing.assert_allclose(enhancer.grid(image), grid[0].numpy(), atol=2e-5)
    enhancer.reset()
    # the profile's output maps (the feature profile's stretch) come after the network
    expected = enhancer.finished(y_torch[0, 0].numpy(), image)
    np.testing.assert_allclose(enhancer(image), expected, atol=2e-5)


def test_the_onnx_graph_is_valid_onnx_and_runs_the_ensemble_in_onnxruntime():
    onnx = pytest.importorskip("onnx", reason="onnx not installed (pip install '.[test]')")
    ort = pytest.importorskip("onnxruntime", reason="onnxruntime not installed")
    nets = [_random_net(seed, profiles=True, padding=padding)
            for seed, padding in ((5, "zeros"), (6, "reflect"))]
    data = ensemble_onnx([net.arrays() for net in nets], ["zeros", "reflect"])
    onnx.checker.check_model(onnx.load_from_string(data), full_check=True)
    image = np.random.default_rng(4).random((192, 256), dtype=np.float32)
    tolerance = torch.tensor([0.25])
    with torch.no_grad():
        view = nets[0].view(torch.from_numpy(image)[None, None], tolerance)
        heads = [net.head(net.features(view)) for net in nets]
    session = ort.InferenceSession(data, providers=["CPUExecutionProvider"])
    (raw,) = session.run(None, {"view": view.numpy()})
    np.testing.assert_allclose(raw, torch.cat(heads, 1).numpy(), atol=2e-5)


def test_profiles_change_the_output_and_need_a_network_that_has_them():
    image = np.random.default_rng(3).random((96, 128), dtype=np.float32)
    net = _random_net(4, profiles=True)
    with torch.no_grad():
        net.conv1.weight[:, 3].normal_(0, 1.0)
    outputs = {p: ToneEnhancer(net.arrays(), profile=p)(image) for p in PROFILES}
    assert np.abs(outputs["direct"] - outputs["feature"]).mean() > 1e-3
    assert ToneEnhancer(net.arrays(), profile="feature").name == "tone-net-feature"
    assert ToneEnhancer(net.arrays()).name == "tone-net"
    np.testing.assert_array_equal(ToneEnhancer(net.arrays())(image), outputs[DEFAULT_PROFILE])
    plain = _random_net(4).arrays()
    with pytest.raises(HdrvoError, match="no profiles"):
        ToneEnhancer(plain, profile="feature")
    with pytest.raises(HdrvoError, match="unknown tone-net profile 'loud'"):
        ToneEnhancer(net.arrays(), profile="loud")
    with pytest.raises(ValueError, match="tolerance"):
        net(torch.from_numpy(image)[None, None])
    assert {profile for _, profile in VARIANTS.values()} <= set(PROFILES)


def test_profile_target_goes_from_the_direct_to_the_feature_clip():
    images = [np.random.default_rng(5).random((240, 320)).astype(np.float32)]
    inputs, targets = training_batch(images, 4, np.random.default_rng(0),
                                     torch.Generator().manual_seed(0),
                                     looks=((2.0, (4, 3)), (4.0, (4, 3))))
    assert targets.shape == (4, 2, *CROP)
    spread = targets.std(dim=(2, 3)).mean(0)
    assert spread[1] > spread[0]  # the feature end's target has more local contrast
    options = ToneOptions(feature_noise_weight=0.5, feature_clip=4.0)
    for t, channel in ((0.0, 0), (1.0, 1)):
        _, parts = tone_train.tone_loss(_Echo(), inputs, targets, options, torch.full((4,), t))
        fit = float((inputs - torch.cat([targets[:, channel:channel + 1]] * 2)).abs().mean())
        assert parts["fit"] == pytest.approx(fit, rel=1e-5)


def test_feature_tiles_set_the_feature_ends_target_grid():
    yy, xx = np.mgrid[:CROP[0], :CROP[1]] / CROP[1]
    noise = np.random.default_rng(6).random(CROP)
    crop = np.clip(0.2 + 0.6 * xx * yy + 0.05 * noise, 0, 1).astype(np.float32)  # shading
    levels = np.rint(crop * 255).astype(np.uint8)
    reference = cv2.createCLAHE(2.0, (8, 6)).apply(levels).astype(np.float32) / 255
    looks = tone_train._looks(ToneOptions(feature_noise_weight=0.5, feature_tiles=(8, 6)))
    assert looks == ((2.0, (4, 3)), (2.0, (8, 6)))
    np.testing.assert_array_equal(target(crop, looks[1]), reference)
    assert np.abs(target(crop, looks[0]) - reference).mean() > 0.01  # finer tiles
    with pytest.raises(HdrvoError, match="feature-noise-weight"):
        train_tone(Path("unused"), Path("unused"), ToneOptions(feature_tiles=(8, 6)))


def test_capture_target_is_each_captures_own_clahe_at_the_feature_end():
    images = [np.random.default_rng(7).random((240, 320)).astype(np.float32)]
    inputs, clean = training_batch(images, 4, np.random.default_rng(0),
                                   torch.Generator().manual_seed(0))
    options = ToneOptions(feature_noise_weight=0.5, feature_tiles=(8, 6),
                          feature_target="capture")
    targets = tone_train.capture_targets(options, inputs, clean)
    assert targets.shape == (8, 2, *CROP)
    np.testing.assert_array_equal(targets[:, 0], torch.cat([clean, clean])[:, 0])
    clahe = cv2.createCLAHE(2.0, (8, 6))
    for capture, own in zip(inputs[:, 0].numpy(), targets[:, 1].numpy(), strict=True):
        levels = np.rint(capture * 255).astype(np.uint8)
        np.testing.assert_array_equal(own, clahe.apply(levels).astype(np.float32) / 255)
    for t, channel in ((0.0, 0), (1.0, 1)):  # the loss fits the blend each capture's t picks
        _, parts = tone_train.tone_loss(_Echo(), inputs, targets, options, torch.full((4,), t))
        fit = float((inputs - targets[:, channel:channel + 1]).abs().mean())
        assert parts["fit"] == pytest.approx(fit, rel=1e-5)
        noise_weight = 3.0 + (0.5 - 3.0) * t  # not a teacher's targets: every term stays
        assert parts["loss"] == pytest.approx(parts["fit"] + parts["grad"] + 0.5 * parts[
            "invariance"] + noise_weight * parts["noise"], rel=1e-5)
    assert tone_train.capture_targets(ToneOptions(), inputs, clean) is clean
    with pytest.raises(HdrvoError, match="--feature-target needs --feature-noise-weight"):
        train_tone(Path("unused"), Path("unused"), ToneOptions(feature_target="capture"))


def test_profile_noise_weight_goes_from_direct_to_feature():
    options = ToneOptions(noise_weight=3.0, feature_noise_weight=0.5)
    weights = tone_train.noise_weights(options, torch.tensor([0.0, 0.5, 1.0]))
    np.testing.assert_allclose(weights.numpy(), [3.0, 1.75, 0.5])
    assert float(tone_train.noise_weights(ToneOptions(noise_weight=2.0), None)) == 2.0


def test_curve_is_monotone_and_keeps_every_edge():
    grid = ToneForward([_random_net(3).arrays()])(low_view(np.full((96, 128), 0.3, np.float32))[0])
    ramp = np.tile(np.linspace(0, 1, 128, dtype=np.float32), (96, 1))
    out = apply_curve(ramp, grid)
    assert np.all(np.diff(out, axis=1) > 0)  # strictly increasing along every row
    assert out.min() > 0 and out.max() < 1
    step = np.zeros((96, 128), np.float32)
    step[:, 64:] = 0.5
    edge = apply_curve(step, grid)
    assert np.all(edge[:, 64] - edge[:, 63] > 0.05)  # no blur: the step stays one pixel wide
    assert np.abs(np.diff(edge[:, :63], axis=1)).max() < 0.02


def test_flat_grid_scales_the_curves_variation_over_the_frame():
    grid = ToneForward([_random_net(3).arrays()])(low_view(np.full((96, 128), 0.3, np.float32))[0])
    mean = grid.mean(axis=(1, 2), keepdims=True)
    assert flat_grid(grid, 1.0) is grid
    np.testing.assert_allclose(flat_grid(grid, 0.0), mean)
    assert flat_grid(grid, 0.0).shape == (3, 1, 1)
    np.testing.assert_allclose(flat_grid(grid, 0.25) - mean, 0.25 * (grid - mean), atol=1e-6)
    # a (3, 1, 1) grid is one curve for every pixel: the same as that grid spread over cells
    frame = np.random.default_rng(1).random((50, 70)).astype(np.float32)
    spread = np.broadcast_to(flat_grid(grid, 0.0), grid.shape).copy()
    np.testing.assert_allclose(apply_curve(frame, flat_grid(grid, 0.0), 1.3),
                               apply_curve(frame, spread, 1.3), atol=1e-6)


@pytest.mark.parametrize("spatial", [1.0, 0.0])
def test_spatial_zero_applies_one_curve_per_frame(spatial):
    """At ``spatial`` 0 a gray level maps to the same output anywhere in the frame, whatever
    surrounds it; at 1 (every profile as shipped) the curves are local. The running grid
    (the state) is the network's own either way."""
    frame = np.full((96, 128), 0.05, np.float32)
    frame[:, 64:] = 0.8  # a dark half and a bright half, a mid-gray patch in each
    frame[40:56, 24:40] = frame[40:56, 88:104] = 0.3
    net = _random_net(3, profiles=True).arrays()
    enhancer = ToneEnhancer(net, profile="feature", guided=0.0, spatial=spatial)
    assert ToneEnhancer(net, profile="feature").spatial == 1.0
    out = enhancer(frame)
    left, right = out[46:50, 30:34].mean(), out[46:50, 94:98].mean()
    assert (abs(left - right) < 1e-6) == (spatial == 0.0)
    enhancer.reset()
    local = ToneEnhancer(net, profile="feature", guided=0.0)
    np.testing.assert_array_equal(enhancer.grid(frame), local.grid(frame))


def test_noise_map_measures_pixel_noise_not_smooth_content():
    ramp = np.tile(np.linspace(0.1, 0.9, 256, dtype=np.float32), (192, 1))
    assert noise_map(ramp).max() < 1e-4  # a linear ramp is no noise
    noisy = ramp + np.random.default_rng(0).normal(0, 0.02, ramp.shape).astype(np.float32)
    assert np.median(noise_map(noisy)) == pytest.approx(0.02, rel=0.1)


@pytest.mark.parametrize("shape", [(480, 752), (120, 160), (47, 63), (20, 30)])
def test_view_is_the_frame_and_its_noise_map_area_resized_each(shape):
    # one two-channel resize stands in for two single-channel ones: the values must not move
    image = np.random.default_rng(1).random(shape, dtype=np.float32)
    view, gain = low_view(image)
    small = cv2.resize(image, (LOW_W, LOW_H), interpolation=cv2.INTER_AREA)
    assert gain == 1.0
    np.testing.assert_array_equal(view[0], small)
    np.testing.assert_array_equal(view[1], np.log(small + VIEW_EPS).astype(np.float32))
    np.testing.assert_array_equal(
        view[2], np.log(noise_map(image) + NOISE_FLOOR).astype(np.float32))


def test_noise_pairs_share_lighting_and_lighting_pairs_do_not():
    flat = [np.full((240, 320), 0.4, np.float32)]
    inputs, targets = training_batch(flat, 16, np.random.default_rng(0),
                                     torch.Generator().manual_seed(0))
    assert inputs.shape == (32, 1, *CROP) and targets.shape == (16, 1, *CROP)
    means = inputs.mean(dim=(1, 2, 3))
    noise_gap = (means[:8] - means[16:24]).abs()
    lighting_gap = (means[8:16] - means[24:]).abs()
    assert noise_gap.max() < 0.01 < lighting_gap.median()
    differ = (inputs[:8] != inputs[16:24]).float().mean(dim=(1, 2, 3))
    assert differ.max() > 0.1  # fresh noise (pairs that are not fully clipped differ)


def test_noise_margin_makes_small_noise_free_and_keeps_the_excess():
    base = torch.rand(4, 1, 16, 16)
    noise = torch.full_like(base, 0.01)
    noise[0, 0, 0, 0] = 0.1  # one large noise difference
    inputs = torch.cat([base, base + noise])
    targets = base
    parts = {m: tone_train.tone_loss(_Echo(), inputs, targets, ToneOptions(noise_margin=m))[1]
             for m in (0.0, 0.02)}
    n = base[:2].numel()  # the noise pairs are the first half of the pairs
    assert parts[0.0]["noise"] == pytest.approx((0.01 * (n - 1) + 0.1) / n, rel=1e-4)
    assert parts[0.02]["noise"] == pytest.approx(0.08 / n, rel=1e-3)


def test_shift_term_is_zero_for_a_pointwise_map_and_charges_a_position_dependent_one():
    torch.manual_seed(0)
    inputs, targets = torch.rand(8, 1, 48, 64), torch.rand(4, 1, 48, 64)
    options = ToneOptions(shift_weight=0.5)
    _, parts = tone_train.tone_loss(_Echo(), inputs, targets, options, shift=(5, 7))
    assert parts["shift"] == 0.0  # the output of a pixel depends on that pixel alone

    class Vignette(_Echo):  # a fixed pattern in image coordinates
        def forward(self, x, tolerance=None):
            ramp = torch.linspace(0.5, 1.0, x.shape[-1])
            return x * ramp, torch.zeros(x.shape[0], 3, 2, 2)

    loss, parts = tone_train.tone_loss(Vignette(), inputs, targets, options, shift=(5, 7))
    _, off = tone_train.tone_loss(Vignette(), inputs, targets, ToneOptions())
    assert parts["shift"] > 0.01 and "shift" not in off
    assert float(loss) == pytest.approx(off["loss"] + 0.5 * parts["shift"], rel=1e-5)
    # with profiles the weight follows each capture's tolerance: 0 -> 0.5, 1 -> 2.5
    profiled = ToneOptions(shift_weight=0.5, feature_shift_weight=2.5, feature_noise_weight=1.0)
    for t, weight in ((0.0, 0.5), (1.0, 2.5)):
        tolerance = torch.full((4,), t)
        loss, parts = tone_train.tone_loss(Vignette(), inputs, targets, profiled, tolerance,
                                           shift=(5, 7))
        _, off = tone_train.tone_loss(Vignette(), inputs, targets,
                                      ToneOptions(feature_noise_weight=1.0), tolerance)
        assert float(loss) == pytest.approx(off["loss"] + weight * parts["shift"], rel=1e-5)
    assert tone_train.shift_on(ToneOptions(feature_shift_weight=1.0))
    assert not tone_train.shift_on(ToneOptions(feature_shift_weight=0.0))
    low, high = tone_train.SHIFT_RANGE
    shifts = [tone_train.random_shift(torch.Generator().manual_seed(i)) for i in range(20)]
    assert all(low <= d <= high for pair in shifts for d in pair) and len(set(shifts)) > 5


def test_weights_round_trip_and_bad_files(tmp_path):
    net = _random_net()
    path = save_weights(tmp_path / "t.npz", net, {"note": "test"})
    params, card = load_weights(path)
    assert card["architecture"] == "tone-net" and card["note"] == "test"
    for key, value in net.arrays().items():
        np.testing.assert_array_equal(params[key], value)
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    np.savez(tmp_path / "nocard.npz", a=np.zeros(3))
    np.savez(tmp_path / "pickled.npz", card=np.array([{"x": 1}], dtype=object))
    arrays = {**net.arrays(), "card": np.array(json.dumps({"format": FORMAT}))}
    arrays.pop("head.bias")
    np.savez(tmp_path / "short.npz", **arrays)
    misshapen = {**net.arrays(), "card": np.array(json.dumps({"format": FORMAT}))}
    misshapen["conv3.weight"] = misshapen["conv3.weight"][:, :16]  # would run as 2 groups
    np.savez(tmp_path / "misshapen.npz", **misshapen)
    old = {**net.arrays(), "card": np.array(json.dumps({"format": "hdrvo-tone/1"}))}
    np.savez(tmp_path / "old.npz", **old)
    for name in ("junk", "nocard", "pickled", "short", "misshapen", "old", "missing"):
        with pytest.raises(HdrvoError):
            load_weights(tmp_path / f"{name}.npz")
    with pytest.raises(HdrvoError, match="do not fit"):
        load_weights(tmp_path / "misshapen.npz")
    with pytest.raises(HdrvoError, match="retrain"):
        load_weights(tmp_path / "old.npz")


def test_ensemble_averages_its_members_grids(tmp_path):
    nets = [_random_net(seed, profiles=True) for seed in (1, 2, 3)]
    paths = [save_weights(tmp_path / f"m{i}.npz", net, {"seed": i}) for i, net in enumerate(nets)]
    path = save_ensemble(tmp_path / "ens.npz", paths)
    members, card = load_members(path)
    assert [m["seed"] for m in card["members"]] == [0, 1, 2]
    for params, net in zip(members, nets, strict=True):
        for key, value in net.arrays().items():
            np.testing.assert_array_equal(params[key], value)
    image = cv2.GaussianBlur(np.random.default_rng(0).random((96, 128), np.float32), (0, 0), 3)
    ensemble = tone_enhancer(str(path), profile="feature")
    singles = [ToneEnhancer(net.arrays(), profile="feature") for net in nets]
    expected = np.mean([single.grid(image) for single in singles], axis=0)
    np.testing.assert_allclose(ensemble.grid(image), expected, atol=1e-6)
    assert not np.allclose(expected, singles[0].grid(image), atol=1e-3)
    with pytest.raises(HdrvoError, match="ensemble of 3"):  # fine-tuning needs one network
        load_weights(path)
    plain = save_weights(tmp_path / "plain.npz", _random_net())
    with pytest.raises(HdrvoError, match="same inputs"):
        save_ensemble(tmp_path / "mixed.npz", [paths[0], plain])
    scaled = save_weights(tmp_path / "scaled.npz", _random_net(4, normalized=True))
    with pytest.raises(HdrvoError, match="exposure normalization"):
        save_ensemble(tmp_path / "mixed.npz", [plain, scaled])
    with pytest.raises(HdrvoError, match="two members"):
        save_ensemble(tmp_path / "one.npz", paths[:1])
    arrays = dict(np.load(path))
    arrays.pop("m2.head.bias")
    np.savez(tmp_path / "short.npz", **arrays)
    with pytest.raises(HdrvoError, match="do not fit"):
        load_members(tmp_path / "short.npz")


def test_enhance_with_a_bad_npz_is_one_line(tmp_path, euroc_dir):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"PK\x03\x04 broken")
    result = CliRunner().invoke(main, ["enhance", str(euroc_dir / "cam0" / "data"),
                                       str(tmp_path / "out"), "-m", str(bad)])
    assert result.exit_code == 2 and "cannot read weights file" in result.output


def test_streaming_state_is_a_moving_average_that_resets():
    enhancer = ToneEnhancer(_random_net().arrays(), smoothing=0.5)
    frames = {v: np.full((96, 128), v, np.float32) for v in (0.5, 0.55, 0.05)}
    forward = ToneForward(enhancer.members)
    fresh = {v: forward(low_view(frame)[0]) for v, frame in frames.items()}
    np.testing.assert_allclose(enhancer.grid(frames[0.5]), fresh[0.5])
    # a small change of brightness (noise, a slow exposure change): the moving average
    np.testing.assert_allclose(enhancer.grid(frames[0.55]), (fresh[0.5] + fresh[0.55]) / 2,
                               atol=1e-6)
    for _ in range(30):
        grid = enhancer.grid(frames[0.55])
    np.testing.assert_allclose(grid, fresh[0.55], atol=1e-6)  # converges to fresh: no drift
    # a light switched off (10x darker): the new frame's curves at once, no dip in between
    np.testing.assert_allclose(enhancer.grid(frames[0.05]), fresh[0.05], atol=1e-6)
    enhancer.reset()
    np.testing.assert_allclose(enhancer.grid(frames[0.5]), fresh[0.5])
    with pytest.raises(HdrvoError):
        ToneEnhancer(enhancer.members, smoothing=0.0)


def test_adaptation_compensates_a_brightness_change_and_decays():
    """Below 1, the frame after a step is seen and curved scaled back towards the brightness
    before it, the share rule sees the compensated brightness, and the compensation decays by
    ``adaptation`` a frame."""
    members = _random_net().arrays()
    enhancer = ToneEnhancer(members, smoothing=0.5, adaptation=0.25)
    plain = ToneEnhancer(members, smoothing=0.5)
    assert plain.adaptation == 1.0
    assert plain.compensation(0.0) == plain.compensation(-1.4) == 0.0  # never compensates
    texture = np.random.default_rng(0).random((96, 128), dtype=np.float32)
    bright = 0.2 + 0.6 * texture
    dark = bright / 4
    mean = {k: view_parts(f)[0].mean() for k, f in (("bright", bright), ("dark", dark))}
    step = np.log(mean["bright"] + KEY_DELTA) - np.log(mean["dark"] + KEY_DELTA)
    gain = np.exp(0.75 * step)  # about 2.8: the dark frame is brought most of the way back
    forward = ToneForward(enhancer.members)
    fresh_bright = forward(low_view(bright)[0])
    fresh_dark = forward(scaled_view(*view_parts(dark), scale=gain)[0])
    seen = abs(np.log(mean["dark"] + KEY_DELTA) + 0.75 * step - np.log(mean["bright"] + KEY_DELTA))
    share = max(0.5, seen / enhancer.light_change)
    assert share < 1  # uncompensated, the 4x step would take the new curves whole
    enhancer(bright)
    expected = apply_curve(dark, fresh_bright + share * (fresh_dark - fresh_bright), gain)
    np.testing.assert_allclose(enhancer(dark), expected, atol=1e-4)
    assert enhancer._compensation == pytest.approx(0.75 * step, rel=1e-5)
    for frames in range(2, 5):
        enhancer(dark)
        assert enhancer._compensation == pytest.approx(0.75 ** frames * step, rel=1e-4)
    enhancer.reset()
    enhancer(dark)
    assert enhancer._compensation == 0.0
    with pytest.raises(HdrvoError, match="adaptation"):
        ToneEnhancer(members, adaptation=0.0)


def test_max_raise_compensates_a_brightening_and_never_raises_a_frame():
    """With ``max_raise`` 1 a frame that brightened is scaled back
    down as at any ``max_raise``, and one that darkened is left as it is."""
    members = _random_net().arrays()
    one_way = ToneEnhancer(members, smoothing=0.5, adaptation=0.25, max_raise=1.0)
    both = ToneEnhancer(members, smoothing=0.5, adaptation=0.25)
    texture = np.random.default_rng(0).random((96, 128), dtype=np.float32)
    dark = 0.05 + 0.15 * texture
    for enhancer in (one_way, both):
        enhancer(dark)
        enhancer(dark * 4)  # the light comes on: compensated by both
    assert one_way._compensation == pytest.approx(both._compensation)
    assert one_way._compensation < -0.5
    np.testing.assert_allclose(one_way(dark * 4), both(dark * 4), atol=1e-6)
    for enhancer in (one_way, both):
        enhancer.reset()
        enhancer(dark * 4)
        enhancer(dark)  # the light goes down: only the two-way compensation raises it
    assert one_way._compensation == 0.0 and both._compensation > 0.5
    assert ToneEnhancer(members, profile=None).max_raise == MAX_COMPENSATION
    for bad in (0.5, 2 * MAX_COMPENSATION):
        with pytest.raises(HdrvoError, match="max_raise"):
            ToneEnhancer(members, max_raise=bad)


def test_a_brightness_change_raises_the_new_frames_share():
    """Between the moving average and a switch: the share grows with the log change."""
    enhancer = ToneEnhancer(_random_net().arrays(), smoothing=0.5, light_change=0.4)
    a, b = np.full((96, 128), 0.5, np.float32), np.full((96, 128), 0.35, np.float32)
    forward = ToneForward(enhancer.members)
    fresh_a, fresh_b = forward(low_view(a)[0]), forward(low_view(b)[0])
    share = abs(np.log(0.35 + KEY_DELTA) - np.log(0.5 + KEY_DELTA)) / 0.4  # ~0.89
    assert 0.5 < share < 1
    enhancer.grid(a)
    np.testing.assert_allclose(enhancer.grid(b), fresh_a + share * (fresh_b - fresh_a),
                               atol=1e-5)


@pytest.mark.parametrize("profile", PROFILES)
def test_each_profile_keeps_its_own_running_grid(profile):
    """The new frame's share in the running grid is the profile's (the feature profile's
    grid is the slowest); a given smoothing overrides it (no exposure compensation here)."""
    assert SMOOTHING["feature"] < SMOOTHING["direct"] == SMOOTHING["balanced"]
    net = _random_net(3, profiles=True)
    a, b = np.full((96, 128), 0.5, np.float32), np.full((96, 128), 0.53, np.float32)
    for smoothing, share in ((None, SMOOTHING[profile]), (0.9, 0.9)):
        enhancer = ToneEnhancer(net.arrays(), profile=profile, smoothing=smoothing,
                                adaptation=1.0)
        assert enhancer.smoothing == share and enhancer.settings()["smoothing"] == share
        fresh_a, fresh_b = (enhancer._forward(enhancer.view(enhancer.prefiltered(f))[0])
                            for f in (a, b))
        assert np.abs(fresh_b - fresh_a).max() > 5e-4  # the two frames' curves differ
        enhancer.grid(a)
        np.testing.assert_allclose(enhancer.grid(b), fresh_a + share * (fresh_b - fresh_a),
                                   atol=1e-5)


def test_the_direct_profile_denoises_first():
    net = _random_net(profiles=True)
    rng = np.random.default_rng(4)
    scene = cv2.resize(rng.random((12, 16), dtype=np.float32), (128, 96)) * 0.1
    noisy = np.clip(scene + rng.normal(0, 0.01, scene.shape), 0, 1).astype(np.float32)
    direct = ToneEnhancer(net.arrays(), profile="direct")
    assert direct.denoise == DENOISE["direct"] > 0
    assert ToneEnhancer(net.arrays(), profile="feature").denoise == 0
    np.testing.assert_array_equal(direct.prefiltered(noisy),
                                  cv2.GaussianBlur(noisy, (0, 0), DENOISE["direct"]))
    plain = ToneEnhancer(net.arrays(), profile="direct", denoise=0)
    np.testing.assert_array_equal(direct(noisy), plain(direct.prefiltered(noisy)))
    # the output keeps less of the pixel noise: compare a second capture of the same scene
    again = np.clip(scene + rng.normal(0, 0.01, scene.shape), 0, 1).astype(np.float32)

    def capture_noise(enhancer: ToneEnhancer) -> float:
        enhancer.reset()
        first = enhancer(noisy)
        enhancer.reset()
        return float(np.abs(first - enhancer(again)).mean())

    assert capture_noise(direct) < 0.5 * capture_noise(plain)
    assert direct.settings() != plain.settings()  # the evaluation cache tells them apart
    with pytest.raises(HdrvoError):
        ToneEnhancer(net.arrays(), profile="direct", denoise=-1)


def test_inference_does_not_import_torch():
    code = ("import sys, numpy as np; from hdrvo_cli.enhancers.registry import create_enhancer; "
            "e = create_enhancer(sys.argv[1]); e(np.zeros((64, 64), np.float32)); "
            "print('torch' in sys.modules)")
    if not SHIPPED.is_file():
        pytest.skip(f"no shipped tone-net weights at {SHIPPED}")
    out = subprocess.run([sys.executable, "-c", code, "tone-net"], capture_output=True,
                         text=True, check=True)
    assert out.stdout.strip() == "False"


@pytest.fixture
def clean_images(tmp_path, euroc_dir) -> Path:
    folder = tmp_path / "clean"
    folder.mkdir()
    for path in sorted((euroc_dir / "cam0" / "data").glob("*.png"))[:: 30]:
        (folder / path.name).write_bytes(path.read_bytes())
    return folder


def test_training_runs_and_resume_is_bit_identical(tmp_path, clean_images, monkeypatch):
    options = ToneOptions(steps=4, pairs=2, save_every=2)
    straight = train_tone(clean_images, tmp_path / "a", options)
    calls = {"n": 0}
    real_loss = tone_train.tone_loss

    def dies_after_two_steps(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 4:  # steps 1, 2, the step-2 validation, then step 3 dies
            raise KeyboardInterrupt
        return real_loss(*args, **kwargs)

    monkeypatch.setattr(tone_train, "tone_loss", dies_after_two_steps)
    with pytest.raises(KeyboardInterrupt):
        train_tone(clean_images, tmp_path / "b", options)
    monkeypatch.setattr(tone_train, "tone_loss", real_loss)
    with pytest.raises(HdrvoError, match="not empty"):
        train_tone(clean_images, tmp_path / "b", options)
    resumed = train_tone(clean_images, tmp_path / "b", options, resume=True)
    a, card = load_weights(straight)
    b, _ = load_weights(resumed)
    assert card["steps"] == 4 and card["samples"] == 16
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
    assert (tmp_path / "b" / "log.csv").read_text().count("\n") == 3  # header + 2 rows
    state = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=False)
    del state["options"]["feature_clip"]  # as written before that option existed
    torch.save(state, tmp_path / "b" / "checkpoint.pt")
    train_tone(clean_images, tmp_path / "b", options, resume=True)
    with pytest.raises(HdrvoError, match="other options"):
        train_tone(clean_images, tmp_path / "b", ToneOptions(steps=4, pairs=2, save_every=2,
                                                             noise_weight=1.0), resume=True)


def test_train_command_trains_tone_net(tmp_path, clean_images):
    out = tmp_path / "run"
    args = ["train", str(clean_images), "-m", "tone-net", "-o", str(out), "--steps", "2",
            "--batch-size", "2"]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    enhancer = tone_enhancer(str(out / "tone-net.npz"))
    assert enhancer(np.full((60, 80), 0.2, np.float32)).shape == (60, 80)
    tuned = tmp_path / "tuned"
    result = CliRunner().invoke(main, [*args[:5], str(tuned), "--steps", "1", "--batch-size",
                                       "2", "--init", str(out / "tone-net.npz"),
                                       "--noise-weight", "0.5", "--noise-margin", "2.55"])
    assert result.exit_code == 0, result.output
    _, card = load_weights(tuned / "tone-net.npz")
    assert card["init"]["card"]["steps"] == 2 and card["steps"] == 1
    assert card["options"]["noise_weight"] == 0.5
    assert card["options"]["noise_margin"] == pytest.approx(0.01)
    assert card["init"]["card"]["options"]["noise_weight"] == ToneOptions.noise_weight
    assert not tone_enhancer(str(tuned / "tone-net.npz")).normalized
    assert card["config"]["padding"] == "zeros"
    result = CliRunner().invoke(main, [*args[:5], str(tmp_path / "reflect"), "--steps", "1",
                                       "--batch-size", "2", "--padding", "reflect", "--init",
                                       str(out / "tone-net.npz")])  # a new padding fine-tunes
    assert result.exit_code == 0, result.output
    assert load_weights(tmp_path / "reflect" / "tone-net.npz")[1]["config"]["padding"] == \
        "reflect"
    result = CliRunner().invoke(main, [*args[:5], str(tmp_path / "shift"), "--steps", "2",
                                       "--batch-size", "4", "--shift-weight", "0.5"])
    assert result.exit_code == 0, result.output
    log_header = (tmp_path / "shift" / "log.csv").read_text().splitlines()[0]
    assert "train_shift" in log_header and "val_shift" in log_header
    assert load_weights(tmp_path / "shift" / "tone-net.npz")[1]["options"]["shift_weight"] == 0.5
    result = CliRunner().invoke(main, [*args[:5], str(tmp_path / "fshift"), "--steps", "1",
                                       "--batch-size", "4", "--feature-shift-weight", "1"])
    assert result.exit_code != 0 and "needs --feature-noise-weight" in result.output
    result = CliRunner().invoke(main, [*args[:5], str(tmp_path / "fshift"), "--steps", "1",
                                       "--batch-size", "4", "--feature-shift-weight", "1",
                                       "--feature-noise-weight", "0.5"])
    assert result.exit_code == 0, result.output
    options = load_weights(tmp_path / "fshift" / "tone-net.npz")[1]["options"]
    assert options["feature_shift_weight"] == 1.0 and options["shift_weight"] == 0.0
    result = CliRunner().invoke(main, [*args[:5], str(tmp_path / "scaled"), "--steps", "1",
                                       "--batch-size", "2", "--normalize-exposure"])
    assert result.exit_code == 0, result.output
    assert tone_enhancer(str(tmp_path / "scaled" / "tone-net.npz")).normalized
    result = CliRunner().invoke(main, [*args[:5], str(tmp_path / "mixed"), "--steps", "1",
                                       "--batch-size", "2", "--normalize-exposure", "--init",
                                       str(out / "tone-net.npz")])
    assert result.exit_code == 2 and "--normalize-exposure must match" in result.output
    result = CliRunner().invoke(main, [*args[:5], str(tmp_path / "one"), "--steps", "1",
                                       "--batch-size", "1"])
    assert result.exit_code == 2 and "--batch-size >= 2" in result.output


def test_train_command_trains_profiles(tmp_path, clean_images):
    out = tmp_path / "profiles"  # 20 steps: a warm-up of exactly one step divided by zero
    result = CliRunner().invoke(main, ["train", str(clean_images), "-m", "tone-net", "-o",
                                       str(out), "--steps", "20", "--batch-size", "2",
                                       "--feature-noise-weight", "0.5", "--feature-clip",
                                       "3"])
    assert result.exit_code == 0, result.output
    params, card = load_weights(out / "tone-net.npz")
    assert card["config"]["profiles"] and card["options"]["feature_noise_weight"] == 0.5
    assert card["options"]["feature_clip"] == 3.0
    assert params["conv1.weight"].shape[1] == 4
    image = np.full((60, 80), 0.1, np.float32)
    assert tone_enhancer(str(out / "tone-net.npz"), profile="direct")(image).shape == (60, 80)
    result = CliRunner().invoke(main, ["train", str(clean_images), "-m", "tone-net", "-o",
                                       str(tmp_path / "clip"), "--feature-clip", "3"])
    assert result.exit_code == 2 and "needs --feature-noise-weight" in result.output
    assert not (tmp_path / "clip").exists()


def test_train_command_trains_an_ensemble_of_seeds(tmp_path, clean_images):
    out = tmp_path / "ens"
    args = ["train", str(clean_images), "-m", "tone-net", "-o", str(out), "--steps", "2",
            "--batch-size", "2", "--members", "2", "--seed", "5"]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    members, card = load_members(out / "tone-net.npz")
    assert [m["options"]["seed"] for m in card["members"]] == [5, 6]
    alone = train_tone(clean_images, tmp_path / "seed6", ToneOptions(steps=2, pairs=2, seed=6))
    for key, value in load_weights(alone)[0].items():  # a member is that seed's run, exactly
        np.testing.assert_array_equal(members[1][key], value)
    assert not np.array_equal(members[0]["head.weight"], members[1]["head.weight"])
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 2 and "not empty" in result.output
    (out / "tone-net.npz").unlink()  # a finished run resumes to the same ensemble
    result = CliRunner().invoke(main, [*args, "--resume"])
    assert result.exit_code == 0, result.output
    for key, value in load_members(out / "tone-net.npz")[0][1].items():
        np.testing.assert_array_equal(members[1][key], value)


def test_an_ensemble_fine_tunes_each_member_from_its_own(tmp_path, clean_images):
    paths = [save_weights(tmp_path / f"m{i}.npz", _random_net(i)) for i in (1, 2)]
    init = save_ensemble(tmp_path / "init.npz", paths)
    options = ToneOptions(steps=2, pairs=2, seed=5)
    tuned, card = load_members(tone_train.train_tone_ensemble(clean_images, tmp_path / "ft",
                                                              options, 2, init=init))
    assert [m["init"]["member"] for m in card["members"]] == [0, 1]
    alone = train_tone(clean_images, tmp_path / "alone", dataclasses.replace(options, seed=6),
                       init=paths[1])
    for key, value in load_weights(alone)[0].items():  # member 1 is member 1's fine-tuning
        np.testing.assert_array_equal(tuned[1][key], value)
    with pytest.raises(HdrvoError, match="ensemble of 2 tone-nets: fine-tune it with --members 2"):
        tone_train.train_tone_ensemble(clean_images, tmp_path / "three", options, 3, init=init)


def test_distilling_an_ensemble_pulls_the_student_towards_it(tmp_path, clean_images):
    nets = [_random_net(seed, profiles=True) for seed in (1, 2)]
    paths = [save_weights(tmp_path / f"m{i}.npz", net) for i, net in enumerate(nets)]
    teacher_path = save_ensemble(tmp_path / "teacher.npz", paths)
    teacher = tone_train.load_teacher(teacher_path, profiles=True)
    images = collect_images(clean_images)
    inputs, _ = training_batch(images, 2, np.random.default_rng(7),
                               torch.Generator().manual_seed(7))
    tolerance = torch.tensor([0.2, 0.9])
    both = torch.cat([tolerance, tolerance])
    with torch.no_grad():  # the teacher is the mean of its members' grids, as at run time
        grids = [net.grid(net.view(inputs, both)) for net in nets]
        np.testing.assert_allclose(teacher(inputs, both)[1], torch.stack(grids).mean(0), atol=1e-6)

    def distance(weights: Path) -> float:
        student = tone_train.load_teacher(weights, profiles=True)  # one network, frozen
        with torch.no_grad():
            return float((student(inputs, both)[0] - teacher(inputs, both)[0]).abs().mean())

    options = ToneOptions(steps=40, pairs=2, save_every=40, feature_noise_weight=0.5,
                          teacher=str(teacher_path))
    start = train_tone(clean_images, tmp_path / "start", dataclasses.replace(options, steps=1))
    student = train_tone(clean_images, tmp_path / "student", options)
    assert load_weights(student)[1]["options"]["teacher"] == str(teacher_path)
    assert distance(student) < 0.5 * distance(start)
    with pytest.raises(HdrvoError, match="have profiles"):
        train_tone(clean_images, tmp_path / "plain", ToneOptions(steps=1, pairs=2,
                                                                 teacher=str(teacher_path)))


@pytest.mark.skipif(not SHIPPED.is_file(), reason=f"no shipped tone-net weights at {SHIPPED}")
def test_shipped_weights_brighten_the_dark_and_keep_detail(euroc_dir):
    path = sorted((euroc_dir / "cam0" / "data").glob("*.png"))[40]
    clean = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE).astype(np.float32) / 255
    enhancer = tone_enhancer()
    for factor in (0.05, 0.2):
        dark = degrade_image(clean, "dark", index=0, count=1, factor=factor)
        enhancer.reset()
        out = enhancer(dark)
        assert 0.3 < out.mean() < 0.7, factor
        gx = cv2.Sobel(out, cv2.CV_32F, 1, 0)
        assert np.mean(gx**2) > 2 * np.mean(cv2.Sobel(dark, cv2.CV_32F, 1, 0) ** 2)
    enhancer.reset()
    first = enhancer(clean)
    for _ in range(5):  # a static camera under constant light: the output stays put
        again = enhancer(clean)
    assert abs(float(again.mean() - first.mean())) * 255 < 0.5


@pytest.mark.skipif(not SHIPPED.is_file(), reason=f"no shipped tone-net weights at {SHIPPED}")
def test_registry_passes_tone_settings_and_refuses_unknown_options():
    rng = np.random.default_rng(0)
    image = cv2.GaussianBlur(rng.random((96, 128)).astype(np.float32), (0, 0), 2) * 0.3
    profile = create_enhancer("tone-net-feature", device="cpu", precision="fp32")
    plain = create_enhancer("tone-net-feature", stretch=0.0, guided=0.0)
    assert (profile.stretch, profile.guided) == (0.002, 1.0)
    assert (plain.stretch, plain.guided, plain.profile) == (0.0, 0.0, "feature")
    assert np.abs(plain(image) - profile(image)).max() > 0.05  # the settings took effect
    blurred = create_enhancer("tone-net", denoise=1.5)
    assert blurred.settings()["denoise"] == 1.5
    with pytest.raises(HdrvoError, match="no option sigma"):
        create_enhancer("tone-net-direct", sigma=1.0)
    flat = create_enhancer("tone-net-feature", spatial=0.0)
    assert flat.settings()["spatial"] == 0.0 and profile.spatial == 1.0
    assert np.abs(flat(image) - profile(image)).max() > 1e-3
    with pytest.raises(HdrvoError, match="spatial must be in"):
        create_enhancer("tone-net-feature", spatial=1.5)
