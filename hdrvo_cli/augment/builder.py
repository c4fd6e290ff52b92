"""Write pairs, triplets and recurrent pairs plus ``manifest.jsonl`` (contract 3).

For each pose every illumination is modified by the 12 camera conditions; the reference y*
is the variant (any illumination, any condition or the unmodified image) with the highest
gradient information (``hdrvo_cli.gradients.gradient_information`` on the smoothed gray image
at the set's resolution, unclipped candidates first: see :func:`best_variant`). Samples per
pose are set by ``counts`` {(kind, set): n}; inputs cycle through the 12 conditions so that
each is equally represented.

Files: ``OUT/<set>/<scene>/p<pose>_<role>.png``; manifest lines are appended per scene, so an
interrupted run resumes at the first scene missing from the manifest.
"""

from __future__ import annotations

import json
import shutil
import zlib
from collections import Counter
from pathlib import Path

import cv2
import numpy as np

from ..errors import HdrvoError
from ..frames.codec import decode_image
from ..gradients import gradient_information
from ..imageconv import to_gray
from ..progress import progress_bar
from ..synth.pngio import write_json, write_png
from .conditions import CONDITIONS, IDENTITY, apply_condition, condition_name
from .layouts import SceneSource, find_scenes

MANIFEST = "manifest.jsonl"
# set: ((width, height) or None for the source size, gray?)
SETS = {"small": ((160, 120), True), "ft": ((256, 160), False), "full": (None, True)}
KINDS = ("pair", "triplet", "recurrent")
DEFAULT_COUNTS = {
    ("pair", "small"): 12, ("pair", "ft"): 4,
    ("triplet", "small"): 4, ("triplet", "ft"): 2,
    ("recurrent", "small"): 2, ("recurrent", "ft"): 1, ("recurrent", "full"): 2,
}
RECURRENT_GAIN = 1.25  # input1 = input0's illumination scaled by a factor in [1/G, G]


def parse_counts(text: str) -> dict[tuple[str, str], int]:
    """``"pair:small=12,triplet:ft=2"`` -> {("pair", "small"): 12, ("triplet", "ft"): 2}."""
    counts = {}
    for item in filter(None, (part.strip() for part in text.split(","))):
        try:
            key, value = item.split("=")
            kind, set_name = key.split(":")
            n = int(value)
        except ValueError:
            raise HdrvoError(f"bad sample count {item!r}; expected KIND:SET=N") from None
        if kind not in KINDS or set_name not in SETS or n < 0:
            raise HdrvoError(f"bad sample count {item!r}: kinds {KINDS}, sets {tuple(SETS)}")
        counts[(kind, set_name)] = n
    return counts


