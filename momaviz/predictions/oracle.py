"""Noisy-oracle predictions made from ground truth: jittered boxes and masks, class swaps, misses and
false positives. For exercising the evaluator, the recordings and the tables without a model."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pycocotools import mask as mask_utils

from ..data.dataset import SplitData
from ..data.geometry import polygons_to_rle
from ..data.taxonomy import CLASSES, Category
from ..io import write_json_atomic


def oracle_results(
    data: SplitData,
    category: Category,
    seed: int = 0,
    miss: float = 0.1,
    swap: float = 0.1,
    false_pos: float = 0.5,
    jitter: float = 0.08,
    with_masks: bool = True,
    score_range: tuple[float, float] = (0.3, 1.0),
    false_pos_scores: tuple[float, float] = (0.0, 0.9),
) -> list[dict]:
    """COCO results entries for ``category`` of ``data``: each GT instance is detected with probability
    1 - ``miss`` (class swapped with probability ``swap``), box corners jittered by ``jitter`` of its
    size; ``false_pos`` extra random boxes per instance on average; true detections score uniformly in
    ``score_range``, false positives in ``false_pos_scores``."""
    rng = np.random.default_rng([seed, list(Category).index(category), len(data.images)])
    k = len(CLASSES[category])
    out: list[dict] = []
    for rec in data.images:
        for inst in rec.of(category):
            if rng.random() < miss or not inst.polygons:
                continue
            cls = inst.class_id if rng.random() >= swap else int(rng.integers(k))
            x, y, w, h = inst.bbox_xywh  # type: ignore[misc]
            dx, dy = rng.normal(0, jitter, 2) * (w, h)
            e: dict = {
                "image_id": rec.id,
                "category_id": cls + 1,
                "score": round(float(rng.uniform(*score_range)), 6),
                "bbox": [
                    round(float(x + dx), 2),
                    round(float(y + dy), 2),
                    round(float(max(w * (1 + rng.normal(0, jitter)), 1)), 2),
                    round(float(max(h * (1 + rng.normal(0, jitter)), 1)), 2),
                ],
            }
            if with_masks:
                polys = [p + (dx, dy) for p in inst.polygons]
                rle = polygons_to_rle(polys, rec.height, rec.width)
                rle["counts"] = rle["counts"].decode("ascii")
                e["segmentation"] = rle
            out.append(e)
        for _ in range(rng.poisson(false_pos * max(len(rec.of(category)), 1))):
            w, h = rng.uniform(4, rec.width / 4), rng.uniform(4, rec.height / 4)
            x, y = rng.uniform(0, rec.width - w), rng.uniform(0, rec.height - h)
            e = {
                "image_id": rec.id,
                "category_id": int(rng.integers(k)) + 1,
                "score": round(float(rng.uniform(*false_pos_scores)), 6),
                "bbox": [round(float(v), 2) for v in (x, y, w, h)],
            }
            if with_masks:
                m = np.zeros((rec.height, rec.width), np.uint8, order="F")
                m[int(y) : int(y + h), int(x) : int(x + w)] = 1
                rle = mask_utils.encode(m)
                rle["counts"] = rle["counts"].decode("ascii")
                e["segmentation"] = rle
            out.append(e)
    return out


def write_oracle_predictions(pred_dir: Path, splits: dict, seed: int = 0, **kw: object) -> None:
    """Write ``PRED_DIR/<split>/<category>.json`` for each loaded split in ``splits`` (Split -> SplitData)."""
    for split, data in splits.items():
        for c in Category:
            write_json_atomic(
                Path(pred_dir) / split.value / f"{c.value}.json", oracle_results(data, c, seed, **kw)
            )
