"""``hdrvo evaluate``: does enhancement make VO track longer and drift less?

For every sequence (optionally also with photometric degradations, see
:mod:`hdrvo_cli.degrade`) and every enhancement method:

1. the sequence is enhanced into ``OUT/enhanced/<seq>/<method>/`` (cached: a later run with
   the same source and method reuses it; degraded inputs are cached in ``OUT/inputs/``);
2. front-end metrics are measured on the enhanced frames (:mod:`hdrvo_cli.vo.frontend`;
   cached in ``<method>.frontend.json`` next to them);
3. with a VO (``vo="orbslam3"`` or ``"dso"``, see :mod:`hdrvo_cli.vo.systems`, or any
   ``vo_cmd`` template), the VO runs ``trials`` times per method (``jobs`` at once) on a
   prepared copy in ``OUT/vo/<seq>/<method>/`` and, with ground truth, its trajectory is
   scored: ATE RMSE after Sim(3) alignment in % of the ground-truth path length, and the
   share of frames tracked (:mod:`hdrvo_cli.vo.ate`). Per cell the ATE is the median over
   successful trials and tracked % the median over all trials (a failed run tracks 0 %);
   a cell where no trial produced a trajectory is a failure, shown as "-".

Outputs: ``results.json`` (everything, per-frame inliers and per-trial scores included),
``frontend.csv``, ``vo.csv``, ``table_<metric>.csv`` (methods as columns, sequences as rows)
and PNG plots in ``plots/``: per sequence the per-frame inliers per method, the middle frame
as each method enhanced it (``<seq>_frames.png``) and, with VO, the aligned trajectories of
every method over the ground truth above a tracked/lost timeline per method and trial
(``<seq>_trajectories.png``; the trajectory of the trial with the median ATE is drawn).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import logging
import math
import shutil
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from .degrade import degrade_frames, parse_degradation
from .enhance import enhance_sequence, enhancer_options
from .enhancers.registry import Enhancer, available_enhancers, create_enhancer
from .errors import HdrvoError
from .frames import Frame, open_sink, open_source
from .frames.atomic import atomic_write, atomic_write_csv
from .imageconv import to_uint
from .lineplot import COLORS, line_plot
from .modelfiles import shipped_weights
from .progress import progress_bar
from .vo.ate import AteResult, ate, tracked_mask
from .vo.calib import Intrinsics, find_calibration, sequence_intrinsics
from .vo.dither import SHARE, dither, dither_rng
from .vo.frontend import MAX_CORNERS, MIN_INLIERS, RATIO, frontend_metrics
from .vo.plots import contact_sheet, tracking_plot, trajectory_plot
from .vo.runner import VoInput, VoJob, VoRun, run_jobs, write_vo_input
from .vo.systems import VoSystem, vo_system
from .vo.trajectory import find_ground_truth, read_trajectory

log = logging.getLogger("hdrvo")

DEFAULT_METHODS = ("none", "ghe", "clahe", "small-cnn", "tone-net")
# folder names that say nothing about the sequence: the row is named after the parent
_GENERIC = {"images", "data", "cam0", "mav0", "rgb", "frames", "image_0"}
# metric -> (label, higher is better)
METRICS = {
    "tracked_share": ("front-end: frame pairs with >= 30 inliers (%)", True),
    "inliers": ("front-end: mean essential-matrix inliers", True),
    "keypoints": ("front-end: mean ORB keypoints per frame", True),
    "track_length": ("front-end: mean KLT track length (frames)", True),
    "ate_percent": ("VO: ATE RMSE (% of path length)", False),
    "tracked_percent": ("VO: frames tracked (%)", True),
}


@dataclasses.dataclass(frozen=True)
class SequenceSpec:
    """One table row: ``source`` is read (``origin`` is the recorded sequence it came from)."""

    name: str
    origin: Path
    degradation: str | None = None
    ground_truth: Path | None = None


@dataclasses.dataclass
class Cell:
    """Results for one (sequence, method)."""

    sequence: str
    method: str
    frontend: dict[str, float]
    inliers: list[int]
    sample: Frame | None = dataclasses.field(default=None, repr=False)  # middle frame
    runs: list[VoRun] = dataclasses.field(default_factory=list)
    ate_rmse: float | None = None
    ate_percent: float | None = None
    tracked_percent: float | None = None
    trial_ate: list[float | None] = dataclasses.field(default_factory=list)  # % per run
    trial_tracked: list[float] = dataclasses.field(default_factory=list)  # % per run
    tracked: list[np.ndarray] = dataclasses.field(default_factory=list, repr=False)
    frame_times: np.ndarray | None = dataclasses.field(default=None, repr=False)
    plotted_trial: int | None = None  # the run with the median ATE (drawn in the plots)
    aligned: np.ndarray | None = dataclasses.field(default=None, repr=False)
    reference: np.ndarray | None = dataclasses.field(default=None, repr=False)

    def value(self, metric: str) -> float | None:
        """The number shown in table ``metric`` (None: VO failed or not run)."""
        if metric == "tracked_share":
            return 100.0 * self.frontend["tracked_share"]
        if metric in self.frontend:
            return self.frontend[metric]
        return getattr(self, metric)

    def record(self) -> dict[str, Any]:
        """JSON-ready summary."""
        return {
            "sequence": self.sequence,
            "method": self.method,
            "frontend": self.frontend,
            "inliers_per_frame": self.inliers,
            "vo": {
                "runs": [
                    {**run.record(), "ate_percent": a, "tracked_percent": t}
                    for run, a, t in zip(self.runs, self.trial_ate, self.trial_tracked, strict=True)
                ],
                "ate_rmse": self.ate_rmse,
                "ate_percent": self.ate_percent,
                "tracked_percent": self.tracked_percent,
                "plotted_trial": self.plotted_trial,
            },
        }


@dataclasses.dataclass
class EvaluationReport:
    """What :func:`evaluate` measured; ``cells[(sequence, method)]``."""

    out: Path
    sequences: list[str]
    methods: list[str]
    cells: dict[tuple[str, str], Cell]
    system: VoSystem | None
    ground_truth: bool
    trials: int = 1
    dithers: int = 0

    @property
    def vo(self) -> bool:
        """True when a VO ran."""
        return self.system is not None

    def note(self) -> str:
        """The line printed under the tables: how to read them, and which VO ran how."""
        text = DEFAULT_METRICS_NOTE.format(out=self.out)
        if self.system is not None:
            text += f"\n{self.system.note}; median of {self.trials} trial(s) per cell"
            if self.dithers:
                text += (
                    f" on the frames and on each of {self.dithers} dither(s) (a random "
                    f"{SHARE:.0%} of the pixels one gray level up or down)"
                )
            text += "."
        return text

    def metrics(self) -> list[str]:
        """The tables that have numbers: front-end always, VO ones when VO ran."""
        names = ["tracked_share", "inliers"]
        if self.vo and self.ground_truth:
            names.append("ate_percent")
        if self.vo:
            names.append("tracked_percent")
        return names

    def table(self, metric: str) -> list[list[float | None]]:
        """Rows = sequences, columns = methods."""
        return [[self.cells[s, m].value(metric) for m in self.methods] for s in self.sequences]


def sequence_specs(
    paths: Sequence[str | Path],
    *,
    ground_truth: Sequence[str | Path] = (),
    degradations: Sequence[str] = (),
    recorded: bool = True,
) -> list[SequenceSpec]:
    """Table rows for ``paths``: each as recorded (unless ``recorded`` is False) and with
    every degradation. ``ground_truth`` files pair with ``paths`` in order; missing ones are
    looked for next to each sequence (TUM ``groundtruth.txt`` or EuRoC csv)."""
    if ground_truth and len(ground_truth) != len(paths):
        raise HdrvoError(f"got {len(ground_truth)} --gt files for {len(paths)} sequences")
    for text in degradations:
        parse_degradation(text)
    specs: list[SequenceSpec] = []
    used: set[str] = set()
    for i, raw in enumerate(paths):
        path = Path(raw)
        if not path.exists():
            raise HdrvoError(f"sequence not found: {path}")
        gt = Path(ground_truth[i]) if ground_truth else find_ground_truth(path)
        if gt is not None and not gt.is_file():
            raise HdrvoError(f"ground-truth file not found: {gt}")
        base = path.stem if path.name.lower() not in _GENERIC else path.resolve().parent.name
        name, k = base, 2
        while name in used:
            name, k = f"{base}-{k}", k + 1
        used.add(name)
        variants = ([None] if recorded else []) + list(degradations)
        for deg in variants:
            label = name if deg is None else f"{name}+{_slug(deg)}"
            specs.append(SequenceSpec(label, path, deg, gt))
    return specs


def _slug(degradation: str) -> str:
    """``overexposed:gain=24`` -> ``overexposed-gain24`` (a folder-friendly row label)."""
    return degradation.replace(":", "-").replace("=", "")


def _rpg_times(origin: Path) -> dict[str, float]:
    """RPG ``images.txt`` (``t images/NAME``) next to or above ``origin``: name -> seconds."""
    folder = origin if origin.is_dir() else origin.parent
    for base in (folder, folder.parent):
        listing = base / "images.txt"
        if listing.is_file():
            times = {}
            for line in listing.read_text().splitlines():
                parts = line.split()
                if len(parts) >= 2 and not parts[0].startswith("#"):
                    times[Path(parts[1]).name] = float(parts[0])
            return times
    return {}


def _stamped(frames: Iterator[Frame], origin: Path, fps: float) -> Iterator[tuple[Frame, float]]:
    """Frames with a timestamp: their own, else the RPG listing's, else ``index / fps``."""
    listing = _rpg_times(origin)
    for frame in frames:
        stamp = frame.timestamp
        if stamp is None:
            stamp = listing.get(frame.name, frame.index / fps)
        yield frame, stamp


