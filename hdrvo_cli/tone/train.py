"""Train tone-net (``hdrvo train DATA --model tone-net``): on-the-fly captures of clean
images (:mod:`hdrvo_cli.tone.data`), Adam, bf16 autocast on CPU, resumable checkpoints.

Loss per batch, for captures ``y_a, y_b`` of the same crops and their target ``t``::

    L1(y, t) + grad_weight * sum_s L1(d_s(y), d_s(t)) + invariance_weight * L1(y_a, y_b)
    + w_noise(t) * mean(max(|y_a - y_a'| - noise_margin, 0)) + smooth_weight * TV(grid)

with ``d_s`` the horizontal and vertical differences after 1x, 2x and 4x average pooling
(local contrast and corners as the target has them: at 1x it penalizes amplified noise, at
2x and 4x, where noise averages out, it asks for the target's contrast, which a plain L1
on noisy dark inputs trades away), ``y_a, y_b`` the lighting pairs (independent lighting:
the output should not depend on it), ``y_a, y_a'`` the noise pairs (the same lighting and
fresh noise: their difference is the noise the curve passes on, so this term is what keeps
dark, noisy frames from turning into speckles; with ``noise_margin`` > 0 only the noise above
that amplitude costs, since VO ignores small noise — DSO's photometric residual is Huber
beyond 9 gray levels, ORB's FAST corners need 7-20 — and is broken by large noise) and TV
the total variation of the coefficient grid (smooth curves change slowly as the camera
moves). With ``shift_weight`` > 0 a last term, ``shift_weight * L1(y_a[s:], f(x_a[s:]))``,
asks the lighting pairs' first captures to come out the same when the frame is cropped by a
random offset ``s`` (:data:`SHIFT_RANGE` pixels down and right): a scene point keeps its
brightness when the camera moves it across the image, which is DSO's brightness constancy
(the network's view of the cropped frame is shifted and slightly zoomed); with
``feature_shift_weight`` its weight goes linearly with the tolerance ``t`` below, from
``shift_weight`` at ``t = 0`` to ``feature_shift_weight`` at ``t = 1``.

``w_noise`` is ``noise_weight``, or, with ``feature_noise_weight`` set, a model with
*profiles*: each pair draws a noise tolerance ``t`` in [0, 1], the network sees it as an
input, and ``w_noise(t)`` goes linearly from ``noise_weight`` (``t = 0``, direct VO: DSO
wants little noise) to ``feature_noise_weight`` (``t = 1``, feature VO: ORB-SLAM wants
contrast and corners even where that passes on noise); with ``feature_clip`` and / or
``feature_tiles`` the target's CLAHE goes along, from :data:`~hdrvo_cli.tone.data.TARGET_LOOK`
at ``t = 0`` to that clip limit and tile grid at ``t = 1`` (the target image is the blend of
the two); with ``feature_target="capture"`` that look is applied to each capture itself
(:func:`capture_targets`) instead of the clean crop. One network then serves both
families, chosen per run (:data:`hdrvo_cli.tone.enhancer.PROFILES`).

With ``teacher`` (distillation) each capture's target is instead the teacher's output for
that capture, and the invariance and TV terms are dropped (the teacher's outputs carry its
own; the noise term stays at the weights given, 0 for pure distillation): one network learns
to reproduce a tone-net ensemble (:func:`train_tone_ensemble`) at the cost of one member.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import time
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from ..errors import HdrvoError
from ..frames.atomic import atomic_path, atomic_write_csv
from ..progress import progress_bar
from .curve import VIEW_CHANNELS
from .data import TARGET_LOOK, TargetLook, collect_images, target, training_batch
from .model import ToneEnsemble, ToneNet
from .weights import (
    exposure_normalized,
    load_members,
    load_weights,
    paddings,
    save_ensemble,
    save_weights,
)

log = logging.getLogger("hdrvo")
GRAD_SCALES = (1, 2, 4)
SHIFT_RANGE = (4, 32)  # pixels of the 192 x 256 crop, each axis, for the shift term
VALIDATION_SHIFT = (16, 16)
FEATURE_TARGETS = ("clean", "capture")  # whose CLAHE look is the target at tolerance 1


@dataclasses.dataclass(frozen=True)
class ToneOptions:
    """Training settings (recorded in the checkpoint and the model card)."""

    steps: int = 12000
    pairs: int = 8
    lr: float = 2e-3
    width: int = 16
    grad_weight: float = 1.0
    invariance_weight: float = 0.5
    noise_weight: float = 3.0
    noise_margin: float = 0.0  # [0, 1]: per-pixel noise differences below this are free
    feature_noise_weight: float | None = None  # the noise weight at tolerance 1 (profiles)
    feature_clip: float | None = None  # the target's CLAHE clip limit at tolerance 1
    feature_tiles: tuple[int, int] | None = None  # its CLAHE tile grid (x, y) at tolerance 1
    feature_target: str = "clean"  # tolerance 1's target: that CLAHE of the clean crop or
    # of each capture itself (FEATURE_TARGETS)
    normalize_exposure: bool = False  # scale each frame to a fixed log-average first
    padding: str = "zeros"  # the convolutions' padding (curve.PADDINGS)
    shift_weight: float = 0.0  # the shift-consistency term (0: off)
    feature_shift_weight: float | None = None  # the shift weight at tolerance 1 (profiles)
    teacher: str | None = None  # tone-net weights (an ensemble) whose outputs are the targets
    smooth_weight: float = 0.05
    seed: int = 0
    save_every: int = 500
    bf16: bool = False  # autocast gains nothing here: the cost is full-resolution elementwise


def _diffs(y: torch.Tensor) -> torch.Tensor:
    return torch.cat([(y[..., :, 1:] - y[..., :, :-1]).flatten(1),
                      (y[..., 1:, :] - y[..., :-1, :]).flatten(1)], 1)


def profile_weights(direct: float, feature: float | None,
                    tolerance: torch.Tensor | None) -> torch.Tensor:
    """A term's weight for each pair's ``(P,)`` tolerance in [0, 1]: linear from ``direct``
    (``t = 0``) to ``feature`` (``t = 1``); the scalar ``direct`` where ``feature`` is None."""
    if feature is None or tolerance is None:
        return torch.tensor(direct)
    return direct + (feature - direct) * tolerance


def noise_weights(options: ToneOptions, tolerance: torch.Tensor | None) -> torch.Tensor:
    """``w_noise(t)`` for each pair's ``(P,)`` tolerance (a scalar without profiles)."""
    return profile_weights(options.noise_weight, options.feature_noise_weight, tolerance)


