"""Image file bytes to and from the library convention (float32 in [0, 1])."""

from __future__ import annotations

import cv2
import numpy as np

from ..errors import HdrvoError
from ..imageconv import to_float, to_uint

# extensions whose OpenCV encoder holds 16-bit samples
_SIXTEEN_BIT_EXTENSIONS = (".png", ".tif", ".tiff", ".pgm", ".ppm")


def decode_image(data: bytes, label: str) -> tuple[np.ndarray, int]:
    """Encoded image bytes to (image, bit_depth).

    image: float32 in [0, 1], ``(H, W)`` gray or ``(H, W, 3)`` RGB (alpha dropped); uint8 files
    give bit_depth 8 (divided by 255), uint16 and float files 16 (uint16 divided by 65535).
    Raises :class:`HdrvoError` naming ``label`` when the bytes do not decode.
    """
    pixels = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if pixels is None or pixels.size == 0:
        raise HdrvoError(f"cannot decode image {label} (corrupt or not an image)")
    if pixels.ndim == 3:
        code = cv2.COLOR_BGRA2RGB if pixels.shape[2] == 4 else cv2.COLOR_BGR2RGB
        pixels = cv2.cvtColor(pixels, code) if pixels.shape[2] in (3, 4) else pixels[:, :, 0]
    return to_float(pixels), 8 if pixels.dtype == np.uint8 else 16


def check_encodable(extension: str, bit_depth: int) -> None:
    """Raise :class:`HdrvoError` if files with ``extension`` cannot hold ``bit_depth`` bits."""
    if bit_depth == 16 and extension.lower() not in _SIXTEEN_BIT_EXTENSIONS:
        raise HdrvoError(
            f"{extension} files cannot hold 16-bit pixels; use --format png or tif, or "
            "--bit-depth 8"
        )


def encode_image(image: np.ndarray, extension: str, bit_depth: int = 8) -> bytes:
    """``(H, W)`` or ``(H, W, 3)`` RGB float32 in [0, 1] to file bytes for ``extension``.

    Pixels are rounded to ``bit_depth`` (8 or 16) bits; PNG uses OpenCV's default compression.
    """
    check_encodable(extension, bit_depth)
    pixels = to_uint(image, bit_depth)
    if pixels.ndim == 3:
        pixels = cv2.cvtColor(pixels, cv2.COLOR_RGB2BGR)
    ok, buffer = cv2.imencode(extension, pixels)
    if not ok:
        raise HdrvoError(f"OpenCV cannot encode {extension} images")
    return buffer.tobytes()
