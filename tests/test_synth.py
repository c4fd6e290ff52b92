"""Synthetic scenes: textures, scene specs, trajectories, Mitsuba layers, illumination sets."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest
from click.testing import CliRunner

from hdrvo_cli.cli import main
from hdrvo_cli.errors import HdrvoError
from hdrvo_cli.synth.scene import random_scene
from hdrvo_cli.synth.textures import PHOTOS, PROCEDURAL, make_texture, random_texture
from hdrvo_cli.synth.trajectory import handheld_path, look_at, rotation_to_quaternion


def _mitsuba():
    """Mitsuba as ``hdrvo synth`` gets it: llvm_ad_rgb, or scalar_rgb where LLVM cannot render
    (probed in a subprocess, so rendering here cannot abort the test run)."""
    try:
        from hdrvo_cli.synth.render import require_mitsuba

        mi = require_mitsuba("llvm_ad_rgb")
        mi.render(mi.load_dict({"type": "scene", "integrator": {"type": "path"}, "sensor": {
            "type": "perspective", "film": {"type": "hdrfilm", "width": 4, "height": 4}}}))
    except Exception as exc:  # missing package, or no variant renders
        pytest.skip(f"mitsuba cannot render here: {exc}")
    return mi


def test_textures_load_offline_and_splits_are_disjoint():
    assert not set(PHOTOS["train"]) & set(PHOTOS["test"])
    for name in PHOTOS["train"] + PHOTOS["test"]:
        tex = make_texture({"kind": "photo", "name": name})
        assert tex.ndim == 3 and tex.shape[2] == 3 and tex.dtype == np.float32
        assert 0 <= tex.min() and tex.max() <= 1 and max(tex.shape[:2]) <= 256
    for kind in PROCEDURAL:
        a, b = make_texture({"kind": kind, "seed": 3}), make_texture({"kind": kind, "seed": 3})
        assert np.array_equal(a, b) and a.std() > 0.01
    rng = np.random.default_rng(0)
    test_specs = [random_texture(rng, "test") for _ in range(200)]
    assert all(s["name"] in PHOTOS["test"] for s in test_specs if s["kind"] == "photo")
    assert all(s["seed"] >= 2**30 for s in test_specs if s["kind"] != "photo")


def test_scene_specs_are_deterministic_and_respect_the_split():
    a = random_scene(np.random.default_rng(7), "train")
    b = random_scene(np.random.default_rng(7), "train")
    assert json.dumps(a) == json.dumps(b)
    names = [light["name"] for light in a["lights"]]
    assert len(names) == len(set(names)) >= 2
    test = random_scene(np.random.default_rng(7), "test")
    textures = [s["texture"] for s in (*test["surfaces"].values(), *test["objects"])]
    assert all(t["name"] in PHOTOS["test"] for t in textures if t["kind"] == "photo")


def test_trajectory_translates_smoothly_with_orthonormal_poses():
    rng = np.random.default_rng(1)
    poses = handheld_path(rng, 120, np.array([-1, 1, -1.0]), np.array([1, 1.6, 1.0]),
                          np.array([0, 1.2, -3.0]))
    assert poses.shape == (120, 4, 4)
    for pose in poses[::10]:
        assert np.allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-9)
        assert np.linalg.det(pose[:3, :3]) == pytest.approx(1.0)
    steps = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)
    assert np.ptp(poses[:, :3, 3], axis=0).max() > 0.3  # real translation for VO init
    assert steps.max() < 0.1  # smooth: no jumps between frames
    q = rotation_to_quaternion(poses[5, :3, :3])
    x, y, z, w = q
    rot = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                    [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                    [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])
    assert np.allclose(rot, poses[5, :3, :3], atol=1e-9)


def _test_room():
    spec = random_scene(np.random.default_rng(2), "train", textured=False,
                        lights=("ceiling", "bulb"), scene_id="unit")
    spec["objects"] = []
    spec["lights"][1]["center"] = [0.5, 1.7, -1.5]
    spec["lights"][1]["radius"] = 0.05
    return spec


def test_layers_sum_to_the_all_lights_render_and_project_correctly():
    _mitsuba()
    from hdrvo_cli.synth.render import LayerRenderer, combine_layers

    renderer = LayerRenderer(_test_room(), width=64, height=48, spp=128)
    pose = look_at([0, 1.5, 0], [0, 1.5, -2])
    layers = renderer.render_layers(pose, seed=1)
    assert set(layers) == {"ceiling0", "bulb1"}
    assert all(layer.shape == (48, 64, 3) and layer.min() >= 0 for layer in layers.values())
    total = renderer.render(pose, ("ceiling0", "bulb1"), seed=9)
    summed = combine_layers(layers, {"ceiling0": 1.0, "bulb1": 1.0})
    lit = total.mean(axis=2) < np.percentile(total.mean(axis=2), 98)  # leave the bulb out
    assert summed[lit].mean() == pytest.approx(total[lit].mean(), rel=0.05)
    assert np.abs(summed - total)[lit].mean() < 0.25 * total[lit].mean()  # per-pixel MC noise
    # deterministic for a seed
    assert np.array_equal(renderer.render(pose, ("bulb1",), seed=3),
                          renderer.render(pose, ("bulb1",), seed=3))
    # the bulb appears where the pinhole intrinsics project its centre (pose convention)
    bulb = layers["bulb1"].mean(axis=2)
    ys, xs = np.nonzero(bulb > 0.5 * bulb.max())
    fx, fy, cx, cy = renderer.intrinsics()
    cam = pose[:3, :3].T @ (np.array([0.5, 1.7, -1.5]) - pose[:3, 3])
    assert xs.mean() == pytest.approx(fx * cam[0] / cam[2] + cx, abs=1.0)
    assert ys.mean() == pytest.approx(fy * cam[1] / cam[2] + cy, abs=1.0)


def test_illumination_sets_cli_tiny_render_resume_and_determinism(tmp_path):
    _mitsuba()
    args = ["synth", "sets", "--scenes", "1", "--poses", "3", "--setups", "2",
            "--size", "64x48", "--spp", "2", "--seed", "4"]
    runner = CliRunner()
    for name in ("a", "b"):
        result = runner.invoke(main, [*args[:2], str(tmp_path / name), *args[2:]])
        assert result.exit_code == 0, result.output
    scene = tmp_path / "a" / "train_00000"
    meta = json.loads((scene / "synth.json").read_text())
    assert meta["split"] == "train" and len(meta["poses"]) == 3 and len(meta["setups"]) == 2
    assert all(len(s["cameras"]) == 3 and "exposure_time" in s["cameras"][0]
               for s in meta["setups"])
    for k in range(2):
        for i in range(3):
            rel = f"train_00000/illum_{k:02d}/frame_{i:06d}.png"
            assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes()
    again = runner.invoke(main, [*args[:2], str(tmp_path / "a"), *args[2:], "--resume"])
    assert again.exit_code == 0 and '"scenes_skipped": 1' in again.output
    refused = runner.invoke(main, [*args[:2], str(tmp_path / "a"), *args[2:]])
    assert refused.exit_code == 2 and "not empty" in refused.output


def test_synth_without_mitsuba_is_one_clear_line(tmp_path, monkeypatch):
    monkeypatch.setitem(sys.modules, "mitsuba", None)  # import mitsuba now raises ImportError
    from hdrvo_cli.synth.render import require_mitsuba

    with pytest.raises(HdrvoError, match="needs Mitsuba 3"):
        require_mitsuba("llvm_ad_rgb")
    result = CliRunner().invoke(main, ["synth", "sets", str(tmp_path / "o"), "--size", "8x8"])
    assert result.exit_code == 2
    assert result.output.count("\n") == 1 and "hdrvo: error:" in result.output


def test_llvm_probe_survives_a_crashing_backend_and_names_the_fix(monkeypatch):
    from hdrvo_cli.synth import render

    monkeypatch.setattr(render, "_LLVM_PROBE", "import os; print('15.0.6', flush=True); os.abort()")
    problem = render.llvm_problem.__wrapped__()
    assert problem.startswith("Mitsuba's LLVM backend crashes with libLLVM 15.0.6")
    assert "apt-get install libllvm19" in problem and "DRJIT_LIBLLVM_PATH" in problem
    monkeypatch.setattr(render, "_LLVM_PROBE", "pass")
    assert render.llvm_problem.__wrapped__() is None


def test_llvm_variants_fall_back_to_scalar_with_one_warning(monkeypatch, caplog):
    from hdrvo_cli.synth import render

    available = ("scalar_rgb", "scalar_spectral", "llvm_ad_rgb", "llvm_ad_mono",
                 "llvm_ad_spectral")
    monkeypatch.setattr(render, "llvm_problem", lambda: "LLVM is broken here")
    fallback = render._usable_variant.__wrapped__
    with caplog.at_level("WARNING", logger="hdrvo"):
        assert fallback("llvm_ad_mono", available) == "scalar_rgb"
        assert fallback("llvm_ad_spectral", available) == "scalar_spectral"
        assert fallback("cuda_ad_rgb", available) == "cuda_ad_rgb"  # not LLVM: untouched
    assert [r.getMessage() for r in caplog.records] == [
        "LLVM is broken here; rendering with scalar_rgb instead (2-3x slower)",
        "LLVM is broken here; rendering with scalar_spectral instead (2-3x slower)"]


def test_test_sequences_layout_ground_truth_and_held_out_split(tmp_path):
    _mitsuba()
    from hdrvo_cli.synth.sequences import schedule, test_rooms
    from hdrvo_cli.vo.calib import _read_dso

    result = CliRunner().invoke(main, [
        "synth", "sequences", str(tmp_path / "seq"), "--conditions", "switch,low-texture",
        "--frames", "12", "--size", "48x32", "--spp", "1"])
    assert result.exit_code == 0, result.output
    for condition in ("switch", "low-texture"):
        folder = tmp_path / "seq" / condition
        images = sorted((folder / "images").iterdir())
        times = (folder / "times.txt").read_text().splitlines()
        gt = [ln for ln in (folder / "groundtruth.txt").read_text().splitlines()
              if not ln.startswith("#")]
        assert len(images) == len(times) == len(gt) == 12
        assert all(len(line.split()) == 3 for line in times)
        assert all(len(line.split()) == 8 for line in gt)
        assert cv2_shape(images[0]) == (32, 48)
        calib = _read_dso(folder / "camera.txt")
        assert calib.size == (48, 32) and calib.fx > 0
        meta = json.loads((folder / "synth.json").read_text())
        assert meta["split"] == "test" and len(meta["cameras"]) == 12
    assert not (tmp_path / "seq" / ".layers").exists()  # cache removed after success
    weights, _ = schedule("switch", 100)
    assert len({tuple(sorted(w)) for w in weights}) >= 2  # lights really toggle
    rooms = test_rooms(0)
    for spec in rooms.values():
        textures = [s["texture"] for s in (*spec["surfaces"].values(), *spec["objects"])]
        assert all(t["name"] in PHOTOS["test"] for t in textures if t["kind"] == "photo")
        assert all(t["seed"] >= 2**30 for t in textures if t["kind"] in PROCEDURAL)


def cv2_shape(path):
    import cv2

    return cv2.imread(str(path), cv2.IMREAD_UNCHANGED).shape


def test_clean_illumination_sets_are_settled_setups_of_the_same_rooms(tmp_path):
    _mitsuba()
    args = ["--scenes", "1", "--poses", "2", "--setups", "2", "--size", "64x48", "--spp", "2",
            "--seed", "4"]
    runner = CliRunner()
    for name, extra in (("noisy", []), ("clean", ["--clean"])):
        result = runner.invoke(main, ["synth", "sets", str(tmp_path / name), *args, *extra])
        assert result.exit_code == 0, result.output
    noisy, clean = (json.loads((tmp_path / name / "train_00000" / "synth.json").read_text())
                    for name in ("noisy", "clean"))
    assert clean["clean"] and not noisy["clean"]
    assert clean["spec"] == noisy["spec"] and clean["poses"] == noisy["poses"]
    assert all(s["exposure"]["mode"] == "settled" for s in clean["setups"])
    assert [s["weights"] for s in clean["setups"]] == [s["weights"] for s in noisy["setups"]]


def test_settled_exposure_meters_each_frame_and_clean_capture_has_no_noise():
    from hdrvo_cli.synth.camera import random_camera
    from hdrvo_cli.synth.sets import _expose_sequence

    rng = np.random.default_rng(3)
    scene = rng.uniform(0.2, 1.0, (48, 64)).astype(np.float32)
    radiances = [scene, 8.0 * scene]  # the light comes up 3 stops between the two frames
    setup = {"exposure": {"mode": "settled", "target": 0.45}}
    camera = random_camera(np.random.default_rng(5))
    frames, cameras = _expose_sequence(radiances, setup, camera, None)
    # noise-free and exposed for itself: the brighter frame comes out as the first one did
    assert np.abs(frames[1] - frames[0]).max() <= 2.0 / 255
    assert cameras[1]["exposure_time"] * cameras[1]["gain"] == pytest.approx(
        cameras[0]["exposure_time"] * cameras[0]["gain"] / 8.0, rel=0.02)
    again, _ = _expose_sequence(radiances, setup, camera, None)
    assert all(np.array_equal(a, b) for a, b in zip(frames, again, strict=True))
    noisy, _ = _expose_sequence(radiances, setup, camera, np.random.default_rng(0))
    assert not np.array_equal(noisy[0], frames[0])
