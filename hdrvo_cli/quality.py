"""The quality table: gradient gain, invariance and temporal consistency of any enhancer.

A :class:`ViewSet` is one or more gray sequences ("views") plus groups of frames that show
the same pose (e.g. frame i of every illumination). For an enhancer, :func:`measure` runs
each view as a stream (``reset()`` at its start, so recurrent networks carry state along
it) and reports

- ``gain``: mean per-frame gradient-information gain over the input
  (:class:`hdrvo_cli.gradstats.GainMeter`, the paper's metric);
- ``invariance``: mean SSIM between the outputs of every two frames of a same-pose group
  (different illumination or exposure, same view);
- ``temporal``: mean SSIM without structure (luminance x contrast) between consecutive
  outputs of each view.

View sets from real data: :func:`euroc_views` (EuRoC cam0 with the photometric
degradations of :mod:`hdrvo_cli.degrade` applied in linear space: each degradation is a
view, frame i of all views is one pose) and :func:`exposure_stack_views` (an exposure stack
as a sequence from the longest to the shortest exposure, one pose). :func:`sequence_views`
takes folders of frames along one path (e.g. rendered test sequences of several conditions).
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import cv2
import numpy as np

from .degrade import DEGRADATIONS, degrade_image
from .enhance import enhancer_options
from .enhancers.registry import Enhancer, create_enhancer
from .errors import HdrvoError
from .frames import open_source
from .gradstats import GainMeter
from .imageconv import to_float, to_gray
from .ssim import ssim_images

CLASSICAL = ("none", "normalize", "ghe", "clahe")
NETWORKS = ("small-cnn", "small-lstm", "ft-cnn", "ft-lstm")


@dataclass
class ViewSet:
    """``views``: name -> list of (H, W) float32 [0, 1] frames; ``groups``: same-pose sets of
    (view, frame index) whose outputs should agree."""

    name: str
    views: dict[str, list[np.ndarray]]
    groups: list[list[tuple[str, int]]] = field(default_factory=list)

    @property
    def frames(self) -> int:
        return sum(len(v) for v in self.views.values())


@dataclass
class Quality:
    """One enhancer on one view set (see the module docstring for the three measures)."""

    enhancer: str
    views: str
    gain: float | None
    invariance: float | None
    temporal: float | None
    frames: int


def _read_gray(path: Path, limit: int | None, scale: float = 1.0) -> list[np.ndarray]:
    frames = []
    for frame in open_source(path):
        gray = to_gray(frame.image)
        if scale != 1.0:
            gray = cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        frames.append(gray)
        if limit is not None and len(frames) >= limit:
            break
    if not frames:
        raise HdrvoError(f"no frames in {path}")
    return frames


def euroc_views(path: Path, frames: int | None = 40, seed: int = 0,
                degradations: Sequence[str] = tuple(DEGRADATIONS), scale: float = 1.0) -> ViewSet:
    """EuRoC (or any frame source) ``path``: the original and each degradation as views.

    ``scale`` resizes the frames first (INTER_AREA), e.g. 0.5 to make slow networks fit.
    """
    original = _read_gray(Path(path), frames, scale)
    views = {"original": original}
    for name in degradations:
        views[name] = [degrade_image(image, name, index=i, count=len(original), seed=seed)
                       for i, image in enumerate(original)]
    groups = [[(view, i) for view in views] for i in range(len(original))]
    return ViewSet("euroc-degraded", views, groups)


def exposure_stack_views(path: Path, scale: float = 1.0) -> ViewSet:
    """An exposure stack folder (frames of one pose, longest exposure first)."""
    stack = _read_gray(Path(path), None, scale)
    return ViewSet("exposure-stack", {"stack": stack}, [[("stack", i) for i in range(len(stack))]])


def sequence_views(name: str, folders: dict[str, Path], frames: int | None = 40,
                   scale: float = 1.0) -> ViewSet:
    """Sequences of the same poses under different conditions (one frame source each).

    Frame i of every sequence is taken as one pose; sequences are cut to the shortest.
    """
    views = {key: _read_gray(Path(p), frames, scale) for key, p in folders.items()}
    count = min(len(v) for v in views.values())
    views = {key: v[:count] for key, v in views.items()}
    groups = [[(key, i) for key in views] for i in range(count)] if len(views) > 1 else []
    return ViewSet(name, views, groups)


def heldout_views(data: Path, set_name: str = "small", val_fraction: float = 0.1,
                  seed: int = 0, limit: int = 48, unseen_by: Path | None = None) -> ViewSet:
    """Held-out samples of an ``hdrvo augment`` set: its ``test`` split if it has one, else
    the scenes ``hdrvo train`` holds out for validation (same ``val_fraction`` and ``seed``),
    or, with ``unseen_by`` (a manifest the networks were trained on), the scenes of ``data``
    that manifest does not have at all.

    Each triplet's two illuminations form a same-pose group (invariance); each recurrent
    pair is a 2-frame view (temporal); at most ``limit`` of each, evenly spread.
    """
    from .training.dataset import read_image, read_manifest, split_scenes

    records = [r for r in read_manifest(data)
               if r.set == set_name and r.kind in ("triplet", "recurrent")]
    held = [r for r in records if r.split == "test"]
    if unseen_by is not None:
        seen = {r.scene for r in read_manifest(unseen_by)}
        held = [r for r in records if r.scene not in seen]
    elif not held:
        held = split_scenes([r for r in records if r.split == "train"], val_fraction, seed)[1]

    def spread(kind: str) -> list:
        chosen = [r for r in held if r.kind == kind]
        step = max(1, len(chosen) // limit)
        return chosen[::step][:limit]

    def gray(path: Path) -> np.ndarray:
        return to_gray(to_float(read_image(path)))

    views: dict[str, list[np.ndarray]] = {}
    groups = []
    for r in spread("triplet"):
        views[f"{r.id}/y1"], views[f"{r.id}/y2"] = [gray(r.files["y1"])], [gray(r.files["y2"])]
        groups.append([(f"{r.id}/y1", 0), (f"{r.id}/y2", 0)])
    for r in spread("recurrent"):
        views[r.id] = [gray(r.files["input0"]), gray(r.files["input1"])]
    if not views:
        raise HdrvoError(f"no held-out triplets or recurrent pairs in set {set_name} of {data}")
    scenes = sorted({r.scene for r in held})
    return ViewSet(f"synthetic held-out scenes ({', '.join(scenes)})", views, groups)


def _mean(values: list[float]) -> float | None:
    return float(np.mean(values)) if values else None


def measure(enhancer: Enhancer, view_set: ViewSet, name: str | None = None,
            on_frame: Callable[[], None] | None = None) -> Quality:
    """Run ``enhancer`` over every view of ``view_set`` and score the outputs."""
    gains = GainMeter()
    outputs: dict[str, list[np.ndarray]] = {}
    temporal: list[float] = []
    for view, frames in view_set.views.items():
        enhancer.reset()
        outs = []
        for image in frames:
            out = enhancer(image)
            gains.add(image, out)
            outs.append(out)
            if on_frame is not None:
                on_frame()
        temporal += [ssim_images(a, b, structure=False) for a, b in itertools.pairwise(outs)]
        outputs[view] = outs
    invariance = [ssim_images(outputs[va][ia], outputs[vb][ib])
                  for group in view_set.groups
                  for (va, ia), (vb, ib) in itertools.combinations(group, 2)]
    return Quality(name or enhancer.name, view_set.name, gains.mean, _mean(invariance),
                   _mean(temporal), view_set.frames)


def quality_table(enhancers: Sequence[str], view_sets: Sequence[ViewSet],
                  device: str = "cpu", progress=None) -> list[Quality]:
    """:func:`measure` for every enhancer name (or weights path) on every view set.

    ``progress``: a rich Progress (e.g. :func:`hdrvo_cli.progress.progress_bar`) or None.
    """
    results = []
    for name in enhancers:
        enhancer = create_enhancer(name, **enhancer_options(name, device=device))
        for view_set in view_sets:
            task = progress.add_task(f"{name} {view_set.name}", total=view_set.frames) \
                if progress is not None else None
            step = (lambda t=task: progress.advance(t)) if task is not None else None
            results.append(measure(enhancer, view_set, name, on_frame=step))
            if task is not None:
                progress.remove_task(task)
    return results


def _cell(value: float | None, best: bool) -> str:
    if value is None:
        return "-"
    text = f"{value:.3f}"
    return f"**{text}**" if best else text


def render_markdown(results: Sequence[Quality]) -> str:
    """One Markdown table per view set: rows enhancers, columns gain / invariance / temporal;
    the best value of each column in bold (higher is better for all three)."""
    lines = []
    for views in dict.fromkeys(r.views for r in results):
        rows = [r for r in results if r.views == views]
        best = {key: max((getattr(r, key) for r in rows if getattr(r, key) is not None),
                         default=None) for key in ("gain", "invariance", "temporal")}
        lines += [f"**{views}** ({rows[0].frames} frames)", "",
                  "| enhancer | gradient gain | invariance SSIM | temporal SSIM (l x c) |",
                  "|---|---:|---:|---:|"]
        for r in rows:
            cells = [_cell(getattr(r, k), getattr(r, k) is not None and getattr(r, k) == best[k])
                     for k in ("gain", "invariance", "temporal")]
            lines.append(f"| {r.enhancer} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def results_json(results: Sequence[Quality]) -> str:
    """The results as a JSON list of objects."""
    return json.dumps([asdict(r) for r in results], indent=1)
