"""Frame-by-frame enhancement of a whole sequence: the library behind ``hdrvo enhance``."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path

from .enhancers.registry import Enhancer, create_enhancer
from .frames import Frame, open_sink, open_source
from .gradstats import GainMeter
from .imageconv import to_gray
from .progress import progress_bar

# the enhancers that are no networks (they take no device, precision or threads)
CLASSICAL = frozenset({"none", "normalize", "ghe", "clahe", "denoised-clahe"})


def enhancer_options(
    model: str,
    *,
    clip_limit: float = 3.0,
    tiles: int = 8,
    device: str = "auto",
    precision: str = "fp32",
    threads: int | None = None,
) -> dict:
    """The options that apply to ``model``: CLAHE's clip limit and tiles for ``clahe``,
    nothing for the other classical enhancers (``denoised-clahe`` runs at its own
    defaults), device, precision and CPU threads for
    networks."""
    if model == "clahe":
        return {"clip_limit": clip_limit, "tiles": tiles}
    if model in CLASSICAL:
        return {}
    return {"device": device, "precision": precision, "threads": threads}


def enhance_frames(
    frames: Iterable[Frame],
    enhancer: Enhancer,
    reset_every: int | None = None,
    skip: Callable[[Frame], bool] | None = None,
) -> Iterator[Frame]:
    """Yield each frame enhanced: image ``(H, W)`` float32 in [0, 1], name/index/timestamp kept.

    Input frames (gray or RGB, float32 [0, 1]) are converted to gray with BT.601 luma. The
    enhancer's state is reset on the first frame, on a resolution change and, with
    ``reset_every``, every that many frames. Frames for which ``skip`` returns True (already
    written by an earlier run) are not yielded; a recurrent enhancer still runs on them so its
    state matches an uninterrupted run.
    """
    shape, since_reset = None, 0
    for frame in frames:
        gray = to_gray(frame.image)
        if gray.shape != shape or (reset_every and since_reset >= reset_every):
            enhancer.reset()
            shape, since_reset = gray.shape, 0
        since_reset += 1
        if skip is not None and skip(frame):
            if enhancer.recurrent:
                enhancer(gray)
            continue
        yield replace(frame, image=enhancer(gray))


@dataclass(frozen=True)
class EnhanceReport:
    """What :func:`enhance_sequence` did.

    ``frames_written``: frames enhanced and written; ``frames_kept``: frames an earlier run
    wrote, kept by ``resume``; ``frames_skipped``: unreadable input frames skipped;
    ``seconds`` and ``fps``: wall time and written frames per second; ``gradient_in`` /
    ``gradient_out``: mean gradient information g (the paper's metric, see
    :mod:`hdrvo_cli.gradients`) of the written frames before and after enhancement;
    ``gradient_gain``: the mean over frames of g(output) / g(input), frames with g(input) = 0
    left out (the per-frame ratio ``hdrvo gradstats IN OUT`` reports). All three are None
    without frames or with ``stats=False``; the gain also when no frame has g(input) > 0.
    """

    source: str
    destination: str
    model: str
    frames_written: int
    frames_kept: int
    frames_skipped: int
    seconds: float
    fps: float
    gradient_in: float | None
    gradient_out: float | None
    gradient_gain: float | None

    def summary(self) -> str:
        """One line for the log."""
        text = (
            f"{self.model}: wrote {self.frames_written} frame"
            f"{'' if self.frames_written == 1 else 's'} to {self.destination} in "
            f"{self.seconds:.1f} s ({self.fps:.1f} fps)"
        )
        if self.frames_kept:
            text += f", kept {self.frames_kept} from an earlier run"
        if self.frames_skipped:
            text += f", skipped {self.frames_skipped} unreadable"
        if self.gradient_gain is not None:
            text += (
                f"; mean gradient information {self.gradient_in:.4g} -> "
                f"{self.gradient_out:.4g}, mean per-frame gain x{self.gradient_gain:.2f}"
            )
        return text


class _LastFrame:
    """Passes frames through and remembers the latest one (the enhancer's current input)."""

    def __init__(self, frames: Iterable[Frame]) -> None:
        self.frames, self.frame = frames, None

    def __iter__(self) -> Iterator[Frame]:
        for frame in self.frames:
            self.frame = frame
            yield frame


def enhance_sequence(
    src: str | Path,
    dst: str | Path,
    model: str | Enhancer = "tone-net",
    *,
    clip_limit: float = 3.0,
    tiles: int = 8,
    device: str = "auto",
    precision: str = "fp32",
    threads: int | None = None,
    reset_every: int | None = None,
    format: str | None = None,
    bit_depth: int = 8,
    lossless: bool = True,
    skip_bad: bool = False,
    strict: bool = False,
    timestamps: str = "check",
    overwrite: bool = False,
    resume: bool = False,
    fps: float | None = None,
    y4m_colour: str = "mono",
    stats: bool = True,
    progress: bool = True,
) -> EnhanceReport:
    """Enhance every frame of ``src`` with ``model`` and write the gray results to ``dst``.

    ``src``/``dst``: anything :func:`hdrvo_cli.frames.open_source` / ``open_sink`` accept
    (folders, DSO/EuRoC layouts mirrored, zips, videos, y4m, ``-`` for stdin/stdout).
    ``model``: a registered name, a weights file path, or an :class:`Enhancer`. Enhancer
    options are passed only where they apply (see :func:`enhancer_options`). Output pixels:
    the enhanced float image rounded to ``bit_depth`` bits, so 16-bit input written at 8 bits
    maps v/65535 -> round(255 v/65535). ``stats``: measure the gradient information of every
    written frame before and after (two Sobel passes each). ``skip_bad``, ``strict`` and
    ``timestamps`` go to ``open_source``. One frame is in memory at a time.
    A rich progress bar goes to stderr when ``progress``. Raises :class:`HdrvoError` on bad
    input or output.
    """
    if isinstance(model, Enhancer):
        enhancer = model
    else:
        options = enhancer_options(
            model, clip_limit=clip_limit, tiles=tiles, device=device, precision=precision,
            threads=threads,
        )
        enhancer = create_enhancer(model, **options)
    started = time.perf_counter()
    gain = GainMeter("paper")
    with open_source(src, skip_bad=skip_bad, strict=strict, timestamps=timestamps) as source:
        with open_sink(
            dst,
            like=source,
            format=format,
            bit_depth=bit_depth,
            overwrite=overwrite,
            resume=resume,
            fps=fps,
            lossless=lossless,
            y4m_colour=y4m_colour,
        ) as sink:
            inputs = _LastFrame(source)
            with progress_bar(transient=False) if progress else _NoProgress() as bar:
                task = bar.add_task("enhance", total=source.count)
                for frame in enhance_frames(inputs, enhancer, reset_every, skip=sink.resumed):
                    sink.write(frame)
                    if stats:
                        gain.add(to_gray(inputs.frame.image), frame.image)
                    bar.update(task, completed=sink.written + sink.kept + source.skipped)
    seconds = time.perf_counter() - started
    return EnhanceReport(
        source=str(src),
        destination=str(dst),
        model=getattr(enhancer, "name", str(model)),
        frames_written=sink.written,
        frames_kept=sink.kept,
        frames_skipped=source.skipped,
        seconds=seconds,
        fps=sink.written / seconds if seconds > 0 else 0.0,
        gradient_in=gain.mean_in,
        gradient_out=gain.mean_out,
        gradient_gain=gain.mean,
    )


class _NoProgress:
    """Stands in for the progress bar when ``progress=False``."""

    def __enter__(self) -> _NoProgress:
        return self

    def __exit__(self, *exc) -> None:
        pass

    def add_task(self, *args, **kwargs) -> int:
        return 0

    def update(self, *args, **kwargs) -> None:
        pass
