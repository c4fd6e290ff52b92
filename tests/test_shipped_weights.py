"""The weights shipped in models/: they load, match their model cards, and enhance real frames."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hdrvo_cli.degrade import degrade_image
from hdrvo_cli.enhancers.registry import create_enhancer
from hdrvo_cli.frames import open_source
from hdrvo_cli.gradients import gradient_information
from hdrvo_cli.nets import build_network
from hdrvo_cli.nets.weights import load_network, weights_path

NAMES = ("small-cnn", "small-lstm", "ft-cnn", "ft-lstm")


@pytest.mark.parametrize("name", NAMES)
def test_weights_match_their_card(name):
    import torch

    path = weights_path(name)
    assert path.is_file(), f"{path} is not shipped"
    payload = torch.load(path, map_location="cpu", weights_only=True)
    card = payload["card"]
    assert json.loads(payload["card_json"]) == card
    assert card["architecture"] == name
    model, loaded_card = load_network(name)
    assert loaded_card == card
    assert model.recurrent == card["recurrent"] == (name in ("small-lstm", "ft-lstm"))
    fresh = build_network(name, **card["config"]).state_dict()
    assert {k: v.shape for k, v in fresh.items()} == {
        k: v.shape for k, v in model.state_dict().items()}
    # the card records how it was trained and how it scored on held-out scenes
    assert card["stages"] and all(s["steps"] > 0 for s in card["stages"])
    assert card["training_data"]["manifest"].endswith(".jsonl")
    assert 0 < card["validation"]["val_ssim"] <= 1
    assert card["validation"]["scenes"]


@pytest.mark.parametrize("name", NAMES)
def test_weights_brighten_a_dark_euroc_frame(name, euroc_dir):
    frame = next(iter(open_source(euroc_dir))).image
    dark = degrade_image(frame, "dark", count=1)
    enhancer = create_enhancer(name)
    out = enhancer(dark)
    assert out.shape == frame.shape and out.dtype == np.float32
    assert 0.0 <= out.min() and out.max() <= 1.0
    # every shipped network lifts a 3-stop-underexposed frame
    assert out.mean() > 1.1 * dark.mean()
    if name.startswith("small-"):
        # the small ones (trained properly) also more than double brightness and gradients;
        # the ft-* weights are barely trained from scratch (see models/README.md) and do not
        assert out.mean() > 2 * dark.mean()
        assert gradient_information(out) > 2 * gradient_information(dark)
