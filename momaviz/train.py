"""Training loop for MAD-Net and per-category Mask R-CNN (single process or torchrun + DDP)."""

from __future__ import annotations

import logging
import math
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np
import torch
from torch.utils.data import DataLoader

from .dataset import SplitData, available_splits, load_split
from .errors import DatasetError, Interrupted, OutputError, UsageError
from .models.build import build_model
from .models.checkpoint import load_checkpoint, save_checkpoint
from .models.config import ModelConfig, ModelKind, resolve_device
from .models.weights import load_pretrained
from .taxonomy import Split
from .train_data import DetectionDataset, EpochSampler, collate
from .training_meta import EpochRecord, ResumeState, TrainingMeta

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrainOptions:
    epochs: int = 10
    batch_size: int = 2
    lr: float = 1e-3
    momentum: float = 0.9
    weight_decay: float = 1e-4
    warmup_iters: int = 100
    device: str = "auto"  # resolve_device: cuda where there is one
    seed: int = 0
    max_iters: int | None = None
    minutes: float | None = None
    workers: int = 1
    clip_grad: float | None = (
        10.0  # max gradient norm (None: no clipping); keeps from-scratch training stable
    )
    rotate: bool = True  # 90-degree rotation augmentation, p=0.25 each way (Sec. 3.5)
    flip: bool = False  # horizontal flip, p=0.5 (not in the thesis)
    zoom: float = 0.0  # random crop of side (1 - zoom .. 1) x the image's (0: off; not in the thesis)
    color: float = 0.0  # brightness, contrast, saturation each x (1 +- color) (0: off; not in the thesis)
    val_loss: bool = True
    optimizer: Literal["sgd", "adamw"] = "sgd"  # the thesis's SGD; AdamW trains faster from scratch
    schedule: Literal["constant", "cosine"] = "constant"  # cosine: decay to 0 over the budget

    def __post_init__(self) -> None:
        object.__setattr__(self, "device", resolve_device(self.device))
        for name in ("epochs", "batch_size"):
            if getattr(self, name) < 1:
                raise UsageError(f"--{name.replace('_', '-')} must be at least 1")
        if self.lr <= 0:
            raise UsageError("--lr must be positive")
        if self.weight_decay < 0:
            raise UsageError("--weight-decay must be >= 0")
        if self.optimizer not in ("sgd", "adamw"):
            raise UsageError(f"--optimizer must be sgd or adamw, got {self.optimizer!r}")
        if not 0 <= self.zoom < 1:
            raise UsageError(f"--zoom must be in [0, 1), got {self.zoom}")
        if not 0 <= self.color < 1:
            raise UsageError(f"--color must be in [0, 1), got {self.color}")
        if self.schedule not in ("constant", "cosine"):
            raise UsageError(f"--schedule must be constant or cosine, got {self.schedule!r}")
        if self.device.startswith("cuda") and not torch.cuda.is_available():
            raise UsageError("--device cuda asked for, but no CUDA device is available here")


class Recipe(StrEnum):
    """``default``: momaviz's (warm-up, clipping, weight decay: stable from random weights on a CPU);
    ``thesis``: the thesis's Sec. 3.4 settings (docs/models.md, "Training recipes")."""

    DEFAULT = "default"
    THESIS = "thesis"


# What --recipe thesis sets (options given on the command line still win). Model keys, then
# TrainOptions keys. Per-head ROI sampling: each head gets its own copy of the proposals (Fig. 3.27).
THESIS_RECIPE: dict[str, dict[str, Any]] = {
    "model": {"backbone": "resnet50", "min_size": 800, "max_size": 1344, "roi_sampling": "per_head"},
    "options": {
        "optimizer": "sgd", "lr": 1e-3, "momentum": 0.9, "weight_decay": 0.0, "warmup_iters": 0,
        "clip_grad": None, "schedule": "constant", "epochs": 10, "batch_size": 2, "rotate": True,
        "flip": False, "zoom": 0.0, "color": 0.0,
    },
}  # fmt: skip
RANDOM_INIT_NOTE = (
    "trained from random weights: the thesis fine-tunes COCO-pretrained Mask R-CNNs (Sec. 3.4); "
    "give --weights for a local COCO checkpoint"
)


