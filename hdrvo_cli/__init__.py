"""hdrvo: image enhancement in front of visual odometry for hard lighting.

Library convention: every image inside the library is a ``numpy.float32`` array with values in
[0, 1], shaped ``(H, W)`` for grayscale or ``(H, W, 3)`` for RGB. Conversion to and from 8/16-bit
integers happens only at the I/O boundary (:mod:`hdrvo_cli.imageconv`, :mod:`hdrvo_cli.frames`).
"""

__version__ = "0.1.0"
