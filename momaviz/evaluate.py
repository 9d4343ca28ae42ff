"""Thesis-protocol evaluation (Sec. 3.5.2) on COCO results, through a COCO engine.

Protocol ``thesis``: keep detections with score >= 0.5, IoU threshold 0.5, up to 100 detections per
image, AP per class = mean of the 101-point interpolated precision (the COCO definition), "all" =
mean over the classes that have ground truth. Protocol ``coco``: no score filter, AP@[.5:.95], AP50
and AP75 (the PR curves and TP/FP/FN are those at IoU 0.5).

The engine is hotcoco (a Rust COCO engine) by default; pycocotools is the reference and gives the
same numbers (the tests check this).
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import tempfile
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from operator import attrgetter
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
from pycocotools import mask as mask_utils

from . import __version__
from .dataset import MANIFEST, GroundTruthHead, read_coco_file, split_dir, with_taxonomy_ids
from .detections import Result, Rle, gc_paused, rle_for_pycocotools
from .errors import DatasetError, UsageError
from .io import sha256_file
from .predictions import GroundTruthHeads, Predictions, file_refs
from .protocol import IOU_TYPES, MAX_DETECTIONS, RECALL_THRESHOLDS, Engine, IouType, Protocol
from .results import (
    SCHEMA_VERSION,
    BootstrapInfo,
    CategoryResult,
    ClassNamesRef,
    DatasetRef,
    FileRef,
    InputWarning,
    IouResult,
    ModelInfo,
    NotEvaluated,
    ProtocolInfo,
    Provenance,
    ResultsDoc,
    SplitResult,
    summarize,
)
from .taxonomy import CATEGORIES, CLASSES, EVAL_SPLITS, Category, Split

log = logging.getLogger(__name__)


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


def _gt_dict(gt: dict | Path, category: Category) -> dict:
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
        import hotcoco as lib

        cache = cache if cache is not None else EngineCache()
        if cache.gt is None:
            try:
                if isinstance(gt, Path) and head is not None and head.named and head.class_ids.remap is None:
                    cache.gt = lib.COCO(str(gt))  # hotcoco parses the file itself (faster than Python)
                else:
                    cache.gt = lib.COCO(_gt_dict(gt, category))
            except ValueError as e:  # what the validator let through and hotcoco's parser does not take
                where = gt if isinstance(gt, Path) else "ground truth"
                raise DatasetError(
                    f"{where}: the COCO engine cannot read it ({e}); run: momaviz check"
                ) from None
        coco_gt = cache.gt
        if cache.dets is not dets:
            with tempfile.NamedTemporaryFile(suffix=".json") as f:
                f.write(msgspec.json.encode(list(dets)))
                f.flush()
                cache.dets, cache.dt = dets, coco_gt.loadRes(f.name)
        coco_dt = cache.dt
        ev = lib.COCOeval(coco_gt, coco_dt, iou_type)
        set_thr: Any = list(iou_thrs)
    else:
        from pycocotools.coco import COCO
        from pycocotools.cocoeval import COCOeval

        gd = _gt_dict(gt, category)
        # pycocotools writes into what it is given (result boxes/areas, GT segmentations): copy first
        gd = {**gd, "annotations": [{"iscrowd": 0, **a} for a in gd["annotations"]]}
        if not dets:  # pycocotools cannot load an empty result list
            return _no_detections(gd, category)
        with _quiet():
            coco_gt = COCO()
            coco_gt.dataset = gd
            coco_gt.createIndex()
            coco_dt = coco_gt.loadRes(msgspec.to_builtins(list(dets)))
        ev = COCOeval(coco_gt, coco_dt, iou_type)
        set_thr = iou_thrs
    ev.params.catIds = list(range(1, k + 1))
    ev.params.iouThrs = set_thr
    ev.params.maxDets = [1, 10, 100]
    ev.params.areaRng = [[float(area_rng[0]), float(area_rng[1])]]
    ev.params.areaRngLbl = ["all"]
    # pycocotools prints its progress; hotcoco prints nothing (and redirecting sys.stdout is not
    # thread-safe: evaluate runs hotcoco on two threads)
    with _quiet() if engine is not Engine.HOTCOCO else contextlib.nullcontext():
        ev.evaluate()
        ev.accumulate()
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
        else any(a.get("iscrowd", 0) for a in _gt_dict(gt, category)["annotations"])
    )
    if has_crowd or exact_counts:
        tp, fp, ngt = _counts_from_records(ev.evalImgs, k, len(iou_thrs), t50)
    else:
        ngt = list(head.n_gt) if head is not None else _n_gt(_gt_dict(gt, category), k)
        recall = np.asarray(ev.eval["recall"], dtype=np.float64)[t50, :, 0, -1]
        tp = [int(round(recall[c] * ngt[c])) if ngt[c] else 0 for c in range(k)]
        fp = [n - t for n, t in zip(_considered(dets, k), tp, strict=True)]
    out = ClassCurves(
        ap, ap50, ap75, prec[t50, :, :, 0, -1].T.copy(), scores[t50, :, :, 0, -1].T.copy(), tp, fp, ngt
    )
    if records:
        from .bootstrap import records_from_evalimgs

        ids = head.image_ids if head is not None else [im["id"] for im in _gt_dict(gt, category)["images"]]
        out.records = records_from_evalimgs(ev.evalImgs, ids, k, len(iou_thrs), t50)
    return out


def _counts_from_records(
    records: list, k: int, n_thr: int, t50: int
) -> tuple[list[int], list[int], list[int]]:
    """TP, FP and ground truth per class at IoU 0.5 from the engine's per-image match records."""
    from .bootstrap import records_from_evalimgs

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


