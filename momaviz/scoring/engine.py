"""One category through a COCO engine (hotcoco or pycocotools) at the thesis protocol or COCO's: detections prepared per IoU type, per-class AP, AP50, AP75, PR curves and TP / FP / FN at the operating point (``ClassCurves``)."""

from __future__ import annotations

import contextlib
import io
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass
from operator import attrgetter
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
from pycocotools import mask as mask_utils

from ..data.dataset import GroundTruthHead, read_coco_file, with_taxonomy_ids
from ..data.taxonomy import CLASSES, Category
from ..errors import DatasetError
from ..predictions.detections import Result, Rle, rle_for_pycocotools
from .bootstrap import records_from_evalimgs
from .protocol import MATCH_IOU, Engine, IouType, Protocol


@dataclass
class ClassCurves:
    """Engine output for one category: arrays indexed [class] (and [recall point])."""

    ap: list[float | None]
    ap50: list[float | None]
    ap75: list[float | None]
    precision: np.ndarray  # (K, 101) at IoU 0.5, -1 where a class has no ground truth
    scores: np.ndarray  # (K, 101)
    tp: list[int]
    fp: list[int]
    n_gt: list[int]
    records: Any = None  # bootstrap.Records when asked for


class BoxResult(msgspec.Struct, gc=False):
    image_id: int
    category_id: int
    score: float
    bbox: list[float]


class SegResult(msgspec.Struct, gc=False):
    """No bbox on purpose: with one, COCO engines take the box area as the mask area."""

    image_id: int
    category_id: int
    score: float
    segmentation: Rle


EngineDet = BoxResult | SegResult | Result  # Result: box and mask, both IoU types in one load


@dataclass
class EngineCache:
    """One category file's ground truth (and detections) loaded into hotcoco once for both IoU
    types: ``run_engine`` reuses ``dt`` when it is given the same ``dets`` list again."""

    gt: Any = None
    dets: Any = None
    dt: Any = None


def _mean_valid(a: np.ndarray) -> float | None:
    v = a[a > -1]
    return float(np.mean(v)) if v.size else None


def _quiet() -> contextlib.AbstractContextManager:
    return contextlib.redirect_stdout(io.StringIO())


def gt_dict(gt: dict | Path, category: Category) -> dict:
    """Ground truth as a dict with the taxonomy's ids (remapped by class name where the file's
    ``categories`` give them other ids) and named category list (hotcoco warns without names)."""
    if isinstance(gt, Path):
        gt = with_taxonomy_ids(read_coco_file(gt), category, gt)
    return {**gt, "categories": [{"id": i + 1, "name": n} for i, n in enumerate(CLASSES[category])]}


def prepare_dets(entries: Sequence[Result | dict], iou_type: IouType, protocol: Protocol) -> list[EngineDet]:
    """Score-filter checked entries and shape them for one IoU type (bbox from the RLE if missing)."""
    items = [e if isinstance(e, Result) else msgspec.convert(e, Result) for e in entries]
    thr = Protocol(protocol).score_threshold
    if iou_type == "segm":
        return [
            SegResult(int(e.image_id), e.category_id, e.score, e.segmentation)  # type: ignore[arg-type]
            for e in items
            if e.score >= thr
        ]
    out: list[EngineDet] = []
    for e in items:
        if e.score < thr:
            continue
        bbox = e.bbox
        if bbox is None:
            bbox = [float(v) for v in mask_utils.toBbox(rle_for_pycocotools(e.segmentation))]  # type: ignore[arg-type]
        out.append(BoxResult(int(e.image_id), e.category_id, e.score, bbox))
    return out


def prepare_full(entries: Sequence[Result], protocol: Protocol) -> list[Result] | None:
    """Score-filtered checked entries, as they are, for both IoU types in one engine load; ``None``
    when some entry lacks a box or a mask (then each type is prepared on its own, ``prepare_dets``).
    The box's area then stands for the mask's, which only area ranges would read: the protocols
    use one range, "all"."""
    thr = Protocol(protocol).score_threshold
    kept = [e for e in entries if e.score >= thr]
    if any(e.bbox is None or e.segmentation is None or e.file_name is not None for e in kept):
        return None
    return kept


def _considered(dets: Sequence[EngineDet], k: int, max_dets: int = 100) -> list[int]:
    """Per class, detections an engine evaluates: at most ``max_dets`` per image and class."""
    if not dets:
        return [0] * k
    n = len(dets)
    key = np.fromiter(map(attrgetter("image_id"), dets), np.int64, n) * (k + 1)
    key += np.fromiter(map(attrgetter("category_id"), dets), np.int64, n)
    uniq, cnt = np.unique(key, return_counts=True)
    return (
        np.bincount(uniq % (k + 1) - 1, weights=np.minimum(cnt, max_dets), minlength=k)
        .astype(int)
        .tolist()[:k]
    )


