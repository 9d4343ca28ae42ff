"""Training loop for MAD-Net and per-category Mask R-CNN (single process or torchrun + DDP)."""

from __future__ import annotations

import hashlib
import logging
import math
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch
from torch.utils.data import DataLoader

from ..data.dataset import SplitData, available_splits, load_split
from ..data.taxonomy import Split
from ..errors import DatasetError, Interrupted, OutputError, UsageError
from ..models.build import build_model
from ..models.checkpoint import load_checkpoint, save_checkpoint
from ..models.config import ModelConfig, ModelKind
from ..models.weights import load_pretrained
from .meta import EpochRecord, ResumeState, TrainingMeta
from .recipe import RANDOM_INIT_NOTE, Recipe, TrainOptions, departures, learning_rate
from .samples import DetectionDataset, EpochSampler, OrientationBatches, collate

log = logging.getLogger(__name__)


class TrainObserver(Protocol):
    """What watches a training run (rank 0): ``step`` after every optimizer step (1-based
    ``iteration``, the 0-based ``epoch`` it is in, the loss terms with their sum as ``loss``, the
    learning rate), ``epoch_end`` after each epoch's entry of the loss history (with the model
    afterwards, for predictions)."""

    def step(
        self, iteration: int, epoch: int, losses: dict[str, float], lr: float, model: torch.nn.Module
    ) -> None: ...

    def epoch_end(self, entry: EpochRecord, model: torch.nn.Module) -> None: ...


def _to_device(targets: list[dict], kind: ModelKind, device: torch.device) -> list[dict]:
    if kind is ModelKind.MADNET:
        return [{c: {k: v.to(device) for k, v in d.items()} for c, d in t.items()} for t in targets]
    return [{k: v.to(device) for k, v in next(iter(t.values())).items()} for t in targets]


def _val_loss(model: torch.nn.Module, loader: DataLoader, kind: ModelKind, device: torch.device) -> float:
    """Mean loss on a split without updating weights or batch-norm statistics."""
    model.train()
    bns = [m for m in model.modules() if isinstance(m, torch.nn.modules.batchnorm._BatchNorm)]
    for m in bns:
        m.eval()
    total, n = 0.0, 0
    with torch.no_grad():
        for images, targets in loader:
            losses = model([im.to(device) for im in images], _to_device(targets, kind, device))
            total += float(sum(losses.values()))
            n += 1
    return total / max(n, 1)


@dataclass
class TrainState:
    epoch: int = 0
    iteration: int = 0
    seconds: float = 0.0
    history: list[EpochRecord] = field(default_factory=list)
    saved: str | None = None  # what the last checkpoint this run wrote holds ("epoch 2, iteration 20")


@dataclass
class Placement:
    """Where this process trains: its rank among ``world`` processes and its device."""

    rank: int
    world: int
    device: torch.device

    @property
    def distributed(self) -> bool:
        return self.world > 1


@dataclass
class Loaders:
    dataset: DetectionDataset
    sampler: EpochSampler
    train: DataLoader
    val: DataLoader | None  # Val-S1 loss after each epoch (rank 0 only)


