"""Plots drawn in one 2D view each (Rerun 0.41 has no x-y plot view, and one view per plot makes the
blueprint heavy: about 3.5 KiB each): a grid of cells, each a 0..100 square with a frame, grid
lines, tick labels and a title, all cells of a grid in one static entity (frames, grid lines and
curves; titles and tick labels; bars), optionally with a legend beside them. Used for PR curves (recall right, precision up), instance-count bars and loss curves (a
``TimeSeriesView`` would plot against the recording's image timeline, not epochs)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from ..curves import LossCurve
from ..results import ResultsDoc
from ..taxonomy import CATEGORIES, CLASSES, COLORS, Category, Split
from .common import LABEL_TEXT, Code, legend_marks, swatch_boxes

PLOT = 100.0  # each cell's plot is a 0..100 square
CELL = 150.0  # cell pitch: the plot plus room for the tick labels and the title
PR_ROOT = "pr"
LOSS_ROOT = "loss"
RGB = tuple[int, int, int]
# Line colours of the models in the PR plots (matplotlib's tab10, in order)
MODEL_COLORS: tuple[RGB, ...] = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
)


def pr_root(iou_type: str) -> str:
    return f"{PR_ROOT}/{iou_type}"


@dataclass
class Cell:
    """One plot at grid position (``row``, ``col``). ``lines``: (label, colour, x (N,), y (N,)) in
    0..1 data units, y up; ``bars``: (label, colour, height 0..1); ``note`` replaces the data."""

    row: int
    col: int
    title: str
    lines: list[tuple[str, RGB, np.ndarray, np.ndarray]] = field(default_factory=list)
    bars: list[tuple[str, RGB, float]] = field(default_factory=list)
    note: str | None = None
    x_ticks: tuple[str, str, str] = ("0", "0.5", "recall 1")
    y_ticks: tuple[str, str, str] = ("0", "0.5", "precision 1")

    @property
    def origin(self) -> tuple[float, float]:
        return self.col * CELL, self.row * CELL

    def to_scene(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """(N, 2) scene points of data (x, y) in 0..1 (y up; the 2D view is y-down)."""
        ox, oy = self.origin
        return np.stack(
            [ox + np.asarray(x) * PLOT, oy + PLOT - np.clip(np.asarray(y), 0, 1) * PLOT], 1
        ).astype(np.float32)


LEGEND_GAP = 30.0  # from the last column's cell pitch to the names of a grid's legend
# A grid's legend is drawn at twice a legend view's scale: a grid view shows more scene units per
# pixel (about 1.6 px a unit for 3 rows of cells), and labels keep their screen size
GRID_LEGEND_SCALE = 2.0
GRID_SWATCH_X = 26.0  # names to swatches, before the scale: clears the longest name at a grid's zoom
BAR_LABEL_DY = 1.5  # a bar's count is written this far under its bottom edge (a label hangs below its point)


def grid_legend_x(cols: int) -> float:
    """Where the names of a grid's legend are centred: right of its ``cols`` columns."""
    return cols * CELL + LEGEND_GAP


def grid_view(path: str, name: str, rows: int, cols: int, legend: int = 0) -> rrb.Spatial2DView:
    """A view of the grid at ``path``: its ``rows`` x ``cols`` cells and, with ``legend`` rows, the
    legend logged with it."""
    x1, y1 = cols * CELL, rows * CELL
    if legend:
        k = GRID_LEGEND_SCALE
        x1, y1 = grid_legend_x(cols) + (GRID_SWATCH_X + 6) * k, max(y1, legend * 10 * k)
    return rrb.Spatial2DView(
        name=name, origin=f"/{path}", visual_bounds=rrb.VisualBounds2D(x_range=[-25, x1], y_range=[-22, y1])
    )


