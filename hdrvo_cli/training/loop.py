"""The paper's three training stages, with checkpoints, exact resume, logs and DDP.

``train(data, out, model, stages, ...)`` runs the stages in order, each initialized from the
previous one's weights, and writes for each stage ``OUT/<stage>/``:

- ``checkpoint.pt``: model, optimizer, epoch, step, RNG states and the history, rewritten
  (atomically) after every epoch; ``resume=True`` continues from it bit-identically;
- ``log.csv`` and ``log.json``: one row per epoch (training loss, validation metrics, time);
- ``<model>.pt``: the weights after the stage's last epoch, with a model card;

and ``OUT/<model>.pt``, the weights of the last stage run.

Stages (``STAGES``): ``pretrain`` on pairs (LogRMSE to the reference), ``invariance`` on
triplets (siamese: both illuminations through the same network), ``recurrent`` on
consecutive-frame pairs (recurrent networks only; the state of frame 0 feeds frame 1 and
the loss back-propagates through both). See :mod:`hdrvo_cli.training.losses`.

Reproducibility: the network is initialized from ``seed``; epoch ``e`` visits the training
samples in the order of ``numpy.random.default_rng((seed, e))`` and sample ``i``'s random
crop/flip comes from ``default_rng((seed, e, i))``, so an epoch does not depend on what ran
before it and a resumed run repeats a straight run exactly (CPU, same thread count).

Distributed: under ``torchrun`` (``WORLD_SIZE`` > 1) each process joins a process group
(gloo on CPU, nccl on CUDA), wraps the network in DistributedDataParallel and takes every
``world``-th sample of the epoch order; rank 0 validates, logs and writes checkpoints.
Batch-norm statistics are per process (rank 0's buffers are broadcast every step).
"""

from __future__ import annotations

import csv
import io
import json
import os
import platform
import random
import shutil
import time
from collections.abc import Sequence
from contextlib import nullcontext
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch
import torch.distributed as dist
from torch import nn

from ..errors import HdrvoError
from ..frames.atomic import atomic_path, atomic_write
from ..nets.enhancer import autocast_context, resolve_device
from ..progress import progress_bar, stderr_console
from .dataset import SampleSet, manifest_path, read_manifest, select, split_scenes
from .losses import LOG_EPSILON, invariance_loss, log_rmse, recurrent_loss
from .metrics import validate

STAGES = ("pretrain", "invariance", "recurrent")
STAGE_KIND = {"pretrain": "pair", "invariance": "triplet", "recurrent": "recurrent"}
# manifest set each network trains on (contract 3); recurrent pairs may only exist as "full"
MODEL_SET = {"small-cnn": "small", "small-lstm": "small", "ft-cnn": "ft", "ft-lstm": "ft"}
CHECKPOINT = "checkpoint.pt"


@dataclass
class StageOptions:
    """Hyper-parameters shared by the stages of one ``train`` call.

    ``epochs``: per stage, or a list with one value per stage of the ``train`` call.
    ``steps_per_epoch``: batches per epoch and process (None: one pass over the training
    samples). ``crop``: (h, w) random training crops (centre crops for validation), needed
    for full-resolution recurrent pairs on a CPU. ``set_name``: manifest set (default: the
    model's, falling back to ``full`` for recurrent pairs). ``val_samples``: at most this many
    validation samples, evenly spread (None: all). ``ssim_weight``: weight of the SSIM term.
    ``precision``: ``fp32``, or ``bf16`` autocast for the training forward pass (on a CPU with
    AMX it about halves ft-cnn's step time); losses and validation stay fp32.
    """

    epochs: int | list[int] = 10
    batch_size: int = 8
    lr: float = 1e-4
    steps_per_epoch: int | None = None
    val_fraction: float = 0.1
    val_samples: int | None = 64
    seed: int = 0
    crop: tuple[int, int] | None = None
    set_name: str | None = None
    ssim_weight: float = 1.0
    precision: str = "fp32"
    network: dict = field(default_factory=dict)


@dataclass
class StageResult:
    """What one stage produced: its weights file, last validation row and timing."""

    stage: str
    weights: Path
    epochs: int
    steps: int
    seconds: float
    train_samples: int
    val_samples: int
    val_scenes: list[str]
    last: dict


