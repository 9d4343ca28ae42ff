"""The confusion matrix at IoU 0.5 (``CategoryAnalysis.confusion``): ground-truth class against
predicted class, background on both sides, the detections COCO ignores left out as eval leaves them out."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..data.dataset import SplitData
from ..data.taxonomy import CLASSES, Category
from ..predictions.detections import Result
from ..scoring.engine import Protocol, analysis_eval, prepare_dets
from ..scoring.matching import match_one
from ..scoring.metric import MetricInputs
from ..scoring.protocol import MATCH_IOU, THESIS_SCORE
from .document import Confusion


def coco_ignored(data: SplitData, dets: Sequence[Result], c: Category) -> set[int]:
    """Indices of ``dets`` that COCO's evaluation ignores (``matching.match_image``, box IoU): on a
    crowd region of their class, or past the 100 best of their class on their image."""
    by_img: dict[int, list[int]] = {}
    for i, d in enumerate(dets):
        by_img.setdefault(int(d.image_id), []).append(i)
    recs = data.by_id()
    out: set[int] = set()
    for iid, idx in by_img.items():
        if iid not in recs:
            continue
        m = match_one(recs[iid], c, [dets[i] for i in idx])
        _, ign, _ = m.outcome("bbox")
        out.update(i for i, flag in zip(idx, ign, strict=True) if flag)
    return out


def confusion(
    gt: dict | Path,
    entries: Sequence[Result],
    c: Category,
    score_threshold: float = THESIS_SCORE,
    drop: Sequence[int] = (),
    data: SplitData | None = None,
) -> Confusion:
    """Rows = ground-truth class (+ background), columns = predicted class (+ background), IoU 0.5
    (``drop``: classes whose ground truth is left out). With ``data`` the detections COCO ignores
    (``coco_ignored``: on a crowd region, past the 100 best) are left out, as ``eval`` leaves them
    out of TP and FP; the engine's matrix would count them as background false positives."""
    kept = [e for e in entries if e.score >= score_threshold]
    if data is not None:
        ign = coco_ignored(data, kept, c)
        kept = [e for i, e in enumerate(kept) if i not in ign]
    dets = prepare_dets(kept, "bbox", Protocol.THESIS)
    _, _, ev = analysis_eval(gt, dets, c, "bbox", drop)
    cm = ev.confusion_matrix(iou_thr=MATCH_IOU)
    names = [*CLASSES[c], "background"]
    return Confusion(names, np.asarray(cm["matrix"]).astype(int).tolist())


@dataclass(frozen=True)
class ConfusionMatrix:
    """The ``Metric`` of the confusion matrix (boxes)."""

    key: str = "confusion"

    def compute(self, x: MetricInputs) -> Confusion:
        return confusion(x.gt, x.entries, x.category, x.score_threshold, x.drop, x.data)


CONFUSION = ConfusionMatrix()
