"""Training of the ResNet-34 FCN (``models/fcn.py``, where its inference is) on one category's maps.

Sec. 3.1.2's setting: images resized to ``size`` x ``size`` (200), Adam at lr 1e-3; here from random
weights unless ``weights`` names a local ResNet-34 file, and with per-class binary cross-entropy
(``fcn.LOSS_NOTE``). The loss history per epoch has the detection models' layout, so ``momaviz
curves`` draws it."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from ..data.dataset import ImageRecord, SplitData, available_splits, load_split
from ..data.taxonomy import Split
from ..models.config import FCNConfig
from ..models.fcn import LOSS_NOTE, ResNet34FCN, load_encoder_weights, save_fcn
from ..scoring.semantic import instance_maps
from .meta import EpochRecord, TrainingMeta
from .recipe import TrainOptions

log = logging.getLogger(__name__)


def batch_of(
    data: SplitData, images: Sequence[ImageRecord], cfg: FCNConfig
) -> tuple[torch.Tensor, torch.Tensor]:
    """(N, 3, S, S) float 0..1 and (N, C, S, S) float targets at the model's square size."""
    xs, ys = [], []
    for img in images:
        xs.append(cv2.resize(data.read_rgb(img), (cfg.size, cfg.size), interpolation=cv2.INTER_AREA))
        maps = instance_maps(img.of(cfg.category), cfg.category, img.height, img.width).astype(np.uint8)
        ys.append(
            np.stack([cv2.resize(m, (cfg.size, cfg.size), interpolation=cv2.INTER_NEAREST) for m in maps])
        )
    x = torch.from_numpy(np.stack(xs)).permute(0, 3, 1, 2).float().div_(255)
    return x, torch.from_numpy(np.stack(ys)).float()


def _loss(model: ResNet34FCN, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    return F.binary_cross_entropy_with_logits(model(x), y)  # mean over pixels and classes


def _fcn_epoch(model: ResNet34FCN, opt: torch.optim.Optimizer, train: SplitData, order: np.ndarray, cfg: FCNConfig,
               options: TrainOptions, it: int, total: int, epoch: int,
               progress: Callable[[int, int, dict[str, float]], object] | None, observer: Any) -> tuple[float, int, int]:  # fmt: skip
    """One pass over Train-S in ``order`` (batches of ``options.batch_size``) until ``total``
    iterations: (the summed loss, the steps taken, the iteration reached)."""
    run, n = 0.0, 0
    bs = options.batch_size
    for b in range(0, len(order), bs):
        if it >= total:
            break
        x, y = batch_of(train, [train.images[i] for i in order[b : b + bs]], cfg)
        model.train()
        loss = _loss(model, x.to(options.device), y.to(options.device))
        opt.zero_grad()
        loss.backward()
        opt.step()
        it += 1
        run, n = run + float(loss.detach()), n + 1
        if progress:
            progress(it, total, {"loss": float(loss.detach())})
        if observer is not None:
            observer.step(it, epoch, {"loss": float(loss.detach())}, options.lr, model)
    return run, n, it


def _fcn_val_loss(model: ResNet34FCN, val: SplitData, cfg: FCNConfig, batch_size: int, device: str) -> float:
    """The mean loss over Val-S1's batches, in eval mode."""
    model.eval()
    with torch.no_grad():
        vals = [float(_loss(model, *[t.to(device) for t in batch_of(val, val.images[i : i + batch_size], cfg)]))
                for i in range(0, len(val.images), batch_size)]  # fmt: skip
    return float(np.mean(vals))


def train_fcn(
    root: str | Path,
    cfg: FCNConfig,
    out: str | Path,
    options: TrainOptions,
    weights: str | Path | None = None,
    progress: Callable[[int, int, dict[str, float]], object] | None = None,
    observer: Any = None,
    val_s1: SplitData | None = None,
) -> TrainingMeta:
    """Train on Train-S (Val-S1 loss after each epoch where present); writes ``out`` after every
    epoch and returns its metadata. Of ``options`` the FCN takes ``epochs``, ``batch_size``, ``lr``
    (Adam's), ``seed``, ``max_iters`` and ``device``. ``observer`` (a ``train.TrainObserver``) sees
    every step and every epoch's end (the training recording); ``val_s1``: Val-S1 already loaded."""
    root = Path(root)
    torch.manual_seed(options.seed)
    train = load_split(root, Split.TRAIN_S)
    val = (
        val_s1
        if val_s1 is not None
        else (load_split(root, Split.VAL_S1) if Split.VAL_S1 in available_splits(root) else None)
    )
    model = ResNet34FCN(cfg.classes)
    if weights is not None:
        log.info("%s: %d encoder tensors", weights, load_encoder_weights(model, weights))
    model.to(options.device)
    opt = torch.optim.Adam(model.parameters(), lr=options.lr)
    rng = np.random.default_rng(options.seed)
    per_epoch = -(-len(train.images) // options.batch_size)
    total = (
        options.epochs * per_epoch
        if options.max_iters is None
        else min(options.max_iters, options.epochs * per_epoch)
    )
    history: list[EpochRecord] = []
    it, t0 = 0, time.perf_counter()
    for epoch in range(options.epochs):
        order = rng.permutation(len(train.images))
        run, n, it = _fcn_epoch(model, opt, train, order, cfg, options, it, total, epoch, progress, observer)
        if n == 0:
            break
        entry = EpochRecord(epoch=epoch + 1, iterations=it, train_loss=run / n)
        if val is not None:
            entry.val_s1_loss = _fcn_val_loss(model, val, cfg, options.batch_size, options.device)
        history.append(entry)
        if observer is not None:
            observer.epoch_end(entry, model)
        save_fcn(out, model, cfg, _meta(cfg, options, weights, it, time.perf_counter() - t0, history))
        if it >= total:
            break
    meta = _meta(cfg, options, weights, it, time.perf_counter() - t0, history)
    save_fcn(out, model, cfg, meta)
    return meta


def _meta(cfg: FCNConfig, options: TrainOptions, weights: str | Path | None, it: int, secs: float,
          history: list[EpochRecord]) -> TrainingMeta:  # fmt: skip
    return TrainingMeta(
        model="resnet34_fcn", category=cfg.category.value, size=cfg.size, epochs_planned=options.epochs,
        epochs=len(history), batch_size=options.batch_size, lr=options.lr, optimizer="adam", seed=options.seed,
        iterations=it, train_seconds=round(secs, 3), pretrained=str(weights) if weights else None,
        departures=[LOSS_NOTE] + ([] if weights else ["encoder from random weights (the thesis's: ImageNet)"]),
        loss_history=list(history),
    )  # fmt: skip