def _r(v: float | None) -> float | None:
    return None if v is None else round(float(v), 12)


def drop_classes(curves: ClassCurves, classes: Sequence[int]) -> ClassCurves:
    """``curves`` with ``classes`` (0-based) not evaluated: no AP, no curve, no ground truth counted,
    left out of "All" and of the bootstrap's resamples. COCO scores each class on its own, so the
    other classes' numbers are those of the full evaluation."""
    for c in classes:
        curves.ap[c] = curves.ap50[c] = curves.ap75[c] = None
        curves.precision[c] = -1.0
        curves.scores[c] = -1.0
        curves.tp[c] = curves.fp[c] = curves.n_gt[c] = 0
        if curves.records is not None:
            curves.records.n_gt[:, c] = 0
    return curves


def class_names_ref(predictions: Predictions, splits: Sequence[Split]) -> ClassNamesRef | None:
    """The provenance of a model's own class list (``--class-names``), or ``None`` without one."""
    mc = predictions.class_names
    if mc is None:
        return None
    dropped: dict[str, dict[str, dict[str, int]]] = {}
    for (s, c), d in predictions.dropped.items():
        if s in splits:
            dropped.setdefault(s.value, {})[c.value] = dict(sorted(d.items()))
    return ClassNamesRef(
        path=str(mc.path),
        sha256=sha256_file(mc.path),
        mapping={c.value: t.mapping(c) for c, t in predictions.tables.items()},
        dropped=dropped,
        not_evaluated={
            c.value: [CLASSES[c][i] for i in t.missing]
            for c, t in predictions.tables.items()
            if t.missing and any((s, c) in predictions for s in splits)
        },
    )