def shift_on(options: ToneOptions) -> bool:
    """Whether the shift term is on at any tolerance."""
    return options.shift_weight > 0 or (options.feature_shift_weight or 0) > 0


def tone_loss(net: ToneNet, inputs: torch.Tensor, targets: torch.Tensor,
              options: ToneOptions, tolerance: torch.Tensor | None = None,
              shift: tuple[int, int] = VALIDATION_SHIFT
              ) -> tuple[torch.Tensor, dict[str, float]]:
    """The loss above for ``inputs`` ``(2P, 1, h, w)``, ``targets`` ``(P, 1, h, w)`` (or
    ``(P, 2, h, w)``: the targets at tolerance 0 and 1, blended by ``tolerance``; or
    ``(2P, 1 or 2, h, w)``: one per capture, a teacher's outputs or
    :func:`capture_targets`) and, for a network with
    profiles, each pair's ``tolerance`` ``(P,)`` in [0, 1]; ``shift`` ``(dy, dx)``: the
    crop offset of the shift term (used where :func:`shift_on`)."""
    pairs = inputs.shape[0] // 2
    both_t = None if tolerance is None else torch.cat([tolerance, tolerance])
    if targets.shape[1] == 2:
        t = tolerance if targets.shape[0] == pairs else both_t
        targets = torch.lerp(targets[:, :1], targets[:, 1:], t[:, None, None, None])
    with torch.autocast("cpu", dtype=torch.bfloat16, enabled=options.bf16):
        y, grid = net(inputs, both_t)
    y = y.float()
    noisy = pairs // 2  # the first pairs share their lighting (data.training_batch)
    # a teacher's outputs, one per capture, already carry its invariance and smoothness
    # (those terms are dropped)
    distil = options.teacher is not None
    both = targets if targets.shape[0] == 2 * pairs else torch.cat([targets, targets])
    fit = F.l1_loss(y, both)
    grad = sum(F.l1_loss(_diffs(F.avg_pool2d(y, k)), _diffs(F.avg_pool2d(both, k)))
               for k in GRAD_SCALES)
    invariance = F.l1_loss(y[noisy:pairs], y[pairs + noisy:])
    excess = F.relu((y[:noisy] - y[pairs:pairs + noisy]).abs() - options.noise_margin)
    weights = noise_weights(options, None if tolerance is None else tolerance[:noisy])
    noise = excess.mean()
    weighted_noise = (excess.mean(dim=(1, 2, 3)) * weights).mean()
    smooth = (grid[..., 1:, :] - grid[..., :-1, :]).abs().mean() + \
        (grid[..., :, 1:] - grid[..., :, :-1]).abs().mean()
    kept = 0.0 if distil else 1.0
    total = fit + options.grad_weight * grad + kept * options.invariance_weight * invariance + \
        weighted_noise + kept * options.smooth_weight * smooth
    parts = {"loss": total.item(), "fit": fit.item(), "grad": grad.item(),
             "invariance": invariance.item(), "noise": noise.item(), "smooth": smooth.item()}
    if shift_on(options):
        dy, dx = shift
        lit = slice(noisy, pairs)  # the lighting pairs' first captures
        lit_t = None if tolerance is None else tolerance[lit]
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=options.bf16):
            moved, _ = net(inputs[lit, :, dy:, dx:], lit_t)
        per_capture = (moved.float() - y[lit, :, dy:, dx:]).abs().mean(dim=(1, 2, 3))
        weights = profile_weights(options.shift_weight, options.feature_shift_weight, lit_t)
        total = total + (per_capture * weights).mean()
        parts.update(loss=total.item(), shift=per_capture.mean().item())
    return total, parts


