"""``hdrvo train``: train a network on an ``hdrvo augment`` set through the paper's stages,
or tone-net on a folder of well-exposed images."""

from __future__ import annotations

from pathlib import Path

import click

from ..errors import HdrvoError
from .params import size_callback


def _ints(text: str, what: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",")]
    except ValueError:
        raise HdrvoError(f"{what} must be an integer or a comma list, not '{text}'") from None
    if any(v < 1 for v in values):
        raise HdrvoError(f"{what} must be positive, not '{text}'")
    return values


def _crop(text: str | None) -> tuple[int, int] | None:
    if text is None:
        return None
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise HdrvoError(f"--crop must be WIDTHxHEIGHT (e.g. 160x120), not '{text}'") from None
    return h, w


@click.command("train")
@click.argument("data", type=click.Path(exists=True, path_type=Path))
@click.option("--model", "-m", required=True,
              type=click.Choice(["small-cnn", "small-lstm", "ft-cnn", "ft-lstm", "tone-net"]),
              help="Network to train.")
@click.option("--stage", "stage", type=click.Choice(["pretrain", "invariance", "recurrent"]),
              help="Run one stage.")
@click.option("--stages", default=None,
              help="Comma list of stages in order, or 'all' (the default): pretrain, "
                   "invariance, and recurrent for the -lstm networks.")
@click.option("--out", "-o", required=True, type=click.Path(path_type=Path),
              help="Output folder: OUT/<stage>/ (checkpoint, logs, weights) and OUT/<model>.pt.")
@click.option("--init", type=click.Path(exists=True, dir_okay=False, path_type=Path),
              help="Start from these weights (tensors whose names and shapes match; a "
                   "tone-net ensemble: each of --members from its own member).")
@click.option("--init-vgg19", type=click.Path(exists=True, dir_okay=False, path_type=Path),
              help="ft-*: torchvision vgg19 .pth for the encoder (first 8 convs frozen).")
@click.option("--epochs", default="10", show_default=True,
              help="Epochs per stage: N, or one N per stage (e.g. 20,10,10).")
@click.option("--batch-size", default=8, show_default=True, type=click.IntRange(1),
              help="Samples per step (tone-net: crops, each captured twice).")
@click.option("--lr", type=click.FloatRange(0, min_open=True),
              help="Adam learning rate [default: 1e-4, the paper's; tone-net: 2e-3 peak of a "
                   "one-cycle schedule].")
@click.option("--steps", default=12000, show_default=True, type=click.IntRange(1),
              help="tone-net: training steps.")
@click.option("--steps-per-epoch", type=click.IntRange(1),
              help="Batches per epoch and process (default: one pass over the samples).")
@click.option("--val-fraction", default=0.1, show_default=True, type=click.FloatRange(0, 1),
              help="Fraction of the training scenes held out, whole, for validation.")
@click.option("--val-samples", default=64, show_default=True, type=click.IntRange(1),
              help="At most this many validation samples per epoch (evenly spread).")
@click.option("--crop", help="Random training crops WIDTHxHEIGHT (centre crops to validate).")
@click.option("--set", "set_name", type=click.Choice(["small", "ft", "full"]),
              help="Manifest set to use (default: small for small-*, ft for ft-*; "
                   "recurrent pairs fall back to full).")
@click.option("--ssim-weight", default=1.0, show_default=True, type=click.FloatRange(0),
              help="Weight of the SSIM term in the invariance and recurrent losses.")
@click.option("--noise-weight", default=3.0, show_default=True, type=click.FloatRange(0),
              help="tone-net: weight of the noise term (outputs of two captures that differ "
                   "only by sensor noise).")
@click.option("--noise-margin", default=0.0, show_default=True, type=click.FloatRange(0, 255),
              help="tone-net: noise below this many 8-bit gray levels (per pixel, between "
                   "the two captures) is free; only the excess is weighted.")
@click.option("--feature-noise-weight", type=click.FloatRange(0), metavar="W",
              help="tone-net: train profiles, one network for direct and feature VO: each "
                   "sample draws a noise tolerance the network sees, weighting noise from "
                   "--noise-weight (direct) to W (feature); pick one at run time with "
                   "`hdrvo enhance -m tone-net-direct` / `-m tone-net-feature`.")
@click.option("--feature-clip", type=click.FloatRange(0, min_open=True), metavar="C",
              help="tone-net with --feature-noise-weight: the target's CLAHE clip limit at "
                   "the feature end (default: the direct end's 2, i.e. the same target).")
@click.option("--feature-tiles", callback=size_callback, metavar="XxY",
              help="tone-net with --feature-noise-weight: the target's CLAHE tile grid at "
                   "the feature end (default: the direct end's 4x3).")
@click.option("--feature-target", type=click.Choice(["clean", "capture"]), default="clean",
              show_default=True,
              help="tone-net with --feature-noise-weight: whose CLAHE is the target at the "
                   "feature end: the clean image's (brightness as if well exposed) or each "
                   "capture's own (CLAHE's look on the frame as captured).")
@click.option("--teacher", type=click.Path(exists=True, dir_okay=False, path_type=Path),
              help="tone-net: distil these tone-net weights (e.g. an ensemble): each "
                   "capture's target is the teacher's output instead of the CLAHE target.")
