"""Illumination sets for training: per pose, the same view under several lighting setups.

Output (the generic layout ``hdrvo augment`` reads), per scene::

    OUT/train_00000/illum_00/frame_000000.png  8-bit RGB, one folder per lighting setup
    OUT/train_00000/illum_01/frame_000000.png  ... identically named frames along a path
    OUT/train_00000/synth.json                 scene spec, poses, setups, camera per frame

Each setup is a weighted sum of the per-light layers plus its own camera (response, noise,
vignetting) with either auto-exposure (with lag) or a fixed, deliberately wrong exposure.
``clean`` sets instead give every setup a settled auto-exposure and the sensor's noise-free
expectation: well-exposed frames for tone-net, whose training captures them anew.
``synth.json`` is written last, so a scene with it is complete (``resume`` skips it).
"""

from __future__ import annotations

import shutil
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..errors import HdrvoError
from ..progress import progress_bar
from .camera import AutoExposure, Camera, random_camera
from .pngio import write_json, write_png
from .render import LayerRenderer, combine_layers, require_mitsuba
from .scene import camera_region, random_scene
from .trajectory import handheld_path

SPLIT_CODE = {"train": 0, "test": 1}  # seeds of the two splits never coincide
METADATA = "synth.json"


def scene_rng(seed: int, split: str, index: int, *extra: int) -> np.random.Generator:
    """The generator of scene ``index`` of ``split`` (disjoint streams per split)."""
    return np.random.default_rng([seed, SPLIT_CODE[split], index, *extra])


def random_setup(rng: np.random.Generator, lights: list[str]) -> dict:
    """A lighting setup: per-light RGB weights (some lights off) and an exposure strategy."""
    on = [name for name in lights if rng.random() < 0.6] or [str(rng.choice(lights))]
    weights = {}
    for name in on:
        scale = float(np.exp(rng.normal(0.0, 0.6)))
        tint = np.clip(1.0 + rng.normal(0.0, 0.08, 3), 0.7, 1.3)
        weights[name] = [float(v) for v in scale * tint]
    if rng.random() < 0.5:
        exposure = {"mode": "auto", "speed": float(rng.uniform(0.25, 0.8)),
                    "delay": int(rng.integers(0, 3)), "target": float(rng.uniform(0.35, 0.55))}
    else:  # fixed exposure, off from the metered one by -3..+3 stops
        exposure = {"mode": "fixed", "bias_stops": float(rng.uniform(-3.0, 3.0))}
    return {"weights": weights, "exposure": exposure}


def _expose_sequence(radiances, setup: dict, camera: Camera, rng) -> tuple[list, list]:
    """Frames and per-frame cameras for one setup along the path (``rng`` None: noise-free
    frames; a ``settled`` exposure meters each frame on its own and does not lag)."""
    exp = setup["exposure"]
    ae = AutoExposure(target=exp.get("target", 0.45), speed=exp.get("speed", 0.5),
                      delay=exp.get("delay", 0))
    camera = ae.converge(camera, radiances[0])
    if exp["mode"] == "fixed":
        camera = replace(camera, exposure_time=camera.exposure_time * 2.0 ** exp["bias_stops"])
    frames, cameras = [], []
    for radiance in radiances:
        if exp["mode"] == "settled":
            camera = ae.converge(camera, radiance)
        frame = camera.capture(radiance, rng)
        frames.append(frame)
        cameras.append(camera.to_dict())
        if exp["mode"] == "auto":
            camera = ae.update(camera, frame)
    return frames, cameras


