"""Plots drawn in one 2D view per grid (Rerun 0.41 to 0.46 has no x-y plot view, and one view per plot
makes the blueprint heavy: about 3.5 KiB each): a ``Grid`` of cells, each a 0..100 square with a
frame, grid lines, tick labels, a title and optionally a key (a row per curve: a stroke of its
colour and a text, e.g. its AP), all in one static entity with the grid's legend (names and
colours) beside it; laid out for the zoom at which the grid fills a typical view (``Grid.fit``),
since labels keep their screen size. Used for PR curves (recall right, precision up),
instance-count bars and loss curves (a ``TimeSeriesView`` would plot against the recording's
image timeline, not epochs)."""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from ..analysis.document import SplitAnalysis
from ..data.taxonomy import CATEGORIES, CLASSES, COLORS, Category, Split
from ..scoring.results import ResultsDoc
from ..training.curves import LossCurve
from .layout import LABEL_PX, label_px
from .legend import LEGEND_SWATCH_HALF, LegendEntry, legend_entries, legend_marks, swatch_boxes
from .style import LABEL_TEXT, LEGEND_LABEL_DROP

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


def pr_y_ticks(col: int) -> tuple[str, str, str]:
    """A PR cell's y tick labels: the axis named in the first column only (a row reads across)."""
    return ("0", "0.5", "precision 1" if col == 0 else "1")