def random_shift(gen: torch.Generator) -> tuple[int, int]:
    """A random ``(dy, dx)`` crop offset for the shift term, each in :data:`SHIFT_RANGE`."""
    low, high = SHIFT_RANGE
    dy, dx = torch.randint(low, high + 1, (2,), generator=gen).tolist()
    return dy, dx


def capture_targets(options: ToneOptions, inputs: torch.Tensor,
                    targets: torch.Tensor) -> torch.Tensor:
    """The targets for ``feature_target="capture"``: ``(2P, 2, h, w)``, each capture's own
    at tolerance 0 (the clean crop's, as ever) and at 1 the feature end's CLAHE look of the
    capture itself, from ``inputs`` ``(2P, 1, h, w)`` (8-bit levels in [0, 1]) and the clean
    ``targets`` ``(P, 1, h, w)``; other settings return ``targets`` as they are. CLAHE is a
    field of monotone per-pixel curves, as tone-net's output is, so the feature end can
    match it on a clean capture and trades it only for the noise term."""
    if options.feature_target == "clean":
        return targets
    look = _feature_end_look(options)
    own = np.stack([target(c, look) for c in inputs[:, 0].numpy()])
    return torch.cat([torch.cat([targets, targets]), torch.from_numpy(own)[:, None]], 1)


