"""Streaming frame I/O: sources and sinks for folders, zips, videos, y4m and VO layouts.

``open_source(path)`` yields :class:`Frame` objects one at a time; ``open_sink(path,
like=source)`` writes them, mirroring a DSO/EuRoC input layout. Memory stays constant
whatever the sequence length.
"""

from .frame import IMAGE_EXTENSIONS, Frame, natural_key
from .sinks import FORMATS, FrameSink, open_sink
from .sources import FrameSource, iter_frames, open_source

__all__ = [
    "FORMATS",
    "IMAGE_EXTENSIONS",
    "Frame",
    "FrameSink",
    "FrameSource",
    "iter_frames",
    "natural_key",
    "open_sink",
    "open_source",
]
