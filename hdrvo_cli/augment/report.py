"""The augment summary as a table on stdout: samples per kind/set and per camera condition."""

from __future__ import annotations

from rich.console import Console
from rich.table import Table

from .conditions import CONDITIONS, condition_name


def print_summary(summary: dict) -> None:
    """Print one row per kind:set with its total and its count under each condition."""
    names = [condition_name(*c) for c in CONDITIONS]
    table = Table(title=f"{summary['samples']} samples from {summary['scenes']} scenes "
                  f"(splits: {summary['splits']})")
    table.add_column("kind:set")
    table.add_column("total", justify="right")
    for name in names:
        table.add_column(name, justify="right")
    per_condition = summary["per_condition"]
    for key, total in summary["per_set"].items():
        table.add_row(key, str(total), *(str(per_condition.get(f"{key}:{n}", 0)) for n in names))
    Console(width=220).print(table)
