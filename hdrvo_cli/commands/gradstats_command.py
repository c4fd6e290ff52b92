"""``hdrvo gradstats IN [OTHER]``: gradient information per frame, summary and comparison."""

from __future__ import annotations

import click

from ..errors import HdrvoError
from .params import size_callback

# metric -> {command-line option: metric parameter}
_METRIC_OPTIONS = {
    "shim": {"shim_delta": "delta", "shim_lambda": "lam"},
    "zhang": {"zhang_order": "order", "zhang_percentile": "percentile"},
}


@click.command(
    "gradstats",
    epilog="Example: hdrvo gradstats cam0/ clahe/ --plot gain.png --heatmaps heat/",
)
@click.argument("source", metavar="IN")
@click.argument("other", metavar="[OTHER]", required=False)
@click.option(
    "--metric",
    type=click.Choice(["paper", "shim", "zhang"]),
    default="paper",
    show_default=True,
    help="paper: g(y); shim: Shim et al. 2014; zhang: Zhang et al. 2017.",
)
@click.option("--shim-delta", type=float, help="Shim's magnitude threshold in [0, 1). [0.06]")
@click.option("--shim-lambda", type=float, help="Shim's log-mapping strength. [1000]")
@click.option("--zhang-order", type=float, help="Zhang's sine-weight exponent k. [5]")
@click.option("--zhang-percentile", type=float, help="Zhang's peak percentile p in (0, 1). [0.7]")
@click.option("--csv", "csv_path", metavar="FILE", help="Per-frame values as CSV ('-': stdout).")
@click.option("--json", "json_path", metavar="FILE", help="Frames, summary as JSON ('-': stdout).")
@click.option(
    "--heatmaps",
    metavar="DIR",
    help="With OTHER: a PNG per frame of ||grad OTHER|| - ||grad IN||, jet at +-30 levels/px.",
)
@click.option("--plot", metavar="FILE.png", help="Plot the metric over the frames (one or both).")
@click.option(
    "--plot-size",
    metavar="WxH",
    default="800x400",
    show_default=True,
    callback=size_callback,
    help="Plot size in pixels, WIDTHxHEIGHT.",
)
@click.option("--summary-only", is_flag=True, help="Print the summary table, not every frame.")
@click.option("--skip-bad", is_flag=True, help="Skip unreadable frames instead of stopping.")
@click.option("--overwrite", is_flag=True, help="Replace existing output files.")
def command(
    source: str,
    other: str | None,
    metric: str,
    csv_path: str | None,
    json_path: str | None,
    heatmaps: str | None,
    plot: str | None,
    plot_size: tuple[int, int],
    summary_only: bool,
    skip_bad: bool,
    overwrite: bool,
    **metric_options: float | None,
) -> None:
    """Gradient information of each frame of IN, or IN compared with OTHER frame by frame.

    IN and OTHER are image folders, single images, videos, zips, DSO/EuRoC layouts or '-'
    (y4m on stdin);
    color frames are converted to gray with BT.601 luma. Intensities are on the 0-255 scale
    (16-bit input keeps fractional levels). The default metric is the paper's
    g(y) = sum over pixels of ||grad y||^2 with the 3x3 Sobel filter divided by 8 (a ramp
    rising one gray level per pixel has gradient 1) and replicated borders, in
    (gray levels/pixel)^2. shim: 5x5 Gaussian blur, Sobel magnitude / sqrt(2*16*255^2), sum
    of log10(lambda (m - delta) + 1) / log10(lambda (1 - delta) + 1) over m >= delta.
    zhang: Scharr / 32 squared gradient norms, sorted, weighted by sin^k weights peaking at
    percentile p and summing to 1.

    Prints a per-frame table and a summary (mean, median, min, max); with OTHER also the
    per-frame gain, as the ratio OTHER/IN and the difference OTHER-IN. The two sequences must
    have the same number of frames of the same size.
    """
    from rich.console import Console

    from ..gradstats import gradstats

    params = {}
    for option, value in metric_options.items():
        if value is None:
            continue
        owner = next(m for m, options in _METRIC_OPTIONS.items() if option in options)
        if owner != metric:
            flag = "--" + option.replace("_", "-")
            raise HdrvoError(f"{flag} applies to --metric {owner}, not {metric}")
        params[_METRIC_OPTIONS[owner][option]] = value
    gradstats(
        source,
        other,
        metric=metric,
        params=params,
        csv_path=csv_path,
        json_path=json_path,
        heatmaps=heatmaps,
        plot=plot,
        plot_size=plot_size,
        overwrite=overwrite,
        skip_bad=skip_bad,
        console=Console(),
        per_frame_table=not summary_only,
    )
