"""Frame sources: image folders, zips of images, single images, video files and y4m streams
(``-`` = stdin).

Every source is an iterable of :class:`Frame` that holds one decoded frame at a time.
"""

from __future__ import annotations

import logging
import os
import statistics
import sys
import zipfile
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

from ..errors import HdrvoError
from .codec import decode_image
from .frame import Frame, generated_name, is_image_name, natural_key
from .layouts import Layout, detect_layout
from .video import VIDEO_EXTENSIONS, VideoReader
from .y4m import read_frames, read_header

log = logging.getLogger("hdrvo")


class FrameSource:
    """Iterable of :class:`Frame`; use as a context manager so files are closed.

    Attributes: ``kind`` (``folder``, ``zip``, ``image``, ``video``, ``y4m``, ``dso``,
    ``euroc``, ``listed``), ``path`` (None for stdin), ``count`` (frames expected, None if unknown;
    estimated from the duration for video), ``layout`` (the dataset layout or None), ``fps``
    (None if unknown), ``skipped`` (frames passed over as unreadable with ``skip_bad``).
    """

    kind = "source"
    path: Path | None = None
    count: int | None = None
    layout: Layout | None = None
    fps: float | None = None
    skipped = 0

    def __iter__(self) -> Iterator[Frame]:
        raise NotImplementedError

    def close(self) -> None:
        """Release open files."""

    def __enter__(self) -> FrameSource:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _FolderFiles:
    """Image files directly inside a folder (hidden files and other extensions ignored)."""

    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.names = sorted(
            (e.name for e in os.scandir(folder) if e.is_file() and is_image_name(e.name)),
            key=natural_key,
        )

    def read(self, name: str) -> bytes:
        try:
            return (self.folder / name).read_bytes()
        except OSError as exc:
            raise HdrvoError(f"cannot read {self.folder / name}: {exc.strerror}") from None

    def label(self, name: str) -> str:
        return str(self.folder / name)

    def close(self) -> None:
        pass


class _OneFile(_FolderFiles):
    """A single image file, read as a sequence of one frame."""

    def __init__(self, path: Path) -> None:
        self.folder, self.names = path.parent, [path.name]


class _ZipFiles:
    """Image entries of a zip archive; entries are named by their base name."""

    def __init__(self, path: Path) -> None:
        self.path = path
        try:
            self.archive = zipfile.ZipFile(path)
        except (zipfile.BadZipFile, OSError) as exc:
            raise HdrvoError(f"cannot open zip {path}: {exc}") from None
        entries = {}
        for info in self.archive.infolist():
            base = info.filename.rsplit("/", 1)[-1]
            if info.is_dir() or info.filename.startswith("__MACOSX/") or not is_image_name(base):
                continue
            if base in entries:
                raise HdrvoError(f"{path} holds two images named {base} in different folders")
            entries[base] = info
        self.entries = entries
        self.names = sorted(entries, key=natural_key)

    def read(self, name: str) -> bytes:
        try:
            return self.archive.read(self.entries[name])
        except (zipfile.BadZipFile, zlib.error, OSError) as exc:
            raise HdrvoError(f"cannot read {self.label(name)}: {exc}") from None

    def label(self, name: str) -> str:
        return f"{self.path}:{self.entries[name].filename}"

    def close(self) -> None:
        self.archive.close()


def _fps_from(timestamps: list[float | None]) -> float | None:
    """Frame rate from the median timestamp step, None without usable timestamps."""
    pairs = zip(timestamps[:-1], timestamps[1:], strict=True)
    steps = [b - a for a, b in pairs if a is not None and b is not None]
    step = statistics.median(steps) if steps else 0.0
    return 1.0 / step if step > 0 else None


class ImageFilesSource(FrameSource):
    """Frames from image files in a folder or zip (or one image file), in natural name order.

    A frame that does not decode stops the run (HdrvoError naming the file) or, with
    ``skip_bad``, is logged and skipped; a frame whose size differs from the first frame's
    always stops it.
    """

    def __init__(
        self,
        files: _FolderFiles | _ZipFiles,
        kind: str,
        path: Path,
        *,
        skip_bad: bool,
        layout: Layout | None = None,
    ) -> None:
        if not files.names:
            hint = f" (did you mean {path / 'images'}?)" if (path / "images").is_dir() else ""
            files.close()
            raise HdrvoError(f"no images in {path}{hint}")
        self.files, self.kind, self.path, self.layout = files, kind, path, layout
        self.skip_bad = skip_bad
        self.count = len(files.names)
        self.timestamps = layout.timestamps(files.names) if layout else [None] * self.count
        self.fps = _fps_from(self.timestamps)

    def __iter__(self) -> Iterator[Frame]:
        shape = None
        for index, name in enumerate(self.files.names):
            label = self.files.label(name)
            try:
                image, depth = decode_image(self.files.read(name), label)
            except HdrvoError as exc:
                if not self.skip_bad:
                    raise
                self.skipped += 1
                log.warning("skipping %s", exc)
                continue
            if shape is None:
                shape = image.shape[:2]
            elif image.shape[:2] != shape:
                raise HdrvoError(
                    f"{label} is {image.shape[1]}x{image.shape[0]} but earlier frames are "
                    f"{shape[1]}x{shape[0]}; a sequence needs one resolution"
                )
            yield Frame(image, name, index, self.timestamps[index], depth)

    def close(self) -> None:
        self.files.close()