def _feature_options(options: ToneOptions) -> list[str]:
    """The options given that change the feature end's target (command-line names)."""
    given = {"--feature-clip": options.feature_clip is not None,
             "--feature-tiles": options.feature_tiles is not None,
             "--feature-target": options.feature_target != "clean"}
    return [name for name, on in given.items() if on]


def _feature_end_look(options: ToneOptions) -> TargetLook:
    """The target's CLAHE look at tolerance 1."""
    clip, tiles = TARGET_LOOK
    return options.feature_clip or clip, tuple(options.feature_tiles or tiles)


def _looks(options: ToneOptions) -> tuple[TargetLook, ...]:
    """The CLAHE looks of the clean crop's targets: at tolerance 0, and at 1 where that one
    differs and is the clean crop's (``feature_target="clean"``)."""
    if options.feature_target != "clean" or not _feature_options(options):
        return (TARGET_LOOK,)
    return TARGET_LOOK, _feature_end_look(options)


def _tolerance(options: ToneOptions, pairs: int, gen: torch.Generator) -> torch.Tensor | None:
    """Each pair's random noise tolerance for a model with profiles, else None."""
    if options.feature_noise_weight is None:
        return None
    return torch.rand(pairs, generator=gen)


def load_teacher(path: str | Path, profiles: bool) -> ToneEnsemble:
    """The tone-net (one network or an ensemble) at ``path`` in torch, frozen, for
    distillation; its inputs must match the student's (``profiles``)."""
    members, card = load_members(path)
    normalized = exposure_normalized(card)
    nets = []
    for params, padding in zip(members, paddings(card), strict=True):
        width, channels = params["conv1.weight"].shape[:2]
        if channels != VIEW_CHANNELS + profiles:
            raise HdrvoError(f"--teacher {path}: its networks "
                             f"{'have' if channels > VIEW_CHANNELS else 'lack'} profiles, the "
                             "student's must match (--feature-noise-weight)")
        net = ToneNet(int(width), profiles=profiles, normalized=normalized,
                      padding=padding)
        net.load_state_dict({k: torch.from_numpy(v) for k, v in params.items()})
        nets.append(net)
    return ToneEnsemble(nets).eval().requires_grad_(False)


def _teach(teacher: ToneEnsemble | None, inputs: torch.Tensor, targets: torch.Tensor,
           tolerance: torch.Tensor | None) -> torch.Tensor:
    """The targets: the teacher's output for every capture where there is a teacher."""
    if teacher is None:
        return targets
    with torch.no_grad():
        return teacher(inputs, None if tolerance is None else torch.cat([tolerance, tolerance]))[0]


def _check_empty(out: Path, resume: bool, overwrite: bool) -> None:
    if out.exists() and any(out.iterdir()) and not (resume or overwrite):
        raise HdrvoError(f"{out} is not empty; pass --resume to continue or --overwrite")


def _validation(images: list[np.ndarray], options: ToneOptions) -> tuple:
    """Fixed validation batch ``(inputs, targets, tolerance)``."""
    rng, gen = np.random.default_rng((options.seed, 1)), torch.Generator().manual_seed(1)
    inputs, targets = training_batch(images, 32, rng, gen, _looks(options))
    return inputs, capture_targets(options, inputs, targets), _tolerance(options, 32, gen)


def _init_weights(init: Path, member: int | None) -> tuple[dict[str, np.ndarray], dict]:
    """``(params, card)`` of the single network ``init``, or of its ``member`` (an index)
    where ``init`` is an ensemble."""
    if member is None:
        return load_weights(init)
    members, card = load_members(init)
    return members[member], card["members"][member]


