"""Frame sinks: image folders, zips, single images, video files, y4m streams (``-`` = stdout)
and mirrored DSO/EuRoC layouts.

Sinks are context managers: leaving the block normally finishes the output; leaving it on an
exception keeps only complete files (frames already renamed into a folder stay, a partial
zip, video or y4m file is deleted). Existing outputs are refused unless ``overwrite``.
"""

from __future__ import annotations

import logging
import os
import sys
import zipfile
from pathlib import Path
from typing import BinaryIO

import numpy as np

from ..errors import HdrvoError
from ..imageconv import to_gray
from .atomic import atomic_write, partial_path, remove_partials
from .codec import check_encodable, encode_image
from .frame import Frame, is_image_name
from .layouts import Layout, WrittenFrame
from .sources import FrameSource
from .video import VIDEO_EXTENSIONS, VideoWriter
from .y4m import format_frame, format_header

log = logging.getLogger("hdrvo")

FORMATS = ("png", "jpg", "jpeg", "tif", "tiff", "pgm", "ppm", "bmp")
DEFAULT_FPS = 30.0


class FrameSink:
    """Writes frames; attributes ``kind``, ``path`` (None for stdout), ``written`` (frames
    written) and ``kept`` (frames an earlier run wrote, kept by ``resume``)."""

    kind = "sink"
    path: Path | None = None

    def __init__(self) -> None:
        self.written = 0
        self.kept = 0

    def write(self, frame: Frame) -> None:
        """Write one frame (image float32 in [0, 1], gray or RGB as the sink allows)."""
        raise NotImplementedError

    def resumed(self, frame: Frame) -> bool:
        """True if an earlier run already wrote ``frame`` and ``resume`` keeps it."""
        return False

    def close(self) -> None:
        """Finish the output."""

    def abort(self) -> None:
        """Stop after an error, leaving no partial file behind."""
        self.close()

    def __enter__(self) -> FrameSink:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def _refuse_existing(path: Path, overwrite: bool, resume: bool = False) -> None:
    """Raise unless ``path`` is absent, an empty folder, or the flags allow reusing it."""
    if not path.exists() or overwrite or resume:
        return
    if path.is_dir() and not any(path.iterdir()):
        return
    also = " or --resume to continue it" if path.is_dir() else ""
    raise HdrvoError(f"output {path} already exists; use --overwrite to replace it{also}")


def _output_name(name: str, extension: str | None) -> str:
    stem, dot, suffix = name.rpartition(".")
    if not dot:
        stem, suffix = name, "png"
    return f"{stem}.{extension or suffix}"


class FolderSink(FrameSink):
    """One image file per frame in ``folder``, named after the frame (extension replaced by
    ``extension`` if given), written atomically."""

    kind = "folder"

    def __init__(
        self,
        folder: Path,
        *,
        extension: str | None,
        bit_depth: int,
        overwrite: bool,
        resume: bool,
        check: bool = True,
    ) -> None:
        super().__init__()
        if folder.exists() and not folder.is_dir():
            raise HdrvoError(f"output {folder} exists and is not a folder")
        if check:
            _refuse_existing(folder, overwrite, resume)
        folder.mkdir(parents=True, exist_ok=True)
        remove_partials(folder)
        self.path, self.extension, self.bit_depth = folder, extension, bit_depth
        self.resume = resume
        self.names: set[str] = set()

    def name_for(self, frame: Frame) -> str:
        """The output file name of ``frame``."""
        return _output_name(frame.name, self.extension)

    def write(self, frame: Frame) -> None:
        name = self.name_for(frame)
        atomic_write(
            self.path / name,
            encode_image(frame.image, "." + name.rpartition(".")[2], self.bit_depth),
        )
        self.names.add(name)
        self.written += 1

    def resumed(self, frame: Frame) -> bool:
        name = self.name_for(frame)
        if self.resume and (self.path / name).is_file():
            self.names.add(name)
            self.kept += 1
            return True
        return False

    def close(self) -> None:
        stale = sum(
            1 for e in os.scandir(self.path) if is_image_name(e.name) and e.name not in self.names
        )
        if stale:
            log.warning(
                "%s holds %d image files this run did not write (from an earlier run?); DSO "
                "reads every file there",
                self.path,
                stale,
            )