class _Cache:
    """A folder produced from a source, reused when its recorded recipe matches."""

    def __init__(self, folder: Path, recipe: dict[str, Any]) -> None:
        self.folder, self.recipe = folder, recipe
        self.marker = folder.parent / f"{folder.name}.json"

    def valid(self) -> bool:
        if not (self.marker.is_file() and self.folder.is_dir()):
            return False
        try:
            return json.loads(self.marker.read_text()) == self.recipe
        except ValueError:
            return False

    def done(self) -> None:
        atomic_write(self.marker, (json.dumps(self.recipe, indent=2) + "\n").encode())


def _degraded_input(spec: SequenceSpec, out: Path, seed: int) -> tuple[Path, dict[str, Any]]:
    """The sequence to enhance and its recipe: the recorded one, or its degraded copy in
    OUT/inputs/."""
    recipe: dict[str, Any] = {"source": str(spec.origin.resolve())}
    if spec.degradation is None:
        return spec.origin, recipe
    recipe.update(degradation=spec.degradation, seed=seed)
    dst = out / "inputs" / spec.name
    cache = _Cache(dst, recipe)
    if cache.valid():
        return dst, recipe
    cache.marker.unlink(missing_ok=True)
    dst.parent.mkdir(parents=True, exist_ok=True)
    with open_source(spec.origin) as source:
        with open_sink(dst, like=source, overwrite=True) as sink:
            with progress_bar() as bar:
                task = bar.add_task(f"degrade {spec.name}", total=source.count)
                name, params = parse_degradation(spec.degradation)
                for frame in degrade_frames(source, name, seed=seed, **params):
                    sink.write(frame)
                    bar.advance(task)
    cache.done()
    return dst, recipe


