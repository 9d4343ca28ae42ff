"""PR curves drawn as x-y line plots in a 2D view (Rerun 0.41 has no x-y plot view): recall to the
right, precision up, on a 0..100 square with grid lines and tick labels."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from ..results import ResultsDoc
from ..taxonomy import CATEGORIES, CLASSES, Split
from .common import pr_path

PLOT = 100.0  # PR plots are drawn on a 0..100 square


def pr_views(iou_type: str, splits: Sequence[Split]) -> list:
    bounds = rrb.VisualBounds2D(x_range=[-22, 106], y_range=[-8, 114])
    return [
        rrb.Spatial2DView(
            name=f"{c.value} {s.display}", origin=f"/{pr_path(iou_type, c, s)}", visual_bounds=bounds
        )
        for c in CATEGORIES
        for s in splits
    ]


def log_pr_axes(rec: rr.RecordingStream, path: str) -> None:
    """A square frame with ticks at 0, 0.5, 1 (the plot is y-up: precision 1 is drawn at the top)."""
    frame = np.array([[0, 0], [PLOT, 0], [PLOT, PLOT], [0, PLOT], [0, 0]], np.float32)
    grid = [np.array([[x, 0], [x, PLOT]], np.float32) for x in (25, 50, 75)] + [
        np.array([[0, y], [PLOT, y]], np.float32) for y in (25, 50, 75)
    ]
    rec.log(
        f"{path}/axes/frame",
        rr.LineStrips2D([frame], colors=[(200, 200, 200)], radii=rr.Radius.ui_points(1.0)),
        static=True,
    )
    rec.log(
        f"{path}/axes/grid",
        rr.LineStrips2D(grid, colors=[(90, 90, 90)], radii=rr.Radius.ui_points(0.5)),
        static=True,
    )
    ticks = [(v * PLOT, PLOT + 4) for v in (0, 0.5, 1)] + [(-8, PLOT - v * PLOT) for v in (0, 0.5, 1)]
    labels = ["0", "0.5", "recall 1"] + ["0", "0.5", "precision 1"]
    rec.log(
        f"{path}/axes/ticks",
        rr.Points2D(ticks, labels=labels, radii=0.01, colors=[(200, 200, 200)]),
        static=True,
    )


def log_pr_curves(rec: rr.RecordingStream, doc: ResultsDoc, splits: Sequence[Split]) -> None:
    """Per split x category x IoU type: one line per class (the results file's 101-point curve)."""
    recall = np.array(doc.protocol.recall_thresholds, np.float32)
    for s in splits:
        for c in CATEGORIES:
            for t in ("bbox", "segm"):
                path = pr_path(t, c, s)
                log_pr_axes(rec, path)
                block = doc.block(s, c, t)
                if block is None:
                    rec.log(
                        f"{path}/note",
                        rr.Points2D([(50, 50)], labels=["not evaluated"], radii=0.01),
                        static=True,
                    )
                    continue
                strips, ids, labels = [], [], []
                for k, name in enumerate(CLASSES[c]):
                    p = block.precision.get(name)
                    if p is None:
                        continue
                    strips.append(
                        np.stack([recall * PLOT, PLOT - np.clip(np.array(p, np.float32), 0, 1) * PLOT], 1)
                    )
                    ids.append(k + 1)
                    ap = block.ap[name]
                    labels.append(f"{name} {ap:.3f}" if ap is not None else name)
                rec.log(
                    f"{path}/curves",
                    rr.LineStrips2D(
                        strips, class_ids=ids, labels=labels, show_labels=True, radii=rr.Radius.ui_points(2.0)
                    ),
                    static=True,
                )
