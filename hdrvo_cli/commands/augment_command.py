"""``hdrvo augment SRC OUT``: pairs, triplets and recurrent pairs from illumination sets."""

from __future__ import annotations

import click

from ..augment.builder import DEFAULT_COUNTS, parse_counts

_DEFAULT = ",".join(f"{k}:{s}={n}" for (k, s), n in DEFAULT_COUNTS.items())


@click.command(
    "augment",
    epilog="Example: hdrvo augment data/train_sets data/train --seed 1\n\n"
    "Layouts: New Tsukuba (SRC/illumination/<light>/left/), generic (SRC/<illumination>/"
    "<frames>, identical names), exposure stack (images + shutter_times.txt), plain image "
    "folder, or a folder of such scenes (e.g. hdrvo synth sets output).",
)
@click.argument("src", metavar="SRC")
@click.argument("out", metavar="OUT")
@click.option("--per-pose", default=_DEFAULT, show_default=True, metavar="KIND:SET=N,...",
              help="Samples per pose for each kind (pair, triplet, recurrent) and set "
              "(small 160x120 gray, ft 256x160 RGB, full gray); unlisted ones are not written.")
@click.option("--split", type=click.Choice(["train", "test"]),
              help="Split recorded in the manifest (default: synth.json's, else train).")
@click.option("--seed", type=int, default=0, show_default=True, help="Random seed.")
@click.option("--resume", is_flag=True, help="Continue an interrupted run in OUT.")
@click.option("--overwrite", is_flag=True, help="Replace an existing training set in OUT.")
def command(src: str, out: str, per_pose: str, split: str | None, seed: int, resume: bool,
            overwrite: bool) -> None:
    """Build a training set in OUT (manifest.jsonl + PNGs) from the illumination sets in SRC.

    Each input is one of 12 camera conditions (gamma 0.5/0.8/1.25/2.0 x contrast
    0.6/1.0/1.5); the reference is the variant with the most gradient information.
    """
    from ..augment.builder import build_training_set
    from ..augment.report import print_summary

    summary = build_training_set(src, out, counts=parse_counts(per_pose), seed=seed,
                                 split=split, overwrite=overwrite, resume=resume)
    print_summary(summary)