def category_result(
    curves: ClassCurves,
    category: Category,
    n_det: list[int],
    protocol: Protocol,
    bootstrap: int = 0,
    seed: int = 0,
) -> IouResult:
    """The results-file block of one split x category x IoU type; with ``bootstrap`` resamples of
    the images, the 95% interval of each class's AP and of "All" (``curves`` must carry records)."""
    names = CLASSES[category]
    valid = [a for a in curves.ap50 if a is not None]
    out = IouResult(
        ap={n: _r(curves.ap50[i]) for i, n in enumerate(names)},
        all=_r(float(np.mean(valid))) if valid else None,
        n_gt=dict(zip(names, curves.n_gt, strict=True)),
        n_det=dict(zip(names, n_det, strict=True)),
        tp=dict(zip(names, curves.tp, strict=True)),
        fp=dict(zip(names, curves.fp, strict=True)),
        fn={n: curves.n_gt[i] - curves.tp[i] for i, n in enumerate(names)},
        precision={
            n: None
            if curves.n_gt[i] == 0 and curves.ap50[i] is None
            else [_r(v) for v in curves.precision[i]]  # type: ignore[misc]
            for i, n in enumerate(names)
        },
        scores={
            n: None if curves.ap50[i] is None else [_r(v) for v in curves.scores[i]]  # type: ignore[misc]
            for i, n in enumerate(names)
        },
    )
    if bootstrap and curves.records is not None:
        from .bootstrap import bootstrap as resample
        from .bootstrap import interval

        ap, all_ = resample(curves.records, RECALL_THRESHOLDS, bootstrap, seed)
        out.ap_ci95 = {
            n: interval(ap[:, i]) if curves.ap50[i] is not None else None for i, n in enumerate(names)
        }
        out.all_ci95 = interval(all_) if out.all is not None else None
    if protocol is Protocol.COCO:
        for key, vals in (("ap_50_95", curves.ap), ("ap75", curves.ap75)):
            v = [a for a in vals if a is not None]
            setattr(out, key, {n: _r(vals[i]) for i, n in enumerate(names)})
            setattr(out, f"{key}_all", _r(float(np.mean(v))) if v else None)
    return out


# ------------------------------------------------------------------------------------ the results


@dataclass
class EvalRequest:
    root: Path
    name: str
    splits: tuple[Split, ...] = EVAL_SPLITS
    categories: tuple[Category, ...] = CATEGORIES
    protocol: Protocol = Protocol.THESIS
    engine: Engine = Engine.HOTCOCO
    model: dict = field(default_factory=dict)  # model metadata (kind, training block) for the tables
    bootstrap: int = 0  # resamples of the images for 95% intervals (0: none)
    bootstrap_seed: int = 0

    def __post_init__(self) -> None:
        if self.bootstrap < 0 or self.bootstrap == 1:
            raise UsageError(f"--bootstrap must be 0 (off) or at least 2 resamples, got {self.bootstrap}")
        try:
            self.protocol = Protocol(self.protocol)
            self.engine = Engine(self.engine)
        except ValueError as e:
            raise UsageError(str(e)) from None
        self.root = Path(self.root)


def protocol_info(protocol: Protocol) -> ProtocolInfo:
    return ProtocolInfo(
        name=protocol.value,
        score_threshold=Protocol(protocol).score_threshold,
        iou_thresholds=[round(float(v), 2) for v in protocol.iou_thresholds],
        max_detections=MAX_DETECTIONS,
        recall_thresholds=[round(v, 2) for v in RECALL_THRESHOLDS],
    )


@dataclass
class _Job:
    """One (split, category) file to score: its prepared detections per IoU type."""

    split: Split
    category: Category
    head: GroundTruthHead
    block: CategoryResult
    types: list[tuple[IouType, Sequence[EngineDet]]] = field(default_factory=list)


