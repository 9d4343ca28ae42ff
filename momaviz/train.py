"""Training loop for MAD-Net and per-category Mask R-CNN (single process or torchrun + DDP)."""

from __future__ import annotations

import logging
import math
import os
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, Sampler

from .dataset import SplitData, available_splits, load_split
from .errors import DatasetError, UsageError
from .geometry import rasterize
from .models.build import ModelConfig, ModelKind, build_model
from .models.checkpoint import load_checkpoint, save_checkpoint
from .taxonomy import Category, Split

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrainOptions:
    epochs: int = 10
    batch_size: int = 2
    lr: float = 1e-3
    momentum: float = 0.9
    weight_decay: float = 1e-4
    warmup_iters: int = 100
    device: str = "cpu"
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


def rotate_target(boxes: np.ndarray, w: int, h: int, k: int) -> np.ndarray:
    """Boxes (N, 4) xyxy after ``np.rot90(image, k)`` of a (h, w) image (k=1 counter-clockwise, k=-1 clockwise)."""
    x0, y0, x1, y1 = boxes.T
    if k == 1:
        return np.stack([y0, w - x1, y1, w - x0], 1)
    if k == -1:
        return np.stack([h - y1, x0, h - y0, x1], 1)
    return boxes


class DetectionDataset(Dataset):
    """Images of a split with per-category targets (torchvision tensors; see ``models.madnet``)."""

    def __init__(
        self,
        data: SplitData,
        categories: tuple[Category, ...],
        augment: bool = False,
        seed: int = 0,
        flip: bool = False,
        zoom: float = 0.0,
        color: float = 0.0,
    ) -> None:
        self.data, self.categories, self.augment, self.seed = data, categories, augment, seed
        self.flip, self.zoom, self.color = flip, zoom, color
        self.epoch = 0
        self.records = [r for r in data.images if any(r.of(c) for c in categories)]

    def __len__(self) -> int:
        return len(self.records)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __getitem__(self, i: int) -> tuple[torch.Tensor, dict]:
        rec = self.records[i]
        path = self.data.image_path(rec)
        img = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if img is None:
            raise DatasetError(f"{path}: image cannot be read")
        img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
        k, flip = 0, False
        if self.augment or self.flip:
            u, v = np.random.default_rng([self.seed, self.epoch, i]).random(2)
            k = (-1 if u < 0.25 else (1 if u < 0.5 else 0)) if self.augment else 0
            flip = self.flip and v < 0.5
        # zoom and colour draw from their own stream so that rotation and flip stay as they were
        extra = np.random.default_rng([self.seed, self.epoch, i, 1]) if self.zoom or self.color else None
        crop = (
            zoom_window(extra, rec.width, rec.height, self.zoom) if extra is not None and self.zoom else None
        )
        targets = {}
        for c in self.categories:
            inst = [x for x in rec.of(c) if x.polygons and x.bbox_xywh[2] >= 1 and x.bbox_xywh[3] >= 1]  # type: ignore[index]
            boxes = np.array([x.bbox_xyxy for x in inst], np.float32).reshape(-1, 4)
            masks = (
                np.stack([rasterize(x.polygons, rec.height, rec.width) for x in inst])
                if inst
                else np.zeros((0, rec.height, rec.width), np.uint8)
            )
            labels = np.array([x.class_id + 1 for x in inst], np.int64)
            if crop is not None:
                boxes, masks, labels = crop_targets(boxes, masks, labels, crop)
            w, h = masks.shape[2], masks.shape[1]
            if flip:
                boxes = np.stack([w - boxes[:, 2], boxes[:, 1], w - boxes[:, 0], boxes[:, 3]], 1)
                masks = masks[:, :, ::-1]
            if k:
                boxes = rotate_target(boxes, w, h, k).astype(np.float32)
                masks = np.rot90(masks, k, axes=(1, 2))
            masks = np.ascontiguousarray(masks)
            targets[c.value] = {
                "boxes": torch.from_numpy(np.ascontiguousarray(boxes, np.float32)),
                "masks": torch.from_numpy(masks),
                "labels": torch.from_numpy(labels),
            }
        if crop is not None:
            x0, y0, x1, y1 = crop
            img = img[y0:y1, x0:x1]
        if flip:
            img = img[:, ::-1]
        if k:
            img = np.rot90(img, k)
        img = np.ascontiguousarray(img)
        out = torch.from_numpy(img).permute(2, 0, 1).float().div_(255)
        if extra is not None and self.color:
            out = jitter_colors(out, extra.uniform(1 - self.color, 1 + self.color, 3))
        return out, targets


