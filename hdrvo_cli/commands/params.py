"""Shared click parameter callbacks for the subcommands."""

from __future__ import annotations

import click


def size_callback(ctx: click.Context, param: click.Parameter, value: str | None):
    """Parse ``WIDTHxHEIGHT`` (e.g. ``800x400``) into ``(width, height)`` ints; None passes."""
    if value is None:
        return None
    try:
        width, height = (int(v) for v in value.lower().split("x"))
    except ValueError:
        raise click.BadParameter(f"expected WIDTHxHEIGHT, e.g. 800x400, got {value!r}") from None
    return width, height


device_option = click.option(
    "--device",
    type=click.Choice(["auto", "cpu", "cuda"]),
    default="auto",
    show_default=True,
    help="Where networks run (auto: CUDA when available).",
)