class ZipSink(FrameSink):
    """Frames as image entries of a zip archive (stored, PNG is already compressed),
    written to a temporary file and renamed into place when complete."""

    kind = "zip"

    def __init__(self, path: Path, *, extension: str | None, bit_depth: int, overwrite: bool):
        super().__init__()
        _refuse_existing(path, overwrite)
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path, self.extension, self.bit_depth = path, extension, bit_depth
        self.tmp = partial_path(path)
        self.archive = zipfile.ZipFile(self.tmp, "w", zipfile.ZIP_STORED)

    def name_for(self, frame: Frame) -> str:
        return _output_name(frame.name, self.extension)

    def write(self, frame: Frame) -> None:
        name = self.name_for(frame)
        extension = "." + name.rpartition(".")[2]
        self.archive.writestr(name, encode_image(frame.image, extension, self.bit_depth))
        self.written += 1

    def close(self) -> None:
        self.archive.close()
        os.replace(self.tmp, self.path)

    def abort(self) -> None:
        self.archive.close()
        self.tmp.unlink(missing_ok=True)


class ImageSink(FrameSink):
    """The one frame of a single-frame input as an image file at ``path`` (its extension
    gives the format), written atomically when the sink finishes; a second frame is an
    error and leaves no file."""

    kind = "image"

    def __init__(self, path: Path, *, bit_depth: int, overwrite: bool) -> None:
        super().__init__()
        check_encodable(path.suffix, bit_depth)
        _refuse_existing(path, overwrite)
        self.path, self.bit_depth = path, bit_depth
        self.data: bytes | None = None

    def write(self, frame: Frame) -> None:
        if self.data is not None:
            raise HdrvoError(f"output {self.path} is one image file but the input has more "
                             "than one frame; give a folder, .zip, video or .y4m output")
        self.data = encode_image(frame.image, self.path.suffix, self.bit_depth)
        self.written += 1

    def close(self) -> None:
        if self.data is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            atomic_write(self.path, self.data)

    def abort(self) -> None:
        self.data = None


def _gray(frame: Frame) -> np.ndarray:
    """Video and y4m carry gray: RGB frames are converted with BT.601 luma."""
    return to_gray(frame.image)


class VideoSink(FrameSink):
    """Frames as a gray video (see :mod:`hdrvo_cli.frames.video` for the codecs), written to
    a temporary file and renamed into place when complete."""

    kind = "video"

    def __init__(
        self, path: Path, *, fps: float, bit_depth: int, lossless: bool, overwrite: bool
    ) -> None:
        super().__init__()
        _refuse_existing(path, overwrite)
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path, self.tmp = path, partial_path(path)
        self.writer = VideoWriter(self.tmp, fps, bit_depth, lossless)

    def write(self, frame: Frame) -> None:
        self.writer.write(_gray(frame))
        self.written += 1

    def close(self) -> None:
        self.writer.close()
        if self.written:
            os.replace(self.tmp, self.path)

    def abort(self) -> None:
        try:
            self.writer.close()
        finally:
            self.tmp.unlink(missing_ok=True)