def setup_placement(opts: TrainOptions) -> Placement:
    """Single process, or one rank of ``torchrun`` (gloo on CPU, nccl on CUDA); seeds torch and numpy."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    if world > 1:
        import torch.distributed as dist

        if not dist.is_initialized():
            dist.init_process_group("nccl" if opts.device.startswith("cuda") else "gloo")
    device = torch.device(opts.device)
    if world > 1 and opts.device.startswith("cuda"):
        device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
        torch.cuda.set_device(device)
    torch.manual_seed(opts.seed)
    np.random.seed(opts.seed)
    return Placement(rank, world, device)


def make_loaders(
    root: Path, cfg: ModelConfig, opts: TrainOptions, where: Placement, val_s1: SplitData | None = None
) -> Loaders:
    """Train-S (this rank's share, augmented) and, on rank 0, Val-S1 for the validation loss
    (``val_s1``: that split already loaded, as the training recording's watch set loads it)."""
    if Split.TRAIN_S not in available_splits(root):
        raise DatasetError(f"{root}: no Train-S split to train on (expected {root}/train-s/annotations/)")
    cats = cfg.categories
    train_ds = DetectionDataset(
        load_split(root, Split.TRAIN_S),
        cats,
        augment=opts.rotate,
        seed=opts.seed,
        flip=opts.flip,
        zoom=opts.zoom,
        color=opts.color,
    )
    if not len(train_ds):
        raise DatasetError(f"{root}/train-s: no annotated image for {', '.join(c.value for c in cats)}")
    sampler = EpochSampler(len(train_ds), opts.seed, where.rank, where.world)
    # workers are made anew each epoch (not persistent): a worker's copy of the dataset would keep
    # the epoch it was made in, and with it that epoch's augmentation draws
    batching: dict[str, Any] = (
        dict(batch_sampler=OrientationBatches(sampler, train_ds, opts.batch_size))
        if opts.group_orientation
        else dict(batch_size=opts.batch_size, sampler=sampler)
    )
    loader = DataLoader(train_ds, collate_fn=collate, num_workers=opts.workers, **batching)
    val_loader = None
    if opts.val_loss and Split.VAL_S1 in available_splits(root) and where.rank == 0:
        val_loader = DataLoader(
            DetectionDataset(val_s1 if val_s1 is not None else load_split(root, Split.VAL_S1), cats),
            batch_size=opts.batch_size,
            collate_fn=collate,
            num_workers=0,
        )
    return Loaders(train_ds, sampler, loader, val_loader)


def prepare_model(
    cfg: ModelConfig,
    opts: TrainOptions,
    out: Path,
    resume: bool,
    weights: str | Path | None,
    device: torch.device,
) -> tuple[torch.nn.Module, torch.optim.Optimizer, TrainState]:
    """A fresh model and optimizer, resumed from ``out`` or initialised from ``weights`` if asked."""
    model = build_model(cfg).to(device)
    if opts.channels_last:
        model = model.to(memory_format=torch.channels_last)
    state = TrainState()
    optimizer = make_optimizer([p for p in model.parameters() if p.requires_grad], opts)
    if resume and out.is_file():
        ck = load_checkpoint(out, expect=cfg)
        model.load_state_dict(ck.state_dict)
        was = ck.meta.option("optimizer", "sgd")
        if was != opts.optimizer:
            raise UsageError(f"{out}: trained with --optimizer {was}; resume it with the same optimizer")
        if ck.optimizer:
            optimizer.load_state_dict(ck.optimizer)
        t = ck.meta.train_state or ResumeState()
        state = TrainState(t.epoch, t.iteration, t.seconds, list(t.history))
    elif weights is not None:
        load_pretrained(model, cfg, weights)
    return model, optimizer, state


def wrap_distributed(model: torch.nn.Module, cfg: ModelConfig, where: Placement) -> torch.nn.Module:
    if not where.distributed:
        return model
    from torch.nn.parallel import DistributedDataParallel as DDP

    if where.device.type == "cuda" and cfg.norm == "batch":  # (GroupNorm needs no synchronisation)
        model = torch.nn.SyncBatchNorm.convert_sync_batchnorm(model)
    return DDP(model, device_ids=[where.device.index] if where.device.type == "cuda" else None)


def train_step(
    model: torch.nn.Module,
    optimizer: torch.optim.Optimizer,
    opts: TrainOptions,
    kind: ModelKind,
    images: list[torch.Tensor],
    targets: list[dict],
    device: torch.device,
    iteration: int,
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """One optimizer step; returns (total loss, loss terms). A non-finite loss is a ``UsageError``."""
    losses = model([im.to(device) for im in images], _to_device(targets, kind, device))
    loss = sum(losses.values())
    if not torch.isfinite(loss):
        raise UsageError(f"training diverged at iteration {iteration} (loss {float(loss)}); try a lower --lr")
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    if opts.clip_grad:
        params = [p for g in optimizer.param_groups for p in g["params"]]
        torch.nn.utils.clip_grad_norm_(params, opts.clip_grad)
    optimizer.step()
    return loss, losses


@dataclass
class _Budget:
    """When a run ends: after ``total`` iterations or ``minutes`` of wall time from ``t_start``."""

    total: int
    minutes: float | None
    t_start: float

    def ended_by(self, iteration: int) -> str | None:
        if iteration >= self.total:
            return "max_iters"
        if self.minutes is not None and time.perf_counter() - self.t_start >= self.minutes * 60:
            return "minutes"
        return None


def _train_epoch(
    model: torch.nn.Module, optimizer: torch.optim.Optimizer, cfg: ModelConfig, opts: TrainOptions,
    loaders: Loaders, state: TrainState, where: Placement, budget: _Budget,
    progress: Callable[[int, int, dict[str, float]], None] | None, observer: TrainObserver | None,
) -> tuple[float, int, str | None]:  # fmt: skip
    """One pass over the training batches, until the budget ends: (the summed loss, the number of
    steps, which budget ended it or None)."""
    model.train()
    run, n = 0.0, 0
    for images, targets in loaders.train:
        ended = budget.ended_by(state.iteration)
        if ended is not None:
            return run, n, ended
        lr = learning_rate(opts, state.iteration, budget.total, time.perf_counter() - budget.t_start)
        for g in optimizer.param_groups:
            g["lr"] = lr
        loss, losses = train_step(
            model, optimizer, opts, cfg.kind, images, targets, where.device, state.iteration
        )
        state.iteration += 1
        run += float(loss.detach())
        n += 1
        if where.rank == 0 and (progress or observer):
            terms = {"loss": float(loss.detach()), **{k: float(v.detach()) for k, v in losses.items()}}
            if progress:
                progress(state.iteration, budget.total, terms)
            if observer:
                observer.step(state.iteration, state.epoch, terms, lr, model)
    return run, n, None


def run_epochs(
    model: torch.nn.Module,
    optimizer: torch.optim.Optimizer,
    cfg: ModelConfig,
    opts: TrainOptions,
    loaders: Loaders,
    state: TrainState,
    where: Placement,
    out: Path,
    progress: Callable[[int, int, dict[str, float]], None] | None,
    prov: dict[str, Any] | None = None,
    observer: TrainObserver | None = None,
) -> tuple[str, int]:
    """The epoch loop (a checkpoint after every epoch, ``prov`` in its metadata); returns (which
    budget ended the run: "epochs", "max_iters" or "minutes"; iterations per epoch)."""
    per_epoch = math.ceil(len(loaders.sampler) / opts.batch_size)
    total = (
        opts.epochs * per_epoch if opts.max_iters is None else min(opts.max_iters, opts.epochs * per_epoch)
    )
    budget = _Budget(total, opts.minutes, time.perf_counter() - state.seconds)
    stopped_by = "epochs"
    while state.epoch < opts.epochs:
        loaders.sampler.set_epoch(state.epoch)
        loaders.dataset.set_epoch(state.epoch)
        run, n, ended = _train_epoch(
            model, optimizer, cfg, opts, loaders, state, where, budget, progress, observer
        )
        stopped_by = ended or stopped_by
        if n == 0:
            break
        entry = EpochRecord(epoch=state.epoch + 1, iterations=state.iteration, train_loss=run / n)
        if loaders.val is not None:
            entry.val_s1_loss = _val_loss(model, loaders.val, cfg.kind, where.device)
        state.history.append(entry)
        if observer and where.rank == 0:
            observer.epoch_end(entry, model)
        log.info("epoch %d: %s", entry.epoch, entry.describe())
        state.epoch += 1 if ended is None else 0
        state.seconds = time.perf_counter() - budget.t_start
        if where.rank == 0:
            save_checkpoint(out, model, cfg, _meta(opts, state, where, per_epoch, prov), optimizer)
            state.saved = f"epoch {state.epoch}, iteration {state.iteration}"
        if ended is not None:
            break
    state.seconds = time.perf_counter() - budget.t_start
    return stopped_by, per_epoch


def train(
    root: str | Path,
    cfg: ModelConfig,
    opts: TrainOptions,
    out: str | Path,
    resume: bool = False,
    weights: str | Path | None = None,
    progress: Callable[[int, int, dict[str, float]], None] | None = None,
    recipe: Recipe = Recipe.DEFAULT,
    observer: TrainObserver | None = None,
    val_s1: SplitData | None = None,
) -> TrainingMeta:
    """Train on Train-S of ``root``; writes the checkpoint ``out`` (after every epoch and at the end)
    and returns its metadata. ``progress(iteration, total_iterations, losses)`` after each step;
    ``observer`` (rank 0 only) sees every step and every epoch's end (a training recording);
    ``val_s1``: Val-S1 already loaded (the recording's), else read here for the validation loss."""
    root, out = Path(root), Path(out)
    prov: dict[str, Any] = {"recipe": Recipe(recipe).value, "pretrained": str(weights) if weights else None}
    if weights is None and Recipe(recipe) is Recipe.THESIS:
        log.warning(RANDOM_INIT_NOTE)
    if departed := departures(recipe, weights is not None):
        prov["departures"] = departed  # the checkpoint and every results file say so
    where = setup_placement(opts)
    loaders = make_loaders(root, cfg, opts, where, val_s1)
    model, optimizer, state = prepare_model(cfg, opts, out, resume, weights, where.device)
    model = wrap_distributed(model, cfg, where)
    if where.device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(where.device)
    had = f"epoch {state.epoch}, iteration {state.iteration}" if resume and out.is_file() else None
    try:
        stopped_by, per_epoch = run_epochs(
            model, optimizer, cfg, opts, loaders, state, where, out, progress, prov, observer
        )
    except KeyboardInterrupt:
        raise Interrupted(interrupted_text(out, state.saved, had)) from None
    except OutputError as e:  # a full disk at an epoch's checkpoint: the one before it stays
        raise OutputError(f"{e}{kept_text(out, state.saved, had)}", e.reason) from None
    if where.distributed:  # batch-norm statistics: rank 0's are authoritative (as DDP broadcasts them)
        import torch.distributed as dist

        for b in (model.module if hasattr(model, "module") else model).buffers():
            dist.broadcast(b, 0)
    meta = _meta(opts, state, where, per_epoch, prov)
    meta.weights_sha256 = weights_digest(model)
    meta.stopped_by = stopped_by
    if where.rank == 0:
        try:
            save_checkpoint(out, model, cfg, meta, optimizer)
        except OutputError as e:
            raise OutputError(f"{e}{kept_text(out, state.saved, had)}", e.reason) from None
    if where.distributed:
        import torch.distributed as dist

        dist.barrier()
        dist.destroy_process_group()
    return meta


def kept_text(out: Path, saved: str | None, had: str | None) -> str:
    """``; OUT holds the last complete checkpoint (epoch N, iteration M)`` when one of this run
    (or the one it resumed from) is there, else nothing."""
    held = saved if saved is not None else had
    return "" if held is None else f"; {out} holds the last complete checkpoint ({held})"


def interrupted_text(out: Path, saved: str | None, had: str | None) -> str:
    """What a Ctrl+C kept: the last checkpoint this run completed (or the one it resumed from)."""
    if saved is None and had is None:
        return "interrupted before the first epoch ended: no checkpoint written"
    held = saved if saved is not None else had
    return (
        f"interrupted; {out} holds the last complete checkpoint ({held}): "
        "the same command with --resume goes on from it"
    )


def make_optimizer(params: list[torch.nn.Parameter], opts: TrainOptions) -> torch.optim.Optimizer:
    """SGD with momentum (the thesis's) or AdamW (betas 0.9/0.999; ``momentum`` is not used); with
    ``opts.fused``, torch's fused implementation of either (the same update, one kernel)."""
    fused = {"fused": True} if opts.fused else {}  # one kernel for all parameters' updates
    if opts.optimizer == "adamw":
        return torch.optim.AdamW(params, lr=opts.lr, weight_decay=opts.weight_decay, **fused)
    return torch.optim.SGD(
        params, lr=opts.lr, momentum=opts.momentum, weight_decay=opts.weight_decay, **fused
    )


def weights_digest(model: torch.nn.Module) -> str:
    """SHA-256 over the model's tensors in key order (identical across DDP ranks when in sync)."""

    inner = model.module if hasattr(model, "module") else model
    h = hashlib.sha256()
    for k, v in sorted(inner.state_dict().items()):
        h.update(k.encode())
        h.update(v.detach().cpu().contiguous().numpy().tobytes())
    return h.hexdigest()


def _meta(
    opts: TrainOptions, state: TrainState, where: Placement, per_epoch: int, provenance: dict | None = None
) -> TrainingMeta:
    """The run's ``TrainingMeta`` so far; ``provenance``: its recipe, pretrained weights, departures."""
    device, world = where.device, where.world
    cuda = device.type == "cuda"
    return TrainingMeta(
        epochs=round(state.iteration / max(per_epoch, 1), 2),
        epochs_planned=opts.epochs,
        batch_size=opts.batch_size * world,
        iterations=state.iteration,
        train_seconds=round(state.seconds, 3),
        peak_gpu_memory_bytes=torch.cuda.max_memory_allocated(device) if cuda else None,
        peak_gpu_memory_reserved_bytes=torch.cuda.max_memory_reserved(device) if cuda else None,
        device=str(device),
        world_size=world,
        options=asdict(opts),
        **(provenance or {}),
        loss_history=list(state.history),
        train_state=ResumeState(state.epoch, state.iteration, state.seconds, list(state.history)),
    )