def apply_recipe(
    recipe: Recipe, model: dict[str, Any], options: dict[str, Any], given: set[str]
) -> tuple[dict[str, Any], dict[str, Any]]:
    """``model`` and ``options`` (keyword dicts for ``ModelConfig`` / ``TrainOptions``) with the
    recipe's values, except for the keys in ``given`` (what the user set explicitly)."""
    if Recipe(recipe) is Recipe.DEFAULT:
        return model, options
    m = {**model, **{k: v for k, v in THESIS_RECIPE["model"].items() if k not in given}}
    o = {**options, **{k: v for k, v in THESIS_RECIPE["options"].items() if k not in given}}
    return m, o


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
    loader = DataLoader(
        train_ds,
        batch_size=opts.batch_size,
        sampler=sampler,
        collate_fn=collate,
        num_workers=opts.workers,
        persistent_workers=opts.workers > 0,
    )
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
    t_start = time.perf_counter() - state.seconds
    stop = False
    stopped_by = "epochs"
    while state.epoch < opts.epochs and not stop:
        loaders.sampler.set_epoch(state.epoch)
        loaders.dataset.set_epoch(state.epoch)
        model.train()
        run, n = 0.0, 0
        for images, targets in loaders.train:
            if state.iteration >= total or (
                opts.minutes is not None and time.perf_counter() - t_start >= opts.minutes * 60
            ):
                stop = True
                stopped_by = "max_iters" if state.iteration >= total else "minutes"
                break
            lr = learning_rate(opts, state.iteration, total, time.perf_counter() - t_start)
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
                    progress(state.iteration, total, terms)
                if observer:
                    observer.step(state.iteration, state.epoch, terms, lr, model)
        if n == 0:
            break
        entry = EpochRecord(epoch=state.epoch + 1, iterations=state.iteration, train_loss=run / n)
        if loaders.val is not None:
            entry.val_s1_loss = _val_loss(model, loaders.val, cfg.kind, where.device)
        state.history.append(entry)
        if observer and where.rank == 0:
            observer.epoch_end(entry, model)
        log.info("epoch %d: %s", entry.epoch, entry.describe())
        state.epoch += 1 if not stop else 0
        state.seconds = time.perf_counter() - t_start
        if where.rank == 0:
            save_checkpoint(out, model, cfg, _meta(opts, state, where, per_epoch, prov), optimizer)
            state.saved = f"epoch {state.epoch}, iteration {state.iteration}"
        if stop:
            break
    state.seconds = time.perf_counter() - t_start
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
        prov["departures"] = [RANDOM_INIT_NOTE]  # the checkpoint and every results file say so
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
    """SGD with momentum (the thesis's) or AdamW (betas 0.9/0.999; ``momentum`` is not used)."""
    if opts.optimizer == "adamw":
        return torch.optim.AdamW(params, lr=opts.lr, weight_decay=opts.weight_decay)
    return torch.optim.SGD(params, lr=opts.lr, momentum=opts.momentum, weight_decay=opts.weight_decay)


def learning_rate(opts: TrainOptions, iteration: int, total: int, elapsed: float) -> float:
    """Linear warm-up over ``warmup_iters``, then constant or cosine decay. The cosine runs over the
    iteration budget or, with ``minutes``, over whichever budget is nearer its end."""
    warm = min(1.0, (iteration + 1) / max(opts.warmup_iters, 1))
    if opts.schedule == "constant":
        return opts.lr * warm
    done = iteration / max(total, 1)
    if opts.minutes:
        done = max(done, elapsed / (opts.minutes * 60))
    return opts.lr * warm * 0.5 * (1 + math.cos(math.pi * min(done, 1.0)))


def weights_digest(model: torch.nn.Module) -> str:
    """SHA-256 over the model's tensors in key order (identical across DDP ranks when in sync)."""
    import hashlib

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