def _hotcoco_eval(
    gt: dict | Path, dets: Sequence[EngineDet], category: Category, iou_type: IouType,
    head: GroundTruthHead | None, cache: EngineCache,
) -> Any:  # fmt: skip
    """hotcoco's ``COCOeval`` of ``dets`` against ``gt``, the file and the detections loaded once
    per ``cache``."""
    import hotcoco as lib

    if cache.gt is None:
        try:
            if isinstance(gt, Path) and head is not None and head.named and head.class_ids.remap is None:
                cache.gt = lib.COCO(str(gt))  # hotcoco parses the file itself (faster than Python)
            else:
                cache.gt = lib.COCO(gt_dict(gt, category))
        except ValueError as e:  # what the validator let through and hotcoco's parser does not take
            where = gt if isinstance(gt, Path) else "ground truth"
            raise DatasetError(f"{where}: the COCO engine cannot read it ({e}); run: momaviz check") from None
    if cache.dets is not dets:
        with tempfile.NamedTemporaryFile(suffix=".json") as f:
            f.write(msgspec.json.encode(list(dets)))
            f.flush()
            cache.dets, cache.dt = dets, cache.gt.loadRes(f.name)
    return lib.COCOeval(cache.gt, cache.dt, iou_type)


def _pycocotools_eval(
    gt: dict | Path, dets: Sequence[EngineDet], category: Category, iou_type: IouType
) -> Any:
    """pycocotools' ``COCOeval`` of ``dets`` (not empty: it cannot load an empty list) against ``gt``."""
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    gd = gt_dict(gt, category)
    # pycocotools writes into what it is given (result boxes/areas, GT segmentations): copy first
    gd = {**gd, "annotations": [{"iscrowd": 0, **a} for a in gd["annotations"]]}
    with _quiet():
        coco_gt = COCO()
        coco_gt.dataset = gd
        coco_gt.createIndex()
        coco_dt = coco_gt.loadRes(msgspec.to_builtins(list(dets)))
    return COCOeval(coco_gt, coco_dt, iou_type)


def run_engine(
    gt: dict | Path,
    dets: Sequence[EngineDet],
    category: Category,
    iou_type: IouType,
    protocol: Protocol,
    engine: Engine = Engine.HOTCOCO,
    head: GroundTruthHead | None = None,
    exact_counts: bool = False,
    records: bool = False,
    cache: EngineCache | None = None,
    area_rng: tuple[float, float] = (0.0, 1e10),
) -> ClassCurves:
    """Evaluate prepared ``dets`` against ground truth (a COCO dict or file), ground truth and
    unmatched detections outside ``area_rng`` (pixels, both ends in) ignored as COCO's area ranges.

    TP/FP at IoU 0.5 come from the engine's recall and the per-image detection counts when the
    ground truth has no crowd regions (then no detection is ignored), else, or with
    ``exact_counts``, from its per-image match records. With ``records`` the curves carry the
    per-detection outcomes (``bootstrap.Records``) for intervals over images. ``cache`` keeps the
    loaded ground truth (and ``dets``) for the next call on the same file (hotcoco only).
    """
    k = len(CLASSES[category])
    iou_thrs = protocol.iou_thresholds
    if engine is Engine.HOTCOCO:
        ev = _hotcoco_eval(gt, dets, category, iou_type, head, cache if cache is not None else EngineCache())
        ev.params.iouThrs = list(iou_thrs)
    else:
        if not dets:
            return _no_detections(gt_dict(gt, category), category)
        ev = _pycocotools_eval(gt, dets, category, iou_type)
        ev.params.iouThrs = iou_thrs
    ev.params.catIds = list(range(1, k + 1))
    ev.params.maxDets = [1, 10, 100]
    ev.params.areaRng = [[float(area_rng[0]), float(area_rng[1])]]
    ev.params.areaRngLbl = ["all"]
    # pycocotools prints its progress; hotcoco prints nothing (and redirecting sys.stdout is not
    # thread-safe: evaluate runs hotcoco on two threads)
    with _quiet() if engine is not Engine.HOTCOCO else contextlib.nullcontext():
        ev.evaluate()
        ev.accumulate()
    return _curves(ev, iou_thrs, gt, dets, category, head, exact_counts, records)