@dataclass
class Cell:
    """One plot at grid position (``row``, ``col``). ``lines``: (label, colour, x (N,), y (N,)) in
    0..1 data units, y up (the label is in its details, not drawn); ``key``: (text, colour) rows
    listed right of the plot, each after a stroke of its line's colour (e.g. each line's class and
    AP); ``bars``: (label, colour, length 0..1), horizontal, solid, one a row from the top, the
    label after the bar's end; ``row_names``: a name left of each bar's row (where a grid row
    shares them, given to its first column only); ``note`` replaces the data."""

    row: int
    col: int
    title: str
    lines: list[tuple[str, RGB, np.ndarray, np.ndarray]] = field(default_factory=list)
    key: list[tuple[str, RGB]] = field(default_factory=list)
    bars: list[tuple[str, RGB, float]] = field(default_factory=list)
    row_names: tuple[str, ...] = ()
    note: str | None = None
    x_ticks: tuple[str, str, str] = ("0", "0.5", "recall 1")
    y_ticks: tuple[str, str, str] = ("0", "0.5", "precision 1")

    @staticmethod
    def to_scene(origin: tuple[float, float], x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """(N, 2) float32 scene points of data (x, y) in 0..1 (y up; the 2D view is y-down) in the
        plot whose top-left corner is ``origin``."""
        ox, oy = origin
        return np.stack(
            [ox + np.asarray(x) * PLOT, oy + PLOT - np.clip(np.asarray(y), 0, 1) * PLOT], 1
        ).astype(np.float32)


LEGEND_GAP = 30.0  # from the last column's cell pitch to the names of a grid's legend
BAR_FILL = 0.7  # a bar's thickness, of its row's height
BAR_LABEL_DX = 3.0  # a bar's count is written this far after its end
TITLE_DY = 16.0  # a cell's title is at least this far above its plot
# Labels keep their screen size while the view zooms the scene to fit it: a grid is laid out for
# the zoom at which it fills a grid tab of a 1600 x 1000 px viewer (``VIEW_PX``), with labels
# about ``label_px`` wide and ``LABEL_PX`` high (``common``'s, measured in screenshots of the web
# viewer), so they clear each other at that zoom and near it.
VIEW_PX = (1600.0, 880.0)
LEGEND_ROW_PX = 36.0  # a grid legend's rows
KEY_ROW_PX = 24.0  # a key's rows (closer where they would not fit beside the plot)
# a label hangs below its point: lifting it by the legends' drop (rows of 10 units) at this row height
# sets it level with its swatch or stroke
LABEL_DROP_PX = LEGEND_LABEL_DROP * LEGEND_ROW_PX / 10
KEY_GAP, KEY_STROKE, KEY_TEXT_GAP = 6.0, 8.0, 3.0  # a key row: plot to stroke, the stroke, stroke to text
KEY_SLACK = 1.15  # a key's text is placed and room made for it as if this much wider than ``label_px``
# says: a class name with its AP ran over its stroke (seen), the estimate is for short labels
X_MARGIN, Y_MARGIN = 45.0, 28.0  # least room left of and above the first cell (y ticks' labels, titles)


@dataclass(frozen=True)
class Fit:
    """A grid's layout at its fitted zoom: ``units_per_px`` (scene units a screen pixel), the
    horizontal cell ``pitch``, the legend's ``scale`` (``legend_marks``) and ``swatch_x``."""

    units_per_px: float
    pitch: float
    scale: float
    swatch_x: float

    def half(self, text: str) -> float:
        """About half the width of ``text``'s label, in scene units."""
        return label_px(text) / 2 * self.units_per_px


@dataclass(frozen=True, eq=False)
class Grid:
    """Plots as one static entity at ``path`` (``log_grid``) and the view that shows them
    (``view``): ``cells`` at a pitch of ``fit.pitch`` x ``CELL`` units (wider when a cell has a key)
    and, with ``legend``, a legend (names, colours; None: a heading) right of the last column."""

    path: str
    cells: tuple[Cell, ...]
    legend: tuple[LegendEntry, ...] = ()

    @property
    def rows(self) -> int:
        return max([c.row for c in self.cells], default=0) + 1

    @property
    def cols(self) -> int:
        return max([c.col for c in self.cells], default=0) + 1

    @functools.cached_property
    def fit(self) -> Fit:
        """The layout at the zoom that fits the grid into ``VIEW_PX`` (found by iterating: the
        zoom depends on the grid's extent, which depends on its labels' widths at that zoom). A
        keyed grid's pitch holds the plot, its key (stroke, gap, text) and the next cell's y tick
        labels; any grid's is at least ``CELL``."""
        keys = [t for c in self.cells for t, _ in c.key]
        ticks = [t for c in self.cells if c.col > 0 for t in (*c.y_ticks, *c.row_names)]
        named = any(c.row_names for c in self.cells if c.col > 0)  # bars with their names in every column
        bar_labels = [t for c in self.cells for t, _, _ in c.bars]
        longest = max([n for n, _ in self.legend], key=len, default="")
        f = Fit(0.55, CELL, 2.0, 26.0)
        for _ in range(6):
            pitch = CELL
            if keys or named:
                if keys:
                    right = (
                        KEY_GAP + KEY_STROKE + KEY_TEXT_GAP + 2 * KEY_SLACK * max(f.half(t) for t in keys) + 4
                    )
                else:  # a full bar's label after it
                    right = BAR_LABEL_DX + 2 * KEY_SLACK * max([f.half(t) for t in bar_labels], default=0) + 4
                left = 4 + 2 * max([f.half(t) for t in ticks], default=0)
                pitch = max(CELL, PLOT + right + left)
            w = self.cols * pitch + X_MARGIN
            h = self.rows * CELL + Y_MARGIN
            if self.legend:
                w += LEGEND_GAP + (f.swatch_x + 10) * f.scale
                h = max(h, len(self.legend) * 10 * f.scale + Y_MARGIN)
            u = max(w / VIEW_PX[0], h / VIEW_PX[1])
            k = LEGEND_ROW_PX * u / 10
            f = Fit(u, pitch, k, (f.half(longest) + 4) / k + LEGEND_SWATCH_HALF)
        return f

    def origin(self, c: Cell) -> tuple[float, float]:
        """Top-left corner of ``c``'s plot."""
        return c.col * self.fit.pitch, c.row * CELL

    @property
    def legend_x(self) -> float:
        """Where the legend's names are centred."""
        return self.cols * self.fit.pitch + LEGEND_GAP

    def y_tick_x(self, c: Cell, text: str) -> float:
        """Where a y tick label of ``c`` is centred: its right end a little left of the plot."""
        return self.origin(c)[0] - 4 - self.fit.half(text)

    @property
    def title_dy(self) -> float:
        """A cell's title this far above its plot: clear of the top tick label under it (a label
        hangs below its point)."""
        return max(TITLE_DY, (LABEL_PX + 3) * self.fit.units_per_px)

    def view(self, name: str) -> rrb.Spatial2DView:
        """A 2D view of the grid and its legend."""
        f = self.fit
        x1, y1 = self.cols * f.pitch, self.rows * CELL
        if self.legend:
            x1, y1 = self.legend_x + (f.swatch_x + 10) * f.scale, max(y1, len(self.legend) * 10 * f.scale)
        ticks = [t for c in self.cells if c.col == 0 for t in (*c.y_ticks, *c.row_names)]
        x0 = max([X_MARGIN] + [6 + 2 * f.half(t) for t in ticks])  # the first column's y tick labels
        return rrb.Spatial2DView(
            name=name,
            origin=f"/{self.path}",
            visual_bounds=rrb.VisualBounds2D(x_range=[-x0, x1], y_range=[-Y_MARGIN, y1]),
        )


def fill_columns(path: str, cells: Sequence[Cell], legend: Sequence[LegendEntry] = ()) -> Grid:
    """``cells`` in reading order, in the number of columns whose grid the view shows largest (the
    least scene units a screen pixel, ``Grid.fit``); y axes named in the first column."""
    best: Grid | None = None
    for cols in range(1, len(cells) + 1):
        placed = tuple(
            replace(c, row=i // cols, col=i % cols, y_ticks=pr_y_ticks(i % cols)) for i, c in enumerate(cells)
        )
        g = Grid(path, placed, tuple(legend))
        if best is None or g.fit.units_per_px < best.fit.units_per_px:
            best = g
    return best or Grid(path, (), tuple(legend))


@dataclass
class _Marks:
    """What a grid draws, gathered column-wise: line strips (points, colour, ui radius, hidden
    label), text points (position, text) and solid boxes (xywh, colour, radius in scene units)."""

    strips: list[np.ndarray] = field(default_factory=list)
    scol: list[RGB] = field(default_factory=list)
    srad: list[float] = field(default_factory=list)
    slab: list[str] = field(default_factory=list)
    pts: list[tuple[float, float]] = field(default_factory=list)
    labels: list[str] = field(default_factory=list)
    boxes: list[tuple[float, float, float, float]] = field(default_factory=list)
    bcol: list[RGB] = field(default_factory=list)
    brad: list[float] = field(default_factory=list)

    def strip(self, xy: np.ndarray, col: RGB, radius: float, label: str = "") -> None:
        self.strips.append(np.asarray(xy, np.float32))
        self.scol.append(col)
        self.srad.append(radius)
        self.slab.append(label)

    def text(self, x: float, y: float, text: str) -> None:
        self.pts.append((x, y))
        self.labels.append(text)


def _frame_marks(m: _Marks, grid: Grid, c: Cell, ox: float, oy: float) -> None:
    """A cell's frame, grid lines, tick labels and title."""
    m.strip(np.array([[0, 0], [PLOT, 0], [PLOT, PLOT], [0, PLOT], [0, 0]], np.float32) + (ox, oy),
            (200, 200, 200), 0.6)  # fmt: skip
    for v in (25, 50, 75):
        m.strip(np.array([[ox + v, oy], [ox + v, oy + PLOT]]), (90, 90, 90), 0.6)
        m.strip(np.array([[ox, oy + v], [ox + PLOT, oy + v]]), (90, 90, 90), 0.6)
    for v, t in zip((0, 0.5, 1), c.x_ticks, strict=True):
        m.text(ox + v * PLOT, oy + PLOT + 5, t)
    for v, t in zip((0, 0.5, 1), c.y_ticks, strict=True):
        m.text(grid.y_tick_x(c, t), oy + PLOT - v * PLOT, t)
    m.text(ox + PLOT / 2, oy - grid.title_dy, c.title)


def _data_marks(m: _Marks, grid: Grid, c: Cell, ox: float, oy: float) -> None:
    """A cell's curves, its key (a stroke and a name per entry) and its bars (with their counts)."""
    f = grid.fit
    for lab, col, x, y in c.lines:
        m.strip(Cell.to_scene((ox, oy), x, y), col, 2.0, lab)
    row = min(KEY_ROW_PX * f.units_per_px, PLOT / max(1, len(c.key)))
    for i, (text, col) in enumerate(c.key):
        y = oy + (i + 0.5) * row
        x = ox + PLOT + KEY_GAP
        m.strip(np.array([[x, y], [x + KEY_STROKE, y]]), col, 2.0)
        m.text(
            x + KEY_STROKE + KEY_TEXT_GAP + KEY_SLACK * f.half(text), y - LABEL_DROP_PX * f.units_per_px, text
        )
    rh = PLOT / max(1, len(c.bars), len(c.row_names))
    for k, name in enumerate(c.row_names):
        m.text(grid.y_tick_x(c, name), oy + (k + 0.5) * rh - LABEL_DROP_PX * f.units_per_px, name)
    for k, (lab, col, length) in enumerate(c.bars):
        y, half = oy + (k + 0.5) * rh, BAR_FILL * rh / 2
        end = ox + max(0.0, min(length, 1.0)) * PLOT
        # solid: a thin box outlined thicker than it is high (an outline no thicker left a seam
        # of background along the bar's middle, seen)
        r, b = 0.6 * half, 0.4 * half
        if (
            length > 0
        ):  # the shortest drawn bar is a stub: an AP of 0.004 still shows one (its number after it)
            end = max(end, ox + 2 * r + 0.5)
        if end - ox > 2 * r:
            m.boxes.append((ox + r, y - b, end - ox - 2 * r, 2 * b))
            m.bcol.append(col)
            m.brad.append(r)
        # its count: grey text after it (a yellow label is unreadable on light grey)
        m.text(end + BAR_LABEL_DX + f.half(lab), y - LABEL_DROP_PX * f.units_per_px, lab)


def log_grid(rec: rr.RecordingStream, grid: Grid) -> None:
    """``grid`` as one static entity (one chunk, one set of columns): frames, grid lines, curves
    (their labels in their details, not drawn) and key strokes as LineStrips2D; titles, tick
    labels, notes, key texts, the bars' counts (under each bar) and the legend's names as Points2D;
    bars and the legend's swatches as Boxes2D; the layout is ``grid.fit``'s."""
    m = _Marks()
    for c in grid.cells:
        ox, oy = grid.origin(c)
        _frame_marks(m, grid, c, ox, oy)
        if c.note is not None:
            m.text(ox + PLOT / 2, oy + PLOT / 2, c.note)
        else:
            _data_marks(m, grid, c, ox, oy)
    bxy = np.array(m.boxes, np.float32).reshape(-1, 4)
    bradius = np.array(m.brad, np.float32)  # bars and swatches: scene units
    bcol, pts, labels = list(m.bcol), list(m.pts), list(m.labels)
    if grid.legend:
        k = grid.fit.scale
        lm = legend_marks(grid.legend, grid.legend_x, k, grid.fit.swatch_x)
        sb, sc, sr = swatch_boxes(lm, k)
        bxy, bradius = np.concatenate([bxy, sb]), np.concatenate([bradius, sr])  # swatches: scene units
        bcol += sc
        pts += [tuple(p) for p in lm.name_points.tolist()]
        labels += lm.names
    parts: list = [
        rr.LineStrips2D(m.strips, colors=m.scol, radii=rr.Radius.ui_points(np.array(m.srad, np.float32)),
                        **({"labels": m.slab, "show_labels": False} if any(m.slab) else {})),
        rr.Points2D(pts, labels=labels, radii=0.01, colors=[LABEL_TEXT] * len(pts), show_labels=True),
    ]  # fmt: skip
    if len(bxy):
        parts.append(rr.Boxes2D(array=bxy, array_format=rr.Box2DFormat.XYWH, colors=bcol, radii=bradius))
    rec.log(grid.path, *parts, static=True)


def pr_grid(doc: ResultsDoc, iou_type: str, splits: Sequence[Split]) -> Grid:
    """The PR curves of ``doc`` for ``iou_type`` at ``/pr/<iou_type>``: one cell per category (row)
    x split (column), a line per class with ground truth (the 101-point curve) in its class colour,
    the classes' APs in the cell's key and the class colours' legend right of the grid."""
    recall = np.array(doc.protocol.recall_thresholds, np.float64)
    cells = []
    for r, c in enumerate(CATEGORIES):
        for k, s in enumerate(splits):
            cell = Cell(r, k, f"{c.value} {s.display}", y_ticks=pr_y_ticks(k))
            block = doc.block(s, c, iou_type)  # type: ignore[arg-type]
            if block is None:
                cell.note = "not evaluated"
            else:
                for i, name in enumerate(CLASSES[c]):
                    p = block.precision.get(name)
                    if p is None:
                        continue
                    ap = block.ap[name]
                    x, y = pr_line(recall, np.array(p, np.float64))
                    cell.lines.append((f"{name} AP {ap_text(ap)}", COLORS[c][i], x, y))
                    cell.key.append((f"{name} {ap_text(ap)}", COLORS[c][i]))
            cells.append(cell)
    return Grid(pr_root(iou_type), tuple(cells), tuple(legend_entries(())))


def pr_line(recall: np.ndarray, precision: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A PR curve as drawn: the 101-point precision (N,) at ``recall`` (N,) up to the last recall
    with precision above 0, then straight down to 0 there (COCO's curve is 0 beyond the recall a
    model reaches: drawn along the axis, every class's tail piled on the others'). A curve that is
    0 throughout is one point at the origin."""
    pos = np.flatnonzero(precision > 0)
    if not len(pos):
        return np.zeros(1), np.zeros(1)
    k = int(pos[-1]) + 1
    if k == len(recall):
        return recall, precision
    return np.r_[recall[:k], recall[k - 1]], np.r_[precision[:k], 0.0]


def ap_text(ap: float | None) -> str:
    """An AP as a key shows it (a class with ground truth but no AP: "n/a")."""
    return f"{ap:.3f}" if ap is not None else "n/a"


def count_grid(path: str, counts: dict[Split, dict[Category, list[int]]]) -> Grid:
    """Instance counts (Fig. 3.18) at ``path``: one cell per category (row) x split (column), a
    horizontal bar per class in class colours and order, its class named left of the row and its
    count after it, bars sharing a scale along a row; the class colours' legend right of the grid."""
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
                    row_names=tuple(CLASSES[c]) if k == 0 else (),  # a row shares them
                    x_ticks=("0", "", f"{top} instances"),
                    y_ticks=("", "", ""),
                )
            )
    return Grid(path, tuple(cells), tuple(legend_entries(())))


NICE_STEPS = (1.0, 1.2, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0)


def nice_top(v: float) -> float:
    """The smallest round number (``NICE_STEPS`` times a power of ten) at or above ``v`` > 0: a
    loss axis ends at 8 and is ticked at 4, not at 7.83 and 3.91."""
    if not math.isfinite(v) or v <= 0:
        return 1.0
    scale = 10.0 ** math.floor(math.log10(v))
    return next(round(s * scale, 12) for s in NICE_STEPS if s * scale >= v * (1 - 1e-12))


def loss_cells(curves: Sequence[LossCurve], colors: Sequence[RGB]) -> list[Cell]:
    """Two cells, train loss and Val-S1 loss per epoch (Figs. 4.1-4.3), one line per curve in
    ``colors``, on one scale (0 to ``nice_top`` of the largest loss) and one epoch axis (0 to the
    last epoch)."""
    last = max([max(c.epochs, default=0) for c in curves] + [1])
    last = math.ceil(last)  # epochs are whole on the axis (a run stopped mid-epoch ends inside it)
    last += last % 2  # ... and even, so that the middle tick is a whole epoch too (13 runs on 0..14)
    top = nice_top(max([v for c in curves for v in (*c.train, *c.val) if v is not None] + [1e-9]))
    mid = f"{last // 2}"
    ticks = dict(x_ticks=("0", mid, f"{last} epochs"), y_ticks=("0", f"{top / 2:.3g}", f"loss {top:.3g}"))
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


def loss_grid(curves: Sequence[LossCurve], colors: Sequence[RGB]) -> Grid:
    """``loss_cells`` at ``/loss``, with the runs' names and colours as the legend."""
    legend = dict.fromkeys((c.name, col) for c, col in zip(curves, colors, strict=False))
    return Grid(LOSS_ROOT, tuple(loss_cells(curves, colors)), tuple(legend))


SLICE_BAR = MODEL_COLORS[0]
SLICES_ROOT = "slices"


def slices_grid(split: Split, block: SplitAnalysis | None) -> Grid | None:
    """AP by slice of one split (``analyze``'s ``slices`` blocks per category) at
    ``/slices/<split>``: a row per slice kind, a column per category, a horizontal bar per slice
    (its box AP "all" at IoU 0.5, with the slice's instances), the slices named left of their
    bars; a kind the data does not have says so. None when the split has no slices."""
    from ..scoring.slices import SliceKind

    kinds = [k.value for k in SliceKind]
    cells = []
    for col, c in enumerate(CATEGORIES):
        ca = block.of(c) if block is not None else None
        sl = ca.slices if ca is not None else None
        if not sl:
            continue
        for row, kind in enumerate(kinds):
            if kind not in sl:
                continue
            b = sl[kind]
            title = f"{c.value}: {kind.replace('_', ' ')}"
            ticks = {"x_ticks": ("0", "0.5", "AP 1"), "y_ticks": ("", "", "")}
            if not isinstance(b, dict):
                cells.append(Cell(row, col, title, note=str(b), **ticks))  # type: ignore[arg-type]
                continue
            bars = []
            for per in b.values():
                ap, n = per["bbox"].all, sum(per["bbox"].instances.values())
                bars.append((f"{ap_text(ap)} (n {n})", SLICE_BAR, ap or 0.0))
            cells.append(Cell(row, col, title, bars=bars, row_names=tuple(b), **ticks))  # type: ignore[arg-type]
    if not cells:
        return None
    rows = sorted({c.row for c in cells})  # no empty rows: kinds no category has
    cells = [replace(c, row=rows.index(c.row)) for c in cells]
    return Grid(f"{SLICES_ROOT}/{split.value}", tuple(cells))
