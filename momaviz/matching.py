"""Per-image matching at the operating point: which detections are true positives and which
ground-truth instances were missed, per image and category (what a recording shows; the AP itself
comes from the COCO engine in ``evaluate``)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pycocotools import mask as mask_utils

from .dataset import ImageRecord, SplitData
from .detections import Result, rle_for_pycocotools
from .predictions import Predictions
from .protocol import MATCH_IOU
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
    threshold) in file order; ``det_tp`` (D,) bool; ``gt_matched`` (G,) bool in ``img.of(category)``
    order (crowd regions are never matched)."""

    detections: tuple[Result, ...]
    det_boxes_xywh: np.ndarray  # (D, 4) float64
    det_tp: np.ndarray
    gt_matched: np.ndarray


@dataclass(frozen=True, eq=False)
class SplitMatches:
    """The images of one split chosen for display, with their matches per category."""

    split: Split
    data: SplitData
    images: tuple[ImageRecord, ...]
    matches: dict[tuple[int, Category], ImageMatch]


def match_one(img: ImageRecord, category: Category, dets: Sequence[Result]) -> ImageMatch:
    """Greedy COCO matching of ``dets`` against ``img``'s ground truth of ``category`` (box IoU)."""
    gts = img.of(category)
    boxes = np.array([result_box_xywh(d) for d in dets], np.float64).reshape(-1, 4)
    tp, matched = match_image(
        np.array([g.bbox_xywh for g in gts], np.float64).reshape(-1, 4),
        np.array([g.class_id for g in gts]),
        np.array([g.iscrowd for g in gts]),
        boxes,
        np.array([d.category_id - 1 for d in dets]),
        np.array([d.score for d in dets]),
        iou_threshold=MATCH_IOU,
    )
    return ImageMatch(tuple(dets), boxes, tp, matched)


def match_splits(
    datas: Sequence[SplitData],
    preds: Predictions,
    score_threshold: float,
    limit: int | None,
) -> list[SplitMatches]:
    """Matches of the first ``limit`` images of each split, every category (a category without
    predictions has every ground-truth instance missed)."""
    out = []
    for data in datas:
        s = data.split
        per: dict[Category, dict[int, list[Result]]] = {}
        for c in CATEGORIES:
            per[c] = {}
            for r in preds.get(s, c) or []:
                if r.score >= score_threshold:
                    per[c].setdefault(int(r.image_id), []).append(r)
        images = tuple(data.images[:limit])
        matches = {
            (img.id, c): match_one(img, c, per[c].get(img.id, [])) for img in images for c in CATEGORIES
        }
        out.append(SplitMatches(s, data, images, matches))
    return out