def _curves(
    ev: Any, iou_thrs: np.ndarray, gt: dict | Path, dets: Sequence[EngineDet], category: Category, head: GroundTruthHead | None,
    exact_counts: bool, records: bool,
) -> ClassCurves:  # fmt: skip
    """The ``ClassCurves`` of an accumulated ``COCOeval`` (either engine's) at ``iou_thrs`` (T,)."""
    k = len(CLASSES[category])
    prec = np.asarray(ev.eval["precision"], dtype=np.float64)  # [T, R, K, A, M]
    scores = np.asarray(ev.eval["scores"], dtype=np.float64)
    t50 = int(np.argmin(np.abs(iou_thrs - 0.5)))
    t75 = int(np.argmin(np.abs(iou_thrs - 0.75)))
    ap = [_mean_valid(prec[:, :, c, 0, -1]) for c in range(k)]
    ap50 = [_mean_valid(prec[t50, :, c, 0, -1]) for c in range(k)]
    ap75 = [_mean_valid(prec[t75, :, c, 0, -1]) for c in range(k)]
    has_crowd = (
        head.has_crowd
        if head is not None
        else any(a.get("iscrowd", 0) for a in gt_dict(gt, category)["annotations"])
    )
    if has_crowd or exact_counts:
        tp, fp, ngt = _counts_from_records(ev.evalImgs, k, len(iou_thrs), t50)
    else:
        ngt = list(head.n_gt) if head is not None else _n_gt(gt_dict(gt, category), k)
        recall = np.asarray(ev.eval["recall"], dtype=np.float64)[t50, :, 0, -1]
        tp = [int(round(recall[c] * ngt[c])) if ngt[c] else 0 for c in range(k)]
        fp = [n - t for n, t in zip(_considered(dets, k), tp, strict=True)]
    out = ClassCurves(
        ap, ap50, ap75, prec[t50, :, :, 0, -1].T.copy(), scores[t50, :, :, 0, -1].T.copy(), tp, fp, ngt
    )
    if records:
        ids = head.image_ids if head is not None else [im["id"] for im in gt_dict(gt, category)["images"]]
        out.records = records_from_evalimgs(ev.evalImgs, ids, k, len(iou_thrs), t50)
    return out


def _counts_from_records(
    records: list, k: int, n_thr: int, t50: int
) -> tuple[list[int], list[int], list[int]]:
    """TP, FP and ground truth per class at IoU 0.5 from the engine's per-image match records."""

    ids = sorted({int(e["image_id"]) for e in records if e})
    rec = records_from_evalimgs(records, ids, k, n_thr, t50)
    tp = np.bincount(rec.cls[rec.tp], minlength=k)[:k]
    fp = np.bincount(rec.cls[~rec.tp], minlength=k)[:k]
    return tp.tolist(), fp.tolist(), rec.n_gt.sum(0).tolist()


def _n_gt(gt: dict, k: int) -> list[int]:
    ngt = [0] * k
    for a in gt["annotations"]:
        if not a.get("iscrowd", 0) and 1 <= a["category_id"] <= k:
            ngt[a["category_id"] - 1] += 1
    return ngt


def _no_detections(gt: dict, category: Category) -> ClassCurves:
    k = len(CLASSES[category])
    ngt = _n_gt(gt, k)
    prec = np.array([[0.0 if n else -1.0] * 101 for n in ngt])
    ap = [0.0 if n else None for n in ngt]
    return ClassCurves(ap, list(ap), list(ap), prec, np.where(prec > -1, 0.0, -1.0), [0] * k, [0] * k, ngt)


def analysis_eval(
    gt: dict | Path, dets: list, c: Category, iou_type: str, drop: Sequence[int] = ()
) -> tuple[Any, Any, Any]:
    """hotcoco's (COCO, results, COCOeval at IoU 0.5) for the analysis's error kinds and confusion: on one file (its COCO dict, ``SplitData.coco``, or its path); ``drop``: 0-based
    classes left out (the model's class list lacks them)."""
    import hotcoco

    gt = gt_dict(gt, c)
    if drop:
        gt = {**gt, "annotations": [a for a in gt["annotations"] if a["category_id"] - 1 not in drop]}
    coco_gt = hotcoco.COCO(gt)
    coco_dt = coco_gt.loadRes(msgspec.to_builtins(dets)) if dets else coco_gt.loadRes([])
    ev = hotcoco.COCOeval(coco_gt, coco_dt, iou_type)
    ev.params.iouThrs = [MATCH_IOU]
    return coco_gt, coco_dt, ev
