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
* RPG event-camera / TUM style: ``images/`` with ``images.txt`` (or ``rgb/`` with
  ``rgb.txt``), rows ``t images/NAME``, and ``calib.txt``; mirrored the same way.

A timestamp file (``times.txt``, ``data.csv``, ``images.txt``/``rgb.txt``) must agree with
the images: one line per image for DSO (it pairs them by position), one row per image and no
row without one for the listings. Otherwise reading stops with an HdrvoError, unless the
layout was detected with ``timestamps="ignore"``: then the file is neither read nor mirrored.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import HdrvoError
from .atomic import atomic_write

log = logging.getLogger("hdrvo")
TIMESTAMPS = ("check", "ignore")  # what to do with a layout's timestamp file (see above)


def _seconds(text: str, source: Path) -> float:
    """A timestamp field as a float; HdrvoError naming ``source`` if it is not a number."""
    try:
        return float(text)
    except ValueError:
        raise HdrvoError(f"{source}: timestamp '{text}' is not a number") from None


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
    has_exposure: bool = False
    ignored: bool = False  # times.txt exists but is neither read nor mirrored

    def timestamps(self, names: list[str]) -> list[float | None]:
        """Seconds per image; times.txt lines pair with images by position, as in DSO.

        A line count other than the image count is an HdrvoError naming both counts.
        """
        rows = self.times_rows
        if rows is None:
            return [None] * len(names)
        times = self.root / "times.txt"
        if len(rows) != len(names):
            raise HdrvoError(
                f"{times} has {len(rows)} lines for {len(names)} images in {self.images}; DSO "
                f"would ignore every timestamp (fix it, or pass --timestamps ignore to write "
                f"the frames without times.txt)"
            )
        return [_seconds(t, times) for _, t in rows]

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
        if self.ignored:
            log.info("ignoring times.txt (--timestamps ignore): the output has none")
        if self.times_rows and self.has_exposure:
            log.info("times.txt: the exposure column is dropped (enhanced frames do not have it)")
        skipped = [n for n in ("pcalib.txt", "vignette.png") if (self.root / n).exists()]
        if skipped:
            log.info(
                "not copying %s: photometric calibration does not apply to enhanced frames "
                "(run DSO with mode=1)",
                " and ".join(skipped),
            )


