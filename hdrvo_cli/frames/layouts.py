"""Dataset layouts that VO tools read, detected on input and mirrored on output.

* DSO / TUM-monoVO: ``images/`` or ``images.zip``, ``times.txt`` (``id t [exposure_ms]``),
  ``camera.txt``, optional ``pcalib.txt`` and ``vignette.png``. The output gets the same
  image container, ``camera.txt`` copied, and ``times.txt`` with its first two columns only:
  the enhanced frames no longer have the recorded exposure, and DSO rescales brightness by
  exposure ratios even with ``mode=1``. ``pcalib.txt``/``vignette.png`` are not copied
  (photometric calibration does not describe enhanced frames).
* EuRoC camera folder: ``data/<stamp_ns>.png``, ``data.csv``, ``sensor.yaml``, found at the
  given path, under ``cam0/`` or under ``mav0/cam0/``; the output mirrors that relative path
  with ``data.csv`` (rows of the frames written) and ``sensor.yaml``.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

from .atomic import atomic_write

log = logging.getLogger("hdrvo")


@dataclass
class WrittenFrame:
    """A frame a sink holds in its output: source position and output file name."""

    index: int
    name: str


@dataclass
class DsoLayout:
    """A DSO / TUM-monoVO sequence folder (see the module docstring)."""

    root: Path
    images: Path
    times_rows: list[tuple[str, str]] | None = None
    kind: str = "dso"
    dropped: list[str] = field(default_factory=list)

    def timestamps(self, names: list[str]) -> list[float | None]:
        """Seconds per image; times.txt lines pair with images by position, as in DSO."""
        rows = self.times_rows
        if rows is None:
            return [None] * len(names)
        if len(rows) != len(names):
            log.warning(
                "%s has %d lines for %d images; DSO ignores such a file, so the output gets "
                "no times.txt",
                self.root / "times.txt",
                len(rows),
                len(names),
            )
            self.times_rows = None
            return [None] * len(names)
        return [float(t) for _, t in rows]

    def output_images(self, dst: Path) -> Path:
        """Where the mirrored output keeps its frames."""
        return dst / self.images.name

    def finish(self, dst: Path, written: list[WrittenFrame]) -> None:
        """Write ``times.txt`` (two columns) and copy ``camera.txt`` into ``dst``."""
        if self.times_rows is not None:
            lines = [" ".join(self.times_rows[w.index]) + "\n" for w in written]
            atomic_write(dst / "times.txt", "".join(lines).encode())
        camera = self.root / "camera.txt"
        if camera.is_file():
            atomic_write(dst / "camera.txt", camera.read_bytes())

    def describe(self) -> None:
        """Log what the mirrored output leaves out and why."""
        if self.times_rows and self.dropped:
            log.info("times.txt: the exposure column is dropped (enhanced frames do not have it)")
        skipped = [n for n in ("pcalib.txt", "vignette.png") if (self.root / n).exists()]
        if skipped:
            log.info(
                "not copying %s: photometric calibration does not apply to enhanced frames "
                "(run DSO with mode=1)",
                " and ".join(skipped),
            )


@dataclass
class EurocLayout:
    """An EuRoC camera folder ``<root>/<camera>/{data/, data.csv, sensor.yaml}``."""

    root: Path
    camera: str
    csv_header: list[str]
    stamps: dict[str, str]
    kind: str = "euroc"
    names: list[str] = field(default_factory=list)

    @property
    def images(self) -> Path:
        return self.root / self.camera / "data"

    def timestamps(self, names: list[str]) -> list[float | None]:
        """Seconds per image from data.csv's nanosecond stamps, matched by file name."""
        self.names = names
        missing = sum(name not in self.stamps for name in names)
        if missing:
            csv = self.root / self.camera / "data.csv"
            log.warning("%d images have no row in %s", missing, csv)
        return [int(self.stamps[n]) * 1e-9 if n in self.stamps else None for n in names]

    def output_images(self, dst: Path) -> Path:
        return dst / self.camera / "data"

    def finish(self, dst: Path, written: list[WrittenFrame]) -> None:
        """Write data.csv rows of the written frames (source names map to output names) and
        copy sensor.yaml."""
        out = dst / self.camera
        by_index = {w.index: w.name for w in written}
        rows = [
            f"{self.stamps[name]},{by_index[i]}\n"
            for i, name in enumerate(self.names)
            if i in by_index and name in self.stamps
        ]
        atomic_write(out / "data.csv", "".join(self.csv_header + rows).encode())
        sensor = self.root / self.camera / "sensor.yaml"
        if sensor.is_file():
            atomic_write(out / "sensor.yaml", sensor.read_bytes())

    def describe(self) -> None:
        log.info("EuRoC layout: mirroring %s/{data/, data.csv, sensor.yaml}", self.camera)


Layout = DsoLayout | EurocLayout


def _read_times(path: Path) -> tuple[list[tuple[str, str]], bool]:
    rows, exposure = [], False
    for line in path.read_text().splitlines():
        tokens = line.split()
        if not tokens or tokens[0].startswith("#"):
            continue
        rows.append((tokens[0], tokens[1] if len(tokens) > 1 else "0"))
        exposure = exposure or len(tokens) > 2
    return rows, exposure


def _read_euroc_csv(path: Path) -> tuple[list[str], dict[str, str]]:
    header, stamps = [], {}
    for line in path.read_text().splitlines(keepends=True):
        if line.startswith("#"):
            header.append(line)
            continue
        stamp, _, name = line.strip().partition(",")
        if name:
            stamps[name.strip()] = stamp.strip()
    return header, stamps


def detect_layout(path: Path) -> Layout | None:
    """The DSO or EuRoC layout rooted at folder ``path``, or None for anything else."""
    images = next((path / n for n in ("images", "images.zip") if (path / n).exists()), None)
    if images is not None and ((path / "times.txt").is_file() or (path / "camera.txt").is_file()):
        layout = DsoLayout(path, images)
        if (path / "times.txt").is_file():
            layout.times_rows, exposure = _read_times(path / "times.txt")
            layout.dropped = ["exposure"] if exposure else []
        return layout
    for camera in ("", "cam0", "mav0/cam0"):
        folder = path / camera if camera else path
        if (folder / "data").is_dir() and (folder / "data.csv").is_file():
            header, stamps = _read_euroc_csv(folder / "data.csv")
            return EurocLayout(path, camera, header, stamps)
    return None
