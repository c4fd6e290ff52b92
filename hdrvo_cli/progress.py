"""Progress bars on stderr, so stdout stays clean for pipes."""

from __future__ import annotations

import logging

from rich.console import Console
from rich.progress import (
    BarColumn,
    MofNCompleteColumn,
    Progress,
    ProgressColumn,
    Task,
    TextColumn,
    TimeElapsedColumn,
    TimeRemainingColumn,
)
from rich.text import Text

stderr_console = Console(stderr=True)


class _RateColumn(ProgressColumn):
    """Items per second, e.g. ``23.4 fps``."""

    def __init__(self, unit: str) -> None:
        super().__init__()
        self.unit = unit

    def render(self, task: Task) -> Text:
        speed = task.finished_speed or task.speed
        return Text("-" if speed is None else f"{speed:.1f} {self.unit}")


def progress_bar(unit: str = "fps", transient: bool = False) -> Progress:
    """A rich progress bar on stderr with count, rate, elapsed time and ETA.

    Use as a context manager: ``with progress_bar() as p: t = p.add_task("enhance", total=n)``.
    ``total=None`` gives an indeterminate bar (e.g. for a pipe of unknown length).
    """
    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        _RateColumn(unit),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=stderr_console,
        transient=transient,
    )


class _ConsoleHandler(logging.Handler):
    """Log records as ``hdrvo: message`` lines on stderr, above any live progress bar."""

    def emit(self, record: logging.LogRecord) -> None:
        prefix = "hdrvo: warning: " if record.levelno >= logging.WARNING else "hdrvo: "
        stderr_console.print(
            prefix + record.getMessage(), markup=False, highlight=False, soft_wrap=True
        )


def log_to_stderr() -> logging.Logger:
    """The ``hdrvo`` logger, printing INFO and above to stderr (installed once)."""
    logger = logging.getLogger("hdrvo")
    if not any(isinstance(h, _ConsoleHandler) for h in logger.handlers):
        logger.addHandler(_ConsoleHandler())
    logger.setLevel(logging.INFO)
    return logger
