"""Test sequences with ground truth for the paper's nine lighting conditions.

Every sequence is rendered from held-out scenes (split "test": own seeds, own textures) in
the DSO/TUM-monoVO layout plus TUM ground truth::

    OUT/<condition>/images/000000.png  8-bit gray frames
    OUT/<condition>/times.txt          "id t_seconds exposure_ms" (exposure = time x gain)
    OUT/<condition>/camera.txt         DSO pinhole calibration (no distortion)
    OUT/<condition>/groundtruth.txt    TUM "t tx ty tz qx qy qz qw", camera-to-world
    OUT/<condition>/synth.json         scene, light schedule, camera per frame, timings

The eight conditions of the main room share one trajectory and one set of per-light layers
(three ceiling lamps, a window and a bright bulb, all on the wall the camera faces), so they
differ only in lighting and exposure; ``low-texture`` is a second, untextured room. Layers
are cached (float16) under ``OUT/.layers`` so an interrupted run resumes frame by frame.
"""

from __future__ import annotations

import shutil
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..errors import HdrvoError
from ..frames.atomic import atomic_write
from ..progress import progress_bar
from ..vo.calib import Intrinsics
from .camera import AutoExposure, Camera
from .pngio import write_json, write_png
from .render import LayerRenderer, combine_layers, require_mitsuba
from .scene import camera_region, random_scene, wall_frame
from .sets import scene_rng
from .trajectory import handheld_path, to_tum_line

CONDITIONS = ("1-light", "2-lights", "3-lights", "switch", "hdr1", "hdr2", "overexposed",
              "bright-switch", "low-texture")
MAIN_LIGHTS = ("ceiling", "ceiling", "ceiling", "window", "bulb")
C0, C1, C2, WINDOW, BULB = "ceiling0", "ceiling1", "ceiling2", "window3", "bulb4"
# the one camera of all test sequences (like the paper's single sensor)
TEST_CAMERA = Camera(full_well=10000.0, read_noise=4.0, response="sigmoid", response_gamma=2.2,
                     response_contrast=3.0, vignetting=0.3)


def _phases(n: int, cuts: tuple[float, ...], states: list[dict]) -> list[dict]:
    """Per-frame weights: ``states[k]`` holds from frame cuts[k-1]*n to cuts[k]*n."""
    edges = [0, *(int(c * n) for c in cuts), n]
    return [states[k] for k in range(len(states)) for _ in range(edges[k + 1] - edges[k])]


def schedule(condition: str, n: int) -> tuple[list[dict], dict]:
    """(per-frame light weights, exposure settings) of ``condition`` over ``n`` frames."""
    auto = {"mode": "auto", "target": 0.45, "speed": 0.3, "delay": 2}
    if condition == "1-light":
        return [{C0: 0.25}] * n, auto
    if condition == "2-lights":
        return [{C0: 0.4, C1: 0.4}] * n, auto
    if condition in ("3-lights", "overexposed"):
        exposure = auto if condition == "3-lights" else {"mode": "fixed", "bias_stops": 2.5}
        return [{C0: 1.0, C1: 1.0, C2: 1.0}] * n, exposure
    if condition == "switch":
        on, off = {C0: 0.3, C1: 1.0, C2: 1.0}, {C0: 0.3}
        return _phases(n, (0.2, 0.4, 0.6, 0.8), [on, off, {C0: 0.3, C1: 1.0}, off, on]), auto
    if condition == "hdr1":
        return [{WINDOW: 1.0, C0: 0.5}] * n, auto
    if condition == "hdr2":
        return [{BULB: 1.0, C0: 0.3, C1: 0.3}] * n, auto
    if condition == "bright-switch":
        dim = {C0: 0.6, C1: 0.6}
        states = [dim, {**dim, WINDOW: 1.5}, dim, {**dim, WINDOW: 1.5, BULB: 1.0}]
        return _phases(n, (0.25, 0.5, 0.75), states), auto
    if condition == "low-texture":
        return [{C0: 0.8, C1: 0.8}] * n, auto
    raise HdrvoError(f"unknown test condition {condition!r}; use one of {CONDITIONS}")


