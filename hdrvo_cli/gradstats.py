"""Gradient statistics of a frame sequence, or of two compared frame by frame.

The library call behind ``hdrvo gradstats``: per-frame metric values (see
:mod:`hdrvo_cli.gradients`), a summary (mean, median, min, max), with a second sequence the
per-frame gain (ratio OTHER / IN and difference OTHER - IN), gradient-difference heatmaps,
a plot over time and CSV / JSON exports. Frames stream through one pair at a time.
"""

from __future__ import annotations

import csv
import io
import json
import statistics
import sys
from collections.abc import Callable, Iterable, Iterator
from contextlib import ExitStack
from dataclasses import dataclass, field
from itertools import zip_longest
from pathlib import Path

import cv2
import numpy as np
from rich.console import Console
from rich.table import Table

from .errors import HdrvoError
from .frames import FrameSource, open_source
from .frames.atomic import atomic_write
from .gradients import get_metric, gradient_magnitude
from .imageconv import to_gray, to_uint
from .lineplot import check_size, line_plot
from .progress import progress_bar

HEATMAP_LIMIT = 30.0  # gray levels/pixel mapped to the ends of the jet colormap (paper Fig. 3)
STATS = ("mean", "median", "min", "max")
_ATTRIBUTES = ("value", "other", "ratio", "diff")  # FrameStat attributes behind the columns
NamedFrames = Iterable[tuple[str, np.ndarray]]


@dataclass
class FrameStat:
    """One frame's metric in IN (``value``) and, when compared, in OTHER (``other``)."""

    index: int
    name: str
    value: float
    other: float | None = None
    other_name: str | None = None

    @property
    def ratio(self) -> float | None:
        """OTHER / IN; None without OTHER or when IN's value is 0."""
        if self.other is None or self.value == 0:
            return None
        return self.other / self.value

    @property
    def diff(self) -> float | None:
        """OTHER - IN; None without OTHER."""
        return None if self.other is None else self.other - self.value


@dataclass
class GradStats:
    """Per-frame metric values of one sequence (or two compared) and their summary."""

    metric: str
    params: dict[str, float]
    sources: tuple[str, ...]
    rows: list[FrameStat] = field(default_factory=list)

    @property
    def compared(self) -> bool:
        return len(self.sources) == 2

    def labels(self) -> list[str]:
        """Short names of the sources for tables and plots: the last path part, or the whole
        path where those coincide."""
        labels = [Path(s).name or s for s in self.sources]
        return labels if len(set(labels)) == len(labels) else list(self.sources)

    def columns(self) -> list[str]:
        """Value columns: ``<metric>_in`` and, when compared, ``<metric>_other``, ratio, diff."""
        if not self.compared:
            return [f"{self.metric}_in"]
        return [f"{self.metric}_in", f"{self.metric}_other", "ratio", "diff"]

    def values(self, row: FrameStat) -> tuple[float | None, ...]:
        """One frame's values in the order of :meth:`columns`."""
        return tuple(getattr(row, a) for a in _ATTRIBUTES[: len(self.columns())])

    def column(self, key: str) -> list[float | None]:
        """The per-frame values of one of :meth:`columns`."""
        index = self.columns().index(key)
        return [self.values(row)[index] for row in self.rows]

    def summary(self) -> dict[str, dict[str, float | None]]:
        """For each column: mean, median, min and max over the frames where it is defined."""
        result = {}
        for key in self.columns():
            values = [v for v in self.column(key) if v is not None]
            functions = (statistics.fmean, statistics.median, min, max)
            result[key] = {
                stat: (float(f(values)) if values else None)
                for stat, f in zip(STATS, functions, strict=True)
            }
        return result

    def records(self) -> list[dict]:
        """One dict per frame: index, name, [other_name,] and the value columns."""
        records = []
        for row in self.rows:
            record: dict = {"index": row.index, "name": row.name}
            if self.compared:
                record["other_name"] = row.other_name
            record.update(zip(self.columns(), self.values(row), strict=True))
            records.append(record)
        return records

    def to_dict(self) -> dict:
        """The whole report as JSON-ready data."""
        metric = get_metric(self.metric)
        return {
            "metric": self.metric,
            "description": metric.description,
            "unit": metric.unit,
            "params": self.params,
            "sources": list(self.sources),
            "frames": self.records(),
            "summary": self.summary(),
        }

    def to_csv(self) -> str:
        """CSV text: a header row, then one row per frame (empty cell where undefined)."""
        buffer = io.StringIO()
        records = self.records()
        fields = ["index", "name"] + (["other_name"] if self.compared else []) + self.columns()
        writer = csv.DictWriter(buffer, fieldnames=fields, lineterminator="\n")
        writer.writeheader()
        writer.writerows({k: ("" if v is None else v) for k, v in r.items()} for r in records)
        return buffer.getvalue()

    def to_json(self) -> str:
        """JSON text of :meth:`to_dict` (undefined values are null)."""
        return json.dumps(self.to_dict(), indent=2) + "\n"

    def mean_gain(self) -> float | None:
        """Mean per-frame ratio OTHER / IN over frames where it is defined."""
        return self.summary()["ratio"]["mean"] if self.compared else None