def train_tone(data: Path, out: Path, options: ToneOptions = ToneOptions(), *,
               init: Path | None = None, member: int | None = None, resume: bool = False,
               overwrite: bool = False) -> Path:
    """Train on the images under ``data``; writes ``out/checkpoint.pt``, ``out/log.csv`` and
    the weights ``out/tone-net.npz`` (also every ``save_every`` steps). Returns the weights.

    ``init``: start from these tone-net weights (fine-tuning; their card's history is kept
    under ``init``), from its ``member`` (an index) where ``init`` is an ensemble. Every
    10th image (sorted order) is held out for validation.
    """
    out = Path(out)
    if options.pairs < 2:
        raise HdrvoError("tone-net needs --batch-size >= 2: each batch holds noise pairs and "
                         "lighting pairs")
    if options.feature_target not in FEATURE_TARGETS:
        raise HdrvoError(f"feature target must be one of {', '.join(FEATURE_TARGETS)}, not "
                         f"{options.feature_target!r}")
    feature_options = _feature_options(options)
    if feature_options and options.feature_noise_weight is None:
        raise HdrvoError(f"{feature_options[0]} needs --feature-noise-weight (a model with "
                         "profiles)")
    if options.feature_tiles is not None and min(options.feature_tiles) < 1:
        raise HdrvoError(f"--feature-tiles must be at least 1x1, not "
                         f"{'x'.join(map(str, options.feature_tiles))}")
    if options.feature_shift_weight is not None and options.feature_noise_weight is None:
        raise HdrvoError("--feature-shift-weight needs --feature-noise-weight (a model with "
                         "profiles)")
    if options.teacher is not None and feature_options:
        raise HdrvoError("--teacher replaces the CLAHE target: --feature-clip, "
                         "--feature-tiles and --feature-target do not apply")
    checkpoint = out / "checkpoint.pt"
    _check_empty(out, resume, overwrite)
    if resume and not checkpoint.is_file():
        raise HdrvoError(f"--resume: no checkpoint in {out}")
    out.mkdir(parents=True, exist_ok=True)
    images = collect_images(data)
    val_images = images[::10]
    train_images = [im for i, im in enumerate(images) if i % 10] or images
    profiles = options.feature_noise_weight is not None
    teacher = None if options.teacher is None else load_teacher(options.teacher, profiles)
    val_inputs, val_targets, val_tolerance = _validation(val_images, options)
    val_targets = _teach(teacher, val_inputs, val_targets, val_tolerance)
    looks = _looks(options)
    torch.manual_seed(options.seed)
    net = ToneNet(options.width, profiles=profiles, normalized=options.normalize_exposure,
                  padding=options.padding)
    card: dict = {"training_data": str(data), "images": len(images),
                  "options": dataclasses.asdict(options)}
    if init is not None:
        params, init_card = _init_weights(init, member)
        if exposure_normalized(init_card) != options.normalize_exposure:
            raise HdrvoError(f"--init {init}: trained "
                             f"{'with' if exposure_normalized(init_card) else 'without'} "
                             "exposure normalization; --normalize-exposure must match")
        try:
            net.load_state_dict({k: torch.from_numpy(v) for k, v in params.items()})
        except RuntimeError as exc:
            raise HdrvoError(f"--init {init}: {str(exc).splitlines()[0]}") from None
        card["init"] = {"path": str(init), "member": member, "card": init_card}
    opt = torch.optim.Adam(net.parameters(), lr=options.lr)
    # warm-up: 5 % of the steps, at least 2.5 (torch divides by zero on exactly one)
    warmup = min(0.9, max(0.05, 2.5 / options.steps))
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, options.lr, total_steps=options.steps,
                                                pct_start=warmup)
    step, history, seconds = 0, [], 0.0
    rng, gen = np.random.default_rng(options.seed), torch.Generator().manual_seed(options.seed)
    if resume:
        state = torch.load(checkpoint, weights_only=False)
        # an option added since the checkpoint was written ran at its default
        defaults = {f.name: f.default for f in dataclasses.fields(ToneOptions)}
        if {**defaults, **state["options"]} != dataclasses.asdict(options):
            raise HdrvoError(f"--resume: {checkpoint} was made with other options "
                             f"{state['options']}")
        net.load_state_dict(state["model"])
        opt.load_state_dict(state["optimizer"])
        sched.load_state_dict(state["scheduler"])
        step, history, seconds = state["step"], state["history"], state["seconds"]
        rng.bit_generator.state = state["numpy_rng"]
        gen.set_state(state["torch_rng"])

    def save() -> Path:
        card.update(steps=step, samples=2 * step * options.pairs, seconds=round(seconds, 1),
                    validation=history[-1] if history else None)
        weights = save_weights(out / "tone-net.npz", net, card)
        payload = {"model": net.state_dict(), "optimizer": opt.state_dict(),
                   "scheduler": sched.state_dict(), "step": step, "history": history,
                   "seconds": seconds, "numpy_rng": rng.bit_generator.state,
                   "torch_rng": gen.get_state(), "options": dataclasses.asdict(options)}
        with atomic_path(checkpoint) as tmp:
            torch.save(payload, tmp)
        columns = list(history[-1])
        atomic_write_csv(out / "log.csv", columns, [[row[k] for k in columns] for row in history])
        return weights

    weights = out / "tone-net.npz"
    with progress_bar(unit="steps/s") as bar:
        task = bar.add_task(f"tone-net seed {options.seed}", total=options.steps, completed=step)
        while step < options.steps:
            started = time.perf_counter()
            inputs, targets = training_batch(train_images, options.pairs, rng, gen, looks)
            targets = capture_targets(options, inputs, targets)
            tolerance = _tolerance(options, options.pairs, gen)
            targets = _teach(teacher, inputs, targets, tolerance)
            shift = random_shift(gen) if shift_on(options) else VALIDATION_SHIFT
            loss, parts = tone_loss(net, inputs, targets, options, tolerance, shift)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            step += 1
            seconds += time.perf_counter() - started
            bar.advance(task)
            if step % options.save_every == 0 or step == options.steps:
                with torch.no_grad():
                    _, val = tone_loss(net, val_inputs, val_targets, options, val_tolerance)
                history.append({"step": step, "samples_per_s": round(
                    2 * step * options.pairs / max(seconds, 1e-9), 1),
                    **{f"train_{k}": round(v, 5) for k, v in parts.items()},
                    **{f"val_{k}": round(v, 5) for k, v in val.items()}})
                log.info("tone-net step %d: %s", step, json.dumps(history[-1]))
                weights = save()
    return weights