def test_rooms(seed: int) -> dict[str, dict]:
    """The two held-out rooms: ``main`` (textured, 5 lights on/facing wall_n), ``low``."""
    main = random_scene(scene_rng(seed, "test", 0), "test", lights=MAIN_LIGHTS,
                        scene_id="test-main")
    w, h, d = main["room"]
    centre, normal, up, _ = wall_frame("wall_n", main["room"])
    window = next(light for light in main["lights"] if light["name"] == WINDOW)
    window.update(wall="wall_n", normal=normal.tolist(), up=up.tolist(),
                  center=[-w / 6, 1.6, float(centre[2] + 0.01)])
    bulb = next(light for light in main["lights"] if light["name"] == BULB)
    bulb["center"] = [w / 6, 1.5, float(centre[2] + 0.6)]
    # the wall the camera faces gets a high-contrast held-out photo, so VO has texture
    main["surfaces"]["wall_n"].update(texture={"kind": "photo", "name": "brick"},
                                      tiles=[3.0, 1.5])
    low = random_scene(scene_rng(seed, "test", 1), "test", textured=False,
                       lights=("ceiling", "ceiling"), scene_id="test-low-texture")
    return {"main": main, "low": low}


def _path(spec: dict, seed: int, n: int, code: int) -> np.ndarray:
    rng = scene_rng(seed, "test", code, 7)
    low, high = camera_region(spec["room"])
    high[2] = max(low[2] + 0.5, min(high[2], low[2] + 1.5))  # 1.3-2.8 m from the wall
    target = wall_frame("wall_n", spec["room"])[0] + np.array([0.0, -0.2, 0.0])
    cycles = max(1.0, n / 200)  # about one slow sweep per 200 frames
    return handheld_path(rng, n, low, high, target, sweep=0.7, cycles=cycles,
                         target_sweep=1.2)


def _render_layers(renderer: LayerRenderer, poses, cache: Path, seed: int, bar, task) -> int:
    """Render (or find cached) layers of every pose into ``cache/<frame>.npz``; returns the
    number of frames rendered now."""
    cache.mkdir(parents=True, exist_ok=True)
    rendered = 0
    for i, pose in enumerate(poses):
        path = cache / f"{i:06d}.npz"
        if not path.exists():
            layers = renderer.render_layers(pose, seed=seed * 100003 + i)
            tmp = cache / f".{i:06d}.tmp.npz"
            np.savez(tmp, **{k: v.astype(np.float16) for k, v in layers.items()})
            tmp.replace(path)
            rendered += 1
        bar.advance(task)
    return rendered


def _expose(cache: Path, n: int, weights: list[dict], exposure: dict, rng) -> tuple[list, list]:
    camera = TEST_CAMERA
    ae = AutoExposure(target=exposure.get("target", 0.45), speed=exposure.get("speed", 0.3),
                      delay=exposure.get("delay", 2))
    frames, cameras = [], []
    for i in range(n):
        with np.load(cache / f"{i:06d}.npz") as data:
            radiance = combine_layers({k: data[k].astype(np.float32) for k in data.files},
                                      weights[i])
        if i == 0:
            camera = ae.converge(camera, radiance)
            if exposure["mode"] == "fixed":
                camera = replace(camera, exposure_time=camera.exposure_time
                                 * 2.0 ** exposure["bias_stops"])
        frame = camera.capture(radiance, rng)
        frames.append(frame)
        cameras.append({"exposure_time": camera.exposure_time, "gain": camera.gain})
        if exposure["mode"] == "auto":
            camera = ae.update(camera, frame)
    return frames, cameras