def evaluate(
    req: EvalRequest,
    predictions: Predictions,
    progress: Callable[[str], None] | None = None,
    heads: GroundTruthHeads | None = None,
) -> ResultsDoc:
    """Evaluate loaded ``predictions`` and return the results document (README, "Results file").

    Absent (split, category) pairs are listed in ``not_evaluated``, never scored as zero."""
    root = Path(req.root)
    heads = heads or GroundTruthHeads(root)
    manifest = root / MANIFEST
    doc = ResultsDoc(
        schema_version=SCHEMA_VERSION,
        model=msgspec.convert({"name": req.name, **req.model}, ModelInfo),
        protocol=protocol_info(req.protocol),
        provenance=Provenance(
            momaviz_version=__version__,
            engine=req.engine.value,
            dataset=DatasetRef(str(root), sha256_file(manifest) if manifest.is_file() else None),
            predictions=msgspec.convert(file_refs(predictions), dict[str, dict[str, FileRef]]),
        ),
        splits={},
        not_evaluated=[],
    )
    ref = class_names_ref(predictions, req.splits)
    if ref is not None:
        doc.provenance.class_names = ref
    remapped: dict[str, dict[str, dict[str, str]]] = {}
    jobs: list[_Job] = []
    for split in req.splits:
        if not split_dir(root, split).is_dir():
            raise DatasetError(f"{split_dir(root, split)}: split folder not found (dataset root {root})")
        sblock: SplitResult | None = None
        for c in req.categories:
            head = heads.get(split, c)
            if head.class_ids.remap is not None:
                remapped.setdefault(split.value, {})[c.value] = {
                    str(a): CLASSES[c][b - 1] for a, b in head.class_ids.remap
                }
            if sblock is None:
                sblock = SplitResult(images=len(head.image_ids))
            entries = predictions.get(split, c)
            if entries is None:
                reason = "no predictions file" if predictions.from_files else "no predictions"
                doc.not_evaluated.append(NotEvaluated(split.value, c.value, None, reason))
                continue
            job = _Job(split, c, head, CategoryResult())
            setattr(sblock, c.value, job.block)
            for i in predictions.not_evaluated_classes(c):
                doc.not_evaluated.append(NotEvaluated(split.value, c.value, None, "the model's class list "
                                                      "has no such class", class_name=CLASSES[c][i]))  # fmt: skip
            full = None
            if predictions.for_iou(split, c, "bbox") is predictions.for_iou(split, c, "segm"):
                with gc_paused():
                    full = prepare_full(entries, req.protocol)
            for t in IOU_TYPES:
                entries = predictions.for_iou(split, c, t) or []
                if t == "segm" and any(e.segmentation is None for e in entries):
                    doc.not_evaluated.append(
                        NotEvaluated(split.value, c.value, t, "predictions have no masks")
                    )
                    continue
                with gc_paused():
                    dets = full if full is not None else prepare_dets(entries, t, req.protocol)
                job.types.append((t, dets))
            jobs.append(job)
        if sblock is not None:
            doc.splits[split.value] = sblock

    def run(job: _Job) -> list[ClassCurves]:
        cache = EngineCache()  # the file and the detections loaded once for both IoU types
        return [
            run_engine(
                job.head.path,
                dets,
                job.category,
                t,
                req.protocol,
                req.engine,
                head=job.head,
                records=req.bootstrap > 0,
                cache=cache,
            )
            for t, dets in job.types
        ]

    # hotcoco releases the GIL: two (split, category) files at a time; results in input order
    workers = 2 if req.engine is Engine.HOTCOCO and len(jobs) > 1 and (os.cpu_count() or 1) > 1 else 1
    with ThreadPoolExecutor(workers) as pool:
        for job, curves_list in zip(jobs, pool.map(run, jobs), strict=True):
            k = len(CLASSES[job.category])
            for (t, dets), curves in zip(job.types, curves_list, strict=True):
                if progress:
                    progress(f"{job.split.display} {job.category.value} {t}")
                log.info(
                    "%s %s %s: %d detections scored (%s)",
                    job.split.display,
                    job.category.value,
                    t,
                    len(dets),
                    req.engine,
                )
                drop_classes(curves, predictions.not_evaluated_classes(job.category))
                n_det = np.bincount([d.category_id - 1 for d in dets], minlength=k).tolist()
                result = category_result(
                    curves, job.category, n_det, req.protocol, req.bootstrap, req.bootstrap_seed
                )
                setattr(job.block, t, result)
    if remapped:
        doc.provenance.ground_truth_class_ids = remapped
    warned = [InputWarning(f.file, f.kind.value, f.count, f.message) for f in heads.warnings
              if f.split in req.splits]  # fmt: skip
    for (s, c), d in predictions.dropped.items():
        if s in req.splits:
            top = ", ".join(f"{n} {k}" for n, k in sorted(d.items(), key=lambda x: (-x[1], x[0]))[:5])
            more = ", ..." if len(d) > 5 else ""
            warned.append(InputWarning(str(predictions.files[(s, c)]), "classes_dropped", sum(d.values()),
                                       f"entries of classes that are not {c.value} classes were left out "
                                       f"({top}{more})"))  # fmt: skip
    if warned:
        doc.warnings = warned
    if req.bootstrap:
        doc.bootstrap = BootstrapInfo(
            req.bootstrap, req.bootstrap_seed, 0.95, "images of the split, with replacement"
        )
    doc.summary = summarize(doc)
    return doc
