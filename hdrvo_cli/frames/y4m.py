"""YUV4MPEG2 (y4m) streams, the raw format ffmpeg pipes through ``-f yuv4mpegpipe``.

Reading accepts ``Cmono``/``Cmono16`` (gray) and 4:2:0, 4:2:2, 4:4:4 colour at 8 bits or
``pNN`` high depth; colour converts to RGB with BT.601, limited range unless the header says
``XCOLORRANGE=FULL`` (gray is full range unless it says ``LIMITED``). Writing emits gray as
``Cmono`` (``Cmono16`` at 16 bits), or as ``C420jpeg`` full range with neutral chroma for
tools that do not read mono.
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass
from fractions import Fraction
from typing import BinaryIO

import cv2
import numpy as np

from ..errors import HdrvoError
from ..imageconv import to_uint

_MAGIC = b"YUV4MPEG2"
_COLOUR = re.compile(r"^(?:(mono)(16)?|(420|422|444)(?:jpeg|mpeg2|paldv)?(?:p(9|1[0-6]))?)$")
_KNOWN_COLOURS = "mono, mono16, 420/422/444 (jpeg, mpeg2, paldv) and their p9..p16"
_MAX_SIDE = 1 << 15  # pixels per side; more is a corrupt header, not a camera
_MAX_LINE = 4096  # bytes in a header or FRAME line


@dataclass(frozen=True)
class Y4mHeader:
    """Stream parameters: size, frame rate, colour space (``mono``/``420``/``422``/``444``),
    bits per sample, and whether samples use the full range."""

    width: int
    height: int
    fps: float | None
    colour: str
    bits: int
    full_range: bool

    def plane_sizes(self) -> list[tuple[int, int]]:
        """(height, width) of each plane in file order."""
        w, h = self.width, self.height
        if self.colour == "mono":
            return [(h, w)]
        cw = (w + 1) // 2 if self.colour in ("420", "422") else w
        ch = (h + 1) // 2 if self.colour == "420" else h
        return [(h, w), (ch, cw), (ch, cw)]


def parse_header(line: bytes, label: str) -> Y4mHeader:
    """The first line of a y4m stream (without its newline) to a :class:`Y4mHeader`."""
    if not line.startswith(_MAGIC):
        raise HdrvoError(f"{label} is not a y4m stream (no YUV4MPEG2 header)")
    fields = {}
    for token in line[len(_MAGIC) :].decode("ascii", "replace").split():
        fields.setdefault(token[0], []).append(token[1:])
    try:
        width, height = int(fields["W"][0]), int(fields["H"][0])
    except (KeyError, ValueError):
        raise HdrvoError(f"{label}: y4m header lacks a valid width/height") from None
    if not (0 < width <= _MAX_SIDE and 0 < height <= _MAX_SIDE):
        raise HdrvoError(
            f"{label}: y4m header gives a {width}x{height} frame (W and H must be 1..{_MAX_SIDE})"
        )
    fps = None
    if "F" in fields:
        num, _, den = fields["F"][0].partition(":")
        if num.isdigit() and den.isdigit() and int(num) > 0 and int(den) > 0:
            fps = int(num) / int(den)
    colour_tag = fields.get("C", ["420jpeg"])[0]
    match = _COLOUR.match(colour_tag)
    if match is None:
        raise HdrvoError(
            f"{label}: unsupported y4m colour space C{colour_tag} (known: {_KNOWN_COLOURS})"
        )
    mono, mono16, colour, high = match.groups()
    colour = mono or colour
    bits = 16 if mono16 else int(high or 8)
    extras = fields.get("X", [])
    full_range = colour == "mono"
    if "COLORRANGE=FULL" in extras:
        full_range = True
    elif "COLORRANGE=LIMITED" in extras:
        full_range = False
    return Y4mHeader(width, height, fps, colour, bits, full_range)


def _to_unit(plane: np.ndarray, bits: int, full_range: bool, chroma: bool) -> np.ndarray:
    """Samples to float: luma in [0, 1], chroma centred on 0 (nominal range +-0.5)."""
    scale = float(1 << (bits - 8))
    values = plane.astype(np.float32)
    if full_range:
        peak = float((1 << bits) - 1)
        return (values - 128.0 * scale) / peak if chroma else values / peak
    if chroma:
        return (values - 128.0 * scale) / (224.0 * scale)
    return (values - 16.0 * scale) / (219.0 * scale)


def planes_to_image(planes: list[np.ndarray], header: Y4mHeader) -> np.ndarray:
    """Decoded planes to ``(H, W)`` gray or ``(H, W, 3)`` RGB float32 in [0, 1]."""
    y = _to_unit(planes[0], header.bits, header.full_range, chroma=False)
    if header.colour == "mono":
        return np.clip(y, 0.0, 1.0)
    size = (header.width, header.height)
    cb, cr = (
        cv2.resize(_to_unit(p, header.bits, header.full_range, True), size, cv2.INTER_LINEAR)
        for p in planes[1:]
    )
    rgb = np.stack([y + 1.402 * cr, y - 0.344136 * cb - 0.714136 * cr, y + 1.772 * cb], axis=2)
    return np.clip(rgb, 0.0, 1.0).astype(np.float32)


def _read_exact(stream: BinaryIO, size: int) -> bytes:
    """Up to ``size`` bytes (fewer at the end of the stream), read in chunks of at most 1 MiB
    so a header announcing huge frames cannot allocate more than the stream holds."""
    chunks, remaining = [], size
    while remaining:
        chunk = stream.read(min(remaining, 1 << 20))
        if not chunk:
            break
        chunks.append(chunk)
        remaining -= len(chunk)
    return b"".join(chunks)


def read_header(stream: BinaryIO, label: str) -> Y4mHeader:
    """Read and parse the header line from ``stream``; raise HdrvoError on an empty stream."""
    line = stream.readline(_MAX_LINE)
    if not line:
        raise HdrvoError(f"{label} is empty (expected a y4m stream, e.g. ffmpeg -f yuv4mpegpipe)")
    if not line.endswith(b"\n"):
        raise HdrvoError(f"{label}: y4m header line is not terminated (corrupt stream)")
    return parse_header(line.rstrip(b"\n"), label)


def read_frames(stream: BinaryIO, header: Y4mHeader, label: str) -> Iterator[np.ndarray]:
    """Yield each frame of ``stream`` (after its header) as float32 [0, 1] gray or RGB."""
    dtype = np.uint8 if header.bits == 8 else np.dtype("<u2")
    sizes = header.plane_sizes()
    nbytes = sum(h * w for h, w in sizes) * np.dtype(dtype).itemsize
    index = 0
    while True:
        marker = stream.readline(_MAX_LINE)
        if not marker:
            return
        if not (marker.startswith(b"FRAME") and marker.endswith(b"\n")):
            raise HdrvoError(f"{label}: frame {index} does not start with FRAME (corrupt stream)")
        data = _read_exact(stream, nbytes)
        if len(data) != nbytes:
            raise HdrvoError(f"{label}: frame {index} is truncated ({len(data)} of {nbytes} bytes)")
        flat = np.frombuffer(data, dtype)
        planes, start = [], 0
        for h, w in sizes:
            planes.append(flat[start : start + h * w].reshape(h, w))
            start += h * w
        yield planes_to_image(planes, header)
        index += 1


def format_header(width: int, height: int, fps: float, bit_depth: int, colour: str) -> bytes:
    """Header line for gray frames written as ``mono`` or ``420`` (see the module docstring)."""
    rate = Fraction(fps).limit_denominator(1001)
    if colour == "mono":
        tag = "Cmono16" if bit_depth == 16 else "Cmono"
    elif colour == "420":
        tag = "C420p16 XCOLORRANGE=FULL" if bit_depth == 16 else "C420jpeg XCOLORRANGE=FULL"
    else:
        raise HdrvoError(f"y4m output colour must be mono or 420, not {colour}")
    return (
        f"YUV4MPEG2 W{width} H{height} F{rate.numerator}:{rate.denominator} Ip A1:1 {tag}\n"
    ).encode("ascii")


def format_frame(gray: np.ndarray, bit_depth: int, colour: str) -> bytes:
    """``(H, W)`` float32 [0, 1] to one y4m frame (FRAME marker and planes)."""
    luma = to_uint(gray, bit_depth)
    if bit_depth == 16:
        luma = luma.astype("<u2")
    parts = [b"FRAME\n", luma.tobytes()]
    if colour == "420":
        ch, cw = (gray.shape[0] + 1) // 2, (gray.shape[1] + 1) // 2
        neutral = np.full((2, ch, cw), 128 << (bit_depth - 8), dtype=luma.dtype)
        parts.append(neutral.tobytes())
    return b"".join(parts)