def difference_heatmap(
    image_in: np.ndarray, image_other: np.ndarray, limit: float = HEATMAP_LIMIT
) -> np.ndarray:
    """Jet-coloured ||grad OTHER|| - ||grad IN|| of two ``(H, W)`` float32 [0, 1] frames.

    Magnitudes use the paper's operator (Sobel / 8, gray levels/pixel on the 0-255 scale);
    the difference is clipped to [-limit, limit] and mapped linearly onto OpenCV's
    ``COLORMAP_JET``: -limit dark blue, 0 the middle (light green), +limit dark red.
    Returns ``(H, W, 3)`` float32 RGB in [0, 1].
    """
    if image_in.shape != image_other.shape:
        raise HdrvoError(f"heatmap frames differ in size: {image_in.shape} vs {image_other.shape}")
    diff = gradient_magnitude(image_other) - gradient_magnitude(image_in)
    levels = np.rint((np.clip(diff, -limit, limit) + limit) * (255.0 / (2.0 * limit)))
    bgr = cv2.applyColorMap(levels.astype(np.uint8), cv2.COLORMAP_JET)
    return bgr[:, :, ::-1].astype(np.float32) / np.float32(255.0)


def measure(
    frames: NamedFrames,
    others: NamedFrames | None = None,
    *,
    metric: str = "paper",
    params: dict[str, float] | None = None,
    sources: tuple[str, ...] = ("IN", "OTHER"),
    on_pair: Callable[[FrameStat, np.ndarray, np.ndarray | None], None] | None = None,
) -> GradStats:
    """Metric of every ``(name, (H, W) float32 [0, 1])`` frame, and of ``others`` alongside.

    ``others`` must yield as many frames, each the size of its partner; ``sources`` names the
    two sequences in reports and errors. ``on_pair(stat, image_in, image_other)`` is called
    after each frame (progress, heatmaps). Raises :class:`HdrvoError` on a count or size
    mismatch.
    """
    chosen = get_metric(metric)
    params = {**chosen.defaults, **(params or {})}
    stats = GradStats(metric, params, tuple(sources[: 1 if others is None else 2]))
    pairs = zip_longest(frames, others if others is not None else (), fillvalue=None)
    for index, (first, second) in enumerate(pairs):
        if others is not None and (first is None or second is None):
            shorter = stats.sources[0] if first is None else stats.sources[1]
            raise HdrvoError(
                f"{shorter} ends after {index} frames but the other sequence has more; "
                "compared sequences must have the same frame count"
            )
        name, image = first
        stat = FrameStat(index, name, chosen(image, **params))
        other_image = None
        if second is not None:
            stat.other_name, other_image = second
            if other_image.shape != image.shape:
                raise HdrvoError(
                    f"frame {index} differs in size: {name} {image.shape[::-1]} in "
                    f"{stats.sources[0]}, {stat.other_name} {other_image.shape[::-1]} in "
                    f"{stats.sources[1]}"
                )
            stat.other = chosen(other_image, **params)
        stats.rows.append(stat)
        if on_pair is not None:
            on_pair(stat, image, other_image)
    if not stats.rows:
        raise HdrvoError(f"no frames in {stats.sources[0]}")
    return stats