class Y4mSink(FrameSink):
    """Frames as a y4m stream to ``stream`` (stdout) or to a ``.y4m`` file at ``path``."""

    kind = "y4m"

    def __init__(
        self,
        *,
        fps: float,
        bit_depth: int,
        colour: str,
        overwrite: bool = False,
        path: Path | None = None,
        stream: BinaryIO | None = None,
    ) -> None:
        super().__init__()
        if colour not in ("mono", "420"):
            raise HdrvoError(f"y4m output colour must be mono or 420, not {colour}")
        self.fps, self.bit_depth, self.colour, self.path = fps, bit_depth, colour, path
        self.tmp = None
        if path is not None:
            _refuse_existing(path, overwrite)
            path.parent.mkdir(parents=True, exist_ok=True)
            self.tmp = partial_path(path)
            stream = open(self.tmp, "wb")
        self.stream = stream
        self.size: tuple[int, int] | None = None

    def write(self, frame: Frame) -> None:
        gray = _gray(frame)
        if self.size is None:
            self.size = gray.shape
            self.stream.write(
                format_header(gray.shape[1], gray.shape[0], self.fps, self.bit_depth, self.colour)
            )
        elif gray.shape != self.size:
            raise HdrvoError(f"y4m frames must keep one size: {gray.shape} after {self.size}")
        self.stream.write(format_frame(gray, self.bit_depth, self.colour))
        self.written += 1

    def close(self) -> None:
        self.stream.flush()
        if self.tmp is not None:
            self.stream.close()
            os.replace(self.tmp, self.path)

    def abort(self) -> None:
        if self.tmp is None:
            return
        self.stream.close()
        self.tmp.unlink(missing_ok=True)


class LayoutSink(FrameSink):
    """Mirrors a DSO/EuRoC input layout at ``root``: frames go to the layout's image
    container, metadata files are written when the sink finishes."""

    def __init__(self, layout: Layout, root: Path, inner: FolderSink | ZipSink) -> None:
        super().__init__()
        self.layout, self.path, self.inner, self.kind = layout, root, inner, layout.kind
        self.records: list[WrittenFrame] = []
        layout.describe()

    def write(self, frame: Frame) -> None:
        self.inner.write(frame)
        self.written += 1
        self.records.append(WrittenFrame(frame.index, self.inner.name_for(frame)))

    def resumed(self, frame: Frame) -> bool:
        if not self.inner.resumed(frame):
            return False
        self.kept += 1
        self.records.append(WrittenFrame(frame.index, self.inner.name_for(frame)))
        return True

    def close(self) -> None:
        self.inner.close()
        self.layout.finish(self.path, self.records)

    def abort(self) -> None:
        self.inner.abort()
        if isinstance(self.inner, FolderSink):
            self.layout.finish(self.path, self.records)


def check_separate(src: Path, dst: Path) -> None:
    """Refuse an output that is, contains or lies inside the input."""
    s, d = src.resolve(), dst.resolve()
    if d == s:
        raise HdrvoError(f"output {dst} is the input; choose a separate output")
    if s in d.parents:
        raise HdrvoError(f"output {dst} is inside the input {src}; choose a separate output")
    if d in s.parents:
        raise HdrvoError(f"input {src} is inside the output {dst}; choose a separate output")


def _extension(format: str | None) -> str | None:
    if format is None:
        return None
    extension = format.lower().lstrip(".")
    if extension not in FORMATS:
        raise HdrvoError(f"unknown image format '{format}'; choose one of {', '.join(FORMATS)}")
    return extension


def _frame_rate(fps: float | None, like: FrameSource | None) -> float:
    if fps is not None:
        if not fps > 0:
            raise HdrvoError(f"--fps must be positive, got {fps}")
        return float(fps)
    if like is not None and like.fps:
        return like.fps
    log.info("the input has no frame rate; writing %g fps (set --fps)", DEFAULT_FPS)
    return DEFAULT_FPS


def _image_sink(path: Path, like: FrameSource | None, extension: str | None, bit_depth: int,
                overwrite: bool) -> ImageSink:
    """An :class:`ImageSink`, refusing what cannot fit one image file before any work."""
    if extension and "." + extension != path.suffix.lower():
        raise HdrvoError(f"--format {extension} does not match the output {path.name}; "
                         "an image file's name gives its format")
    if like is not None and like.count is not None and like.count > 1:
        raise HdrvoError(f"output {path} is one image file but the input has {like.count} "
                         "frames; give a folder, .zip, video or .y4m output")
    return ImageSink(path, bit_depth=bit_depth, overwrite=overwrite)


