"""Thesis-protocol evaluation (Sec. 3.5.2) on COCO results, through a COCO engine.

Protocol ``thesis``: keep detections with score >= 0.5, IoU threshold 0.5, up to 100 detections per
image, AP per class = mean of the 101-point interpolated precision (the COCO definition), "all" =
mean over the classes that have ground truth. Protocol ``coco``: no score filter, AP@[.5:.95], AP50
and AP75 (the PR curves and TP/FP/FN are those at IoU 0.5).

The engine is hotcoco (a Rust COCO engine) by default; pycocotools is the reference and gives the
same numbers (the tests check this).
"""

from __future__ import annotations

import logging
import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import msgspec
import numpy as np

from .. import __version__
from ..data.dataset import MANIFEST, GroundTruthHead, split_dir
from ..data.taxonomy import CATEGORIES, CLASSES, EVAL_SPLITS, Category, Split
from ..errors import DatasetError, UsageError
from ..io import sha256_file
from ..predictions.detections import gc_paused
from ..predictions.store import GroundTruthHeads, Predictions, file_refs
from .bootstrap import bootstrap as resample
from .bootstrap import interval
from .engine import ClassCurves, EngineCache, EngineDet, prepare_dets, prepare_full, run_engine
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
    ModelPart,
    NotEvaluated,
    ProtocolInfo,
    Provenance,
    ResultsDoc,
    SplitResult,
    summarize,
)

log = logging.getLogger(__name__)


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


@dataclass
class EvalRequest:
    root: Path
    name: str
    splits: tuple[Split, ...] = EVAL_SPLITS
    categories: tuple[Category, ...] = CATEGORIES
    protocol: Protocol = Protocol.THESIS
    engine: Engine = Engine.HOTCOCO
    model: tuple[ModelPart, ...] = ()  # each checkpoint's block (kind, training), for the tables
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


def _new_doc(req: EvalRequest, predictions: Predictions) -> ResultsDoc:
    """The results document's head (model, protocol, provenance), with no split scored yet."""
    root = Path(req.root)
    manifest = root / MANIFEST
    doc = ResultsDoc(
        schema_version=SCHEMA_VERSION,
        model=ModelInfo.of_parts(req.name, req.model, predictions.categories()),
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
    return doc


def _plan(req: EvalRequest, predictions: Predictions, heads: GroundTruthHeads, doc: ResultsDoc) -> list[_Job]:
    """One job per (split, category) with predictions, its detections prepared per IoU type; the
    split blocks, what is not evaluated and the ground truth's renumbered class ids go in ``doc``."""
    root = Path(req.root)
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
            if predictions.get(split, c) is None:
                reason = "no predictions file" if predictions.from_files else "no predictions"
                doc.not_evaluated.append(NotEvaluated(split.value, c.value, None, reason))
                continue
            job = _Job(split, c, head, CategoryResult())
            setattr(sblock, c.value, job.block)
            for i in predictions.not_evaluated_classes(c):
                doc.not_evaluated.append(NotEvaluated(split.value, c.value, None, "the model's class list "
                                                      "has no such class", class_name=CLASSES[c][i]))  # fmt: skip
            job.types = _prepared(req, predictions, split, c, doc)
            jobs.append(job)
        if sblock is not None:
            doc.splits[split.value] = sblock
    if remapped:
        doc.provenance.ground_truth_class_ids = remapped
    return jobs


def _prepared(
    req: EvalRequest, predictions: Predictions, split: Split, c: Category, doc: ResultsDoc
) -> list[tuple[IouType, Sequence[EngineDet]]]:
    """The detections of one (split, category) in the engine's form, per IoU type (prepared once
    where both types score the same entries); a mask type without masks is listed as not evaluated."""
    full = None
    if predictions.for_iou(split, c, "bbox") is predictions.for_iou(split, c, "segm"):
        with gc_paused():
            full = prepare_full(predictions.get(split, c) or [], req.protocol)
    types: list[tuple[IouType, Sequence[EngineDet]]] = []
    for t in IOU_TYPES:
        entries = predictions.for_iou(split, c, t) or []
        if t == "segm" and any(e.segmentation is None for e in entries):
            doc.not_evaluated.append(NotEvaluated(split.value, c.value, t, "predictions have no masks"))
            continue
        with gc_paused():
            dets = full if full is not None else prepare_dets(entries, t, req.protocol)
        types.append((t, dets))
    return types


def _score(
    req: EvalRequest, predictions: Predictions, jobs: list[_Job], progress: Callable[[str], object] | None
) -> None:
    """Run the engine on every job and fill its block (hotcoco releases the GIL: two files at a
    time; results in input order)."""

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
            )  # fmt: skip
            for t, dets in job.types
        ]

    workers = 2 if req.engine is Engine.HOTCOCO and len(jobs) > 1 and (os.cpu_count() or 1) > 1 else 1
    with ThreadPoolExecutor(workers) as pool:
        for job, curves_list in zip(jobs, pool.map(run, jobs), strict=True):
            k = len(CLASSES[job.category])
            for (t, dets), curves in zip(job.types, curves_list, strict=True):
                if progress:
                    progress(f"{job.split.display} {job.category.value} {t}")
                log.info("%s %s %s: %d detections scored (%s)", job.split.display, job.category.value, t,
                         len(dets), req.engine)  # fmt: skip
                drop_classes(curves, predictions.not_evaluated_classes(job.category))
                n_det = np.bincount([d.category_id - 1 for d in dets], minlength=k).tolist()
                result = category_result(
                    curves, job.category, n_det, req.protocol, req.bootstrap, req.bootstrap_seed
                )
                setattr(job.block, t, result)


def _input_warnings(
    req: EvalRequest, predictions: Predictions, heads: GroundTruthHeads
) -> list[InputWarning]:
    """The ground truth's warnings and the prediction entries left out for their class."""
    warned = [InputWarning(f.file, f.kind.value, f.count, f.message) for f in heads.warnings
              if f.split in req.splits]  # fmt: skip
    for (s, c), d in predictions.dropped.items():
        if s in req.splits:
            top = ", ".join(f"{n} {k}" for n, k in sorted(d.items(), key=lambda x: (-x[1], x[0]))[:5])
            more = ", ..." if len(d) > 5 else ""
            warned.append(InputWarning(str(predictions.files[(s, c)]), "classes_dropped", sum(d.values()),
                                       f"entries of classes that are not {c.value} classes were left out "
                                       f"({top}{more})"))  # fmt: skip
    return warned


def evaluate(
    req: EvalRequest,
    predictions: Predictions,
    progress: Callable[[str], object] | None = None,
    heads: GroundTruthHeads | None = None,
) -> ResultsDoc:
    """Evaluate loaded ``predictions`` and return the results document (docs/evaluation.md, "Results file").

    Absent (split, category) pairs are listed in ``not_evaluated``, never scored as zero."""
    heads = heads or GroundTruthHeads(Path(req.root))
    doc = _new_doc(req, predictions)
    jobs = _plan(req, predictions, heads, doc)
    _score(req, predictions, jobs, progress)
    warned = _input_warnings(req, predictions, heads)
    if warned:
        doc.warnings = warned
    if req.bootstrap:
        doc.bootstrap = BootstrapInfo(
            req.bootstrap, req.bootstrap_seed, 0.95, "images of the split, with replacement"
        )
    doc.summary = summarize(doc)
    return doc
