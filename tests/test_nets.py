"""The four enhancement networks: shapes, ranges, streaming state, determinism, VGG19 init."""

from __future__ import annotations

import functools

import numpy as np
import pytest
import torch
from torch import nn

from hdrvo_cli.enhancers.registry import create_enhancer
from hdrvo_cli.errors import HdrvoError
from hdrvo_cli.nets import NETWORK_NAMES, RECURRENT_NAMES, build_network, run_sequence
from hdrvo_cli.nets.base import luma
from hdrvo_cli.nets.enhancer import network_enhancer, resolve_device
from hdrvo_cli.nets.ft_cnn import VGG19_CFG, VGG19Encoder
from hdrvo_cli.nets.fuse import SubPixelUpConv, inference_copy


def _build(name: str, seed: int):
    torch.manual_seed(seed)
    return build_network(name).eval()


@functools.cache
def _net(name: str):
    """A shared random network per name (tests do not train or modify it)."""
    return _build(name, 0)


def _channels(name: str) -> int:
    return 3 if name.startswith("ft") else 1


@pytest.mark.parametrize(
    ("name", "size"),
    [("small-cnn", (479, 751)), ("small-lstm", (479, 751)), ("ft-cnn", (479, 751)),
     *((n, (17, 33)) for n in NETWORK_NAMES), *((n, (33, 17)) for n in NETWORK_NAMES)],
)
def test_odd_sizes_round_trip(name: str, size: tuple[int, int]) -> None:
    net = _net(name)
    x = torch.rand(2, _channels(name), *size)
    with torch.no_grad():
        y, state = net(x)
    assert y.shape == (2, 1, *size) and y.dtype == torch.float32
    assert float(y.min()) > 0.0 and float(y.max()) < 1.0
    assert (state is not None) == (name in RECURRENT_NAMES) == net.recurrent
    if state is not None:
        stride = 8 if name.startswith("small") else 16
        padded = [-(-s // 16) * 16 // stride for s in size]
        assert all(t.shape[0] == 2 and list(t.shape[2:]) == padded for t in state)


@pytest.mark.parametrize("name", NETWORK_NAMES)
def test_gray_and_rgb_inputs(name: str) -> None:
    """Gray nets see the luma of an RGB frame; RGB nets see a gray frame replicated."""
    net = _net(name)
    rgb = torch.rand(1, 3, 32, 48)
    gray = luma(rgb)
    with torch.no_grad():
        if name.startswith("small"):
            torch.testing.assert_close(net(rgb)[0], net(gray)[0])
        else:
            torch.testing.assert_close(net(gray)[0], net(gray.expand(-1, 3, -1, -1))[0])
            assert not torch.equal(net(rgb)[0], net(gray.expand(-1, 3, -1, -1))[0])


def test_bad_inputs_are_refused() -> None:
    net = _net("small-cnn")
    with pytest.raises(HdrvoError, match="too small"):
        net(torch.rand(1, 1, 15, 40))
    with pytest.raises(HdrvoError, match=r"\(B, 1\|3, H, W\)"):
        net(torch.rand(1, 2, 32, 32))
    with pytest.raises(HdrvoError, match="unknown network"):
        build_network("big-cnn")
    with pytest.raises(HdrvoError, match="not recurrent"):
        build_network("small-cnn", lstm_layers=1)
    lstm = _net("small-lstm")
    _, state = lstm(torch.rand(1, 1, 32, 32))
    with pytest.raises(HdrvoError, match="resolution change"):
        lstm(torch.rand(1, 1, 64, 32), state)


@pytest.mark.parametrize("name", NETWORK_NAMES)
def test_config_rebuilds_architecture(name: str) -> None:
    net = _net(name)
    twin = build_network(net.name, **net.config)
    assert {k: v.shape for k, v in net.state_dict().items()} == \
        {k: v.shape for k, v in twin.state_dict().items()}
    twin.load_state_dict(net.state_dict())


@pytest.mark.parametrize("name", NETWORK_NAMES)
def test_deterministic(name: str) -> None:
    a, b = _build(name, 3), _build(name, 3)
    x = torch.rand(1, _channels(name), 40, 56)
    with torch.no_grad():
        ya, _ = a(x)
        yb, _ = b(x)
        yc, _ = a(x)
    assert torch.equal(ya, yb) and torch.equal(ya, yc)
    with torch.no_grad():
        yd, _ = _net(name)(x)
    assert not torch.equal(ya, yd)


@pytest.mark.parametrize("name", RECURRENT_NAMES)
def test_streaming_equals_batched_sequence(name: str) -> None:
    """Frames streamed one by one through the enhancer match run_sequence on a batch of two
    different sequences (so the state is carried, and batch items do not mix)."""
    net = _net(name)
    size = (48, 64) if name.startswith("ft") else (60, 90)
    g = torch.Generator().manual_seed(1)
    frames = torch.rand(3, 2, 1, *size, generator=g)
    with torch.no_grad():
        batched, final = run_sequence(net, frames)
    enhancer = network_enhancer(net)
    streamed = [enhancer(f[0, 0].numpy()) for f in frames]
    for k in range(3):
        np.testing.assert_allclose(streamed[k], batched[k, 0, 0].numpy(), atol=2e-5)
    for carried, batch_state in zip(enhancer._state, final, strict=True):
        torch.testing.assert_close(carried[0], batch_state[0], atol=2e-5, rtol=1e-4)
    # the state matters: one frame alone leaves a different state than the whole history
    fresh = network_enhancer(net)
    fresh(frames[2, 0, 0].numpy())
    assert (fresh._state[1] - enhancer._state[1]).abs().max() > 1e-3


def test_enhancer_resets_on_resolution_change_and_reset() -> None:
    net = _net("small-lstm")
    a, b = np.random.default_rng(0).random((2, 40, 56), dtype=np.float32)
    c = np.random.default_rng(1).random((48, 64), dtype=np.float32)
    enhancer = network_enhancer(net)
    first = enhancer(a)
    enhancer(b)
    after_change = enhancer(c)  # new size: must start from zero state
    np.testing.assert_allclose(after_change, network_enhancer(net)(c), atol=1e-6)
    enhancer(c)
    enhancer.reset()
    np.testing.assert_allclose(enhancer(a), first, atol=1e-6)
    assert enhancer.recurrent and enhancer.name == "small-lstm"


def test_non_recurrent_enhancer_is_per_frame() -> None:
    net = _net("small-cnn")
    enhancer = network_enhancer(net)
    img = np.random.default_rng(2).random((30, 50), dtype=np.float32)
    out = enhancer(img)
    assert out.shape == img.shape and out.dtype == np.float32
    assert 0.0 <= out.min() and out.max() <= 1.0
    with torch.no_grad():
        expected = net(torch.from_numpy(img)[None, None])[0][0, 0].numpy()
    np.testing.assert_allclose(out, expected, atol=2e-5)
    np.testing.assert_array_equal(enhancer(img), out)


def test_precision_and_device_options() -> None:
    net = _net("small-cnn")
    img = np.random.default_rng(3).random((32, 48), dtype=np.float32)
    ref = network_enhancer(net)(img)
    bf16 = network_enhancer(net, precision="bf16")(img)
    assert np.abs(bf16 - ref).max() < 0.05
    with pytest.raises(HdrvoError, match="fp16 needs --device cuda"):
        network_enhancer(net, precision="fp16")
    with pytest.raises(HdrvoError, match="unknown precision"):
        network_enhancer(net, precision="int4")
    auto = network_enhancer(net, device="auto")
    assert auto.device.type == ("cuda" if torch.cuda.is_available() else "cpu")
    if not torch.cuda.is_available():
        with pytest.raises(HdrvoError, match="no CUDA GPU"):
            network_enhancer(net, device="cuda")


def test_one_device_resolver_for_inference_and_training(monkeypatch) -> None:
    from hdrvo_cli.training import loop

    assert loop.resolve_device is resolve_device
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setenv("LOCAL_RANK", "1")  # as under torchrun
    assert resolve_device("cuda") == resolve_device("auto") == torch.device("cuda:1")
    assert resolve_device("cpu") == torch.device("cpu")
    with pytest.raises(HdrvoError, match="unknown device 'tpu'"):
        resolve_device("tpu")


def test_registry_refuses_untrained_names(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("HDRVO_MODELS_DIR", str(tmp_path))
    for name in NETWORK_NAMES:
        with pytest.raises(HdrvoError, match=f"no trained weights for '{name}'"):
            create_enhancer(name)


def _torchvision_vgg19_state(seed: int = 0) -> dict[str, torch.Tensor]:
    """A random state dict with torchvision ``vgg19()``'s keys and shapes (features and
    classifier), built from the layer configuration -- torchvision itself is not needed."""
    g = torch.Generator().manual_seed(seed)
    state: dict[str, torch.Tensor] = {}
    index, cin = 0, 3
    for v in VGG19_CFG + ("M",):
        if v == "M":
            index += 1
            continue
        state[f"features.{index}.weight"] = torch.randn(v, cin, 3, 3, generator=g) * 0.05
        state[f"features.{index}.bias"] = torch.randn(v, generator=g) * 0.05
        index, cin = index + 2, v
    for k, (o, i) in zip((0, 3, 6), ((4096, 25088), (4096, 4096), (1000, 4096)), strict=True):
        state[f"classifier.{k}.weight"] = torch.zeros(o, i)
        state[f"classifier.{k}.bias"] = torch.zeros(o)
    return state


def test_vgg19_layout_matches_torchvision() -> None:
    state = _torchvision_vgg19_state()
    conv_keys = [k for k in state if k.startswith("features.")]
    assert conv_keys[0] == "features.0.weight" and conv_keys[-1] == "features.34.bias"
    assert len(conv_keys) == 32  # 16 conv layers
    assert set(VGG19Encoder().state_dict()) == set(conv_keys)


@pytest.mark.parametrize("name", ["ft-cnn", "ft-lstm"])
def test_init_vgg19_loads_and_freezes_first_8_convs(name: str, tmp_path) -> None:
    state = _torchvision_vgg19_state()
    path = tmp_path / "vgg19-dcbb9e9d.pth"
    torch.save(state, path)
    net = build_network(name, init_vgg19=str(path))
    for key, tensor in net.encoder.state_dict().items():
        torch.testing.assert_close(tensor, state[key], rtol=0, atol=0)
    convs = net.encoder.conv_layers()
    assert len(convs) == 16
    frozen = [not any(p.requires_grad for p in c.parameters()) for c in convs]
    assert frozen == [True] * 8 + [False] * 8
    others = [p for n, p in net.named_parameters() if not n.startswith("encoder.")]
    assert others and all(p.requires_grad for p in others)
    assert net.config["frozen_convs"] == 8 and net.init_source == str(path)
    rebuilt = build_network(name, **net.config)  # config alone restores the freezing
    assert [not c.weight.requires_grad for c in rebuilt.encoder.conv_layers()] == frozen
    assert all(p.requires_grad for p in build_network(name).parameters())


def test_init_vgg19_refuses_wrong_files(tmp_path) -> None:
    state = _torchvision_vgg19_state()
    state["features.10.weight"] = torch.zeros(256, 64, 3, 3)
    torch.save(state, tmp_path / "bad.pth")
    with pytest.raises(HdrvoError, match="features.10.weight has shape"):
        build_network("ft-cnn", init_vgg19=str(tmp_path / "bad.pth"))
    torch.save({"conv.weight": torch.zeros(1)}, tmp_path / "other.pth")
    with pytest.raises(HdrvoError, match="not a torchvision VGG19"):
        build_network("ft-cnn", init_vgg19=str(tmp_path / "other.pth"))
    with pytest.raises(HdrvoError, match="cannot read VGG19"):
        build_network("ft-cnn", init_vgg19=str(tmp_path / "missing.pth"))


@pytest.mark.parametrize("name", NETWORK_NAMES)
def test_inference_copy_computes_the_same(name: str) -> None:
    """The fused copy (BN folded, sub-pixel upsampling convs) matches the network with
    non-trivial batch-norm statistics, and leaves the original untouched."""
    torch.manual_seed(11)
    net = build_network(name)
    with torch.no_grad():  # a few training-mode passes give BN real running statistics
        for _ in range(2):
            net(torch.rand(2, _channels(name), 48, 64) * 0.5)
    net.eval()
    before = {k: v.clone() for k, v in net.state_dict().items()}
    fast = inference_copy(net)
    x = torch.rand(1, _channels(name), 37, 53)
    with torch.no_grad():
        y, state = net(x)
        y_fast, state_fast = fast(x)
        torch.testing.assert_close(y_fast, y, atol=1e-5, rtol=1e-5)
        if state is not None:
            torch.testing.assert_close(fast(x, state_fast)[0], net(x, state)[0], atol=1e-5,
                                       rtol=1e-5)
    assert all(torch.equal(v, net.state_dict()[k]) for k, v in before.items())
    if name.startswith("small"):
        kinds = {type(m).__name__ for m in fast.modules()}
        assert "BatchNorm2d" not in kinds and "Upsample" not in kinds
        assert "SubPixelUpConv" in kinds


@pytest.mark.parametrize(("cin", "cout", "bias", "size"),
                         [(8, 1, False, (23, 31)), (3, 5, True, (16, 9))])
def test_subpixel_upconv_is_upsample_then_conv(cin, cout, bias, size) -> None:
    torch.manual_seed(12)
    conv = nn.Conv2d(cin, cout, 3, padding=1, bias=bias)
    x = torch.randn(2, cin, *size)
    expected = conv(nn.Upsample(scale_factor=2, mode="nearest")(x))
    torch.testing.assert_close(SubPixelUpConv(conv)(x), expected, atol=1e-5, rtol=1e-5)