def stages_for(model: str, stages: Sequence[str]) -> list[str]:
    """Expand ``["all"]`` to the stages ``model`` supports; check the names."""
    from ..nets import RECURRENT_NAMES

    if list(stages) == ["all"]:
        return [s for s in STAGES if s != "recurrent" or model in RECURRENT_NAMES]
    for stage in stages:
        if stage not in STAGES:
            raise HdrvoError(f"unknown stage '{stage}'; choose from {', '.join(STAGES)} or all")
        if stage == "recurrent" and model not in RECURRENT_NAMES:
            raise HdrvoError(f"the recurrent stage needs a recurrent network "
                             f"({', '.join(RECURRENT_NAMES)}), not {model}")
    return list(stages)


def transfer_weights(source: dict[str, torch.Tensor], target: nn.Module) -> tuple[int, int]:
    """Copy the tensors of ``source`` whose names and shapes match into ``target``.

    Returns (copied, left at their initialization): e.g. small-cnn into small-lstm copies the
    encoder, decoder and fusion and leaves the ConvLSTM new.
    """
    own = target.state_dict()
    matched = {k: v for k, v in source.items() if k in own and own[k].shape == v.shape}
    if not matched:
        raise HdrvoError("the --init weights share no layer with this network")
    target.load_state_dict({**own, **matched})
    return len(matched), len(own) - len(matched)


def init_from_scratch(net: nn.Module) -> None:
    """torchvision's VGG initialization (Kaiming-normal, fan-out, zero bias) for every conv.

    PyTorch's default conv init shrinks activations layer by layer; through VGG19's 16 convs
    the signal all but vanishes and a from-scratch ft-* network learns a constant image.
    Used when a network starts from neither --init weights nor ImageNet VGG19.
    """
    for module in net.modules():
        if isinstance(module, (nn.Conv2d, nn.ConvTranspose2d)):
            nn.init.kaiming_normal_(module.weight, mode="fan_out", nonlinearity="relu")
            if module.bias is not None:
                nn.init.zeros_(module.bias)


# fusion = sigmoid(w_gray * gray + w_dec * decoded + b): start as a mild S-curve of the input
# (output in [0.12, 0.88]) with a small decoder share, so detail passes through from step 0
FUSION_INIT = {"gray": 4.0, "decoded": 0.1, "bias": -2.0}


def init_fusion_passthrough(net: nn.Module) -> None:
    """Start the 1x1 fusion so the output follows the gray input (see FUSION_INIT).

    With a random fusion the short schedules this project can afford on a CPU end with the
    decoder's blurred output dominating; starting from the input keeps its detail and lets
    the decoder learn the local brightness and contrast correction.
    """
    conv = net.fusion.conv
    with torch.no_grad():
        conv.weight.copy_(torch.tensor([[[[FUSION_INIT["gray"]]], [[FUSION_INIT["decoded"]]]]]))
        conv.bias.fill_(FUSION_INIT["bias"])


def _write_logs(folder: Path, history: list[dict], header: dict) -> None:
    columns = list(dict.fromkeys(k for row in history for k in row))
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns)
    writer.writeheader()
    writer.writerows(history)
    atomic_write(folder / "log.csv", buffer.getvalue().encode())
    atomic_write(folder / "log.json", json.dumps({**header, "epochs": history}, indent=1).encode())


def _rng_states() -> dict:
    return {"torch": torch.get_rng_state(), "numpy": np.random.get_state(),
            "python": random.getstate()}


def _set_rng_states(states: dict) -> None:
    torch.set_rng_state(states["torch"])
    np.random.set_state(states["numpy"])
    random.setstate(states["python"])


