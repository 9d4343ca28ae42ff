"""Per-image matching at the operating point: which detections are true positives and which
ground-truth instances were missed, per image and category (what a recording shows; the AP itself
comes from the COCO engine in ``evaluate``)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pycocotools import mask as mask_utils

from .dataset import ImageRecord, Instance, SplitData
from .detections import Result, rle_for_pycocotools
from .errors import UsageError
from .geometry import polygons_to_rle
from .predictions import Predictions
from .protocol import MATCH_IOU, IouType, Order
from .taxonomy import CATEGORIES, Category, Split


def match_image(
    gt_boxes_xywh: np.ndarray,
    gt_labels: np.ndarray,
    gt_crowd: np.ndarray,
    det_boxes_xywh: np.ndarray,
    det_labels: np.ndarray,
    det_scores: np.ndarray,
    iou_threshold: float = 0.5,
    gt_rles: list | None = None,
    det_rles: list | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """COCO-style greedy matching on one image (per class, detections by descending score).

    Boxes are xywh; with ``gt_rles``/``det_rles`` the IoU is mask IoU. Returns (det_tp (D,) bool,
    gt_matched (G,) bool). Crowd ground truth is never counted as matched or missed.
    """
    nd, ng = len(det_labels), len(gt_labels)
    det_tp = np.zeros(nd, bool)
    gt_matched = np.zeros(ng, bool)
    if nd == 0 or ng == 0:
        return det_tp, gt_matched
    if gt_rles is not None and det_rles is not None:
        iou = mask_utils.iou(
            [rle_for_pycocotools(r) for r in det_rles], list(gt_rles), [int(c) for c in gt_crowd]
        )
    else:
        iou = mask_utils.iou(
            det_boxes_xywh.astype(np.float64).tolist(),
            gt_boxes_xywh.astype(np.float64).tolist(),
            [int(c) for c in gt_crowd],
        )
    iou = np.asarray(iou, dtype=np.float64).reshape(nd, ng)
    for d in np.argsort(-det_scores, kind="stable"):
        cand = (gt_labels == det_labels[d]) & ~gt_matched & ~gt_crowd.astype(bool) & (iou[d] >= iou_threshold)
        if cand.any():
            g = int(np.argmax(np.where(cand, iou[d], -1.0)))
            gt_matched[g] = True
            det_tp[d] = True
    return det_tp, gt_matched


def result_box_xywh(r: Result) -> tuple[float, float, float, float]:
    """A result's box (xywh pixels): its ``bbox``, or the box of its mask when it has none."""
    if r.bbox is not None:
        x, y, w, h = r.bbox
    else:
        x, y, w, h = mask_utils.toBbox(rle_for_pycocotools(r.segmentation))  # type: ignore[arg-type]
    return float(x), float(y), float(w), float(h)


@dataclass(frozen=True, eq=False)
class ImageMatch:
    """One image x category at the operating point. ``detections``: the results kept (score >= the
    threshold) in file order; ``det_tp`` (D,) bool and ``gt_matched`` (G,) bool (``img.of(category)``
    order; crowd regions are never matched) under box IoU; ``det_tp_mask`` / ``gt_matched_mask`` the
    same under mask IoU, None when the detections carry no masks."""

    detections: tuple[Result, ...]
    det_boxes_xywh: np.ndarray  # (D, 4) float64
    det_tp: np.ndarray
    gt_matched: np.ndarray
    gt_crowd: np.ndarray  # (G,) bool
    det_tp_mask: np.ndarray | None = None
    gt_matched_mask: np.ndarray | None = None

    def errors(self, iou_type: IouType = "bbox") -> tuple[int, int, int]:
        """(TP, FP, FN) under ``iou_type`` (mask counts fall back to box counts without masks)."""
        tp, gm = self.det_tp, self.gt_matched
        if iou_type == "segm" and self.det_tp_mask is not None and self.gt_matched_mask is not None:
            tp, gm = self.det_tp_mask, self.gt_matched_mask
        return int(tp.sum()), int((~tp).sum()), int((~gm & ~self.gt_crowd).sum())


@dataclass(frozen=True, eq=False)
class SplitMatches:
    """The images of one split chosen for display, with their matches per category."""

    split: Split
    data: SplitData
    images: tuple[ImageRecord, ...]
    matches: dict[tuple[int, Category], ImageMatch]


def _gt_rle(img: ImageRecord, g: Instance) -> dict:
    return (
        rle_for_pycocotools(g.rle)
        if g.rle is not None
        else polygons_to_rle(g.polygons, img.height, img.width)
    )


def match_one(img: ImageRecord, category: Category, dets: Sequence[Result]) -> ImageMatch:
    """Greedy COCO matching of ``dets`` against ``img``'s ground truth of ``category``, under box IoU
    and, when every detection has a mask, under mask IoU."""
    gts = img.of(category)
    boxes = np.array([result_box_xywh(d) for d in dets], np.float64).reshape(-1, 4)
    args = (
        np.array([g.bbox_xywh for g in gts], np.float64).reshape(-1, 4),
        np.array([g.class_id for g in gts]),
        np.array([g.iscrowd for g in gts], bool),
        boxes,
        np.array([d.category_id - 1 for d in dets]),
        np.array([d.score for d in dets]),
    )
    tp, matched = match_image(*args, iou_threshold=MATCH_IOU)
    tp_m = matched_m = None
    if all(d.segmentation is not None for d in dets):
        tp_m, matched_m = match_image(
            *args,
            iou_threshold=MATCH_IOU,
            gt_rles=[_gt_rle(img, g) for g in gts] if dets else [],
            det_rles=[d.segmentation for d in dets],
        )
    return ImageMatch(tuple(dets), boxes, tp, matched, args[2], tp_m, matched_m)