def _model_id(model: str) -> str:
    """Cache key of a model: its weights file's absolute path and modification time (a
    named network's shipped file, so retrained weights are not mistaken for the old ones),
    else the name."""
    path = (shipped_weights(model) if model in available_enhancers() else None) or Path(model)
    if not path.is_file():
        return model
    return f"{path.resolve()}@{path.stat().st_mtime_ns}"


def _enhanced(
    source: Path, spec: SequenceSpec, method: str, enhancer: Enhancer, out: Path, recipe: dict
) -> _Cache:
    """Enhanced frames in OUT/enhanced/<seq>/<method>/, made unless a cache matches."""
    dst = out / "enhanced" / spec.name / method
    cache = _Cache(dst, recipe)
    if cache.valid():
        log.info("reusing %s", dst)
        return cache
    cache.marker.unlink(missing_ok=True)
    dst.parent.mkdir(parents=True, exist_ok=True)
    log.info("enhancing %s with %s", spec.name, method)
    enhance_sequence(source, dst, enhancer, overwrite=True)
    cache.done()
    return cache


def _peek(frames: Iterator[Frame], folder: Path) -> tuple[Frame, Iterator[Frame]]:
    """The first frame and an iterator over all frames (the first included)."""
    first = next(frames, None)
    if first is None:
        raise HdrvoError(f"no frames in {folder}")

    def chained() -> Iterator[Frame]:
        yield first
        yield from frames

    return first, chained()


