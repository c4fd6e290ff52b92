"""Keeping freed frame-sized buffers inside the process between frames (glibc).

An enhancer makes a few temporaries the size of the frame (1.4 MB each at 752x480 float32)
and frees them when the frame is done. glibc's default hands freed memory above a threshold
back to the kernel, so the next frame page-faults every one of them in again: for
tone-net's feature profile that was 10.4 ms of a 752x480 frame against 3.4 ms with the
memory kept (in-process, 2-core CPU box). :func:`keep_freed_buffers` raises glibc's
thresholds so that frame-sized blocks come from the heap and stay there for the next frame.
It costs no memory beyond the process's peak and changes no result.
"""

from __future__ import annotations

import ctypes
import functools
import os
import sys

M_TRIM_THRESHOLD = -1  # glibc's mallopt() parameter numbers
M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD = 32 << 20  # glibc's ceiling for it on 64-bit: blocks up to 32 MB (a 4K frame)
TRIM_THRESHOLD = 256 << 20  # keep up to this much freed memory at the heap's top
ENVIRONMENT = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_")  # a user's own setting


@functools.cache
def keep_freed_buffers() -> bool:
    """Set glibc's mmap and trim thresholds for this process (once; later calls return the
    first call's answer). Returns whether they were set: not where the C library is not
    glibc, nor where the user set either threshold in the environment."""
    if not sys.platform.startswith("linux") or any(name in os.environ for name in ENVIRONMENT):
        return False
    try:
        libc = ctypes.CDLL(None)
    except OSError:
        return False
    if not hasattr(libc, "gnu_get_libc_version"):  # musl and others: their own allocator
        return False
    return bool(libc.mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD)) and bool(
        libc.mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))
