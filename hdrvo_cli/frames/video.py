"""Video files through the ffmpeg binary that imageio-ffmpeg ships.

Reading keeps gray streams gray and high-depth streams at 16 bits; writing takes gray frames
and picks a lossless codec VO can trust (FFV1 in mkv/avi, x264 at qp 0 in mp4/mov) or, with
``lossless=False``, x264 at crf 18 in 8-bit 4:2:0 for small files.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path

import imageio_ffmpeg
import numpy as np

from ..errors import HdrvoError
from ..imageconv import to_float, to_uint

VIDEO_EXTENSIONS = (".mp4", ".avi", ".mkv", ".mov")
_HIGH_DEPTH = re.compile(r"(9|10|12|14|16)(le|be)")


def _probe(path: Path) -> dict:
    """ffmpeg's stream metadata for ``path`` (size, fps, pix_fmt, duration)."""
    reader = imageio_ffmpeg.read_frames(str(path))
    try:
        return next(reader)
    except (OSError, RuntimeError, StopIteration) as exc:
        raise HdrvoError(f"cannot read video {path}: {_last_line(exc)}") from None
    finally:
        reader.close()


def _last_line(exc: BaseException) -> str:
    lines = [line.strip() for line in str(exc).splitlines() if line.strip()]
    return lines[-1] if lines else type(exc).__name__


class VideoReader:
    """Frames of a video file: ``(H, W)`` gray when the stream is gray, else ``(H, W, 3)`` RGB,
    float32 in [0, 1]; ``bit_depth`` 16 when the stream has more than 8 bits per sample."""

    def __init__(self, path: Path) -> None:
        self.path = path
        meta = _probe(path)
        self.width, self.height = meta["size"]
        fps = meta.get("fps") or 0.0
        self.fps = float(fps) if fps > 0 else None
        duration = meta.get("duration") or 0.0
        self.count = round(duration * self.fps) if self.fps and duration > 0 else None
        pix_fmt = str(meta.get("pix_fmt", ""))
        self.gray = pix_fmt.startswith(("gray", "y8", "y16"))
        self.bit_depth = 16 if _HIGH_DEPTH.search(pix_fmt.split("(")[0]) else 8

    def __iter__(self) -> Iterator[np.ndarray]:
        channels = 1 if self.gray else 3
        if self.bit_depth == 16:
            pix_fmt, dtype = ("gray16le" if self.gray else "rgb48le"), np.dtype("<u2")
        else:
            pix_fmt, dtype = ("gray" if self.gray else "rgb24"), np.dtype(np.uint8)
        reader = imageio_ffmpeg.read_frames(
            str(self.path), pix_fmt=pix_fmt, bits_per_pixel=8 * dtype.itemsize * channels
        )
        shape = (self.height, self.width) if channels == 1 else (self.height, self.width, 3)
        try:
            next(reader)
            for data in reader:
                pixels = np.frombuffer(data, dtype).reshape(shape)
                yield to_float(pixels.astype(pixels.dtype.newbyteorder("="), copy=False))
        except (OSError, RuntimeError) as exc:
            raise HdrvoError(f"cannot decode video {self.path}: {_last_line(exc)}") from None
        finally:
            reader.close()


def _encoder(path: Path, bit_depth: int, lossless: bool) -> tuple[str, str, list[str]]:
    """(codec, output pix_fmt, extra ffmpeg output args) for ``path``'s container."""
    suffix = path.suffix.lower()
    if not lossless:
        if bit_depth == 16:
            raise HdrvoError("lossy video is 8-bit; use --lossless (FFV1 in .mkv) for 16 bits")
        return "libx264", "yuv420p", ["-crf", "18", "-preset", "medium"]
    if suffix in (".mkv", ".avi"):
        return "ffv1", "gray16le" if bit_depth == 16 else "gray", ["-level", "3"]
    if bit_depth == 16:
        raise HdrvoError(f"16-bit lossless video needs FFV1; write .mkv or .avi, not {suffix}")
    return "libx264", "gray", ["-qp", "0", "-preset", "medium"]


class VideoWriter:
    """Writes ``(H, W)`` gray float32 [0, 1] frames to ``path`` at ``fps`` (opened lazily)."""

    def __init__(self, path: Path, fps: float, bit_depth: int, lossless: bool) -> None:
        self.codec, self.pix_fmt, self.params = _encoder(path, bit_depth, lossless)
        self.path, self.fps, self.bit_depth = path, fps, bit_depth
        self._writer = None
        self._size: tuple[int, int] | None = None

    def write(self, gray: np.ndarray) -> None:
        """Append one ``(H, W)`` frame; every frame must have the first frame's size."""
        h, w = gray.shape
        if self._writer is None:
            if self.pix_fmt == "yuv420p" and (w % 2 or h % 2):
                raise HdrvoError(f"lossy video needs even width and height, got {w}x{h}")
            self._size = (w, h)
            self._writer = imageio_ffmpeg.write_frames(
                str(self.path),
                (w, h),
                pix_fmt_in="gray16le" if self.bit_depth == 16 else "gray",
                pix_fmt_out=self.pix_fmt,
                fps=self.fps,
                quality=None,
                codec=self.codec,
                macro_block_size=1,
                output_params=self.params,
                ffmpeg_log_level="error",
            )
            self._writer.send(None)
        elif (w, h) != self._size:
            raise HdrvoError(f"video frames must keep one size: {w}x{h} after {self._size}")
        pixels = to_uint(gray, self.bit_depth)
        if self.bit_depth == 16:
            pixels = pixels.astype("<u2", copy=False)
        self._writer.send(pixels.tobytes())

    def close(self) -> None:
        """Flush and finish the file (ffmpeg writes the container index)."""
        if self._writer is not None:
            self._writer.close()
            self._writer = None