class GainMeter:
    """Running per-frame gain metric(output) / metric(input), e.g. for the enhance log.

    Keeps the per-frame ratios (``ratios``, frames with metric(input) = 0 left out) and the
    metric of every input and output frame (``values_in``, ``values_out``).
    """

    def __init__(self, metric: str = "paper", **params: float) -> None:
        self.metric = get_metric(metric)
        self.params = {**self.metric.defaults, **params}
        self.ratios: list[float] = []
        self.values_in: list[float] = []
        self.values_out: list[float] = []

    def add(self, image_in: np.ndarray, image_out: np.ndarray) -> float | None:
        """Add one pair of ``(H, W)`` float32 [0, 1] frames; returns its gain (None if g(in)=0)."""
        stat = FrameStat(0, "", self.metric(image_in, **self.params))
        stat.other = self.metric(image_out, **self.params)
        self.values_in.append(stat.value)
        self.values_out.append(stat.other)
        if stat.ratio is not None:
            self.ratios.append(stat.ratio)
        return stat.ratio

    @property
    def mean(self) -> float | None:
        """Mean per-frame gain over the frames added so far (None before any defined gain)."""
        return statistics.fmean(self.ratios) if self.ratios else None

    @property
    def mean_in(self) -> float | None:
        """Mean metric of the input frames (None before the first frame)."""
        return statistics.fmean(self.values_in) if self.values_in else None

    @property
    def mean_out(self) -> float | None:
        """Mean metric of the output frames (None before the first frame)."""
        return statistics.fmean(self.values_out) if self.values_out else None


def mean_gain(
    inputs: Iterable[np.ndarray], outputs: Iterable[np.ndarray], metric: str = "paper", **params
) -> float | None:
    """Mean per-frame gain over paired ``(H, W)`` float32 [0, 1] frames (see :class:`GainMeter`).

    Raises :class:`HdrvoError` when the two iterables differ in length.
    """
    meter = GainMeter(metric, **params)
    try:
        for image_in, image_out in zip(inputs, outputs, strict=True):
            meter.add(image_in, image_out)
    except ValueError as exc:
        raise HdrvoError(f"mean_gain: inputs and outputs differ in length ({exc})") from None
    return meter.mean


# --- outputs -----------------------------------------------------------------------------


def _write(path: Path, data: bytes) -> None:
    """Write ``data`` atomically to ``path``, creating its folder if needed."""
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(path, data)


def _png_bytes(rgb: np.ndarray, path: Path) -> bytes:
    ok, encoded = cv2.imencode(".png", to_uint(rgb, 8)[:, :, ::-1])
    if not ok:
        raise HdrvoError(f"could not encode PNG for {path}")
    return encoded.tobytes()


def _check_new(path: Path, overwrite: bool) -> None:
    if path.exists() and not overwrite:
        raise HdrvoError(f"output exists: {path} (use --overwrite to replace it)")
    if path.is_dir():
        raise HdrvoError(f"output is a folder, expected a file: {path}")


def _check_outside(folder: Path, sources: Iterable[str]) -> None:
    for source in sources:
        src = Path(source)
        if src.is_dir() and folder.resolve().is_relative_to(src.resolve()):
            raise HdrvoError(f"heatmap folder {folder} is inside the input {source}")


def plot_stats(stats: GradStats, size: tuple[int, int] = (800, 400)) -> np.ndarray:
    """The metric per frame of each sequence: ``(H, W, 3)`` float32 RGB in [0, 1]."""
    columns = stats.columns()[: len(stats.sources)]
    series = {
        label: [np.nan if v is None else v for v in stats.column(key)]
        for label, key in zip(stats.labels(), columns, strict=True)
    }
    unit = get_metric(stats.metric).unit
    return line_plot(
        series,
        size,
        title=f"{stats.metric} gradient information per frame",
        xlabel="frame",
        ylabel=unit,
    )


def _fmt(value: float | None, signed: bool = False) -> str:
    if value is None:
        return "-"
    return f"{value:{'+' if signed else ''}.5g}"


def render_tables(stats: GradStats, per_frame: bool = True) -> list[Table]:
    """Rich tables: the per-frame values (optional) and the summary."""
    metric = get_metric(stats.metric)
    params = ", ".join(f"{k}={v:g}" for k, v in stats.params.items())
    caption = f"{metric.description}{'; ' + params if params else ''}; unit: {metric.unit}"
    headers = stats.labels()
    if stats.compared:
        headers += ["ratio", "diff"]
    formats = [_fmt, _fmt, lambda v: "-" if v is None else f"{v:.3f}", lambda v: _fmt(v, True)]
    tables = []
    if per_frame:
        table = Table(title=f"{stats.metric} per frame", caption=caption)
        table.add_column("#", justify="right")
        table.add_column("frame")
        for header in headers:
            table.add_column(header, justify="right")
        for row in stats.rows:
            cells = [f(v) for f, v in zip(formats, stats.values(row), strict=False)]
            table.add_row(str(row.index), row.name, *cells)
        tables.append(table)
    summary = stats.summary()
    table = Table(
        title=f"{stats.metric} summary over {len(stats.rows)} frames",
        caption=None if per_frame else caption,
    )
    table.add_column("")
    for header in headers:
        table.add_column(header, justify="right")
    for stat in STATS:
        cells = [f(summary[key][stat]) for f, key in zip(formats, stats.columns(), strict=False)]
        table.add_row(stat, *cells)
    tables.append(table)
    return tables