@dataclass
class ListedLayout:
    """Images in a folder plus a listing of ``stamp<separator>[prefix]name`` rows.

    EuRoC: ``<base>/data/`` and ``<base>/data.csv`` (nanosecond stamps, ``,``), with
    ``sensor.yaml``; RPG / TUM: ``images/`` and ``images.txt`` (or ``rgb/`` and ``rgb.txt``,
    seconds, space, names prefixed by the folder), with ``calib.txt``. ``base`` is the
    listing's folder relative to ``root`` (``""``, ``cam0`` or ``mav0/cam0`` for EuRoC).
    """

    root: Path
    base: str
    folder: str
    listing: str
    kind: str
    separator: str
    stamp_scale: float
    copies: tuple[str, ...]
    header: list[str] = field(default_factory=list)
    stamps: dict[str, str] = field(default_factory=dict)
    names: list[str] = field(default_factory=list)
    rows: int = 0
    ignored: bool = False  # the listing exists but is neither read nor mirrored

    @property
    def prefix(self) -> str:
        return "" if self.kind == "euroc" else self.folder + "/"

    @property
    def images(self) -> Path:
        return self.root / self.base / self.folder

    def read_listing(self) -> None:
        """Parse the listing: ``#`` lines are the header, other lines map names to stamps."""
        for line in (
            (self.root / self.base / self.listing).read_text(errors="replace").splitlines(True)
        ):
            if line.startswith("#"):
                self.header.append(line)
                continue
            sep = self.separator if self.separator.strip() else None
            parts = line.strip().split(sep, 1)
            if len(parts) == 2:
                self.stamps[parts[1].strip().rsplit("/", 1)[-1]] = parts[0].strip()
                self.rows += 1

    def timestamps(self, names: list[str]) -> list[float | None]:
        """Seconds per image from the listing, matched by file name.

        An image without a row, or a row without an image, is an HdrvoError naming the counts.
        """
        self.names = names
        if self.ignored:
            return [None] * len(names)
        listing = self.root / self.base / self.listing
        unlisted = sum(name not in self.stamps for name in names)
        orphans = len(self.stamps.keys() - set(names))
        if unlisted or orphans:
            raise HdrvoError(
                f"{listing} has {self.rows} rows for {len(names)} images in {self.images} "
                f"({unlisted} images without a row, {orphans} rows without an image); fix it, "
                f"or pass --timestamps ignore to write the frames without {self.listing}"
            )
        return [_seconds(self.stamps[n], listing) * self.stamp_scale for n in names]

    def output_images(self, dst: Path) -> Path:
        return dst / self.base / self.folder

    def finish(self, dst: Path, written: list[WrittenFrame]) -> None:
        """Write the listing's rows for the written frames (source names map to output
        names) and copy the calibration files."""
        out = dst / self.base
        if not self.ignored:
            by_index = {w.index: w.name for w in written}
            rows = [
                f"{self.stamps[name]}{self.separator}{self.prefix}{by_index[i]}\n"
                for i, name in enumerate(self.names)
                if i in by_index
            ]
            atomic_write(out / self.listing, "".join(self.header + rows).encode())
        for name in self.copies:
            if (self.root / self.base / name).is_file():
                atomic_write(out / name, (self.root / self.base / name).read_bytes())

    def describe(self) -> None:
        where = f"{self.base}/" if self.base else ""
        listing = () if self.ignored else (self.listing,)
        files = ", ".join((f"{self.folder}/", *listing) + self.copies)
        log.info("%s layout: mirroring %s{%s}", self.kind, where, files)
        if self.ignored:
            log.info("ignoring %s (--timestamps ignore): the output has none", self.listing)
        other = (self.root / self.base).parent / "cam1"
        if self.kind == "euroc" and self.base and other.is_dir():
            log.info("only cam0 is enhanced; run again on %s for stereo", other)


Layout = DsoLayout | ListedLayout


def _read_times(path: Path) -> tuple[list[tuple[str, str]], bool]:
    rows, exposure = [], False
    for line in path.read_text(errors="replace").splitlines():
        tokens = line.split()
        if not tokens or tokens[0].startswith("#"):
            continue
        rows.append((tokens[0], tokens[1] if len(tokens) > 1 else "0"))
        exposure = exposure or len(tokens) > 2
    return rows, exposure


def detect_layout(path: Path, timestamps: str = "check") -> Layout | None:
    """The DSO, EuRoC or RPG/TUM layout rooted at folder ``path``, or None for anything else.

    ``timestamps``: "check" reads its timestamp file (checked against the images when they
    are listed), "ignore" neither reads nor mirrors it.
    """
    if timestamps not in TIMESTAMPS:
        raise HdrvoError(f"timestamps must be one of {TIMESTAMPS}, not {timestamps!r}")
    ignore = timestamps == "ignore"
    images = next((path / n for n in ("images", "images.zip") if (path / n).exists()), None)
    if images is not None and ((path / "times.txt").is_file() or (path / "camera.txt").is_file()):
        layout = DsoLayout(path, images, ignored=ignore and (path / "times.txt").is_file())
        if (path / "times.txt").is_file() and not ignore:
            layout.times_rows, layout.has_exposure = _read_times(path / "times.txt")
        return layout
    candidates = [(base, "data", "data.csv") for base in ("", "cam0", "mav0/cam0")]
    candidates += [("", "images", "images.txt"), ("", "rgb", "rgb.txt")]
    for base, folder, listing in candidates:
        if (path / base / folder).is_dir() and (path / base / listing).is_file():
            if listing == "data.csv":
                layout = ListedLayout(
                    path, base, folder, listing, "euroc", ",", 1e-9, ("sensor.yaml",)
                )
            else:
                layout = ListedLayout(
                    path, base, folder, listing, "listed", " ", 1.0, ("calib.txt",)
                )
            layout.ignored = ignore
            if not ignore:
                layout.read_listing()
            return layout
    return None
