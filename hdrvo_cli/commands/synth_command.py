"""``hdrvo synth``: render training illumination sets and test sequences with Mitsuba 3."""

from __future__ import annotations

import json

import click

from ..progress import log_to_stderr
from ..synth.sequences import CONDITIONS  # plain names; mitsuba is imported only to render
from .params import size_callback


def _render_options(size: str, spp: int, variant: str):
    """The options both subcommands share, with their own defaults."""
    options = [
        click.option("--size", default=size, show_default=True, callback=size_callback,
                     help="Frame size WIDTHxHEIGHT."),
        click.option("--spp", type=click.IntRange(1), default=spp, show_default=True,
                     help="Samples per pixel per light layer."),
        click.option("--fov", type=float, default=75.0, show_default=True,
                     help="Horizontal field of view in degrees."),
        click.option("--variant", default=variant, show_default=True,
                     help="Mitsuba variant; an llvm_* one falls back to scalar_rgb (slower, "
                     "with a warning) where the LLVM backend cannot render."),
        click.option("--seed", type=int, default=0, show_default=True, help="Random seed."),
        click.option("--resume", is_flag=True, help="Continue an interrupted run in OUT."),
        click.option("--overwrite", is_flag=True, help="Replace existing output in OUT."),
    ]

    def decorate(func):
        for option in reversed(options):
            func = option(func)
        return func

    return decorate


@click.group("synth", epilog="Needs the [synth] extra: pip install 'hdrvo[synth]'.")
def command() -> None:
    """Physically based synthetic data: per-light Mitsuba layers through a camera model."""


@command.command("sets", epilog="Example: hdrvo synth sets data/train --scenes 40 --seed 1")
@click.argument("out", metavar="OUT")
@click.option("--scenes", type=click.IntRange(1), default=20, show_default=True,
              help="Random rooms to render.")
@click.option("--first", type=click.IntRange(0), default=0, show_default=True,
              help="Index of the first scene (to add scenes to an existing set).")
@click.option("--poses", type=click.IntRange(2), default=8, show_default=True,
              help="Poses per scene, along a short smooth path.")
@click.option("--setups", type=click.IntRange(2), default=5, show_default=True,
              help="Lighting setups (+ cameras) per scene, one subfolder each.")
@click.option("--split", type=click.Choice(["train", "test"]), default="train",
              show_default=True, help="Scene/texture pool; test is held out from training.")
@click.option("--clean", is_flag=True,
              help="Settled auto-exposure and no sensor noise in every setup: well-exposed "
              "frames to train tone-net on (hdrvo train DATA -m tone-net).")
@_render_options(size="376x240", spp=16, variant="llvm_ad_rgb")
def sets(out: str, scenes: int, first: int, poses: int, setups: int, size: tuple[int, int],
         spp: int, fov: float, split: str, clean: bool, variant: str, seed: int, resume: bool,
         overwrite: bool) -> None:
    """Illumination sets in OUT: per scene, one subfolder per lighting setup (for augment)."""
    from ..synth.sets import render_illumination_sets

    log_to_stderr()
    summary = render_illumination_sets(
        out, scenes=scenes, first=first, poses=poses, setups=setups, width=size[0],
        height=size[1], spp=spp, fov=fov, seed=seed, split=split, variant=variant,
        clean=clean, overwrite=overwrite, resume=resume)
    click.echo(json.dumps(summary))


@command.command(
    "sequences",
    epilog="Example: hdrvo synth sequences data/testseq --frames 300 --size 752x480 --seed 0",
)
@click.argument("out", metavar="OUT")
@click.option("--conditions", default=",".join(CONDITIONS), show_default=True,
              help="Comma-separated test conditions to render.")
@click.option("--frames", type=click.IntRange(10), default=300, show_default=True,
              help="Frames per sequence.")
@click.option("--fps", type=float, default=30.0, show_default=True, help="Frame rate.")
@click.option("--keep-layers", is_flag=True, help="Keep the per-light layer cache OUT/.layers.")
@_render_options(size="752x480", spp=8, variant="llvm_ad_mono")
def sequences(out: str, conditions: str, frames: int, size: tuple[int, int], spp: int,
              fov: float, fps: float, variant: str, seed: int, keep_layers: bool, resume: bool,
              overwrite: bool) -> None:
    """Test sequences (DSO layout + TUM groundtruth.txt) for the nine lighting conditions."""
    from ..synth.sequences import render_test_sequences

    log_to_stderr()
    summary = render_test_sequences(
        out, conditions=tuple(c.strip() for c in conditions.split(",") if c.strip()),
        frames=frames, width=size[0], height=size[1], spp=spp, fov=fov, fps=fps, seed=seed,
        variant=variant, keep_layers=keep_layers, overwrite=overwrite, resume=resume)
    click.echo(json.dumps(summary))