def fit(image: np.ndarray, size: tuple[int, int] | None) -> np.ndarray:
    """Centre-crop ``(H, W[, 3])`` float32 [0, 1] to the aspect of ``size`` (w, h), then
    resize with area averaging; None keeps the image."""
    if size is None:
        return image
    w, h = size
    ih, iw = image.shape[:2]
    if iw * h > ih * w:  # too wide
        cw = round(ih * w / h)
        image = image[:, (iw - cw) // 2:(iw - cw) // 2 + cw]
    else:
        ch = round(iw * h / w)
        image = image[(ih - ch) // 2:(ih - ch) // 2 + ch]
    interp = cv2.INTER_AREA if image.shape[1] >= w else cv2.INTER_LINEAR
    return cv2.resize(np.ascontiguousarray(image), (w, h), interpolation=interp)


def _gray(image: np.ndarray) -> np.ndarray:
    return to_gray(image) if image.ndim == 3 else image


def _rgb(image: np.ndarray) -> np.ndarray:
    return np.repeat(image[:, :, None], 3, axis=2) if image.ndim == 2 else image


# Sensor noise and clipping both inflate g(y): noise adds gradient energy everywhere, and a
# contrast stretch that crushes shadows to black or highlights to white makes hard false
# edges. Candidates are therefore scored on a Gaussian-smoothed copy (5x5, sigma 1), and a
# candidate with more than MAX_CLIPPED of its pixels at 0 or 1 (in 8-bit terms) is only chosen
# when every candidate clips that much.
MAX_CLIPPED = 0.05
_SMOOTH_SIGMA = 1.0


def clipped_fraction(image: np.ndarray) -> float:
    """Share of pixels of ``(H, W)`` float32 [0, 1] at or below 1/255 or at or above 254/255."""
    return float(np.mean((image <= 1.0 / 255.0) | (image >= 254.0 / 255.0)))


def best_variant(images: dict[str, np.ndarray]) -> dict:
    """The reference y*: the variant with the highest gradient information.

    ``images``: illumination -> ``(H, W[, 3])`` float32 [0, 1]. Candidates are every
    illumination under the identity and the 12 conditions; each is scored with
    ``gradient_information`` of its smoothed gray image, clipped candidates last (see
    ``MAX_CLIPPED``). Returns {"illumination", "gamma", "contrast", "gradient_information",
    "clipped", "image"}.
    """
    best, best_key = None, None
    for name, image in images.items():
        for gamma, contrast in (IDENTITY, *CONDITIONS):
            variant = apply_condition(image, gamma, contrast)
            gray = _gray(variant)
            g = gradient_information(cv2.GaussianBlur(gray, (5, 5), _SMOOTH_SIGMA))
            clipped = clipped_fraction(gray)
            key = (clipped <= MAX_CLIPPED, g)
            if best_key is None or key > best_key:
                best_key = key
                best = {"illumination": name, "gamma": gamma, "contrast": contrast,
                        "gradient_information": g, "clipped": clipped, "image": variant}
    return best


def _describe(ref: dict) -> dict:
    return {k: ref[k] for k in ("illumination", "gamma", "contrast", "gradient_information",
                                "clipped")}


class _SceneWriter:
    """Writes one scene's samples and collects its manifest lines."""

    def __init__(self, out: Path, scene: SceneSource, counts: dict, seed: int, split: str,
                 written: Counter):
        self.out, self.scene, self.counts, self.split = out, scene, counts, split
        self.rng = np.random.default_rng([seed, zlib.crc32(scene.scene.encode())])
        self.written = written  # (kind, set) -> samples so far in the whole run: cycles conditions
        self.lines: list[dict] = []
        self.sets = sorted({s for (_, s), n in counts.items() if n > 0})
        for set_name in self.sets:
            (out / set_name / scene.scene).mkdir(parents=True, exist_ok=True)

    def load(self, pose: int) -> dict[str, dict[str, np.ndarray]]:
        """set -> illumination -> image of ``pose`` prepared for that set."""
        raw = {}
        for name, path in self.scene.poses[pose].items():
            try:
                raw[name] = decode_image(path.read_bytes(), str(path))[0]
            except OSError as exc:
                raise HdrvoError(f"cannot read {path}: {exc.strerror}") from None
        shapes = {image.shape[:2] for image in raw.values()}
        if len(shapes) != 1:
            raise HdrvoError(f"inconsistent layout: pose {pose} of {self.scene.root} has images "
                             f"of different sizes {sorted(shapes)}")
        prepared = {}
        for set_name in self.sets:
            size, gray = SETS[set_name]
            prepared[set_name] = {n: fit(_gray(im) if gray else _rgb(im), size)
                                  for n, im in raw.items()}
        return prepared

    def _write(self, set_name: str, stem: str, image: np.ndarray) -> str:
        rel = f"{set_name}/{self.scene.scene}/{stem}.png"
        write_png(self.out / rel, image)
        return rel

    def _condition(self, kind: str, set_name: str, shift: int = 0) -> tuple[float, float]:
        """The next input condition of (kind, set): they cycle over the whole run."""
        return CONDITIONS[(self.written[kind, set_name] + shift) % len(CONDITIONS)]

    def _line(self, kind, set_name, pose, j, condition, files, frames) -> None:
        root = self.scene.root
        self.written[kind, set_name] += 1
        self.lines.append({
            "id": f"{self.scene.scene}-p{pose:05d}-{kind}-{set_name}-{j:02d}", "kind": kind,
            "set": set_name, "scene": self.scene.scene, "pose": pose, "split": self.split,
            "condition": condition, "files": files,
            "source": {"layout": self.scene.layout, "root": str(root),
                       "frames": {k: str(p.relative_to(root)) for k, p in frames.items()},
                       **self.scene.extra},
        })

    def pose(self, i: int, images: dict, previous: dict | None) -> None:
        illums = self.scene.illuminations
        for set_name in self.sets:
            imgs = images[set_name]
            ref = best_variant(imgs)
            images[set_name + ":ref"] = ref
            ref_file = None
            n_pairs = self.counts.get(("pair", set_name), 0)
            for j in range(n_pairs):
                gamma, contrast = self._condition("pair", set_name)
                light = str(self.rng.choice(illums))
                ref_file = ref_file or self._write(set_name, f"p{i:05d}_ref", ref["image"])
                files = {"input": self._write(set_name, f"p{i:05d}_pair{j:02d}",
                                              apply_condition(imgs[light], gamma, contrast)),
                         "reference": ref_file}
                cond = {"gamma": gamma, "contrast": contrast, "illumination": light,
                        "reference": _describe(ref)}
                self._line("pair", set_name, i, j, cond, files,
                           {"input": self.scene.poses[i][light],
                            "reference": self.scene.poses[i][ref["illumination"]]})
            n_tri = self.counts.get(("triplet", set_name), 0) if len(illums) > 1 else 0
            for j in range(n_tri):
                a, b = (str(x) for x in self.rng.choice(illums, 2, replace=False))
                ca = self._condition("triplet", set_name)
                cb = self._condition("triplet", set_name, 1 + int(self.rng.integers(11)))
                ref_file = ref_file or self._write(set_name, f"p{i:05d}_ref", ref["image"])
                files = {"reference": ref_file,
                         "y1": self._write(set_name, f"p{i:05d}_tri{j:02d}_y1",
                                           apply_condition(imgs[a], *ca)),
                         "y2": self._write(set_name, f"p{i:05d}_tri{j:02d}_y2",
                                           apply_condition(imgs[b], *cb))}
                cond = {"gamma": ca[0], "contrast": ca[1], "illumination": a,
                        "y2": {"gamma": cb[0], "contrast": cb[1], "illumination": b},
                        "reference": _describe(ref)}
                self._line("triplet", set_name, i, j, cond, files,
                           {"y1": self.scene.poses[i][a], "y2": self.scene.poses[i][b],
                            "reference": self.scene.poses[i][ref["illumination"]]})
            if previous is not None:
                self._recurrent(i, set_name, previous, images)

    def _recurrent(self, i: int, set_name: str, previous: dict, images: dict) -> None:
        """Pairs (pose i-1, pose i): same illumination with a small gain change in the
        second input; both references are pose i-1's best variant (same brightness)."""
        n = self.counts.get(("recurrent", set_name), 0)
        if n == 0:
            return
        ref0 = previous[set_name + ":ref"]
        ref1 = apply_condition(images[set_name][ref0["illumination"]], ref0["gamma"],
                               ref0["contrast"])
        poses = self.scene.poses
        for j in range(n):
            gamma, contrast = self._condition("recurrent", set_name)
            light = str(self.rng.choice(self.scene.illuminations))
            gain = float(np.exp(self.rng.uniform(-1, 1) * np.log(RECURRENT_GAIN)))
            stem = f"p{i - 1:05d}_rec{j:02d}"
            in0 = apply_condition(previous[set_name][light], gamma, contrast)
            in1 = apply_condition(np.clip(images[set_name][light] * gain, 0, 1), gamma, contrast)
            files = {"input0": self._write(set_name, stem + "_in0", in0),
                     "input1": self._write(set_name, stem + "_in1", in1),
                     "reference0": self._write(set_name, stem + "_ref0", ref0["image"]),
                     "reference1": self._write(set_name, stem + "_ref1", ref1)}
            cond = {"gamma": gamma, "contrast": contrast, "illumination": light,
                    "gain1": gain, "reference": _describe(ref0)}
            frames = {"input0": poses[i - 1][light], "input1": poses[i][light],
                      "reference0": poses[i - 1][ref0["illumination"]],
                      "reference1": poses[i][ref0["illumination"]]}
            self._line("recurrent", set_name, i - 1, j, cond, files, frames)


def _read_manifest(path: Path) -> list[dict]:
    """Lines of an existing manifest; a torn last line (interrupted append) is dropped."""
    if not path.exists():
        return []
    entries = []
    for line in path.read_text().splitlines():
        try:
            entries.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return entries


def summarize(entries: list[dict]) -> dict:
    """Counts per kind/set and per camera condition of the input (``g<gamma>-c<contrast>``)."""
    per_set = Counter(f"{e['kind']}:{e['set']}" for e in entries)
    per_condition = Counter(
        f"{e['kind']}:{e['set']}:"
        f"{condition_name(e['condition']['gamma'], e['condition']['contrast'])}" for e in entries)
    return {"samples": len(entries), "scenes": len({e["scene"] for e in entries}),
            "splits": dict(Counter(e["split"] for e in entries)),
            "per_set": dict(sorted(per_set.items())),
            "per_condition": dict(sorted(per_condition.items()))}


def build_training_set(
    src: Path, out: Path, *, counts: dict[tuple[str, str], int] | None = None, seed: int = 0,
    split: str | None = None, overwrite: bool = False, resume: bool = False,
) -> dict:
    """Build the training set of every scene under ``src`` into ``out``; returns a summary.

    ``split`` overrides the split (else ``synth.json``'s, else "train"). Writes
    ``out/manifest.jsonl`` and ``out/summary.json``; inputs are never modified.
    """
    counts = DEFAULT_COUNTS if counts is None else counts
    scenes = find_scenes(Path(src))
    out = Path(out)
    manifest = out / MANIFEST
    if out.exists() and any(out.iterdir()) and not (overwrite or resume):
        raise HdrvoError(f"{out} is not empty (use --resume to continue or --overwrite)")
    if overwrite and out.exists():
        manifest.unlink(missing_ok=True)
        for set_name in SETS:
            shutil.rmtree(out / set_name, ignore_errors=True)
    out.mkdir(parents=True, exist_ok=True)
    entries = _read_manifest(manifest) if resume else []
    done = {e["scene"] for e in entries}
    if entries:  # rewrite without a torn tail
        manifest.write_text("".join(json.dumps(e) + "\n" for e in entries))
    todo = [s for s in scenes if s.scene not in done]
    written = Counter((e["kind"], e["set"]) for e in entries)
    with progress_bar(unit="poses/s") as bar:
        task = bar.add_task("augment", total=sum(len(s.poses) for s in todo))
        for scene in todo:
            writer = _SceneWriter(out, scene, counts, seed, split or scene.split, written)
            previous = None
            for i in range(len(scene.poses)):
                images = writer.load(i)
                writer.pose(i, images, previous)
                previous = images
                bar.advance(task)
            with open(manifest, "a") as handle:
                handle.write("".join(json.dumps(line) + "\n" for line in writer.lines))
            entries.extend(writer.lines)
    summary = {**summarize(entries), "src": str(src), "seed": seed,
               "counts": {f"{k}:{s}": n for (k, s), n in counts.items()},
               "conditions": [list(c) for c in CONDITIONS]}
    write_json(out / "summary.json", summary)
    return summary
