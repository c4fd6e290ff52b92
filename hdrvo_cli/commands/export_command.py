"""``hdrvo export --model NAME|PATH --format torchscript|onnx OUT``."""

from __future__ import annotations

import click


@click.command(
    "export",
    epilog="Example: hdrvo export --model tone-net-direct tone-net-direct.onnx",
)
@click.argument("out", metavar="OUT")
@click.option("--model", "model", required=True, metavar="NAME|PATH",
              help="tone-net, tone-net-direct, tone-net-feature (ONNX only), small-cnn, "
                   "small-lstm, ft-cnn, ft-lstm (shipped weights) or a weights file.")
@click.option("--format", "fmt", type=click.Choice(["torchscript", "onnx"]),
              help="Output format. [default: from OUT's suffix: .onnx, .pt/.ts]")
@click.option("--no-check", is_flag=True,
              help="Skip the parity check against hdrvo's own inference.")
@click.option("--overwrite", is_flag=True, help="Replace an existing OUT.")
def command(out: str, model: str, fmt: str | None, no_check: bool, overwrite: bool) -> None:
    """Export a trained network to OUT with dynamic H x W (and explicit recurrent state).

    Inputs: image (B, C, H, W) float32 [0, 1]; recurrent nets also take state and return
    state_out (zeros at the first frame). tone-net is one graph of its whole streaming step
    at the named profile. The model card is embedded as metadata. After writing, the file is
    run against hdrvo's own inference and the max difference printed.
    """
    from ..export import export_model

    report = export_model(model, out, fmt, overwrite=overwrite, check=not no_check)
    click.echo(report.summary())