# --- the command's library call ------------------------------------------------------------


def _gray_frames(source: FrameSource) -> Iterator[tuple[str, np.ndarray]]:
    for frame in source:
        yield frame.name, to_gray(frame.image)


def _measure_sources(
    first: FrameSource,
    second: FrameSource | None,
    metric: str,
    params: dict[str, float] | None,
    sources: tuple[str, ...],
    heatmap_dir: Path | None,
    overwrite: bool,
    show_progress: bool,
) -> GradStats:
    """:func:`measure` on open sources with a progress bar, writing heatmaps on the way."""
    with progress_bar(transient=True) as bar:
        task = bar.add_task("gradstats", total=first.count, visible=show_progress)

        def on_pair(stat: FrameStat, image_in: np.ndarray, image_other: np.ndarray | None):
            if heatmap_dir is not None and image_other is not None:
                path = heatmap_dir / (Path(stat.name).stem + ".png")
                _check_new(path, overwrite)
                _write(path, _png_bytes(difference_heatmap(image_in, image_other), path))
            bar.advance(task)

        return measure(
            _gray_frames(first),
            None if second is None else _gray_frames(second),
            metric=metric,
            params=params,
            sources=sources,
            on_pair=on_pair,
        )


def gradstats(
    source: str | Path,
    other: str | Path | None = None,
    *,
    metric: str = "paper",
    params: dict[str, float] | None = None,
    csv_path: str | Path | None = None,
    json_path: str | Path | None = None,
    heatmaps: str | Path | None = None,
    plot: str | Path | None = None,
    plot_size: tuple[int, int] = (800, 400),
    overwrite: bool = False,
    skip_bad: bool = False,
    console: Console | None = None,
    per_frame_table: bool = True,
    show_progress: bool = True,
) -> GradStats:
    """Measure ``source`` (and compare ``other``), print tables, write the requested files.

    Sources are anything :func:`hdrvo_cli.frames.open_source` reads (folder, video, zip,
    ``-``); frames are converted to gray (BT.601). ``csv_path`` / ``json_path`` of ``"-"``
    write to stdout (then no tables are printed); ``console`` receives the tables (None: no
    tables; ``per_frame_table=False``: the summary only). ``heatmaps`` (needs ``other``) is
    a folder for one PNG per frame, named after the IN frame. Existing files are refused
    unless ``overwrite``.
    """
    if heatmaps is not None and other is None:
        raise HdrvoError("--heatmaps needs a second sequence (OTHER) to compare with")
    if str(source) == "-" and str(other) == "-":
        raise HdrvoError("IN and OTHER cannot both be standard input ('-')")
    if str(csv_path) == "-" and str(json_path) == "-":
        raise HdrvoError("only one of --csv and --json can write to stdout ('-')")
    get_metric(metric)
    if plot is not None:
        check_size(plot_size)
    files = [Path(p) for p in (csv_path, json_path, plot) if p is not None and str(p) != "-"]
    for path in files:
        _check_new(path, overwrite)
    sources = (str(source),) if other is None else (str(source), str(other))
    heatmap_dir = None if heatmaps is None else Path(heatmaps)
    if heatmap_dir is not None:
        _check_outside(heatmap_dir, sources)

    with ExitStack() as stack:
        first = stack.enter_context(open_source(source, skip_bad=skip_bad))
        second = None
        if other is not None:
            second = stack.enter_context(open_source(other, skip_bad=skip_bad))
            exact = "video" not in (first.kind, second.kind)  # video counts are estimates
            if exact and None not in (first.count, second.count) and first.count != second.count:
                raise HdrvoError(
                    f"{source} has {first.count} frames but {other} has {second.count}; "
                    "compared sequences must have the same frame count"
                )
        stats = _measure_sources(
            first, second, metric, params, sources, heatmap_dir, overwrite, show_progress
        )

    for path, text in ((csv_path, stats.to_csv), (json_path, stats.to_json)):
        if path is None:
            continue
        if str(path) == "-":
            sys.stdout.write(text())
            sys.stdout.flush()
        else:
            _write(Path(path), text().encode())
    if plot is not None:
        _write(Path(plot), _png_bytes(plot_stats(stats, plot_size), Path(plot)))
    if console is not None and "-" not in (str(csv_path), str(json_path)):
        for table in render_tables(stats, per_frame_table):
            console.print(table)
    return stats
