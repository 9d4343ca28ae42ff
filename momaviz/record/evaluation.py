"""The evaluation recording (``momaviz eval --rrd``): ground truth | predictions per category with
TP / FP / FN at the operating point, PR curves and tables. Takes computed data only."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from pycocotools import mask as mask_utils

from ..dataset import Instance
from ..detections import Result, rle_for_pycocotools
from ..geometry import mask_to_polygons
from ..matching import SplitMatches
from ..results import ResultsDoc
from ..taxonomy import CATEGORIES, CLASSES, COLORS, Split
from .common import (
    _PANELS,
    FN_COLOR,
    FP_COLOR,
    INFO,
    PR_ROOT,
    TABLES,
    _save,
    gt_path,
    log_contexts,
    log_image,
    log_instances,
    new_recording,
    pred_path,
)
from .plots import log_pr_curves, pr_views


def eval_blueprint(splits: Sequence[Split]) -> rrb.Blueprint:
    rows = [
        rrb.Horizontal(
            rrb.Spatial2DView(
                name=f"{c.value}: ground truth", origin="/", contents=["/image", f"/{c.value}/gt/**"]
            ),
            rrb.Spatial2DView(
                name=f"{c.value}: predictions", origin="/", contents=["/image", f"/{c.value}/pred/**"]
            ),
        )
        for c in CATEGORIES
    ]
    det = rrb.Horizontal(
        rrb.Vertical(*rows),
        rrb.TextDocumentView(origin=f"/{INFO}", name="image"),
        column_shares=[5, 1],
        name="Detections",
    )
    return rrb.Blueprint(
        rrb.Tabs(
            det,
            rrb.Grid(*pr_views("bbox", splits), grid_columns=len(splits), name="PR curves (box)"),
            rrb.Grid(*pr_views("segm", splits), grid_columns=len(splits), name="PR curves (mask)"),
            rrb.TextDocumentView(origin=f"/{TABLES}", name="Tables"),
        ),
        *_PANELS,
    )


def _instances_from_results(results: Sequence[Result], boxes_xywh: np.ndarray) -> list[Instance]:
    """Results as drawable instances: mask outlines traced from the RLE, boxes (D, 4) xywh."""
    out = []
    for r, box in zip(results, boxes_xywh, strict=True):
        polys: tuple[np.ndarray, ...] = ()
        if r.segmentation is not None:
            m = mask_utils.decode(rle_for_pycocotools(r.segmentation))
            polys = tuple(mask_to_polygons(m, epsilon=0.0, min_area=0.0))
        out.append(
            Instance(class_id=r.category_id - 1, polygons=polys, bbox_xywh=tuple(float(v) for v in box))
        )
    return out


def record_evaluation(
    out: str | Path,
    doc: ResultsDoc,
    matches: Sequence[SplitMatches],
    tables_md: str,
    limit: int,
    progress: Callable[[int], None] | None = None,
) -> int:
    """Evaluation recording: GT | predictions per category with the TP / FP / FN of ``matches``, the
    PR curves of ``doc`` and ``tables_md``; returns the images logged."""
    root = Path(matches[0].data.root) if matches else Path(".")
    splits = [m.split for m in matches]
    rec = new_recording("eval", f"{root.resolve()}|{doc.model.name}|{limit}")
    n = 0

    def fill(rec: rr.RecordingStream) -> None:
        nonlocal n
        log_contexts(rec, roots=[f"{PR_ROOT}/bbox", f"{PR_ROOT}/segm"])
        log_pr_curves(rec, doc, splits)
        rec.log(TABLES, rr.TextDocument(tables_md, media_type=rr.MediaType.MARKDOWN), static=True)
        for sm in matches:
            for img in sm.images:
                log_image(rec, n, sm.split, sm.data, img)
                for c in CATEGORIES:
                    m = sm.matches[(img.id, c)]
                    gts = list(img.of(c))
                    dinst = _instances_from_results(m.detections, m.det_boxes_xywh)
                    log_instances(
                        rec,
                        gt_path(c),
                        c,
                        [g for g, ok in zip(gts, m.gt_matched, strict=True) if ok or g.iscrowd],
                    )
                    missed = [g for g, ok in zip(gts, m.gt_matched, strict=True) if not ok and not g.iscrowd]
                    log_instances(
                        rec,
                        f"{gt_path(c)}/missed",
                        c,
                        missed,
                        labels=[f"FN {CLASSES[c][g.class_id]}" for g in missed],
                        colors=[FN_COLOR] * len(missed),
                    )
                    labels = [
                        f"{CLASSES[c][d.class_id]} {r.score:.2f} {'TP' if t else 'FP'}"
                        for d, r, t in zip(dinst, m.detections, m.det_tp, strict=True)
                    ]
                    cols = [
                        COLORS[c][d.class_id] if t else FP_COLOR for d, t in zip(dinst, m.det_tp, strict=True)
                    ]
                    log_instances(rec, pred_path(c), c, dinst, labels=labels, colors=cols)
                n += 1
                if progress:
                    progress(1)

    _save(Path(out), rec, eval_blueprint(splits), fill)
    return n