def zoom_window(rng: np.random.Generator, w: int, h: int, zoom: float) -> tuple[int, int, int, int]:
    """A random crop (x0, y0, x1, y1) of a (h, w) image, each side ``1 - zoom .. 1`` times the image's
    (same aspect ratio); the model's resize then enlarges it, as a zoom in."""
    f = rng.uniform(1 - zoom, 1)
    cw, ch = max(int(round(w * f)), 1), max(int(round(h * f)), 1)
    x0, y0 = int(rng.integers(0, w - cw + 1)), int(rng.integers(0, h - ch + 1))
    return x0, y0, x0 + cw, y0 + ch


def crop_targets(
    boxes: np.ndarray, masks: np.ndarray, labels: np.ndarray, crop: tuple[int, int, int, int]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Targets inside ``crop``: boxes (N, 4) xyxy shifted (an instance the crop cuts gets the box of
    its remaining mask), masks (N, H, W) cut; instances with no mask pixel left are dropped."""
    x0, y0, x1, y1 = crop
    masks = masks[:, y0:y1, x0:x1]
    shifted = boxes - np.array([x0, y0, x0, y0], np.float32)
    boxes = np.clip(shifted, 0, [x1 - x0, y1 - y0] * 2).astype(np.float32)
    for j in np.nonzero((boxes != shifted).any(1))[0]:  # cut by the crop: the box of what is left
        ys, xs = np.nonzero(masks[j])
        if len(xs):
            boxes[j] = [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]
    keep = (
        (boxes[:, 2] - boxes[:, 0] >= 1)
        & (boxes[:, 3] - boxes[:, 1] >= 1)
        & masks.reshape(len(masks), -1).any(1)
    )
    return boxes[keep], masks[keep], labels[keep]


def jitter_colors(img: torch.Tensor, factors: np.ndarray) -> torch.Tensor:
    """(3, H, W) float RGB in [0, 1] with brightness, contrast and saturation scaled by ``factors``."""
    b, c, s = (float(v) for v in factors)
    img = img * b
    mean = img.mean()
    img = (img - mean) * c + mean
    gray = (0.299 * img[0] + 0.587 * img[1] + 0.114 * img[2]).unsqueeze(0)
    return ((img - gray) * s + gray).clamp_(0, 1)


def collate(batch: list) -> tuple[list, list]:
    return [b[0] for b in batch], [b[1] for b in batch]


class EpochSampler(Sampler[int]):
    """A seeded permutation per epoch (the same on every rank); each rank takes its share."""

    def __init__(self, n: int, seed: int, rank: int = 0, world: int = 1) -> None:
        self.n, self.seed, self.rank, self.world, self.epoch = n, seed, rank, world, 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __iter__(self):  # noqa: ANN204
        g = torch.Generator().manual_seed(self.seed * 1000 + self.epoch)
        perm = torch.randperm(self.n, generator=g).tolist()
        per = math.ceil(self.n / self.world)
        perm = (perm * self.world)[: per * self.world]
        return iter(perm[self.rank :: self.world])

    def __len__(self) -> int:
        return math.ceil(self.n / self.world)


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
    history: list | None = None


def train(
    root: str | Path,
    cfg: ModelConfig,
    opts: TrainOptions,
    out: str | Path,
    resume: bool = False,
    weights: str | Path | None = None,
    progress: Callable[[int, int, dict[str, float]], None] | None = None,
) -> dict:
    """Train on Train-S of ``root``; writes the checkpoint ``out`` (after every epoch and at the end)
    and returns its metadata. ``progress(iteration, total_iterations, losses)`` after each step."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    rank = int(os.environ.get("RANK", "0"))
    distributed = world > 1
    if distributed:
        import torch.distributed as dist

        backend = "nccl" if opts.device.startswith("cuda") else "gloo"
        if not dist.is_initialized():
            dist.init_process_group(backend)
    device = torch.device(opts.device)
    if distributed and opts.device.startswith("cuda"):
        device = torch.device("cuda", int(os.environ.get("LOCAL_RANK", "0")))
        torch.cuda.set_device(device)
    torch.manual_seed(opts.seed)
    np.random.seed(opts.seed)
    root = Path(root)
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
    sampler = EpochSampler(len(train_ds), opts.seed, rank, world)
    loader = DataLoader(
        train_ds,
        batch_size=opts.batch_size,
        sampler=sampler,
        collate_fn=collate,
        num_workers=opts.workers,
        persistent_workers=opts.workers > 0,
    )
    val_loader = None
    if opts.val_loss and Split.VAL_S1 in available_splits(root) and rank == 0:
        val_loader = DataLoader(
            DetectionDataset(load_split(root, Split.VAL_S1), cats),
            batch_size=opts.batch_size,
            collate_fn=collate,
            num_workers=0,
        )
    model = build_model(cfg).to(device)
    state = TrainState(history=[])
    params = [p for p in model.parameters() if p.requires_grad]
    optimizer = make_optimizer(params, opts)
    if resume and Path(out).is_file():
        ck = load_checkpoint(out, expect=cfg)
        model.load_state_dict(ck.state_dict)
        was = ck.meta.get("options", {}).get("optimizer", "sgd")
        if was != opts.optimizer:
            raise UsageError(f"{out}: trained with --optimizer {was}; resume it with the same optimizer")
        if ck.optimizer:
            optimizer.load_state_dict(ck.optimizer)
        t = ck.meta.get("train_state", {})
        state = TrainState(
            t.get("epoch", 0), t.get("iteration", 0), t.get("seconds", 0.0), t.get("history", [])
        )
    elif weights is not None:
        from .models.weights import load_pretrained

        load_pretrained(model, cfg, weights)
    if distributed:
        from torch.nn.parallel import DistributedDataParallel as DDP

        if device.type == "cuda" and cfg.norm == "batch":  # (GroupNorm needs no synchronisation)
            model = torch.nn.SyncBatchNorm.convert_sync_batchnorm(model)
        model = DDP(model, device_ids=[device.index] if device.type == "cuda" else None)
    if device.type == "cuda":
        torch.cuda.reset_peak_memory_stats(device)
    per_epoch = math.ceil(len(sampler) / opts.batch_size)
    total = (
        opts.epochs * per_epoch if opts.max_iters is None else min(opts.max_iters, opts.epochs * per_epoch)
    )
    t_start = time.perf_counter() - state.seconds
    stop = False
    stopped_by = "epochs"  # or "max_iters" / "minutes": which budget ended the run
    while state.epoch < opts.epochs and not stop:
        sampler.set_epoch(state.epoch)
        train_ds.set_epoch(state.epoch)
        model.train()
        run, n = 0.0, 0
        for images, targets in loader:
            if state.iteration >= total or (
                opts.minutes is not None and time.perf_counter() - t_start >= opts.minutes * 60
            ):
                stop = True
                stopped_by = "max_iters" if state.iteration >= total else "minutes"
                break
            elapsed = time.perf_counter() - t_start
            lr = learning_rate(opts, state.iteration, total, elapsed)
            for g in optimizer.param_groups:
                g["lr"] = lr
            losses = model([im.to(device) for im in images], _to_device(targets, cfg.kind, device))
            loss = sum(losses.values())
            if not torch.isfinite(loss):
                raise UsageError(
                    f"training diverged at iteration {state.iteration} (loss {float(loss)}); try a lower --lr"
                )
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            if opts.clip_grad:
                torch.nn.utils.clip_grad_norm_(params, opts.clip_grad)
            optimizer.step()
            state.iteration += 1
            run += float(loss.detach())
            n += 1
            if progress and rank == 0:
                progress(
                    state.iteration,
                    total,
                    {"loss": float(loss.detach()), **{k: float(v.detach()) for k, v in losses.items()}},
                )
        if n == 0:
            break
        entry = {"epoch": state.epoch + 1, "iterations": state.iteration, "train_loss": run / n}
        if val_loader is not None:
            entry["val_s1_loss"] = _val_loss(model, val_loader, cfg.kind, device)
        state.history.append(entry)  # type: ignore[union-attr]
        state.epoch += 1 if not stop else 0
        state.seconds = time.perf_counter() - t_start
        if rank == 0:
            save_checkpoint(out, model, cfg, _meta(opts, state, device, world, per_epoch), optimizer)
        if stop:
            break
    state.seconds = time.perf_counter() - t_start
    if distributed:  # batch-norm statistics: rank 0's are authoritative (as DDP broadcasts them)
        import torch.distributed as dist

        for b in (model.module if hasattr(model, "module") else model).buffers():
            dist.broadcast(b, 0)
    meta = _meta(opts, state, device, world, per_epoch)
    meta["weights_sha256"] = weights_digest(model)
    meta["stopped_by"] = stopped_by
    if rank == 0:
        save_checkpoint(out, model, cfg, meta, optimizer)
    if distributed:
        import torch.distributed as dist

        dist.barrier()
        dist.destroy_process_group()
    return meta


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


def _meta(opts: TrainOptions, state: TrainState, device: torch.device, world: int, per_epoch: int) -> dict:
    peak = torch.cuda.max_memory_allocated(device) if device.type == "cuda" else None
    return {
        "epochs": round(state.iteration / max(per_epoch, 1), 2),
        "epochs_planned": opts.epochs,
        "batch_size": opts.batch_size * world,
        "iterations": state.iteration,
        "train_seconds": round(state.seconds, 3),
        "peak_gpu_memory_bytes": peak,
        "device": str(device),
        "world_size": world,
        "options": asdict(opts),
        "loss_history": state.history,
        "train_state": {
            "epoch": state.epoch,
            "iteration": state.iteration,
            "seconds": state.seconds,
            "history": state.history,
        },
    }