def _intrinsics(spec: SequenceSpec, frame: Frame) -> Intrinsics:
    h, w = frame.image.shape[:2]
    return sequence_intrinsics(spec.origin, w, h)


def _frontend(enhanced: _Cache, spec: SequenceSpec, label: str) -> tuple[dict, list[int]]:
    """Front-end summary and per-frame inliers, cached next to the enhanced frames."""
    folder = enhanced.folder
    calib = find_calibration(spec.origin)
    recipe = {
        "enhanced": enhanced.recipe,
        "calibration": None if calib is None else str(calib.resolve()),
        "settings": [MIN_INLIERS, RATIO, MAX_CORNERS],
    }
    cached = folder.parent / f"{folder.name}.frontend.json"
    if cached.is_file():
        try:
            data = json.loads(cached.read_text())
        except ValueError:
            data = {}
        if data.get("recipe") == recipe:
            return data["summary"], data["inliers"]
    with open_source(folder) as source, progress_bar(transient=True) as bar:
        task = bar.add_task(f"front-end {label}", total=source.count)
        first, frames = _peek(iter(source), folder)

        def images() -> Iterator[np.ndarray]:
            for frame in frames:
                yield frame.image
                bar.advance(task)

        metrics = frontend_metrics(images(), _intrinsics(spec, first))
    summary, inliers = metrics.summary(), metrics.inliers
    payload = {"recipe": recipe, "summary": summary, "inliers": inliers}
    atomic_write(cached, json.dumps(payload).encode())
    return summary, inliers


def _vo_input(folder: Path, spec: SequenceSpec, dst: Path, fps: float, draw: int = 0) -> VoInput:
    """The VO input folder of one cell: the enhanced frames, or (``draw`` >= 1) a dither of
    them (:mod:`hdrvo_cli.vo.dither`)."""
    rng = dither_rng(spec.name, draw) if draw else None
    with open_source(folder) as source:
        first, frames = _peek(iter(source), folder)
        pairs = (
            (f.image if rng is None else dither(f.image, rng), t)
            for f, t in _stamped(frames, spec.origin, fps)
        )
        return write_vo_input(pairs, dst, _intrinsics(spec, first))


