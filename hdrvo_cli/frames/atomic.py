"""Atomic writes: a temporary name in the same folder, then ``os.replace``.

An interrupted run leaves either the complete old file, the complete new one, or nothing, so
a rerun with ``--resume`` can trust every file it finds under a final name.
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Iterable, Iterator, Sequence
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


def atomic_write_csv(path: Path, header: Sequence[str], rows: Iterable[Sequence[object]]) -> None:
    """Write a CSV file (``\n`` line ends, None as an empty field) with :func:`atomic_write`."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    writer.writerows([["" if v is None else v for v in row] for row in rows])
    atomic_write(path, buffer.getvalue().encode())


def remove_partials(folder: Path) -> int:
    """Delete temporary files an interrupted hdrvo run left in ``folder``; return how many."""
    removed = 0
    for entry in os.scandir(folder):
        if entry.name.startswith(".") and _PARTIAL_TAG in entry.name and entry.is_file():
            os.unlink(entry.path)
            removed += 1
    return removed
