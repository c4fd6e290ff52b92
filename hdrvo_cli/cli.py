"""The ``hdrvo`` command: a click group whose subcommands live in ``hdrvo_cli.commands``."""

from __future__ import annotations

import errno
import importlib
import sys

import click

from . import __version__
from .errors import HdrvoError

# subcommand name -> module in hdrvo_cli.commands defining a click command named ``command``
SUBCOMMANDS = {
    "enhance": "enhance_command",
    "gradstats": "gradstats_command",
    "synth": "synth_command",
    "augment": "augment_command",
    "train": "train_command",
    "export": "export_command",
    "evaluate": "evaluate_command",
}


class _Group(click.Group):
    """Loads subcommands lazily (fast ``--help``) and turns library errors into one line."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return list(SUBCOMMANDS)

    def get_command(self, ctx: click.Context, name: str) -> click.Command | None:
        module = SUBCOMMANDS.get(name)
        if module is None:
            return None
        return importlib.import_module(f"hdrvo_cli.commands.{module}").command

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except HdrvoError as exc:
            _fail(str(exc))
        except KeyboardInterrupt:
            _fail("interrupted", status=130)
        except OSError as exc:
            if exc.errno == errno.ENOSPC:
                _fail(f"no space left on device while writing {exc.filename or 'output'}")
            if exc.errno == errno.EPIPE:
                sys.exit(0)
            _fail(f"{exc.strerror or exc}: {exc.filename}" if exc.filename else str(exc))


def _fail(message: str, status: int = 2) -> None:
    click.echo(f"hdrvo: error: {message}", err=True)
    sys.exit(status)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="hdrvo")
def main() -> None:
    """Enhance camera frames so visual odometry keeps tracking in hard lighting."""