def _epoch_order(n: int, count: int, seed: int, epoch: int) -> np.ndarray:
    """``count`` sample indices for ``epoch``: successive permutations of range(n)."""
    rng = np.random.default_rng((seed, epoch))
    reps = -(-count // n)
    return np.concatenate([rng.permutation(n) for _ in range(reps)])[:count]


def stage_loss(net: nn.Module, batch: dict[str, torch.Tensor], stage: str,
               ssim_weight: float) -> torch.Tensor:
    """The stage's training loss for one batch (see :mod:`.losses`), computed in fp32 also
    when the network runs under autocast."""
    if stage == "pretrain":
        y, _ = net(batch["input"])
        return log_rmse(y.float(), batch["reference"])
    if stage == "invariance":
        # siamese: one forward over both illuminations, the same weights by construction
        y, _ = net(torch.cat([batch["y1"], batch["y2"]]))
        y1, y2 = y.float().chunk(2)
        return invariance_loss(y1, y2, batch["reference"], ssim_weight)
    y0, state = net(batch["input0"])
    y1, _ = net(batch["input1"], state)
    return recurrent_loss(y0.float(), y1.float(), batch["reference0"], batch["reference1"],
                          ssim_weight)


def _distributed(device: torch.device) -> tuple[int, int, bool]:
    """``(rank, world size, whether this call started the process group)``."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return 0, 1, False
    started = not dist.is_initialized()
    if started:
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")
    return dist.get_rank(), dist.get_world_size(), started


class _Stage:
    """One stage's state: data, network, optimizer, and the epoch loop."""

    def __init__(self, data: Path, folder: Path, model_name: str, stage: str,
                 opts: StageOptions, device: torch.device, init: dict | None,
                 rank: int, world: int) -> None:
        from ..nets import build_network

        self.folder, self.model_name, self.stage, self.opts = folder, model_name, stage, opts
        self.device, self.rank, self.world = device, rank, world
        autocast_context(device, opts.precision)  # a bad precision fails before any work
        kind = STAGE_KIND[stage]
        records = read_manifest(data)
        set_name = opts.set_name or MODEL_SET[model_name]
        if kind == "recurrent" and opts.set_name is None and not any(
                r.kind == kind and r.set == set_name for r in records):
            set_name = "full"
        train_records, val_records = split_scenes(select(records, kind, set_name),
                                                  opts.val_fraction, opts.seed)
        if opts.val_samples is not None and len(val_records) > opts.val_samples:
            keep = np.linspace(0, len(val_records) - 1, opts.val_samples).round().astype(int)
            val_records = [val_records[i] for i in keep]
        channels = 3 if MODEL_SET[model_name] == "ft" else 1
        self.train_set = SampleSet(train_records, channels, opts.crop)
        self.val_set = SampleSet(val_records, channels, opts.crop)
        self.set_name = set_name
        self.val_scenes = sorted({r.scene for r in val_records})
        per_epoch = len(self.train_set) // (opts.batch_size * world)
        self.steps_per_epoch = opts.steps_per_epoch or max(1, per_epoch)

        torch.manual_seed(opts.seed)
        self.net = build_network(model_name, **opts.network).to(device)
        self.init_info = None
        if init is None:
            how = "scratch"
            if "init_vgg19" not in opts.network and model_name.startswith("ft-"):
                init_from_scratch(self.net)
                how += ", Kaiming-normal fan-out convs"
            init_fusion_passthrough(self.net)
            self.init_info = {"from": f"{how}, fusion {FUSION_INIT}"}
        if init is not None:
            copied, fresh = transfer_weights(init["state"], self.net)
            self.init_info = {"from": init["source"], "tensors_copied": copied,
                              "tensors_new": fresh}
        self.optimizer = torch.optim.Adam(
            [p for p in self.net.parameters() if p.requires_grad], lr=opts.lr)
        self.ddp = None
        if world > 1:
            ids = [device.index] if device.type == "cuda" else None
            self.ddp = nn.parallel.DistributedDataParallel(self.net, device_ids=ids)
        self.epoch, self.step, self.history, self.seconds = 0, 0, [], 0.0

    # -- checkpoints -----------------------------------------------------------------------
    def _settings(self) -> dict:
        o = self.opts
        return {"model": self.model_name, "stage": self.stage, "batch_size": o.batch_size,
                "lr": o.lr, "seed": o.seed, "steps_per_epoch": self.steps_per_epoch,
                "crop": list(o.crop) if o.crop else None, "set": self.set_name,
                "ssim_weight": o.ssim_weight, "precision": o.precision, "world_size": self.world,
                "network": self.net.config}

    def save_checkpoint(self) -> None:
        state = {"model": self.net.state_dict(), "optimizer": self.optimizer.state_dict(),
                 "epoch": self.epoch, "step": self.step, "rng": _rng_states(),
                 "history": self.history, "seconds": self.seconds,
                 "settings": self._settings(), "init": self.init_info}
        with atomic_path(self.folder / CHECKPOINT) as tmp:
            torch.save(state, tmp)

    def load_checkpoint(self) -> None:
        path = self.folder / CHECKPOINT
        try:
            state = torch.load(path, map_location=self.device, weights_only=False)
        except Exception as exc:  # noqa: BLE001 - any unreadable file is a user error here
            raise HdrvoError(f"cannot read checkpoint {path}: {exc}") from None
        mine = self._settings()
        saved = {"precision": "fp32", **state["settings"]}  # checkpoints from before the option
        differ = [k for k in mine if saved.get(k) != mine[k]]
        if differ:
            raise HdrvoError(f"{path} was made with other settings ({', '.join(differ)}); "
                             "use the same options or --overwrite")
        self.net.load_state_dict(state["model"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.epoch, self.step = state["epoch"], state["step"]
        self.history, self.seconds = state["history"], state["seconds"]
        self.init_info = state["init"]
        _set_rng_states(state["rng"])

    # -- the loop --------------------------------------------------------------------------
    def _batch(self, indices: Sequence[int], dataset: SampleSet,
               seed: tuple[int, ...] | None) -> dict[str, torch.Tensor]:
        return {k: v.to(self.device) for k, v in dataset.batch(list(indices), seed).items()}

    def run_epoch(self, bar) -> float:
        o, net = self.opts, self.ddp or self.net
        net.train()
        count = self.steps_per_epoch * o.batch_size * self.world
        order = _epoch_order(len(self.train_set), count, o.seed, self.epoch)[self.rank::self.world]
        task = bar.add_task(f"{self.model_name} {self.stage} {self.epoch + 1}/{o.epochs}",
                            total=self.steps_per_epoch) if bar else None
        total = 0.0
        for k in range(self.steps_per_epoch):
            batch = self._batch(order[k * o.batch_size:(k + 1) * o.batch_size], self.train_set,
                                (o.seed, self.epoch))
            with autocast_context(self.device, o.precision):
                loss = stage_loss(net, batch, self.stage, o.ssim_weight)
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()
            self.step += 1
            total += float(loss.detach())
            if task is not None:
                bar.update(task, advance=1, description=f"{self.model_name} {self.stage} "
                           f"{self.epoch + 1}/{o.epochs} loss {total / (k + 1):.4f}")
        if task is not None:
            bar.remove_task(task)
        return total / self.steps_per_epoch

    def validate(self) -> dict:
        self.net.eval()
        batches = [self._batch(range(i, min(i + self.opts.batch_size, len(self.val_set))),
                               self.val_set, None)
                   for i in range(0, len(self.val_set), self.opts.batch_size)]
        with torch.no_grad():
            losses = [float(stage_loss(self.net, b, self.stage, self.opts.ssim_weight))
                      for b in batches]
        metrics = validate(self.net, batches, STAGE_KIND[self.stage])
        return {"val_loss": float(np.mean(losses)), **metrics}

    def fit(self, show_progress: bool) -> None:
        visible = show_progress and self.rank == 0
        with progress_bar(unit="steps") if visible else nullcontext() as bar:
            while self.epoch < self.opts.epochs:
                start = time.perf_counter()
                train_loss = self.run_epoch(bar if self.rank == 0 else None)
                row = {"epoch": self.epoch + 1, "step": self.step, "train_loss": train_loss}
                if self.rank == 0:
                    row.update(self.validate())
                elapsed = time.perf_counter() - start
                self.seconds += elapsed
                row.update(seconds=round(elapsed, 2), lr=self.opts.lr)
                self.history.append(row)
                self.epoch += 1
                if self.rank == 0:
                    self.save_checkpoint()
                    _write_logs(self.folder, self.history, {"settings": self._settings(),
                                                            "init": self.init_info})
                    stderr_console.print(
                        f"{self.model_name} {self.stage} epoch {row['epoch']}/{self.opts.epochs}"
                        f": " + ", ".join(f"{k} {v:.4g}" for k, v in row.items()
                                          if k not in ("epoch", "step", "lr") and v is not None))
                if self.world > 1:
                    dist.barrier()


def _card(stage: _Stage, stages_done: list[dict], data: Path) -> dict:
    """Training part of the model card (save_weights adds architecture, date, version)."""
    return {
        "training_data": {"manifest": str(manifest_path(data)), "set": stage.set_name,
                          "log_epsilon": LOG_EPSILON},
        "stages": stages_done,
        "validation": {"scenes": stage.val_scenes, "samples": len(stage.val_set),
                       **{k: v for k, v in stage.history[-1].items() if k.startswith("val_")}},
    }


def _load_init(init: Path | None) -> dict | None:
    if init is None:
        return None
    from ..nets.weights import load_network

    model, card = load_network(str(init))
    return {"state": model.state_dict(), "source": str(init), "stages": card.get("stages", [])}


def _hardware(device: torch.device) -> str:
    if device.type == "cuda":
        return torch.cuda.get_device_name(device)
    return f"{platform.machine()} CPU ({os.cpu_count()} cores visible)"


def train(data: Path, out: Path, model: str, stages: Sequence[str], *,
          options: StageOptions | None = None, init: Path | None = None,
          resume: bool = False, overwrite: bool = False, device: str = "cpu",
          show_progress: bool = True) -> list[StageResult]:
    """Train ``model`` on the augment set ``data`` through ``stages`` into folder ``out``.

    ``stages``: names from :data:`STAGES` in order, or ``["all"]``. ``init``: a weights file
    (e.g. a previous stage's, or small-cnn's for small-lstm) whose matching tensors start the
    first stage. ``resume``: continue each stage from its checkpoint (finished stages are
    kept); otherwise an existing stage folder needs ``overwrite``. Returns one
    :class:`StageResult` per stage (on every process; weights are written by rank 0).
    """
    from ..nets.weights import save_weights

    options = options or StageOptions()
    stages = stages_for(model, stages)
    epochs = options.epochs if isinstance(options.epochs, list) else [options.epochs]
    if len(epochs) == 1:
        epochs = epochs * len(stages)
    if len(epochs) != len(stages):
        raise HdrvoError(f"{len(epochs)} epoch counts for {len(stages)} stages "
                         f"({', '.join(stages)})")
    if model not in MODEL_SET:
        raise HdrvoError(f"unknown network '{model}'; choose one of {', '.join(MODEL_SET)}")
    torch_device = resolve_device(device)
    rank, world, owns_group = _distributed(torch_device)
    out = Path(out)
    results: list[StageResult] = []
    start = _load_init(init)
    # the card's history: the stages behind the --init weights, then this call's
    done: list[dict] = list(start["stages"]) if start else []
    for stage_name, stage_epochs in zip(stages, epochs, strict=True):
        folder = out / stage_name
        if (folder / CHECKPOINT).exists() and not resume:
            if not overwrite:
                raise HdrvoError(f"{folder} already holds a training run; use --resume to "
                                 "continue it or --overwrite to start again")
            if rank == 0:
                shutil.rmtree(folder)
        if world > 1:
            dist.barrier()
        folder.mkdir(parents=True, exist_ok=True)
        stage = _Stage(data, folder, model, stage_name, replace(options, epochs=stage_epochs),
                       torch_device, start, rank, world)
        if resume and (folder / CHECKPOINT).exists():
            stage.load_checkpoint()
        stage.fit(show_progress)
        summary = {"model": model, "stage": stage_name, "kind": STAGE_KIND[stage_name],
                   "data": str(manifest_path(data)), "epochs": stage.epoch,
                   "steps": stage.step, "batch_size": options.batch_size, "lr": options.lr,
                   "world_size": world, "crop": list(options.crop) if options.crop else None,
                   "precision": options.precision,
                   "train_samples": len(stage.train_set), "seconds": round(stage.seconds, 1),
                   "init": stage.init_info, "device": str(torch_device),
                   "hardware": _hardware(torch_device), "threads": torch.get_num_threads()}
        done.append(summary)
        weights = folder / f"{model}.pt"
        if rank == 0:
            save_weights(weights, stage.net, _card(stage, done, data))
            with atomic_path(out / f"{model}.pt") as tmp:
                shutil.copyfile(weights, tmp)
        results.append(StageResult(stage_name, weights, stage.epoch, stage.step, stage.seconds,
                                   len(stage.train_set), len(stage.val_set), stage.val_scenes,
                                   stage.history[-1]))
        start = {"state": {k: v.detach().clone() for k, v in stage.net.state_dict().items()},
                 "source": f"{stage_name} stage ({weights.name})", "stages": []}
    if world > 1:
        dist.barrier()
    if owns_group:  # left to interpreter exit, gloo's threads can abort a rank (SIGABRT)
        dist.destroy_process_group()
    return results


__all__ = ["STAGES", "StageOptions", "StageResult", "stage_loss", "train", "transfer_weights"]
