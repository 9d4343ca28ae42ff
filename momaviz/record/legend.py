"""The legend: code colours and class colours as marks in a 2D view."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from ..data.taxonomy import CATEGORIES, CLASSES, COLORS
from .style import LABEL_TEXT, LEGEND, LEGEND_LABEL_DROP, LEGEND_SWATCH_X, SWATCH_RING, Code


@dataclass(frozen=True, eq=False)
class LegendMarks:
    """A legend as marks in a 2D scene: ``swatch_centers`` (K, 2) float32 with ``swatch_colors`` K
    RGB (half size ``LEGEND_SWATCH_HALF``), and ``name_points`` (R, 2) float32 with ``names`` R
    (headings included), labels centred on their point."""

    swatch_centers: np.ndarray
    swatch_colors: list[tuple[int, int, int]]
    name_points: np.ndarray
    names: list[str]


LEGEND_SWATCH_HALF = 3.5


def swatch_boxes(
    m: LegendMarks, scale: float = 1.0
) -> tuple[np.ndarray, list[tuple[int, int, int]], np.ndarray]:
    """Boxes2D arrays drawing ``m``'s swatches as solid squares (half size ``LEGEND_SWATCH_HALF *
    scale``, in scene units, so they scale with the view like the rows) each in a thin grey frame:
    (2K, 4) float32 XYWH boxes (frames first), their 2K colours, and their (2K,) float32 radii in
    scene units (an outline of radius r round a box of half size r fills it)."""
    h = LEGEND_SWATCH_HALF * scale / 2  # fill: box and line of half the swatch's half size
    ring_half, ring_r = LEGEND_SWATCH_HALF * scale + 0.5 * scale, 0.5 * scale
    c = m.swatch_centers.reshape(-1, 2)
    boxes = np.concatenate(
        [
            np.hstack([c - ring_half, np.full_like(c, 2 * ring_half)]),
            np.hstack([c - h, np.full_like(c, 2 * h)]),
        ]
    )
    radii = np.array([ring_r] * len(c) + [h] * len(c), np.float32)
    return boxes.astype(np.float32), [SWATCH_RING] * len(c) + list(m.swatch_colors), radii


LegendEntry = tuple[str, tuple[int, int, int] | None]
"""A legend row: its name and its swatch's colour (None: a heading, no swatch)."""


CODE_PARTS = ("box colour: box IoU", "outline: mask IoU", "fill: its class")
"""What each part of a drawn instance is coloured by, in an evaluation's legend (a white box with a
magenta outline: a box match whose mask is a false positive)."""


def legend_entries(codes: Sequence[Code]) -> list[LegendEntry]:
    """The legend of ``codes`` and the class colours: the codes (after the match codes, what the box,
    outline and fill each show: ``CODE_PARTS``), then each category's heading and classes."""
    rows: list[LegendEntry] = [(c.value, c.color or (200, 200, 200)) for c in codes]
    if {Code.TP, Code.FP, Code.FN} & set(codes):  # a box and its outline are coded apart
        rows += [(n, None) for n in CODE_PARTS]
    for cat in CATEGORIES:
        rows.append((cat.value.upper().replace("_", " "), None))
        rows += [(n, COLORS[cat][i]) for i, n in enumerate(CLASSES[cat])]
    return rows


def legend_rows(codes: Sequence[Code]) -> int:
    """Rows of the legend of ``codes`` (``legend_entries``)."""
    return len(legend_entries(codes))


def legend_marks(
    rows: Sequence[LegendEntry], x0: float = 0.0, scale: float = 1.0, swatch_x: float = LEGEND_SWATCH_X
) -> LegendMarks:
    """``rows`` as marks, a row every ``10 * scale`` units from y = 0; names centred on x = ``x0``
    (Rerun centres labels on their point), swatches ``swatch_x * scale`` to the right (half size
    ``LEGEND_SWATCH_HALF * scale``). Labels keep their screen size: ``scale`` fits the rows to the
    view's zoom, and ``swatch_x`` clears the longest name at that zoom."""
    ys = np.arange(len(rows), dtype=np.float32) * 10 * scale
    sw = [(y, c) for y, (_, c) in zip(ys, rows, strict=True) if c is not None]
    return LegendMarks(
        np.array([(x0 + swatch_x * scale, y) for y, _ in sw], np.float32).reshape(-1, 2),
        [c for _, c in sw],
        np.stack(
            [np.full_like(ys, x0), ys - LEGEND_LABEL_DROP * scale], 1
        ),  # a label is drawn below its point
        [n for n, _ in rows],
    )


def log_legend(rec: rr.RecordingStream, codes: Sequence[Code]) -> None:
    """A static legend of ``codes`` and the class colours at ``/legend`` (``legend_marks``)."""
    m = legend_marks(legend_entries(codes))
    boxes, colors, radii = swatch_boxes(m)
    rec.log(
        LEGEND,
        rr.Boxes2D(array=boxes, array_format=rr.Box2DFormat.XYWH, colors=colors, radii=radii),
        rr.Points2D(
            m.name_points, labels=m.names, colors=[LABEL_TEXT] * len(m.names), radii=0.01, show_labels=True
        ),
        static=True,
    )


def legend_view(rows: int) -> rrb.Spatial2DView:
    """A view of the ``/legend`` of ``rows`` rows."""
    return rrb.Spatial2DView(
        name="legend",
        origin=f"/{LEGEND}",
        visual_bounds=rrb.VisualBounds2D(x_range=[-30, LEGEND_SWATCH_X + 8], y_range=[-10, rows * 10]),
    )
