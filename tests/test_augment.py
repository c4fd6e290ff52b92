"""hdrvo augment: layouts, camera conditions, max-gradient references, manifest, resume."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import cv2
import numpy as np
import pytest
from click.testing import CliRunner

from hdrvo_cli.augment import CONDITIONS, apply_condition, build_training_set, find_scenes
from hdrvo_cli.augment.builder import best_variant, parse_counts
from hdrvo_cli.cli import main
from hdrvo_cli.errors import HdrvoError
from hdrvo_cli.gradients import gradient_information
from hdrvo_cli.imageconv import to_float, to_gray

COUNTS = {("pair", "small"): 12, ("pair", "ft"): 2, ("triplet", "small"): 2,
          ("recurrent", "full"): 1, ("recurrent", "small"): 1}


def _write(path: Path, image: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    data = np.rint(np.clip(image, 0, 1) * 255).astype(np.uint8)
    cv2.imwrite(str(path), data if data.ndim == 2 else cv2.cvtColor(data, cv2.COLOR_RGB2BGR))


def _views(poses: int = 3) -> list[np.ndarray]:
    import skimage.data

    base = to_float(skimage.data.astronaut())
    return [cv2.resize(base[40 + 8 * i:340 + 8 * i, 60 + 10 * i:460 + 10 * i], (200, 150),
                       interpolation=cv2.INTER_AREA) for i in range(poses)]


def _generic(root: Path, poses: int = 3) -> Path:
    """Three 'illuminations' of the same views: dim, normal, blown out."""
    for i, view in enumerate(_views(poses)):
        for name, scale in (("dim", 0.15), ("normal", 1.0), ("bright", 3.0)):
            _write(root / name / f"frame_{i:04d}.png", view * scale)
    return root


def _manifest(out: Path) -> list[dict]:
    return [json.loads(line) for line in (out / "manifest.jsonl").read_text().splitlines()]


def test_generic_layout_manifest_is_complete(tmp_path):
    src = _generic(tmp_path / "src")
    out = tmp_path / "out"
    summary = build_training_set(src, out, counts=COUNTS, seed=3)
    entries = _manifest(out)
    assert summary["samples"] == len(entries) == 3 * 12 + 3 * 2 + 3 * 2 + 2 * 1 + 2 * 1
    shapes = {"small": (120, 160), "ft": (160, 256, 3), "full": (150, 200)}
    keys = {"pair": {"input", "reference"}, "triplet": {"reference", "y1", "y2"},
            "recurrent": {"input0", "input1", "reference0", "reference1"}}
    for e in entries:
        assert {"id", "kind", "set", "scene", "pose", "split", "condition", "files",
                "source"} <= set(e)
        assert e["split"] == "train" and e["scene"] == "src"
        assert set(e["files"]) == keys[e["kind"]]
        assert {"gamma", "contrast", "illumination"} <= set(e["condition"])
        for rel in e["files"].values():
            image = cv2.imread(str(out / rel), cv2.IMREAD_UNCHANGED)
            assert image.dtype == np.uint8 and image.shape == shapes[e["set"]]
        for rel in e["source"]["frames"].values():
            assert (src / rel).is_file()
    assert len({e["id"] for e in entries}) == len(entries)
    # the 12 conditions are equally represented among the small pairs
    per = Counter((e["condition"]["gamma"], e["condition"]["contrast"])
                  for e in entries if e["kind"] == "pair" and e["set"] == "small")
    assert set(per) == set(CONDITIONS) and set(per.values()) == {3}
    assert json.loads((out / "summary.json").read_text())["samples"] == len(entries)


def test_reference_is_the_maximum_gradient_variant(tmp_path):
    src = _generic(tmp_path / "src", poses=1)
    out = tmp_path / "out"
    build_training_set(src, out, counts={("pair", "small"): 12}, seed=0)
    entries = _manifest(out)
    ref = to_float(cv2.imread(str(out / entries[0]["files"]["reference"]), 0))

    def score(image):  # the documented rule, recomputed independently
        g = gradient_information(cv2.GaussianBlur(image, (5, 5), 1.0))
        clipped = np.mean((image <= 1 / 255) | (image >= 254 / 255))
        return (clipped <= 0.05, g)

    scene = find_scenes(src)[0]
    candidates = {}
    for name, path in scene.poses[0].items():
        gray = to_gray(to_float(cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB)))
        candidates[name] = cv2.resize(gray, (160, 120), interpolation=cv2.INTER_AREA)
    best = max(score(apply_condition(im, g, c))
               for im in candidates.values() for g, c in [(1.0, 1.0), *CONDITIONS])
    assert entries[0]["condition"]["reference"]["gradient_information"] == pytest.approx(
        best[1], rel=1e-6)
    assert score(ref)[1] == pytest.approx(best[1], rel=0.02)  # after 8-bit rounding
    for e in entries:  # no unclipped input scores above the reference
        image = to_float(cv2.imread(str(out / e["files"]["input"]), 0))
        assert score(image) <= (best[0], best[1] * 1.02)
    edge = np.tile(np.r_[np.full(4, 0.25), np.full(4, 0.75)].astype(np.float32), (8, 1))
    picked = best_variant({"flat": np.full((8, 8), 0.5, np.float32), "edge": edge})
    assert picked["illumination"] == "edge"


def test_reference_avoids_noise_and_clipping():
    """A crushed, noisy variant has more raw gradient energy but is not chosen."""
    rng = np.random.default_rng(0)
    ramp = np.tile(np.linspace(0.2, 0.8, 64, dtype=np.float32), (48, 1))
    clean = ramp + 0.15 * (np.indices((48, 64)).sum(0) % 16 < 8)
    noisy = np.clip(clean * 0.3 + rng.normal(0, 0.08, clean.shape), 0, 1).astype(np.float32)
    assert gradient_information(noisy) > gradient_information(np.clip(clean, 0, 1))
    picked = best_variant({"clean": np.clip(clean, 0, 1).astype(np.float32), "noisy": noisy})
    assert picked["illumination"] == "clean"


def test_recurrent_references_share_brightness(tmp_path):
    out = tmp_path / "out"
    build_training_set(_generic(tmp_path / "src"), out, counts={("recurrent", "full"): 2}, seed=1)
    for e in _manifest(out):
        r0, r1 = (to_float(cv2.imread(str(out / e["files"][k]), 0))
                  for k in ("reference0", "reference1"))
        assert abs(r0.mean() - r1.mean()) < 0.03
        assert e["pose"] + 1 < 3 and 0.79 < e["condition"]["gain1"] < 1.26


def test_determinism_and_resume(tmp_path):
    src = _generic(tmp_path / "coll" / "scene_a")
    _generic(tmp_path / "coll" / "scene_b")
    a, b = tmp_path / "a", tmp_path / "b"
    build_training_set(tmp_path / "coll", a, counts=COUNTS, seed=5)
    full = (a / "manifest.jsonl").read_text()
    # simulate an interruption after the first scene (with a torn half line)
    lines = full.splitlines(keepends=True)
    first = [line for line in lines if '"scene": "scene_a"' in line]
    (b).mkdir()
    (b / "manifest.jsonl").write_text("".join(first) + lines[-1][:40])
    summary = build_training_set(tmp_path / "coll", b, counts=COUNTS, seed=5, resume=True)
    assert (b / "manifest.jsonl").read_text() == full
    assert summary["scenes"] == 2
    with pytest.raises(HdrvoError, match="not empty"):
        build_training_set(tmp_path / "coll", a, counts=COUNTS, seed=5)
    assert src.is_dir()


def test_tsukuba_stack_and_plain_layouts(tmp_path, memorial_dir):
    views = _views(2)
    for light in ("daylight", "flashlight", "fluorescent", "lamps"):
        for i, view in enumerate(views):
            _write(tmp_path / "tsukuba" / "illumination" / light / "left" /
                   f"tsukuba_{light}_L_{i + 1:05d}.png", view * (0.3 + 0.2 * len(light) / 5))
    scene = find_scenes(tmp_path / "tsukuba")[0]
    assert scene.layout == "tsukuba" and len(scene.poses) == 2
    assert scene.illuminations == ["daylight", "flashlight", "fluorescent", "lamps"]
    stack = find_scenes(memorial_dir)[0]
    assert stack.layout == "exposure-stack" and len(stack.poses) == 1
    assert len(stack.illuminations) == 16 and stack.extra["shutter_times"]["memorial0061"] == "32"
    out = tmp_path / "stack"
    build_training_set(memorial_dir, out, counts={("pair", "small"): 12,
                                                  ("triplet", "small"): 2}, seed=0)
    entries = _manifest(out)
    assert Counter(e["kind"] for e in entries) == {"pair": 12, "triplet": 2}
    ref = entries[0]["condition"]["reference"]["illumination"]
    assert ref not in ("memorial0061", "memorial0076")  # neither the longest nor the shortest
    for i, view in enumerate(views):
        _write(tmp_path / "plain" / f"img{i}.png", view)
    plain = find_scenes(tmp_path / "plain")[0]
    assert plain.layout == "plain" and plain.illuminations == ["original"]


def test_bad_layouts_give_one_line_errors(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "empty" / "notes.txt").write_text("no images")
    with pytest.raises(HdrvoError, match="unknown layout"):
        find_scenes(tmp_path / "empty")
    src = _generic(tmp_path / "bad", poses=2)
    (src / "dim" / "frame_0001.png").rename(src / "dim" / "frame_0009.png")
    with pytest.raises(HdrvoError, match="inconsistent layout"):
        find_scenes(src)
    with pytest.raises(HdrvoError, match="KIND:SET=N"):
        parse_counts("pairs-small-3")
    runner = CliRunner()
    for args in (["augment", str(tmp_path / "empty"), str(tmp_path / "o1")],
                 ["augment", str(src), str(tmp_path / "o2")],
                 ["augment", str(tmp_path / "nope"), str(tmp_path / "o3")]):
        result = runner.invoke(main, args)
        assert result.exit_code == 2 and result.output.startswith("hdrvo: error:")
        assert result.output.count("\n") == 1 and "Traceback" not in result.output


def test_split_comes_from_synth_metadata(tmp_path):
    src = _generic(tmp_path / "coll" / "test_00000", poses=2)
    (src / "synth.json").write_text(json.dumps({"split": "test"}))
    _generic(tmp_path / "coll" / "train_00000", poses=2)
    (tmp_path / "coll" / "train_00000" / "synth.json").write_text(json.dumps({"split": "train"}))
    # a scene still rendering (no synth.json) is left out of a synth collection
    _generic(tmp_path / "coll" / "train_00001", poses=2)
    out = tmp_path / "out"
    build_training_set(tmp_path / "coll", out, counts={("pair", "small"): 1}, seed=0)
    split = {e["scene"]: e["split"] for e in _manifest(out)}
    assert split == {"test_00000": "test", "train_00000": "train"}
