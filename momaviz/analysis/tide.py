"""TIDE's error types at IoU 0.5 (``CategoryAnalysis.errors``): how many detections are each kind of
mistake and the AP each kind costs, per IoU type, from hotcoco's ``tide_errors``."""

from __future__ import annotations

import contextlib
import io
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from ..data.taxonomy import Category
from ..predictions.detections import Result
from ..scoring.engine import Protocol, analysis_eval, prepare_dets
from ..scoring.metric import MetricInputs
from ..scoring.protocol import IOU_TYPES, MATCH_IOU, THESIS_SCORE, IouType
from .document import ErrorBreakdown

ERROR_TYPES = ("Cls", "Loc", "Both", "Dupe", "Bkg", "Miss")


def error_breakdown(
    gt: dict | Path,
    entries: Sequence[Result],
    c: Category,
    iou_type: IouType = "segm",
    score_threshold: float = THESIS_SCORE,
    drop: Sequence[int] = (),
) -> ErrorBreakdown:
    """TIDE error types at IoU 0.5 (background below IoU 0.1): count of each and the AP each costs;
    ``drop``: 0-based classes whose ground truth is left out (not evaluated)."""
    dets = [d for d in prepare_dets(entries, iou_type, Protocol.THESIS) if d.score >= score_threshold]
    _, _, ev = analysis_eval(gt, dets, c, iou_type, drop)
    with contextlib.redirect_stdout(io.StringIO()):
        ev.evaluate()
        t = ev.tide_errors(pos_thr=MATCH_IOU, bg_thr=0.1)
    return ErrorBreakdown(
        t["ap_base"],
        {k: int(t["counts"].get(k, 0)) for k in ERROR_TYPES},
        {k: float(t["delta_ap"].get(k, 0.0)) for k in (*ERROR_TYPES, "FP", "FN")},
    )


@dataclass(frozen=True)
class Tide:
    """The ``Metric`` of TIDE's error types, box and mask."""

    key: str = "errors"

    def compute(self, x: MetricInputs) -> dict[str, ErrorBreakdown]:
        return {
            t: error_breakdown(x.gt, x.entries, x.category, t, x.score_threshold, x.drop) for t in IOU_TYPES
        }


TIDE = Tide()