def log_grid(
    rec: rr.RecordingStream, path: str, cells: Sequence[Cell], legend: Sequence[Code] | None = None
) -> None:
    """All ``cells`` as one static entity at ``path`` (one chunk, one set of columns): frames, grid
    lines and curves (labelled) as LineStrips2D, titles, tick labels, notes and the bars' counts
    (under each bar) as Points2D, bars as Boxes2D; with ``legend``, the legend of those codes and
    the class colours right of the grid (``grid_legend_x``, at ``GRID_LEGEND_SCALE``), its swatches
    with the bars and its names with the titles."""
    strips, scol, srad, slab = [], [], [], []
    pts, labels = [], []
    boxes, bcol, brad = [], [], []

    def strip(xy: np.ndarray, col: RGB, radius: float, label: str = "") -> None:
        strips.append(np.asarray(xy, np.float32))
        scol.append(col)
        srad.append(radius)
        slab.append(label)

    for c in cells:
        ox, oy = c.origin
        strip(
            np.array([[0, 0], [PLOT, 0], [PLOT, PLOT], [0, PLOT], [0, 0]], np.float32) + (ox, oy),
            (200, 200, 200),
            0.6,
        )
        for v in (25, 50, 75):
            strip(np.array([[ox + v, oy], [ox + v, oy + PLOT]]), (90, 90, 90), 0.6)
            strip(np.array([[ox, oy + v], [ox + PLOT, oy + v]]), (90, 90, 90), 0.6)
        for v, t in zip((0, 0.5, 1), c.x_ticks, strict=True):
            pts.append((ox + v * PLOT, oy + PLOT + 5))
            labels.append(t)
        for v, t in zip((0, 0.5, 1), c.y_ticks, strict=True):
            pts.append((ox - 9, oy + PLOT - v * PLOT))
            labels.append(t)
        pts.append((ox + PLOT / 2, oy - 10))
        labels.append(c.title)
        if c.note is not None:
            pts.append((ox + PLOT / 2, oy + PLOT / 2))
            labels.append(c.note)
            continue
        for lab, col, x, y in c.lines:
            strip(c.to_scene(x, y), col, 2.0, lab)
        w = PLOT / max(1, len(c.bars))
        for k, (lab, col, h) in enumerate(c.bars):
            top = c.to_scene(np.array([0.0]), np.array([h]))[0, 1]
            boxes.append((ox + k * w + 0.1 * w, top, 0.8 * w, oy + PLOT - top))
            bcol.append(col)
            brad.append(3.0)  # its count: grey text under it (a yellow label is unreadable on light grey)
            pts.append((ox + (k + 0.5) * w, oy + PLOT + BAR_LABEL_DY))
            labels.append(lab)
    bxy = np.array(boxes, np.float32).reshape(-1, 4)
    bradius = rr.Radius.ui_points(np.array(brad, np.float32))  # bars: outlines of constant screen width
    if legend is not None:
        k = GRID_LEGEND_SCALE
        m = legend_marks(legend, grid_legend_x(max([c.col for c in cells], default=0) + 1), k, GRID_SWATCH_X)
        sb, sc, sr = swatch_boxes(m, k)
        bxy, bradius = np.concatenate([bxy, sb]), np.concatenate([bradius, sr])  # swatches: scene units
        bcol += sc
        pts += [tuple(p) for p in m.name_points.tolist()]
        labels += m.names
    parts: list = [
        rr.LineStrips2D(
            strips,
            colors=scol,
            radii=rr.Radius.ui_points(np.array(srad, np.float32)),
            **({"labels": slab, "show_labels": True} if any(slab) else {}),
        ),
        rr.Points2D(pts, labels=labels, radii=0.01, colors=[LABEL_TEXT] * len(pts), show_labels=True),
    ]
    if len(bxy):
        parts.append(rr.Boxes2D(array=bxy, array_format=rr.Box2DFormat.XYWH, colors=bcol, radii=bradius))
    rec.log(path, *parts, static=True)


def pr_cells(doc: ResultsDoc, iou_type: str, splits: Sequence[Split]) -> list[Cell]:
    """One cell per category (row) x split (column): a line per class (the 101-point curve),
    labelled with the class's AP."""
    recall = np.array(doc.protocol.recall_thresholds, np.float64)
    cells = []
    for r, c in enumerate(CATEGORIES):
        for k, s in enumerate(splits):
            cell = Cell(r, k, f"{c.value} {s.display}")
            block = doc.block(s, c, iou_type)  # type: ignore[arg-type]
            if block is None:
                cell.note = "not evaluated"
            else:
                for i, name in enumerate(CLASSES[c]):
                    p = block.precision.get(name)
                    if p is None:
                        continue
                    ap = block.ap[name]
                    label = f"{name} {ap:.3f}" if ap is not None else name
                    cell.lines.append((label, COLORS[c][i], recall, np.array(p, np.float64)))
            cells.append(cell)
    return cells


def log_pr_curves(rec: rr.RecordingStream, doc: ResultsDoc, splits: Sequence[Split]) -> None:
    """PR curves of ``doc`` per IoU type at ``/pr/<bbox|segm>`` (see ``pr_cells``)."""
    for t in ("bbox", "segm"):
        log_grid(rec, pr_root(t), pr_cells(doc, t, splits))


def count_cells(counts: dict[Split, dict[Category, list[int]]]) -> list[Cell]:
    """Instance counts (Fig. 3.18): one cell per category (row) x split (column), a bar per class
    in class colours and order, labelled with its count; bars share a scale along a row."""
    cells = []
    splits = list(counts)
    for r, c in enumerate(CATEGORIES):
        top = max([max(counts[s][c], default=0) for s in splits] + [1])
        for k, s in enumerate(splits):
            bars = [(str(n), COLORS[c][i], n / top) for i, n in enumerate(counts[s][c])]
            cells.append(
                Cell(
                    r,
                    k,
                    f"{c.value} {s.display}",
                    bars=bars,
                    x_ticks=("", "", ""),
                    y_ticks=("0", "", str(top)),
                )
            )
    return cells


def loss_cells(curves: Sequence[LossCurve], colors: Sequence[RGB]) -> list[Cell]:
    """Two cells, train loss and Val-S1 loss per epoch (Figs. 4.1-4.3), one line per curve in
    ``colors``, on one scale (0 to the largest loss) and one epoch axis (0 to the last epoch)."""
    last = max([max(c.epochs, default=0) for c in curves] + [1])
    top = max([v for c in curves for v in (*c.train, *c.val) if v is not None] + [1e-9])
    ticks = dict(
        x_ticks=("0", f"epoch {last / 2:g}", f"epoch {last}"), y_ticks=("0", f"{top / 2:.3g}", f"{top:.3g}")
    )
    train, val = Cell(0, 0, "train loss per epoch", **ticks), Cell(0, 1, "Val-S1 loss per epoch", **ticks)  # type: ignore[arg-type]
    for c, col in zip(curves, colors, strict=False):
        x = np.array(c.epochs, np.float64) / last
        train.lines.append((c.name, col, x, np.array(c.train) / top))
        keep = [i for i, v in enumerate(c.val) if v is not None]
        if keep:
            val.lines.append((c.name, col, x[keep], np.array([c.val[i] for i in keep]) / top))
    for cell in (train, val):
        if not cell.lines:
            cell.note = "no loss recorded"
    return [train, val]
