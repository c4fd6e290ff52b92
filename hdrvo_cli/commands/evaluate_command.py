"""``hdrvo evaluate SEQ... --out DIR``: parse options, call :func:`hdrvo_cli.evaluate.evaluate`."""

from __future__ import annotations

import click
from rich.console import Console
from rich.table import Table

from ..degrade import DEGRADATIONS
from ..evaluate import (
    DEFAULT_METHODS,
    METRICS,
    EvaluationReport,
    best_columns,
    evaluate,
    format_value,
)
from ..progress import log_to_stderr
from ..vo.dither import SHARE
from ..vo.systems import DSO_ENV, ORBSLAM3_INSTALL, ORBSLAM3_TRIALS, SYSTEMS
from .params import device_option


def _names(value: str) -> list[str]:
    return [v.strip() for v in value.split(",") if v.strip()]


def _print_tables(report: EvaluationReport, console: Console) -> None:
    for metric in report.metrics():
        console.print(f"[bold]{METRICS[metric][0]}[/bold]", highlight=False)
        table = Table()
        table.add_column("sequence")
        for method in report.methods:
            table.add_column(method, justify="right")
        for seq, row in zip(report.sequences, report.table(metric), strict=True):
            best = best_columns(row, metric)
            table.add_row(
                seq,
                *(
                    f"[bold]{format_value(v, metric)}[/bold]"
                    if i in best
                    else format_value(v, metric)
                    for i, v in enumerate(row)
                ),
            )
        console.print(table)
    console.print(report.note(), highlight=False)


@click.command("evaluate")
@click.argument("sequences", metavar="SEQ...", nargs=-1, required=True)
@click.option("-o", "--out", required=True, metavar="DIR", help="Output folder (cache + results).")
@click.option(
    "-m",
    "--methods",
    default=",".join(DEFAULT_METHODS),
    show_default=True,
    help="Comma-separated enhancers (names or weights files), one table column each.",
)
@click.option(
    "--degrade",
    default="",
    metavar="LIST",
    help=f"Also evaluate each SEQ with these degradations ({', '.join(DEGRADATIONS)}), "
    "parameters as NAME:KEY=VALUE, e.g. overexposed:gain=24.",
)
@click.option(
    "--recorded/--no-recorded",
    default=True,
    show_default=True,
    help="Keep the as-recorded rows next to the degraded ones.",
)
@click.option(
    "--gt",
    "ground_truth",
    multiple=True,
    metavar="FILE",
    help="Ground truth (TUM or EuRoC .csv), one per SEQ in order [default: found next to SEQ].",
)
@click.option(
    "--vo",
    type=click.Choice(SYSTEMS),
    default=None,
    help=f"Run this VO on every cell: orbslam3 (wheel: {ORBSLAM3_INSTALL}; needs "
    "--orb-vocabulary) or dso (needs --dso-bin).",
)
@click.option(
    "--vo-cmd",
    default=None,
    metavar="TEMPLATE",
    help="Any other VO command; placeholders {images} {calib} {settings} {times} {times_ns} "
    "{seq} {out} {traj} {method}.",
)
@click.option(
    "--orb-vocabulary",
    default=None,
    metavar="FILE",
    help="ORB-SLAM3 vocabulary (DBoW2 text, e.g. ORBvoc.txt).",
)
@click.option(
    "--orb-speed",
    type=click.FloatRange(min=0),
    default=0.5,
    show_default=True,
    metavar="S",
    help="Feed frames to ORB-SLAM3 at S times real time (0: as fast as possible).",
)
@click.option(
    "--dso-bin",
    default=None,
    metavar="PATH",
    help=f"DSO's dso_dataset binary [default: ${DSO_ENV}].",
)
@click.option(
    "--trials",
    type=click.IntRange(min=1),
    default=None,
    help=f"VO runs per sequence and method [default: {ORBSLAM3_TRIALS} for orbslam3, else 1].",
)
@click.option(
    "--dithers",
    type=click.IntRange(min=0),
    default=0,
    show_default=True,
    help=f"Also run the trials on N copies of each cell's frames with a random {SHARE:.0%} of "
    "the pixels one gray level up or down (how near a result is to an edge).",
)
@click.option(
    "--jobs", type=click.IntRange(min=1), default=1, show_default=True, help="VO runs in parallel."
)
@click.option(
    "--timeout",
    type=click.FloatRange(min=0, min_open=True),
    default=600.0,
    show_default=True,
    help="Seconds before a VO run is killed (recorded as failed).",
)
@click.option(
    "--fps",
    type=click.FloatRange(min=0, min_open=True),
    default=20.0,
    show_default=True,
    help="Frame rate assumed for frames without timestamps.",
)
@click.option(
    "--max-diff",
    type=click.FloatRange(min=0),
    default=0.02,
    show_default=True,
    help="Timestamp association tolerance (s) against ground truth.",
)
@click.option("--seed", type=int, default=0, show_default=True, help="Degradation noise seed.")
@device_option
@click.option(
    "--overwrite",
    is_flag=True,
    help="Replace earlier results in DIR (the enhanced-frame cache is reused).",
)
def command(sequences: tuple[str, ...], methods: str, degrade: str, **options) -> None:
    """Enhance each SEQ with each method, measure how trackable it is, optionally run VO.

    Prints tables (methods as columns, sequences as rows, best in bold, "-" where VO failed)
    and writes results.json, frontend.csv, vo.csv, table_*.csv and plots/*.png into DIR.
    """
    log_to_stderr()
    report = evaluate(sequences, methods=_names(methods), degradations=_names(degrade), **options)
    _print_tables(report, Console())
