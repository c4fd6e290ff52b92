"""Atomic writes: a temporary name in the same folder, then ``os.replace``.

An interrupted run leaves either the complete old file, the complete new one, or nothing, so
a rerun with ``--resume`` can trust every file it finds under a final name.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

_PARTIAL_TAG = ".hdrvo-partial-"


def partial_path(path: Path) -> Path:
    """Hidden temporary sibling of ``path`` that keeps its suffix (ffmpeg picks muxers by it)."""
    return path.with_name(f".{path.stem}{_PARTIAL_TAG}{os.getpid()}{path.suffix}")


@contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """Yield a temporary sibling of ``path`` to write; on success it replaces ``path``.

    If the block raises, the temporary file is removed and ``path`` is left untouched.
    """
    tmp = partial_path(Path(path))
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary sibling and ``os.replace``."""
    with atomic_path(path) as tmp, open(tmp, "wb") as handle:
        handle.write(data)


def remove_partials(folder: Path) -> int:
    """Delete temporary files an interrupted hdrvo run left in ``folder``; return how many."""
    removed = 0
    for entry in os.scandir(folder):
        if entry.name.startswith(".") and _PARTIAL_TAG in entry.name and entry.is_file():
            os.unlink(entry.path)
            removed += 1
    return removed
