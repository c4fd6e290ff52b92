"""Layouts ``hdrvo augment`` reads, each turned into scenes of poses x illuminations.

- New Tsukuba: ``SRC/illumination/{daylight,flashlight,fluorescent,lamps}/left/*.png``
  (frames matched by their trailing number, since names carry the illumination).
- generic: ``SRC/<illumination>/<frame>`` with identically named frames in every
  subfolder, ordered along a trajectory (what ``hdrvo synth sets`` writes per scene).
- exposure stack: one folder of shots of a single pose with ``shutter_times.txt`` (one
  line per image, sorted by name); each exposure counts as an illumination.
- plain: one folder of images, one illumination (camera conditions only).
- collection: a folder whose subfolders are each one of the above (one scene each).
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import HdrvoError
from ..frames.frame import is_image_name, natural_key

TSUKUBA_LIGHTS = ("daylight", "flashlight", "fluorescent", "lamps")
_TRAILING_NUMBER = re.compile(r"(\d+)(?!.*\d)")


@dataclass
class SceneSource:
    """One scene: ``poses[i]`` maps illumination name -> image file of pose i."""

    scene: str
    layout: str
    root: Path
    illuminations: list[str]
    poses: list[dict[str, Path]]
    split: str = "train"
    extra: dict = field(default_factory=dict)


def _images(folder: Path) -> list[str]:
    return sorted((e.name for e in os.scandir(folder) if e.is_file() and is_image_name(e.name)),
                  key=natural_key)


def _subdirs(folder: Path) -> list[Path]:
    return sorted((Path(e.path) for e in os.scandir(folder)
                   if e.is_dir() and not e.name.startswith(".")), key=lambda p: natural_key(p.name))


def _split_of(folder: Path) -> str:
    meta = folder / "synth.json"
    if meta.is_file():
        try:
            return str(json.loads(meta.read_text()).get("split", "train"))
        except (json.JSONDecodeError, OSError) as exc:
            raise HdrvoError(f"cannot read {meta}: {exc}") from None
    return "train"


def _tsukuba(root: Path, scene: str) -> SceneSource:
    base = root / "illumination"
    lights = [d.name for d in _subdirs(base) if (d / "left").is_dir()]
    if not lights:
        raise HdrvoError(f"{base}: no <illumination>/left folders (New Tsukuba layout)")
    numbered: dict[str, dict[int, Path]] = {}
    for light in lights:
        folder = base / light / "left"
        numbers = {}
        for name in _images(folder):
            match = _TRAILING_NUMBER.search(Path(name).stem)
            if match is None:
                raise HdrvoError(f"{folder / name}: no frame number in the name")
            numbers[int(match.group(1))] = folder / name
        numbered[light] = numbers
    keys = set.intersection(*(set(n) for n in numbered.values()))
    if any(set(n) != keys for n in numbered.values()) or not keys:
        raise HdrvoError(f"{base}: the illumination folders hold different frame numbers")
    poses = [{light: numbered[light][k] for light in lights} for k in sorted(keys)]
    return SceneSource(scene, "tsukuba", root, lights, poses)


def _generic(root: Path, scene: str, folders: list[Path]) -> SceneSource:
    names = {folder.name: _images(folder) for folder in folders}
    first = folders[0].name
    for folder in folders[1:]:
        if names[folder.name] != names[first]:
            missing = sorted(set(names[first]) ^ set(names[folder.name]))[:3]
            raise HdrvoError(f"inconsistent layout: {folder} and {folders[0]} hold different "
                             f"frame names (e.g. {', '.join(missing)})")
    poses = [{f.name: f / name for f in folders} for name in names[first]]
    return SceneSource(scene, "generic", root, [f.name for f in folders], poses, _split_of(root))


def _stack(root: Path, scene: str, images: list[str]) -> SceneSource:
    times_file = root / "shutter_times.txt"
    times = [line.strip() for line in times_file.read_text().splitlines() if line.strip()]
    if len(times) != len(images):
        raise HdrvoError(f"{times_file}: {len(times)} shutter times for {len(images)} images")
    illum = [Path(n).stem for n in images]
    pose = {name: root / image for name, image in zip(illum, images, strict=True)}
    return SceneSource(scene, "exposure-stack", root, illum, [pose],
                       extra={"shutter_times": dict(zip(illum, times, strict=True))})


def _scene(root: Path, scene: str) -> SceneSource | None:
    """The layout of one scene folder, or None when it holds no images at all."""
    if (root / "illumination").is_dir():
        return _tsukuba(root, scene)
    images = _images(root)
    folders = [d for d in _subdirs(root) if _images(d)]
    if images and folders:
        raise HdrvoError(f"inconsistent layout: {root} holds both images and image folders")
    if images:
        if (root / "shutter_times.txt").is_file():
            return _stack(root, scene, images)
        poses = [{"original": root / name} for name in images]
        return SceneSource(scene, "plain", root, ["original"], poses, _split_of(root))
    if folders:
        return _generic(root, scene, folders)
    return None


def find_scenes(src: Path) -> list[SceneSource]:
    """All scenes under ``src`` (a scene folder or a collection of them); errors if none."""
    src = Path(src)
    if not src.is_dir():
        raise HdrvoError(f"{src} is not a folder")
    scene = _scene(src, src.name)
    if scene is not None:
        return [scene]
    folders = _subdirs(src)
    if any((d / "synth.json").is_file() for d in folders):
        # hdrvo synth output: a scene without synth.json is still rendering or was cut short
        folders = [d for d in folders if (d / "synth.json").is_file()]
    scenes = [s for s in (_scene(d, d.name) for d in folders) if s is not None]
    if not scenes:
        raise HdrvoError(f"unknown layout: {src} holds no images, illumination folders or "
                         "scene folders (see `hdrvo augment --help`)")
    return scenes
