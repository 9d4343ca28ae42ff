"""What a model does on a few fixed Val-S1 images while it trains: its detections, matched to the
ground truth at the operating point as ``eval`` matches them, and the AP of those images per class
and per image. Computation only; ``record.training.TrainingRecording`` draws it."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..data.dataset import ImageRecord, SplitData, load_split, to_coco
from ..data.taxonomy import Category, Split
from ..errors import DatasetError, UsageError
from ..inference.predict import to_results
from ..models.config import ModelConfig, ModelKind
from ..predictions.detections import Result
from ..scoring.engine import prepare_dets, run_engine
from ..scoring.matching import ImageMatch, match_one
from ..scoring.protocol import Protocol


@dataclass(frozen=True, eq=False)
class WatchSet:
    """The watched images: ``images`` of Val-S1 (``data``), chosen once, evenly spread over the split
    in file order (the same images for the same split, whatever the seed)."""

    data: SplitData
    images: tuple[ImageRecord, ...]
    categories: tuple[Category, ...]
    rgb: tuple[np.ndarray, ...]  # (H, W, 3) uint8 each, read once


def watch_set(root: Path, n: int, categories: tuple[Category, ...]) -> WatchSet:
    """``n`` images of ``root``'s Val-S1, evenly spread (``np.linspace`` over its file order)."""
    if n < 1:
        raise UsageError(f"--watch-images must be at least 1, got {n}")
    try:
        data = load_split(root, Split.VAL_S1)
    except DatasetError as e:
        raise DatasetError(f"{e} (the training recording watches Val-S1 images)") from None
    if not data.images:
        raise DatasetError(f"{root}: Val-S1 has no images to watch")
    idx = sorted({int(round(v)) for v in np.linspace(0, len(data.images) - 1, min(n, len(data.images)))})
    images = tuple(data.images[i] for i in idx)
    return WatchSet(data, images, categories, tuple(data.read_rgb(im) for im in images))


@dataclass(frozen=True, eq=False)
class WatchPoint:
    """The model at ``iteration`` on the watched images: per (image id, category) its detections at
    the operating point matched to the ground truth (``matches``); AP at IoU 0.5 (boxes) per class of
    each category over the watched images (``class_ap``, None: no instance), their mean over the
    classes with instances (``all_ap``), and each image's own (``image_ap``)."""

    iteration: int
    matches: dict[tuple[int, Category], ImageMatch]
    class_ap: dict[Category, list[float | None]]
    all_ap: dict[Category, float | None]
    image_ap: dict[tuple[int, Category], float | None]


def _outputs(model: torch.nn.Module, cfg: ModelConfig, ws: WatchSet, device: torch.device) -> list[dict]:
    inner = model.module if hasattr(model, "module") else model
    was_training = inner.training
    inner.eval()
    try:
        with torch.no_grad():
            outs = []
            for rgb in ws.rgb:
                x = torch.from_numpy(rgb).permute(2, 0, 1).float().div_(255).to(device)
                outs.append(inner([x])[0])
    finally:
        inner.train(was_training)
    return outs


def _ap(
    images: list[ImageRecord], dets: list[Result], c: Category
) -> tuple[list[float | None], float | None]:
    curves = run_engine(
        to_coco(images, c), prepare_dets(dets, "bbox", Protocol.THESIS), c, "bbox", Protocol.THESIS
    )
    vals = [v for v in curves.ap50 if v is not None]
    return list(curves.ap50), (sum(vals) / len(vals) if vals else None)


def watch_point(
    model: torch.nn.Module, cfg: ModelConfig, ws: WatchSet, iteration: int, device: torch.device
) -> WatchPoint:
    """Run the model (in eval mode, then back) on the watched images and score what it finds."""
    results: dict[Category, dict[int, list[Result]]] = {c: {} for c in ws.categories}
    for img, out in zip(ws.images, _outputs(model, cfg, ws, device), strict=True):
        per = (
            {c: out[c.value] for c in ws.categories}
            if cfg.kind is ModelKind.MADNET
            else {ws.categories[0]: out}
        )
        for c, o in per.items():
            results[c][img.id] = to_results(img.id, o)
    thr = Protocol.THESIS.operating_threshold
    matches, image_ap = {}, {}
    class_ap, all_ap = {}, {}
    for c in ws.categories:
        every = [r for img in ws.images for r in results[c][img.id]]
        class_ap[c], all_ap[c] = _ap(list(ws.images), every, c)
        for img in ws.images:
            kept = [r for r in results[c][img.id] if r.score >= thr]
            matches[(img.id, c)] = match_one(img, c, kept)
            image_ap[(img.id, c)] = _ap([img], results[c][img.id], c)[1] if img.of(c) else None
    return WatchPoint(iteration, matches, class_ap, all_ap, image_ap)


@dataclass(frozen=True, eq=False)
class FcnWatchPoint:
    """A ResNet-34 FCN at ``iteration`` on the watched images: each image's (C, H, W) bool maps and
    its scores (``semantic.image_scores``: Eq. 3.5 and the variants), and their mean Eq. 3.5."""

    iteration: int
    maps: tuple[np.ndarray, ...]
    scores: tuple[dict[str, float], ...]
    mean_eq35: float


def fcn_ground_truth(ws: WatchSet, category: Category) -> tuple[np.ndarray, ...]:
    """The watched images' ground-truth maps (``semantic.instance_maps``), computed once."""
    from ..scoring.semantic import instance_maps

    return tuple(instance_maps(img.of(category), category, img.height, img.width) for img in ws.images)


def fcn_watch_point(
    model: torch.nn.Module, cfg: object, ws: WatchSet, gt: tuple[np.ndarray, ...], iteration: int, device: str
) -> FcnWatchPoint:
    """The FCN's maps of the watched images (eval mode, then back) and their scores against ``gt``."""
    from ..models.fcn import fcn_maps
    from ..scoring.semantic import image_scores

    was_training = model.training
    model.eval()
    try:
        maps = tuple(fcn_maps(model, cfg, rgb, device) for rgb in ws.rgb)  # type: ignore[arg-type]
    finally:
        model.train(was_training)
    scores = tuple(image_scores(m, g) for m, g in zip(maps, gt, strict=True))
    return FcnWatchPoint(iteration, maps, scores, float(np.mean([s["eq35"] for s in scores])))