class VideoSource(FrameSource):
    """Frames of a video file, named ``frame_000000.png`` onwards, timestamps index / fps.

    A stream that ends before the frame count its container announces (a truncated file) is
    logged as a warning, or with ``strict`` raised as an HdrvoError, once the frames run out.
    """

    kind = "video"

    def __init__(self, path: Path, *, strict: bool = False) -> None:
        self.path, self.strict = path, strict
        self.reader = VideoReader(path)
        self.fps, self.count = self.reader.fps, self.reader.count

    def __iter__(self) -> Iterator[Frame]:
        decoded = 0
        for index, image in enumerate(self.reader):
            stamp = index / self.fps if self.fps else None
            yield Frame(image, generated_name(index), index, stamp, self.reader.bit_depth)
            decoded = index + 1
        if self.count is not None and decoded < self.count:
            message = (
                f"video {self.path} ended early, at frame {decoded} of the {self.count} its "
                f"container announces (a truncated file?)"
            )
            if self.strict:
                raise HdrvoError(message)
            log.warning("%s; use --strict to make this an error", message)


class Y4mSource(FrameSource):
    """Frames of a y4m stream (a ``.y4m`` file, or standard input when ``path`` is None)."""

    kind = "y4m"

    def __init__(self, stream: BinaryIO, path: Path | None) -> None:
        self.stream, self.path = stream, path
        self.label = str(path) if path else "standard input"
        self.header = read_header(stream, self.label)
        self.fps = self.header.fps

    def __iter__(self) -> Iterator[Frame]:
        depth = 8 if self.header.bits == 8 else 16
        for index, image in enumerate(read_frames(self.stream, self.header, self.label)):
            stamp = index / self.fps if self.fps else None
            yield Frame(image, generated_name(index), index, stamp, depth)

    def close(self) -> None:
        if self.path is not None:
            self.stream.close()


def open_source(
    path: str | Path, *, skip_bad: bool = False, strict: bool = False, timestamps: str = "check"
) -> FrameSource:
    """Open ``path`` as a frame source, chosen by what it is.

    ``-``: y4m on standard input; a folder: a DSO or EuRoC layout if it is one, else the images
    in it (png, jpg, tif, pgm, ppm, bmp); ``.zip``: images in the archive; an image file: a
    sequence of that one frame; ``.y4m``: a y4m file; ``.mp4``/``.avi``/``.mkv``/ ``.mov``: a
    video. ``skip_bad`` skips image files that do not decode instead of stopping; ``strict``
    makes a video shorter than its container announces an error, not a warning; ``timestamps``
    ("check" or "ignore") is what to do with a layout's timestamp file (see
    :mod:`hdrvo_cli.frames.layouts`).
    """
    if str(path) == "-":
        if sys.stdin.isatty():
            raise HdrvoError("standard input is a terminal; pipe a y4m stream into it")
        return Y4mSource(sys.stdin.buffer, None)
    path = Path(path)
    if not path.exists():
        raise HdrvoError(f"input not found: {path}")
    suffix = path.suffix.lower()
    if path.is_dir():
        layout = detect_layout(path, timestamps)
        if layout is None:
            return ImageFilesSource(_FolderFiles(path), "folder", path, skip_bad=skip_bad)
        images = layout.images
        files = _ZipFiles(images) if images.suffix == ".zip" else _FolderFiles(images)
        return ImageFilesSource(files, layout.kind, path, skip_bad=skip_bad, layout=layout)
    if suffix == ".zip":
        return ImageFilesSource(_ZipFiles(path), "zip", path, skip_bad=skip_bad)
    if suffix == ".y4m":
        return Y4mSource(open(path, "rb"), path)
    if suffix in VIDEO_EXTENSIONS:
        return VideoSource(path, strict=strict)
    if is_image_name(path.name):
        return ImageFilesSource(_OneFile(path), "image", path, skip_bad=skip_bad)
    raise HdrvoError(
        f"unsupported input {path}: give a folder of images, an image, a .zip, a video "
        f"({', '.join(VIDEO_EXTENSIONS)}), a .y4m file or - for y4m on standard input"
    )


def iter_frames(path: str | Path, *, skip_bad: bool = False) -> Iterator[Frame]:
    """Shortcut: yield the frames of ``open_source(path)`` and close it afterwards."""
    with open_source(path, skip_bad=skip_bad) as source:
        yield from source
