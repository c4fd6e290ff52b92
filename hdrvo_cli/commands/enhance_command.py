"""``hdrvo enhance IN OUT``: parse options, call :func:`hdrvo_cli.enhance.enhance_sequence`."""

from __future__ import annotations

import click

from ..frames import FORMATS
from ..frames.layouts import TIMESTAMPS
from ..progress import log_to_stderr
from .params import device_option


@click.command("enhance")
@click.argument("src", metavar="IN")
@click.argument("dst", metavar="OUT")
@click.option(
    "-m",
    "--model",
    default="tone-net",
    show_default=True,
    metavar="NAME|PATH",
    help="Enhancer: tone-net (hdrvo's network, between its two profiles; pick tone-net-direct "
    "for direct VO such as DSO and tone-net-feature for feature VO such as ORB-SLAM: on rooms "
    "not seen in tuning each beats the default with its VO), "
    "denoised-clahe (CLAHE on a frame denoised to one noise level, for feature VO), "
    "hybrid-feature (denoised-clahe on low-noise frames, tone-net-feature on noisy ones), none, "
    "normalize, ghe, clahe, small-cnn, small-lstm, ft-cnn, ft-lstm, or a weights file "
    "(.pt, .npz).",
)
@click.option(
    "--clip-limit",
    type=float,
    default=3.0,
    show_default=True,
    help="CLAHE clip limit (clahe only).",
)
@click.option(
    "--tiles",
    type=click.IntRange(min=1),
    default=8,
    show_default=True,
    help="CLAHE tile grid, N x N (clahe only).",
)
@click.option(
    "--reset-every",
    type=click.IntRange(min=1),
    default=None,
    metavar="N",
    help="Reset a recurrent network's state every N frames.",
)
@device_option
@click.option(
    "--precision",
    type=click.Choice(["fp32", "bf16", "fp16"]),
    default="fp32",
    show_default=True,
    help="Network arithmetic.",
)
@click.option(
    "--threads",
    type=click.IntRange(min=1),
    default=None,
    metavar="N",
    help="CPU threads for networks [default: torch's]; 1 is best beside a VO on 2 cores.",
)
@click.option(
    "--format",
    "format_",
    type=click.Choice(FORMATS),
    default=None,
    help="Image format of folder/zip output (not for video or y4m) [default: the input's "
    "extension].",
)
@click.option(
    "--bit-depth",
    type=click.Choice(["8", "16"]),
    default="8",
    show_default=True,
    help="Output bits per pixel (16-bit input is mapped v/65535 -> 8 bits unless 16).",
)
@click.option(
    "--lossless/--lossy",
    default=True,
    show_default=True,
    help="Video output: FFV1 (.mkv/.avi) or x264 qp 0 (.mp4/.mov); lossy: x264 crf 18.",
)
@click.option(
    "--fps",
    type=float,
    default=None,
    help="Frame rate of video/y4m output [default: the input's, else 30].",
)
@click.option(
    "--y4m-colour",
    type=click.Choice(["mono", "420"]),
    default="mono",
    show_default=True,
    help="y4m output: Cmono, or C420jpeg with neutral chroma.",
)
@click.option("--skip-bad", is_flag=True, help="Skip unreadable frames instead of stopping.")
@click.option(
    "--strict",
    is_flag=True,
    help="A video that ends before the frame count its container announces is an error "
    "(default: a warning).",
)
@click.option(
    "--timestamps",
    type=click.Choice(TIMESTAMPS),
    default="check",
    show_default=True,
    help="A layout's times.txt / data.csv / images.txt / rgb.txt: check that it matches the "
    "images (else stop), or ignore it (neither read nor mirrored).",
)
@click.option("--overwrite", is_flag=True, help="Replace an existing output.")
@click.option("--resume", is_flag=True, help="Keep frames an earlier run wrote (folder output).")
@click.option(
    "--stats/--no-stats",
    default=True,
    show_default=True,
    help="Report the mean gradient-information gain (costs two Sobel passes/frame).",
)
@click.option("--progress/--no-progress", default=True, help="Progress bar on stderr.")
def command(src: str, dst: str, model: str, format_: str | None, bit_depth: str, **options):
    """Enhance every frame of IN with --model and write gray frames to OUT.

    IN: a folder of images (png jpg tif pgm ppm bmp, natural order), a DSO folder (images/ or
    images.zip + times.txt + camera.txt), an EuRoC camera folder (data/ + data.csv, also
    under cam0/ or mav0/cam0/), an RPG/TUM folder (images/ + images.txt or rgb/ + rgb.txt), a
    .zip, one image, a video (mp4 avi mkv mov), a .y4m file, or - for y4m on stdin. OUT: a
    folder (same names; mirrors a dataset layout so DSO or ORB-SLAM read it unchanged:
    times.txt without its exposure column, no pcalib.txt/vignette.png), a .zip, an image
    (for one frame), a video, a .y4m file, or - for y4m on stdout. 16-bit input maps to 8-bit
    output as round(255 v / 65535).

    \b
    Example (DSO):
      hdrvo enhance seq/ out/ -m tone-net-direct
      dso_dataset files=out/images calib=out/camera.txt mode=1
    """
    from ..enhance import enhance_sequence

    logger = log_to_stderr()
    report = enhance_sequence(src, dst, model, format=format_, bit_depth=int(bit_depth), **options)
    logger.info(report.summary())
