"""Training samples from an ``hdrvo augment`` manifest (``OUT/manifest.jsonl``).

Each manifest line is one sample (contract 3): ``kind`` pair | triplet | recurrent, ``set``
small (160x120 gray) | ft (256x160 RGB) | full (full-resolution gray), ``scene``, ``split``
train | test, and ``files`` relative to the manifest's folder. Samples of the ``test`` split
(scenes reserved for test sequences) are never used for training. Validation holds out
whole *scenes* of the ``train`` split, so no pose or illumination of a validation scene is
ever seen in training.

A loaded sample is a dict of (C, H, W) float32 tensors in [0, 1]: the network inputs keep
the channels the model wants (1 gray, or 3 RGB for ``ft-*`` when the file is RGB); targets
are always gray (BT.601, as VO front-ends convert).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from ..errors import HdrvoError
from ..imageconv import to_float, to_gray

MANIFEST = "manifest.jsonl"
KINDS = ("pair", "triplet", "recurrent")
# per kind: (input file keys, reference file keys); triplets share one reference
FILE_KEYS = {
    "pair": (("input",), ("reference",)),
    "triplet": (("y1", "y2"), ("reference",)),
    "recurrent": (("input0", "input1"), ("reference0", "reference1")),
}
_REQUIRED = ("id", "kind", "set", "scene", "split", "files")


@dataclass(frozen=True)
class Record:
    """One manifest line: ids, grouping and absolute file paths."""

    id: str
    kind: str
    set: str
    scene: str
    split: str
    files: dict[str, Path]


def manifest_path(data: Path) -> Path:
    """The manifest file for ``data`` (a folder holding ``manifest.jsonl``, or the file)."""
    data = Path(data)
    path = data / MANIFEST if data.is_dir() else data
    if not path.is_file():
        raise HdrvoError(f"no training manifest at {path} (run `hdrvo augment SRC OUT` first)")
    return path


def read_manifest(data: Path) -> list[Record]:
    """Parse and check every line of the manifest; errors name the file and line."""
    path = manifest_path(data)
    root = path.parent
    records = []
    for number, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        where = f"{path}:{number}"
        try:
            entry = json.loads(line)
        except json.JSONDecodeError as exc:
            raise HdrvoError(f"{where}: not JSON ({exc.msg})") from None
        missing = [key for key in _REQUIRED if key not in entry]
        if missing:
            raise HdrvoError(f"{where}: missing {', '.join(missing)}")
        kind = entry["kind"]
        if kind not in KINDS:
            raise HdrvoError(f"{where}: unknown kind {kind!r}")
        needed = FILE_KEYS[kind][0] + FILE_KEYS[kind][1]
        absent = [key for key in needed if key not in entry["files"]]
        if absent:
            raise HdrvoError(f"{where}: {kind} sample lacks files {', '.join(absent)}")
        records.append(Record(
            id=str(entry["id"]), kind=kind, set=str(entry["set"]), scene=str(entry["scene"]),
            split=str(entry["split"]),
            files={key: root / entry["files"][key] for key in needed},
        ))
    if not records:
        raise HdrvoError(f"{path}: the manifest is empty")
    return records


def select(records: list[Record], kind: str, set_name: str | None) -> list[Record]:
    """Training-split records of ``kind`` and (if given) ``set_name``; errors if none."""
    chosen = [r for r in records if r.kind == kind and r.split == "train"
              and (set_name is None or r.set == set_name)]
    if not chosen:
        sets = sorted({r.set for r in records if r.kind == kind})
        raise HdrvoError(f"the manifest has no training {kind} samples in set {set_name!r} "
                         f"(sets with {kind} samples: {', '.join(sets) or 'none'})")
    return chosen


def split_scenes(records: list[Record], val_fraction: float,
                 seed: int) -> tuple[list[Record], list[Record]]:
    """Hold out whole scenes: (train, validation), deterministic in ``seed``.

    Scenes are ranked by a hash of (seed, scene) and the first ``ceil(val_fraction *
    scenes)`` (at least one) go to validation. Needs two scenes or more.
    """
    scenes = sorted({r.scene for r in records})
    if len(scenes) < 2:
        raise HdrvoError(f"validation holds out whole scenes, but the data has only "
                         f"{len(scenes)} scene(s): {', '.join(scenes)}")
    ranked = sorted(scenes, key=lambda s: hashlib.sha256(f"{seed}:{s}".encode()).hexdigest())
    count = min(len(scenes) - 1, max(1, int(np.ceil(val_fraction * len(scenes)))))
    held = set(ranked[:count])
    return ([r for r in records if r.scene not in held], [r for r in records if r.scene in held])


def read_image(path: Path) -> np.ndarray:
    """An 8- or 16-bit PNG as stored: (H, W) gray or (H, W, 3) RGB integers."""
    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise HdrvoError(f"cannot read training image {path}")
    if image.ndim == 3:
        image = cv2.cvtColor(image[:, :, :3], cv2.COLOR_BGR2RGB)
    return image


class SampleSet:
    """Records of one kind, loaded as tensors; decoded files are cached in memory.

    ``channels``: 1 converts network inputs to gray, 3 keeps RGB files RGB (gray stays gray).
    ``crop``: (h, w) crop; random (with a random horizontal flip) when :meth:`load` gets a
    generator, centred otherwise.
    """

    def __init__(self, records: list[Record], channels: int = 1,
                 crop: tuple[int, int] | None = None) -> None:
        self.records = records
        self.kind = records[0].kind
        self.channels = channels
        self.crop = crop
        self._cache: dict[Path, np.ndarray] = {}

    def __len__(self) -> int:
        return len(self.records)

    def _image(self, path: Path, gray: bool) -> np.ndarray:
        if path not in self._cache:
            self._cache[path] = read_image(path)
        image = to_float(self._cache[path])
        return to_gray(image) if gray or image.ndim == 2 else image

    def load(self, index: int, rng: np.random.Generator | None = None) -> dict[str, torch.Tensor]:
        """Sample ``index`` as {file key: (C, H, W) float32 [0, 1]} (inputs C per channels)."""
        record = self.records[index]
        inputs, references = FILE_KEYS[record.kind]
        images = {key: self._image(record.files[key], gray=self.channels == 1) for key in inputs}
        images.update({key: self._image(record.files[key], gray=True) for key in references})
        shapes = {image.shape[:2] for image in images.values()}
        if len(shapes) != 1:
            raise HdrvoError(f"sample {record.id}: its images differ in size {sorted(shapes)}")
        images = self._crop(images, shapes.pop(), rng, record.id)
        return {key: torch.from_numpy(np.ascontiguousarray(
            image[None] if image.ndim == 2 else image.transpose(2, 0, 1)))
            for key, image in images.items()}

    def _crop(self, images: dict[str, np.ndarray], shape: tuple[int, int],
              rng: np.random.Generator | None, sample_id: str) -> dict[str, np.ndarray]:
        flip = False
        if self.crop is not None:
            (h, w), (ch, cw) = shape, self.crop
            if ch > h or cw > w:
                raise HdrvoError(f"sample {sample_id}: crop {ch}x{cw} exceeds its size {h}x{w}")
            if rng is None:
                top, left = (h - ch) // 2, (w - cw) // 2
            else:
                top, left = int(rng.integers(0, h - ch + 1)), int(rng.integers(0, w - cw + 1))
            images = {k: v[top:top + ch, left:left + cw] for k, v in images.items()}
        if rng is not None:
            flip = bool(rng.integers(0, 2))
        return {k: v[:, ::-1] for k, v in images.items()} if flip else images

    def batch(self, indices: list[int], seed: tuple[int, ...] | None) -> dict[str, torch.Tensor]:
        """Stack samples; ``seed`` (e.g. (seed, epoch)) makes sample i's crop/flip
        ``default_rng((*seed, i))``, so a batch is the same whatever ran before it."""
        samples = [self.load(i, None if seed is None else np.random.default_rng((*seed, i)))
                   for i in indices]
        return {key: torch.stack([s[key] for s in samples]) for key in samples[0]}