def train_tone_ensemble(data: Path, out: Path, options: ToneOptions, members: int, *,
                        init: Path | None = None, resume: bool = False,
                        overwrite: bool = False) -> Path:
    """Train ``members`` tone-nets alike but for their seeds (``options.seed``, ``+1`` ...)
    under ``out/seed-<s>/`` (each as :func:`train_tone`, one after the other; ``resume``
    continues each where it stopped and starts the missing ones) and write their ensemble
    ``out/tone-net.npz``. One network alone varies from seed to seed about as much as
    training recipes differ on VO; the ensemble averages that variance out. An ensemble
    ``init`` of as many members fine-tunes each member from its own. Returns the ensemble's
    weights."""
    out = Path(out)
    size = 1 if init is None else len(load_members(init)[0])
    if size > 1 and size != members:
        raise HdrvoError(f"--init {init} is an ensemble of {size} tone-nets: fine-tune it "
                         f"with --members {size} (each member from its own)")
    if members < 2:
        return train_tone(data, out, options, init=init, resume=resume, overwrite=overwrite)
    _check_empty(out, resume, overwrite)
    paths = []
    for index, seed in enumerate(range(options.seed, options.seed + members)):
        folder = out / f"seed-{seed}"
        paths.append(train_tone(data, folder, dataclasses.replace(options, seed=seed), init=init,
                                member=index if size > 1 else None,
                                resume=resume and (folder / "checkpoint.pt").is_file(),
                                overwrite=overwrite))
    return save_ensemble(out / "tone-net.npz", paths)