def _write_sequence(folder: Path, frames, cameras, poses, fps: float,
                    intrinsics: Intrinsics, meta: dict) -> None:
    images = folder / "images"
    images.mkdir(parents=True, exist_ok=True)
    for i, frame in enumerate(frames):
        write_png(images / f"{i:06d}.png", frame)
    times = [i / fps for i in range(len(frames))]
    atomic_write(folder / "times.txt", "".join(
        f"{i} {t:.6f} {1000 * c['exposure_time'] * c['gain']:.6f}\n"
        for i, (t, c) in enumerate(zip(times, cameras, strict=True))).encode())
    atomic_write(folder / "camera.txt", intrinsics.dso_camera_txt().encode())
    lines = [to_tum_line(t, p) for t, p in zip(times, poses, strict=True)]
    atomic_write(folder / "groundtruth.txt", ("# t tx ty tz qx qy qz qw (camera-to-world)\n"
                                              + "".join(line + "\n" for line in lines)).encode())
    write_json(folder / "synth.json", {**meta, "cameras": cameras})


def render_test_sequences(
    out: Path, *, conditions: tuple[str, ...] = CONDITIONS, frames: int = 300,
    width: int = 752, height: int = 480, spp: int = 8, fov: float = 75.0, fps: float = 30.0,
    seed: int = 0, variant: str = "llvm_ad_mono", keep_layers: bool = False,
    overwrite: bool = False, resume: bool = False,
) -> dict:
    """Render the test sequences of ``conditions`` under ``out``; returns a timing summary."""
    unknown = set(conditions) - set(CONDITIONS)
    if unknown:
        raise HdrvoError(f"unknown test condition(s) {sorted(unknown)}; use {CONDITIONS}")
    if frames < 10:
        raise HdrvoError("a test sequence needs at least 10 frames")
    require_mitsuba(variant)
    out = Path(out)
    if out.exists() and any(out.iterdir()) and not (overwrite or resume):
        raise HdrvoError(f"{out} is not empty (use --resume to continue or --overwrite)")
    rooms = test_rooms(seed)
    groups = {"main": [c for c in conditions if c != "low-texture"],
              "low": [c for c in conditions if c == "low-texture"]}
    timings = {}
    for code, (room, members) in enumerate(groups.items()):
        todo = [c for c in members if overwrite or not (out / c / "synth.json").exists()]
        if not todo:
            continue
        spec = rooms[room]
        poses = _path(spec, seed, frames, code)
        renderer = LayerRenderer(spec, width=width, height=height, fov=fov, spp=spp,
                                 variant=variant, sampler="multijitter")
        cache = out / ".layers" / f"{room}-{width}x{height}-{frames}-spp{spp}"
        t0 = time.perf_counter()
        with progress_bar(unit="frames/s") as bar:
            task = bar.add_task(f"render {room} room", total=frames)
            rendered = _render_layers(renderer, poses, cache, seed, bar, task)
        seconds = time.perf_counter() - t0
        per_frame = seconds / rendered if rendered else None
        fx, fy, cx, cy = renderer.intrinsics()
        intrinsics = Intrinsics(fx, fy, cx, cy, (), (width, height), "hdrvo synth")
        for condition in todo:
            weights, exposure = schedule(condition, frames)
            rng = scene_rng(seed, "test", 100 + CONDITIONS.index(condition))
            images, cameras = _expose(cache, frames, weights, exposure, rng)
            meta = {"kind": "test-sequence", "condition": condition, "split": "test",
                    "seed": seed, "scene": spec["id"], "frames": frames, "fps": fps,
                    "width": width, "height": height,
                    "intrinsics": {"fx": fx, "fy": fy, "cx": cx, "cy": cy},
                    "render": {"variant": renderer.variant, "integrator": "path", "max_depth": 3,
                               "sampler": "multijitter",
                               "spp": spp, "fov": fov, "layers": len(renderer.lights),
                               "frames_rendered": rendered, "seconds": seconds,
                               "seconds_per_frame": per_frame},
                    "camera": TEST_CAMERA.to_dict(), "exposure": exposure,
                    "weights": weights, "spec": spec}
            _write_sequence(out / condition, images, cameras, poses, fps, intrinsics, meta)
        timings[room] = {"frames": frames, "frames_rendered": rendered,
                         "layers_per_frame": len(renderer.lights), "render_seconds": seconds,
                         "seconds_per_frame": per_frame}
        if not keep_layers:
            shutil.rmtree(cache)
            if not any(cache.parent.iterdir()):
                cache.parent.rmdir()
    return {"out": str(out), "conditions": list(conditions), "timings": timings}
