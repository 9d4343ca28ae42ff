"""Inference: a checkpoint over a split's images -> COCO results per category."""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from pathlib import Path

import msgspec
import numpy as np
import torch
from pycocotools import mask as mask_utils
from torch.utils.data import DataLoader, Dataset

from ..data.dataset import SplitData
from ..data.taxonomy import Category
from ..errors import CheckpointError, UsageError
from ..models.checkpoint import Checkpoint, load_checkpoint
from ..models.config import ModelKind
from ..predictions.detections import Result, Rle
from ..predictions.store import Predictions
from ..scoring.protocol import THESIS_SCORE
from ..scoring.results import ModelConfigInfo, ModelPart

log = logging.getLogger(__name__)


class ImageDataset(Dataset):
    def __init__(self, data: SplitData) -> None:
        self.data = data

    def __len__(self) -> int:
        return len(self.data.images)

    def __getitem__(self, i: int) -> tuple[int, torch.Tensor]:
        rec = self.data.images[i]
        return rec.id, torch.from_numpy(self.data.read_rgb(rec)).permute(2, 0, 1).float().div_(255)


def set_score_threshold(model: torch.nn.Module, thr: float) -> None:
    """Detections below ``thr`` are dropped before the mask head, so only kept ones are pasted."""
    heads = model.heads.values() if hasattr(model, "heads") else [model.roi_heads]
    for h in heads:
        h.score_thresh = thr


def to_results(image_id: int, out: dict[str, torch.Tensor]) -> list[Result]:
    """One image's torchvision output (boxes xyxy, 1-based labels, scores, (K, 1, H, W) mask
    probabilities) as COCO results: masks binarised at 0.5 and RLE-encoded in one call."""
    boxes = out["boxes"].cpu().numpy().astype(np.float64)
    if len(boxes) == 0:
        return []
    masks = (out["masks"][:, 0] >= 0.5).cpu().numpy().astype(np.uint8)
    rles = mask_utils.encode(np.asfortranarray(masks.transpose(1, 2, 0)))
    labels = out["labels"].cpu().numpy()
    scores = out["scores"].cpu().numpy()
    res = []
    for i in range(len(boxes)):
        x0, y0, x1, y1 = boxes[i]
        res.append(
            Result(
                image_id=image_id,
                category_id=int(labels[i]),
                score=round(float(scores[i]), 6),
                bbox=[
                    round(float(x0), 2),
                    round(float(y0), 2),
                    round(float(x1 - x0), 2),
                    round(float(y1 - y0), 2),
                ],
                segmentation=Rle(
                    size=[int(v) for v in rles[i]["size"]], counts=rles[i]["counts"].decode("ascii")
                ),
            )
        )
    return res


def results_of(ck: Checkpoint, image_id: int, output: dict) -> dict[Category, list[Result]]:
    """One image's model output as COCO results per category (a MAD-Net's three heads, or the one
    category of a per-category Mask R-CNN)."""
    if ck.config.kind is ModelKind.MADNET:
        return {c: to_results(image_id, output[c.value]) for c in ck.config.categories}
    return {ck.config.categories[0]: to_results(image_id, output)}


def predict_split(
    model: torch.nn.Module,
    ck: Checkpoint,
    data: SplitData,
    device: str = "cpu",
    batch_size: int = 4,
    score_threshold: float = THESIS_SCORE,
    workers: int = 1,
    progress: Callable[[int], object] | None = None,
) -> dict[Category, list[Result]]:
    """Detections of every image of ``data`` per category (batched forward passes)."""
    set_score_threshold(model, score_threshold)
    out: dict[Category, list[Result]] = {c: [] for c in ck.config.categories}
    loader = DataLoader(
        ImageDataset(data),
        batch_size=batch_size,
        num_workers=workers,
        collate_fn=lambda b: ([x[0] for x in b], [x[1] for x in b]),
    )
    with torch.inference_mode():
        for ids, images in loader:
            preds = model([im.to(device) for im in images])
            for iid, p in zip(ids, preds, strict=True):
                for c, res in results_of(ck, iid, p).items():
                    out[c].extend(res)
            if progress:
                progress(len(ids))
    return out


def model_part(ck: Checkpoint, path: str | Path) -> ModelPart:
    """What the results file says about one checkpoint."""
    return ModelPart(
        kind=ck.config.kind.value,
        backbone=ck.config.backbone,
        categories=[c.value for c in ck.config.categories],
        checkpoint=str(path),
        config=msgspec.convert(ck.config.to_json(), ModelConfigInfo),
        training=msgspec.structs.replace(ck.meta, train_state=None),  # a results file: no resume state
    )


LoadedCheckpoint = tuple[Path, Checkpoint, tuple[Category, ...]]
"""A checkpoint read and checked: its path, its contents, the categories it predicts in this run."""


def load_checkpoints(
    checkpoints: Sequence[str | Path],
    categories: tuple[Category, ...] | None = None,
    min_size: int | None = None,
    max_size: int | None = None,
) -> list[LoadedCheckpoint]:
    """Each checkpoint with the categories it predicts here: those it covers, cut to ``categories``.

    One category per category: two checkpoints that would both predict one are refused, as is one
    that covers none of ``categories``. A single checkpoint with a single category asked for is
    loaded as that category (the ``--category`` of a torchvision checkpoint)."""
    if not checkpoints:
        raise UsageError("no checkpoint given")
    hint = categories[0] if categories and len(categories) == 1 and len(checkpoints) == 1 else None
    out: list[LoadedCheckpoint] = []
    owner: dict[Category, Path] = {}
    for p in map(Path, checkpoints):
        ck = load_checkpoint(p, category=hint, min_size=min_size, max_size=max_size)
        cats = tuple(c for c in ck.config.categories if categories is None or c in categories)
        if not cats:
            raise CheckpointError(
                f"{p}: a {ck.describe()} checkpoint predicts "
                f"{', '.join(c.value for c in ck.config.categories)}, none of "
                f"{', '.join(c.value for c in categories or ())}"
            )
        for c in cats:
            if c in owner:
                raise CheckpointError(
                    f"{p}: {c.value} is predicted by {owner[c]} already (one checkpoint per category)"
                )
            owner[c] = p
        out.append((p, ck, cats))
    return out


def predict_splits(
    datas: Sequence[SplitData],
    loaded: Sequence[LoadedCheckpoint],
    device: str = "cpu",
    batch_size: int = 4,
    score_threshold: float = THESIS_SCORE,
    workers: int = 1,
    progress: Callable[[int], object] | None = None,
    total: Callable[[int], object] | None = None,
) -> tuple[Predictions, tuple[ModelPart, ...]]:
    """Predict every loaded split with every loaded checkpoint (``load_checkpoints``: momaviz's or
    torchvision's; one per category, or a MAD-Net for all three), each for the categories it
    predicts here. Returns (the predictions, each checkpoint's block for the results file:
    ``results.ModelInfo.of_parts`` makes the model block of them)."""
    if total:
        total(len(loaded) * sum(len(d.images) for d in datas))
    preds = Predictions()
    parts: list[ModelPart] = []
    for path, ck, cats in loaded:
        model = ck.model(device)
        log.info("%s: %s on %s, score >= %g", path, ck.describe(), device, score_threshold)
        for d in datas:
            for c, res in predict_split(
                model, ck, d, device, batch_size, score_threshold, workers, progress
            ).items():
                if c in cats:
                    preds.entries[(d.split, c)] = res
        parts.append(model_part(ck, path))
        del model
    return preds, tuple(parts)