def image_errors(sm: SplitMatches, img: ImageRecord, categories: Sequence[Category]) -> int:
    """FP + FN at the operating point under box IoU, summed over ``categories``: the ``worst`` key."""
    return sum(sum(sm.matches[(img.id, c)].errors("bbox")[1:]) for c in categories)


def _kept(
    preds: Predictions, split: Split, score_threshold: float
) -> dict[Category, dict[int, list[Result]]]:
    """The results at or above the operating point, per category and image id."""
    per: dict[Category, dict[int, list[Result]]] = {}
    for c in CATEGORIES:
        per[c] = {}
        for r in preds.get(split, c) or []:
            if r.score >= score_threshold:
                per[c].setdefault(int(r.image_id), []).append(r)
    return per


def _match_all(
    images: Sequence[ImageRecord], per: dict[Category, dict[int, list[Result]]]
) -> dict[tuple[int, Category], ImageMatch]:
    return {(img.id, c): match_one(img, c, per[c].get(img.id, [])) for img in images for c in CATEGORIES}


def _choose(
    pool: Sequence[ImageRecord], key: dict[int, int], order: Order, limit: int | None, errors_only: bool
) -> list[ImageRecord]:
    """``pool`` (file order) filtered to ``key > 0`` if ``errors_only``, sorted by ``key`` (most
    first, ties in file order) unless ``order`` is ``ID``, then cut at ``limit``."""
    chosen = [img for img in pool if key[img.id] > 0] if errors_only else list(pool)
    if order is not Order.ID:
        chosen.sort(key=lambda img: -key[img.id])
    return chosen[:limit]


def match_splits(
    datas: Sequence[SplitData],
    preds: Predictions,
    score_threshold: float,
    limit: int | None,
    order: Order = Order.ID,
    order_categories: Sequence[Category] = CATEGORIES,
    errors_only: bool = False,
) -> list[SplitMatches]:
    """Matches of ``limit`` images of each split, every category (a category without predictions
    has every ground-truth instance missed). ``Order.WORST`` sorts each split by ``image_errors``
    over ``order_categories`` (most first, ties in file order) before the limit; ``errors_only``
    keeps only images with at least one error there."""
    if order is Order.DISAGREE:
        raise UsageError("the disagreement order needs two or more models (momaviz compare)")
    compared = match_models(datas, [preds], score_threshold, limit, order, order_categories, errors_only)
    return [cs.of(0) for cs in compared]  # one model: its worst key is its own FP + FN


@dataclass(frozen=True, eq=False)
class ComparedSplit:
    """The images of one split chosen for a comparison, with each model's matches (``models[k]``
    as ``SplitMatches.matches``)."""

    split: Split
    data: SplitData
    images: tuple[ImageRecord, ...]
    models: tuple[dict[tuple[int, Category], ImageMatch], ...]

    def of(self, k: int) -> SplitMatches:
        """Model ``k``'s matches as a ``SplitMatches`` (for the per-model helpers)."""
        return SplitMatches(self.split, self.data, self.images, self.models[k])


def disagreements(
    models: Sequence[dict[tuple[int, Category], ImageMatch]], img: ImageRecord, categories: Sequence[Category]
) -> int:
    """Ground-truth instances of ``img`` (crowd regions aside) that one model finds and another
    misses, under box IoU 0.5 at the operating point, summed over ``categories``."""
    n = 0
    for c in categories:
        found = np.array([m[(img.id, c)].gt_matched for m in models]).reshape(len(models), -1)
        crowd = models[0][(img.id, c)].gt_crowd
        n += int((found.any(0) & ~found.all(0) & ~crowd).sum())
    return n


def match_models(
    datas: Sequence[SplitData],
    preds: Sequence[Predictions],
    score_threshold: float,
    limit: int | None,
    order: Order = Order.ID,
    order_categories: Sequence[Category] = CATEGORIES,
    errors_only: bool = False,
) -> list[ComparedSplit]:
    """Every model's matches on the same images. ``Order.WORST``: FP + FN summed over the models;
    ``Order.DISAGREE``: ``disagreements`` (``errors_only`` then keeps images where they disagree)."""
    out = []
    for data in datas:
        pool = data.images if order is not Order.ID or errors_only else data.images[:limit]
        models = tuple(_match_all(pool, _kept(p, data.split, score_threshold)) for p in preds)
        if order is Order.DISAGREE:
            key = {img.id: disagreements(models, img, order_categories) for img in pool}
        else:
            sms = [SplitMatches(data.split, data, tuple(pool), m) for m in models]
            key = {img.id: sum(image_errors(sm, img, order_categories) for sm in sms) for img in pool}
        chosen = _choose(pool, key, order, limit, errors_only)
        keep = {img.id for img in chosen}
        out.append(
            ComparedSplit(
                data.split,
                data,
                tuple(chosen),
                tuple({k: v for k, v in m.items() if k[0] in keep} for m in models),
            )
        )
    return out
