"""Per-image matching at the operating point: which detections are true positives and which
ground-truth instances were missed, per image and category (what a recording shows; the AP itself
comes from the COCO engine in ``evaluate``)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pycocotools import mask as mask_utils

from ..data.dataset import ImageRecord, Instance, SplitData
from ..data.geometry import polygons_to_rle
from ..data.taxonomy import CATEGORIES, Category, Split
from ..errors import UsageError
from ..predictions.detections import Result, rle_for_pycocotools
from ..predictions.store import Predictions
from .protocol import MATCH_IOU, MAX_DETECTIONS, IouType, Order


@dataclass(frozen=True, eq=False)
class Matched:
    """One image's matching (all classes) by COCO's rules. ``det_tp`` / ``det_ignored`` (D,) bool:
    a detection is a true positive, ignored (it matched a crowd region, or it is past the
    ``max_dets`` best of its class on the image, which COCO does not evaluate), or else a false
    positive; ``gt_matched`` (G,) bool (a crowd region is never matched nor missed)."""

    det_tp: np.ndarray
    det_ignored: np.ndarray
    gt_matched: np.ndarray

    @property
    def det_fp(self) -> np.ndarray:
        return ~self.det_tp & ~self.det_ignored


def _ious(gt_boxes_xywh: np.ndarray, det_boxes_xywh: np.ndarray, crowd: np.ndarray, nd: int, ng: int,
          gt_rles: list | None, det_rles: list | None) -> np.ndarray:  # fmt: skip
    """(nd, ng) float64 IoUs as COCO computes them: of the masks where both are given, else of the
    xywh boxes; against a crowd region, the intersection over the detection's area."""
    if not (nd and ng):
        return np.zeros((nd, ng))
    if gt_rles is not None and det_rles is not None:
        iou = mask_utils.iou(
            [rle_for_pycocotools(r) for r in det_rles], list(gt_rles), [int(c) for c in crowd]
        )
    else:
        iou = mask_utils.iou(
            np.asarray(det_boxes_xywh, np.float64).reshape(nd, 4).tolist(),
            np.asarray(gt_boxes_xywh, np.float64).reshape(ng, 4).tolist(),
            [int(c) for c in crowd],
        )
    return np.asarray(iou, dtype=np.float64).reshape(nd, ng)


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
    max_dets: int = MAX_DETECTIONS,
) -> Matched:
    """COCO's per-image matching (pycocotools' ``evaluateImg`` at one IoU threshold, area "all"),
    per class: detections by descending score (a stable sort: ties keep their order), the first
    ``max_dets`` evaluated; ground truth with crowd regions last; each detection takes the unmatched
    instance of highest IoU >= the threshold, the *last* of equal IoUs (COCO updates on >=), a
    crowd region only when no instance qualifies, and a detection on a crowd region is ignored.

    Boxes are xywh; with ``gt_rles``/``det_rles`` the IoU is mask IoU (with a crowd region: the
    intersection over the detection's area, as COCO computes it)."""
    nd, ng = len(det_labels), len(gt_labels)
    det_tp = np.zeros(nd, bool)
    ignored = np.zeros(nd, bool)
    gt_matched = np.zeros(ng, bool)
    crowd = np.asarray(gt_crowd, bool).reshape(ng)
    labels_d = np.asarray(det_labels).reshape(nd)
    labels_g = np.asarray(gt_labels).reshape(ng)
    scores = np.asarray(det_scores, np.float64).reshape(nd)
    iou = _ious(gt_boxes_xywh, det_boxes_xywh, crowd, nd, ng, gt_rles, det_rles)
    thr = min(iou_threshold, 1 - 1e-10)
    for cls in np.unique(labels_d):
        di = np.flatnonzero(labels_d == cls)
        di = di[np.argsort(-scores[di], kind="mergesort")]
        ignored[di[max_dets:]] = True  # not evaluated at all
        gi = np.flatnonzero(labels_g == cls)
        gi = gi[np.argsort(crowd[gi], kind="mergesort")]  # instances first, crowd regions last
        for d in di[:max_dets]:
            best, m = thr, -1
            for g in gi:
                if gt_matched[g] and not crowd[g]:
                    continue
                if m > -1 and not crowd[m] and crowd[g]:
                    break  # an instance matched: a crowd region cannot take the detection
                if iou[d, g] < best:
                    continue
                best, m = iou[d, g], g
            if m == -1:
                continue
            if crowd[m]:
                ignored[d] = True
            else:
                det_tp[d] = True
                gt_matched[m] = True
    return Matched(det_tp, ignored, gt_matched)


def result_box_xywh(r: Result) -> tuple[float, float, float, float]:
    """A result's box (xywh pixels): its ``bbox``, or the box of its mask when it has none."""
    if r.bbox is not None:
        x, y, w, h = r.bbox
    else:
        x, y, w, h = mask_utils.toBbox(rle_for_pycocotools(r.segmentation))  # type: ignore[arg-type]
    return float(x), float(y), float(w), float(h)