def _score(
    cell: Cell, spec: SequenceSpec, vo_input: VoInput, max_diff: float, every_frame: bool
) -> None:
    """Per-trial tracked % and ATE, the cell's medians and the median-ATE trial's alignment
    (``every_frame``: the VO writes a pose for every frame it tracks; see ``tracked_mask``)."""
    gt = read_trajectory(spec.ground_truth) if spec.ground_truth else None
    max_gap = 0.0 if every_frame else 1.0
    cell.frame_times = vo_input.times
    results: list[AteResult | None] = []
    for run in cell.runs:
        mask = np.zeros(len(vo_input.times), bool)
        result = None
        if run.trajectory is not None:
            mask = tracked_mask(
                vo_input.times, run.trajectory.times, max_diff=max_diff, max_gap=max_gap
            )
            if gt is not None:
                try:
                    result = ate(run.trajectory, gt, max_diff=max_diff)
                except HdrvoError as exc:
                    run.status, run.message = "no overlap", str(exc)
                    mask[:] = False
        cell.tracked.append(mask)
        results.append(result)
    cell.trial_tracked = [100.0 * float(m.mean()) if len(m) else 0.0 for m in cell.tracked]
    cell.trial_ate = [None if r is None else r.rmse_percent for r in results]
    if not any(run.trajectory is not None and run.status == "ok" for run in cell.runs):
        return
    cell.tracked_percent = float(np.median(cell.trial_tracked))
    errors = sorted((r.rmse_percent, k, r) for k, r in enumerate(results) if r is not None)
    if errors:
        cell.ate_rmse = float(np.median([r.rmse for *_, r in errors]))
        cell.ate_percent = float(np.median([percent for percent, *_ in errors]))
        _, cell.plotted_trial, median_run = errors[(len(errors) - 1) // 2]
        cell.aligned, cell.reference = median_run.aligned, median_run.reference


def _check_outputs(out: Path, overwrite: bool) -> None:
    """Refuse earlier results without ``overwrite``; with it, remove them (not the caches)."""
    results = out / "results.json"
    if not results.exists():
        return
    if not overwrite:
        raise HdrvoError(
            f"{results} exists; pass --overwrite to replace the results "
            "(enhanced frames cached in OUT/enhanced are reused either way)"
        )
    stale = [results, out / "frontend.csv", out / "vo.csv", *out.glob("table_*.csv")]
    stale += list((out / "plots").glob("*.png"))
    for path in stale:
        path.unlink(missing_ok=True)
    if (out / "vo").is_dir():
        shutil.rmtree(out / "vo")


def method_labels(methods: Sequence[str]) -> dict[str, str]:
    """Column label -> model: registered names as they are, weights files by file stem
    (``runs/small-cnn/small-cnn.pt`` -> ``small-cnn``, made unique with ``-2`` ...)."""
    labels: dict[str, str] = {}
    for model in dict.fromkeys(methods):
        base = model if model in available_enhancers() else Path(model).stem or model
        label, k = base, 2
        while label in labels:
            label, k = f"{base}-{k}", k + 1
        labels[label] = model
    return labels


def _enhancers(models: dict[str, str], device: str) -> dict[str, Enhancer]:
    """Create every method first, so a network without weights fails before any work."""
    return {
        label: create_enhancer(model, **enhancer_options(model, device=device))
        for label, model in models.items()
    }


def _write_png(path: Path, image: np.ndarray) -> None:
    ok, data = cv2.imencode(".png", cv2.cvtColor(to_uint(image, 8), cv2.COLOR_RGB2BGR))
    if not ok:
        raise HdrvoError(f"cannot encode plot {path}")
    atomic_write(path, data.tobytes())


def _write_outputs(report: EvaluationReport, extra: dict[str, Any]) -> None:
    out = report.out
    cells = [report.cells[s, m] for s in report.sequences for m in report.methods]
    fe_keys = list(cells[0].frontend)
    atomic_write_csv(
        out / "frontend.csv",
        ["sequence", "method", *fe_keys],
        [[c.sequence, c.method, *(c.frontend[k] for k in fe_keys)] for c in cells],
    )
    if report.vo:
        header = ["sequence", "method", "runs", "ok", "ate_rmse", "ate_percent"]
        atomic_write_csv(
            out / "vo.csv",
            [*header, "tracked_percent", "median_seconds"],
            [
                [
                    c.sequence,
                    c.method,
                    len(c.runs),
                    sum(r.trajectory is not None for r in c.runs),
                    c.ate_rmse,
                    c.ate_percent,
                    c.tracked_percent,
                    round(float(np.median([r.seconds for r in c.runs])), 3),
                ]
                for c in cells
            ],
        )
    for metric in report.metrics():
        rows = report.table(metric)
        atomic_write_csv(
            out / f"table_{metric}.csv",
            ["sequence", *report.methods],
            [[s, *r] for s, r in zip(report.sequences, rows, strict=True)],
        )
    payload = {
        **extra,
        "metrics": {k: METRICS[k][0] for k in report.metrics()},
        "cells": [c.record() for c in cells],
    }
    atomic_write(out / "results.json", (json.dumps(payload, indent=2) + "\n").encode())
    plots = out / "plots"
    plots.mkdir(exist_ok=True)
    for seq in report.sequences:
        row = [report.cells[seq, m] for m in report.methods]
        samples = {c.method: c.sample for c in row if c.sample is not None}
        if samples:
            first = next(iter(samples.values()))
            title = f"{seq}: frame {first.index} ({first.name}) per method"
            sheet = contact_sheet({m: f.image for m, f in samples.items()}, title=title)
            _write_png(plots / f"{seq}_frames.png", sheet)
        for start in range(0, len(row), len(COLORS)):
            group = row[start : start + len(COLORS)]
            suffix = "" if len(row) <= len(COLORS) else f"_{start // len(COLORS) + 1}"
            series = {c.method: [float(v) for v in c.inliers] for c in group}
            image = line_plot(
                series,
                (900, 420),
                title=f"{seq}: essential-matrix inliers",
                ylabel="inliers to previous frame",
            )
            _write_png(plots / f"{seq}_inliers{suffix}.png", image)
            if report.vo:
                _write_png(plots / f"{seq}_trajectories{suffix}.png", _vo_figure(seq, group))


def _vo_figure(seq: str, group: Sequence[Cell]) -> np.ndarray:
    """Aligned trajectories over the ground truth (when any trial was scored) above the
    tracked/lost timeline of every method and trial: (H, 900, 3) float32 RGB [0, 1]."""
    width = 900
    times = next(c.frame_times for c in group if c.frame_times is not None)
    timeline = tracking_plot(
        times, {c.method: c.tracked for c in group}, width, title=f"{seq}: tracked frames"
    )
    aligned = {c.method: c.aligned for c in group if c.aligned is not None}
    if not aligned:
        return timeline
    longest = max(group, key=lambda c: -1 if c.reference is None else len(c.reference))
    top = trajectory_plot(
        longest.reference,
        aligned,
        (width, 560),
        title=f"{seq}: trajectories after Sim(3) alignment (median-ATE trial), top view",
    )
    return np.vstack([top, timeline])


def _middle_frame(folder: Path) -> Frame | None:
    """The middle frame of the sequence in ``folder`` (the first when the count is unknown)."""
    with open_source(folder) as source:
        return next(itertools.islice(iter(source), (source.count or 0) // 2, None), None)


def evaluate(
    sequences: Sequence[str | Path],
    out: str | Path,
    *,
    methods: Sequence[str] = DEFAULT_METHODS,
    degradations: Sequence[str] = (),
    recorded: bool = True,
    ground_truth: Sequence[str | Path] = (),
    vo: str | None = None,
    vo_cmd: str | None = None,
    dso_bin: str | Path | None = None,
    orb_vocabulary: str | Path | None = None,
    orb_speed: float = 0.5,
    trials: int | None = None,
    dithers: int = 0,
    jobs: int = 1,
    timeout: float = 600.0,
    fps: float = 20.0,
    max_diff: float = 0.02,
    seed: int = 0,
    device: str = "auto",
    overwrite: bool = False,
) -> EvaluationReport:
    """Enhance, measure and (with ``vo`` or ``vo_cmd``) run VO on every sequence x method.

    ``sequences``: anything :func:`hdrvo_cli.frames.open_source` reads (folders, DSO/EuRoC
    layouts, videos); ``degradations``: names from :data:`hdrvo_cli.degrade.DEGRADATIONS`,
    optionally with parameters (``overexposed:gain=24``), added as extra rows
    (``recorded=False`` drops the as-recorded rows); ``vo``: ``"orbslam3"`` (needs
    ``orb_vocabulary``; frames fed at ``orb_speed`` times real time, 0 = as fast as possible)
    or ``"dso"`` (``dso_bin``, default ``$HDRVO_DSO_BIN``), see :mod:`hdrvo_cli.vo.systems`;
    ``vo_cmd``: any other VO as a template (see :mod:`hdrvo_cli.vo.runner`); ``trials``: runs
    per cell (None: 3 for ORB-SLAM3, else 1); ``dithers``: also run the ``trials`` on that many
    dithers of each cell's frames (:mod:`hdrvo_cli.vo.dither`; run ``d * trials + k`` is trial
    ``k`` on dither ``d``, 0 = the frames as enhanced), every run counted in the medians;
    ``fps``: frame rate assumed for sources without timestamps; ``max_diff``: timestamp
    association tolerance in seconds. Methods whose enhancer cannot be created (e.g. a
    network without weights) or a VO that cannot run (missing binary, vocabulary or wheel)
    raise :class:`HdrvoError` before any work starts, as does an existing ``results.json``
    without ``overwrite``.
    """
    out = Path(out)
    models = method_labels(methods)
    if not models:
        raise HdrvoError("no methods given")
    if (trials is not None and trials < 1) or jobs < 1:
        raise HdrvoError("--trials and --jobs must be at least 1")
    if dithers < 0:
        raise HdrvoError("--dithers must be at least 0")
    system = vo_system(
        vo, vo_cmd=vo_cmd, dso_bin=dso_bin, orb_vocabulary=orb_vocabulary, orb_speed=orb_speed
    )
    if trials is None:
        trials = 1 if system is None else system.trials
    if system is None:
        dithers = 0  # dithers are VO inputs: without a VO there is nothing to dither
    specs = sequence_specs(
        sequences, ground_truth=ground_truth, degradations=degradations, recorded=recorded
    )
    _check_outputs(out, overwrite)
    enhancers = _enhancers(models, device)
    out.mkdir(parents=True, exist_ok=True)
    cells: dict[tuple[str, str], Cell] = {}
    queued: list[tuple[Cell, SequenceSpec, VoInput, list[VoJob]]] = []
    for spec in specs:
        source, source_recipe = _degraded_input(spec, out, seed)
        for method, model in models.items():
            options = enhancer_options(model, device=device)
            recipe = {"input": source_recipe, "model": _model_id(model), "options": options,
                      "settings": enhancers[method].settings()}
            enhanced = _enhanced(source, spec, method, enhancers[method], out, recipe)
            folder = enhanced.folder
            summary, inliers = _frontend(enhanced, spec, f"{spec.name} / {method}")
            cell = cells[spec.name, method] = Cell(spec.name, method, summary, inliers)
            cell.sample = _middle_frame(folder)
            if system is None:
                continue
            root = out / "vo" / spec.name / method
            inputs = [
                _vo_input(folder, spec, root / ("input" if d == 0 else f"input_dither_{d}"), fps, d)
                for d in range(1 + dithers)
            ]
            batch = [
                job
                for d, vo_input in enumerate(inputs)
                for job in system.jobs(vo_input, root, method, trials, first=d * trials)
            ]
            queued.append((cell, spec, inputs[0], batch))
    if queued:
        all_jobs = [job for *_, batch in queued for job in batch]
        with progress_bar(unit="runs/s") as bar:
            task = bar.add_task("VO", total=len(all_jobs))
            runs = iter(
                run_jobs(
                    all_jobs, workers=jobs, timeout=timeout, on_done=lambda _: bar.advance(task)
                )
            )
        for cell, spec, vo_input, batch in queued:
            cell.runs = [next(runs) for _ in batch]
            _score(cell, spec, vo_input, max_diff, system.every_frame)
    report = EvaluationReport(
        out,
        [s.name for s in specs],
        list(models),
        cells,
        system,
        ground_truth=any(s.ground_truth for s in specs),
        trials=trials,
        dithers=dithers,
    )
    extra = {
        "sequences": [
            {
                "name": s.name,
                "source": str(s.origin),
                "degradation": s.degradation,
                "ground_truth": None if s.ground_truth is None else str(s.ground_truth),
            }
            for s in specs
        ],
        "methods": list(models),
        "models": models,
        "vo": None if system is None else system.record(),
        "trials": trials,
        "dithers": dithers,
        "dither_share": SHARE,
        "min_inliers": MIN_INLIERS,
    }
    _write_outputs(report, extra)
    return report


DEFAULT_METRICS_NOTE = (
    "front-end: ORB matches to the previous frame, RANSAC essential-matrix inliers; VO: ATE "
    "after Sim(3) alignment, '-' = no trajectory. Details: {out}/results.json"
)


def format_value(value: float | None, metric: str) -> str:
    """Table text: "-" for a failed VO cell, else a rounded number."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "-"
    return f"{value:.2f}" if metric == "ate_percent" else f"{value:.1f}"


def best_columns(row: Sequence[float | None], metric: str) -> set[int]:
    """Indices of the best value(s) in a table row (ties all count; None never wins)."""
    values = [(i, v) for i, v in enumerate(row) if v is not None and not math.isnan(v)]
    if not values:
        return set()
    higher = METRICS[metric][1]
    best = (max if higher else min)(v for _, v in values)
    return {i for i, v in values if math.isclose(v, best, rel_tol=1e-9, abs_tol=1e-12)}