@click.option("--normalize-exposure", is_flag=True,
              help="tone-net: scale each frame to a fixed log-average brightness before the "
                   "network sees it and the curves apply (every exposure of a scene looks "
                   "alike to the network; the weights record it).")
@click.option("--padding", type=click.Choice(["zeros", "reflect"]), default="zeros",
              show_default=True,
              help="tone-net: how the convolutions pad the view's edge; reflect gives a "
                   "uniform frame one curve everywhere (no image-fixed border pattern).")
@click.option("--shift-weight", default=0.0, show_default=True, type=click.FloatRange(0),
              help="tone-net: weight of the shift term: a frame and the same frame cropped "
                   "by a few pixels must come out the same where they overlap (brightness "
                   "constancy under camera motion).")
@click.option("--feature-shift-weight", type=click.FloatRange(0), metavar="W",
              help="tone-net with --feature-noise-weight: the shift term's weight at the "
                   "feature end; it goes linearly from --shift-weight (direct) to W.")
@click.option("--members", default=1, show_default=True, type=click.IntRange(1), metavar="K",
              help="tone-net: train K networks, seeds --seed to --seed + K - 1 (in "
                   "OUT/seed-<s>/), and write their ensemble OUT/tone-net.npz (run time "
                   "averages their curves: less seed-to-seed variance, +0.7 ms per member).")
@click.option("--precision", type=click.Choice(["fp32", "bf16"]), default="fp32",
              show_default=True,
              help="bf16: autocast the training forward pass (CPUs with AMX, GPUs).")
@click.option("--seed", default=0, show_default=True, type=int)
@click.option("--device", default="cpu", show_default=True, help="cpu, cuda, cuda:N or auto.")
@click.option("--threads", type=click.IntRange(1), help="torch CPU threads (default: torch's).")
@click.option("--resume", is_flag=True, help="Continue from the checkpoints in OUT.")
@click.option("--overwrite", is_flag=True, help="Discard an earlier run in OUT.")
def command(data: Path, model: str, stage: str | None, stages: str | None, out: Path,
            init: Path | None, init_vgg19: Path | None, epochs: str, batch_size: int,
            lr: float | None, steps: int, steps_per_epoch: int | None, val_fraction: float,
            val_samples: int,
            crop: str | None, set_name: str | None, ssim_weight: float, noise_weight: float,
            noise_margin: float, feature_noise_weight: float | None,
            feature_clip: float | None, feature_tiles: tuple[int, int] | None,
            feature_target: str,
            teacher: Path | None, normalize_exposure: bool,
            padding: str, shift_weight: float, feature_shift_weight: float | None,
            members: int,
            precision: str, seed: int,
            device: str, threads: int | None, resume: bool, overwrite: bool) -> None:
    """Train MODEL on the augment set DATA (a folder with manifest.jsonl); tone-net trains on
    every image under DATA (well-exposed frames), captured anew under random lighting.

    Runs under torchrun for DistributedDataParallel (gloo on CPU, nccl on CUDA; not tone-net).
    """
    import torch

    if threads:
        torch.set_num_threads(threads)
    if model == "tone-net":
        from ..tone.train import ToneOptions, train_tone_ensemble

        options = ToneOptions(steps=steps, pairs=batch_size, lr=lr or ToneOptions.lr,
                              noise_weight=noise_weight,
                              noise_margin=noise_margin / 255,
                              feature_noise_weight=feature_noise_weight,
                              feature_clip=feature_clip, feature_tiles=feature_tiles,
                              feature_target=feature_target,
                              normalize_exposure=normalize_exposure, padding=padding,
                              shift_weight=shift_weight,
                              feature_shift_weight=feature_shift_weight,
                              teacher=None if teacher is None else str(teacher), seed=seed,
                              bf16=precision == "bf16")
        weights = train_tone_ensemble(data, out, options, members, init=init, resume=resume,
                                      overwrite=overwrite)
        click.echo(f"tone-net: {weights} ({steps} steps" +
                   (f" x {members} members)" if members > 1 else ")"))
        return
    from ..training.loop import StageOptions, train

    if stage and stages:
        raise HdrvoError("give --stage or --stages, not both")
    names = [stage] if stage else (stages or "all").split(",")
    network = {"init_vgg19": str(init_vgg19)} if init_vgg19 else {}
    if init_vgg19 and not model.startswith("ft-"):
        raise HdrvoError("--init-vgg19 applies to ft-cnn and ft-lstm only")
    options = StageOptions(epochs=_ints(epochs, "--epochs"), batch_size=batch_size, lr=lr or 1e-4,
                           steps_per_epoch=steps_per_epoch, val_fraction=val_fraction,
                           val_samples=val_samples, seed=seed, crop=_crop(crop),
                           set_name=set_name, ssim_weight=ssim_weight, precision=precision,
                           network=network)
    results = train(data, out, model, names, options=options, init=init, resume=resume,
                    overwrite=overwrite, device=device)
    for result in results:
        metrics = ", ".join(f"{k[4:]} {v:.4g}" for k, v in result.last.items()
                            if k.startswith("val_") and v is not None)
        click.echo(f"{result.stage}: {result.weights} ({result.epochs} epochs, {result.steps} "
                   f"steps, {result.seconds:.0f} s; validation {metrics})")