@dataclass(frozen=True, eq=False)
class ImageMatch:
    """One image x category at the operating point, by COCO's rules (``match_image``).
    ``detections``: the results kept (score >= the threshold) in file order; ``det_tp``,
    ``det_ignored`` (D,) bool and ``gt_matched`` (G,) bool (``img.of(category)`` order; crowd regions
    are never matched) under box IoU; ``det_tp_mask``, ``det_ignored_mask``, ``gt_matched_mask`` the
    same under mask IoU, None when the detections carry no masks. A detection neither TP nor
    ignored is a false positive; an ignored one is on a crowd region or past the 100 best."""

    detections: tuple[Result, ...]
    det_boxes_xywh: np.ndarray  # (D, 4) float64
    det_tp: np.ndarray
    gt_matched: np.ndarray
    gt_crowd: np.ndarray  # (G,) bool
    det_tp_mask: np.ndarray | None = None
    gt_matched_mask: np.ndarray | None = None
    det_ignored: np.ndarray | None = None  # None: none ignored
    det_ignored_mask: np.ndarray | None = None

    def outcome(self, iou_type: IouType = "bbox") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(det_tp, det_ignored, gt_matched) under ``iou_type`` (box where there are no masks)."""
        if iou_type == "segm" and self.det_tp_mask is not None and self.gt_matched_mask is not None:
            ign = self.det_ignored_mask
            return (
                self.det_tp_mask,
                np.zeros_like(self.det_tp_mask) if ign is None else ign,
                self.gt_matched_mask,
            )
        ign = self.det_ignored
        return self.det_tp, np.zeros_like(self.det_tp) if ign is None else ign, self.gt_matched

    def errors(self, iou_type: IouType = "bbox") -> tuple[int, int, int]:
        """(TP, FP, FN) under ``iou_type`` (mask counts fall back to box counts without masks);
        ignored detections are neither."""
        tp, ign, gm = self.outcome(iou_type)
        return int(tp.sum()), int((~tp & ~ign).sum()), int((~gm & ~self.gt_crowd).sum())


@dataclass(frozen=True, eq=False)
class SplitMatches:
    """The images of one split chosen for display, with their matches per category."""

    split: Split
    data: SplitData
    images: tuple[ImageRecord, ...]
    matches: dict[tuple[int, Category], ImageMatch]


def instance_rle(img: ImageRecord, g: Instance) -> dict:
    """A ground-truth instance's mask as a pycocotools RLE (its polygons', or its own RLE)."""
    return (
        rle_for_pycocotools(g.rle)
        if g.rle is not None
        else polygons_to_rle(g.polygons, img.height, img.width)
    )


def match_one(
    img: ImageRecord, category: Category, dets: Sequence[Result], gt_rles: Sequence[dict] | None = None
) -> ImageMatch:
    """Greedy COCO matching of ``dets`` against ``img``'s ground truth of ``category``, under box IoU
    and, when every detection has a mask, under mask IoU (``gt_rles``: the instances' masks as
    ``instance_rle`` gives them, in ``img.of(category)`` order, when the caller has them already)."""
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
    box = match_image(*args, iou_threshold=MATCH_IOU)
    mask = None
    if all(d.segmentation is not None for d in dets):
        rles = (
            [] if not dets else list(gt_rles) if gt_rles is not None else [instance_rle(img, g) for g in gts]
        )
        mask = match_image(
            *args,
            iou_threshold=MATCH_IOU,
            gt_rles=rles,
            det_rles=[d.segmentation for d in dets],
        )
    return ImageMatch(
        tuple(dets), boxes, box.det_tp, box.gt_matched, args[2],
        None if mask is None else mask.det_tp, None if mask is None else mask.gt_matched,
        box.det_ignored, None if mask is None else mask.det_ignored,
    )  # fmt: skip


def image_errors(sm: SplitMatches, img: ImageRecord, categories: Sequence[Category]) -> int:
    """FP + FN at the operating point under box IoU, summed over ``categories``: the ``worst`` key."""
    return sum(sum(sm.matches[(img.id, c)].errors("bbox")[1:]) for c in categories)


SHOWCASE_MIN_OBJECTS = 3  # ground-truth objects an image needs to be the showcase (a scene, not one item)
SHOWCASE_RULE = (
    "the image of the split where the model matches most of what it draws and what is there: the "
    "highest TP / (TP + FP + FN) at the operating point (box IoU 0.5, all categories) among images "
    f"with at least {SHOWCASE_MIN_OBJECTS} objects and at least one error; ties: more instances, "
    "then file order"
)


def showcase(sm: SplitMatches, categories: Sequence[Category] = CATEGORIES) -> int | None:
    """The id of the image ``SHOWCASE_RULE`` picks among ``sm.images`` (None: no image); where no
    image has an error and enough objects, the best match share of all."""
    best: tuple[bool, float, int, int] | None = None
    chosen = None
    for pos, img in enumerate(sm.images):
        tp = fp = fn = 0
        for c in categories:
            a, b, d = sm.matches[(img.id, c)].errors("bbox")
            tp, fp, fn = tp + a, fp + b, fn + d
        objects = sum(not g.iscrowd for g in img.of(Category.OBJECTS))
        share = tp / (tp + fp + fn) if tp + fp + fn else 0.0
        rank = (objects >= SHOWCASE_MIN_OBJECTS and fp + fn > 0, share, tp + fn, -pos)
        if best is None or rank > best:
            best, chosen = rank, img.id
    return chosen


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
    # classes a model's class list lacks are not evaluated: their ground truth is neither missed nor drawn
    drop = {c: sorted({i for p in preds for i in p.not_evaluated_classes(c)}) for c in CATEGORIES}
    for data in (d.without_classes(drop) for d in datas):
        pool = data.images if order is not Order.ID or errors_only else data.images[:limit]
        models = tuple(_match_all(pool, _kept(p, data.split, score_threshold)) for p in preds)
        if order is Order.DISAGREE:
            key = {img.id: disagreements(models, img, order_categories) for img in pool}
        elif order is Order.SHOWCASE:  # that image first, the rest in file order
            best = showcase(SplitMatches(data.split, data, tuple(pool), models[0]), order_categories)
            key = {img.id: int(img.id == best) for img in pool}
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