def render_scene_set(
    folder: Path, index: int, *, seed: int, split: str, poses: int, setups: int,
    width: int, height: int, spp: int, fov: float, variant: str, clean: bool = False,
) -> dict:
    """Render one scene's illumination set into ``folder``; returns its metadata (``clean``:
    see the module doc; the scene, path and lights are those of the same set without it)."""
    rng = scene_rng(seed, split, index)
    spec = random_scene(rng, split, scene_id=folder.name)
    low, high = camera_region(spec["room"])
    target = np.array([rng.uniform(-1, 1) * spec["room"][0] / 2, rng.uniform(0.5, 1.8),
                       rng.uniform(-1, 1) * spec["room"][2] / 2])
    if np.linalg.norm(target - (low + high) / 2) < 1.5:  # look across the room, not at our feet
        target[2] = -spec["room"][2] / 2 if target[2] <= 0 else spec["room"][2] / 2
    path = handheld_path(rng, poses, low, high, target, sweep=0.35, cycles=0.4,
                         target_sweep=0.6)
    renderer = LayerRenderer(spec, width=width, height=height, fov=fov, spp=spp, variant=variant)
    t0 = time.perf_counter()
    layers = [renderer.render_layers(pose, seed=int(rng.integers(2**31))) for pose in path]
    render_s = time.perf_counter() - t0
    setup_specs = []
    for k in range(setups):
        setup = random_setup(rng, renderer.lights)
        if clean:
            setup["exposure"] = {"mode": "settled", "target": setup["exposure"].get("target", 0.45)}
        radiances = [combine_layers(frame_layers, setup["weights"]) for frame_layers in layers]
        camera = random_camera(rng)
        noise = None if clean else scene_rng(seed, split, index, k)
        frames, cameras = _expose_sequence(radiances, setup, camera, noise)
        sub = folder / f"illum_{k:02d}"
        sub.mkdir(parents=True, exist_ok=True)
        for i, frame in enumerate(frames):
            write_png(sub / f"frame_{i:06d}.png", frame)
        setup_specs.append({**setup, "name": sub.name, "cameras": cameras})
    fx, fy, cx, cy = renderer.intrinsics()
    return {
        "kind": "illumination-set", "scene": spec["id"], "split": split, "seed": seed,
        "index": index, "width": width, "height": height, "clean": clean,
        "intrinsics": {"fx": fx, "fy": fy, "cx": cx, "cy": cy},
        "render": {"variant": renderer.variant, "integrator": "path", "max_depth": 3, "spp": spp,
                   "fov": fov, "seconds": render_s, "layers": len(path) * len(renderer.lights),
                   "seconds_per_layer": render_s / max(1, len(path) * len(renderer.lights))},
        "poses": [p.tolist() for p in path], "setups": setup_specs, "spec": spec,
    }


def render_illumination_sets(
    out: Path, *, scenes: int, poses: int = 8, setups: int = 5, width: int = 376,
    height: int = 240, spp: int = 16, fov: float = 75.0, seed: int = 0, split: str = "train",
    first: int = 0, variant: str = "llvm_ad_rgb", clean: bool = False, overwrite: bool = False,
    resume: bool = False,
) -> dict:
    """Render ``scenes`` illumination sets (scene indices ``first`` ..) under ``out``
    (``clean``: settled exposures, no sensor noise; see the module doc).

    Returns a summary: scenes rendered/skipped, frames written, render seconds per layer.
    ``split`` "test" draws scenes and textures from the held-out pool (never in training).
    """
    if split not in SPLIT_CODE:
        raise HdrvoError(f"split must be 'train' or 'test', not {split!r}")
    if scenes < 1 or poses < 2 or setups < 2:
        raise HdrvoError("need at least 1 scene, 2 poses and 2 setups per scene")
    require_mitsuba(variant)  # fail in one line before any output exists
    out = Path(out)
    if out.exists() and any(out.iterdir()) and not (overwrite or resume):
        raise HdrvoError(f"{out} is not empty (use --resume to continue or --overwrite)")
    out.mkdir(parents=True, exist_ok=True)
    done = skipped = layers = 0
    seconds = 0.0
    with progress_bar(unit="scenes/s") as bar:
        task = bar.add_task("synth sets", total=scenes)
        for index in range(first, first + scenes):
            folder = out / f"{split}_{index:05d}"
            if (folder / METADATA).exists() and resume:
                skipped += 1
                bar.advance(task)
                continue
            if folder.exists():
                shutil.rmtree(folder)
            folder.mkdir()
            meta = render_scene_set(folder, index, seed=seed, split=split, poses=poses,
                                    setups=setups, width=width, height=height, spp=spp,
                                    fov=fov, variant=variant, clean=clean)
            write_json(folder / METADATA, meta)
            done += 1
            layers += meta["render"]["layers"]
            seconds += meta["render"]["seconds"]
            bar.advance(task)
    return {"out": str(out), "scenes_rendered": done, "scenes_skipped": skipped,
            "frames": done * poses * setups, "layers": layers,
            "seconds_per_layer": seconds / layers if layers else None}