def open_sink(
    path: str | Path,
    *,
    like: FrameSource | None = None,
    format: str | None = None,
    bit_depth: int = 8,
    overwrite: bool = False,
    resume: bool = False,
    fps: float | None = None,
    lossless: bool = True,
    y4m_colour: str = "mono",
) -> FrameSink:
    """Open ``path`` as a frame sink, chosen by its name.

    ``-``: y4m on standard output; ``.y4m``: a y4m file; ``.mp4``/``.avi``/``.mkv``/``.mov``: a
    gray video (``lossless``: FFV1 or x264 qp 0, else x264 crf 18); ``.zip``: images in an
    archive; an image file name (``.png``, ``.jpg`` ...; not an existing folder): the one frame
    of a single-frame input; anything else: a folder of images, which mirrors ``like``'s
    DSO/EuRoC layout when it has one. ``format`` changes the image extension (default: the
    input's; refused for a video or y4m output); ``bit_depth`` 8 or 16; ``fps`` sets the
    video/y4m rate (default: ``like``'s, else 30); ``resume`` (folders only) keeps frames an
    earlier run wrote. ``like`` is the source the frames come from: it gives names, layout and
    rate, and the output must not overlap it.
    """
    if bit_depth not in (8, 16):
        raise HdrvoError(f"bit depth must be 8 or 16, not {bit_depth}")
    extension = _extension(format)
    stdout = str(path) == "-"
    suffix = "" if stdout else Path(path).suffix.lower()
    stream = stdout or suffix in (".y4m", *VIDEO_EXTENSIONS)
    if extension:
        if stream:
            name = "standard output" if stdout else path
            raise HdrvoError(f"--format {extension} sets the images of a folder, .zip or image "
                             f"output; {name} is a video or y4m stream")
        check_encodable("." + extension, bit_depth)
    if stdout:
        if resume:
            raise HdrvoError("--resume needs a folder output")
        if sys.stdout.isatty():
            raise HdrvoError("standard output is a terminal; redirect or pipe the y4m stream")
        return Y4mSink(
            fps=_frame_rate(fps, like),
            bit_depth=bit_depth,
            colour=y4m_colour,
            stream=sys.stdout.buffer,
        )
    path = Path(path)
    if like is not None and like.path is not None:
        check_separate(like.path, path)
    one_image = is_image_name(path.name) and not path.is_dir()
    if resume and (one_image or stream or suffix == ".zip"):
        raise HdrvoError(f"--resume needs a folder output, not a {suffix} file")
    if suffix == ".y4m":
        return Y4mSink(
            fps=_frame_rate(fps, like),
            bit_depth=bit_depth,
            colour=y4m_colour,
            overwrite=overwrite,
            path=path,
        )
    if suffix in VIDEO_EXTENSIONS:
        return VideoSink(
            path,
            fps=_frame_rate(fps, like),
            bit_depth=bit_depth,
            lossless=lossless,
            overwrite=overwrite,
        )
    if suffix == ".zip":
        return ZipSink(path, extension=extension, bit_depth=bit_depth, overwrite=overwrite)
    if one_image:
        return _image_sink(path, like, extension, bit_depth, overwrite)
    layout = like.layout if like is not None else None
    if layout is None:
        return FolderSink(
            path, extension=extension, bit_depth=bit_depth, overwrite=overwrite, resume=resume
        )
    if path.exists() and not path.is_dir():
        raise HdrvoError(f"output {path} exists and is not a folder")
    _refuse_existing(path, overwrite, resume)
    images = layout.output_images(path)
    if images.suffix == ".zip":
        if resume:
            raise HdrvoError("--resume needs a folder output; this layout writes images.zip")
        inner: FolderSink | ZipSink = ZipSink(
            images, extension=extension, bit_depth=bit_depth, overwrite=True
        )
    else:
        inner = FolderSink(
            images,
            extension=extension,
            bit_depth=bit_depth,
            overwrite=overwrite,
            resume=resume,
            check=False,
        )
    return LayoutSink(layout, path, inner)
