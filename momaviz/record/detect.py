"""The detection recording (``momaviz detect``): a user's own images or video, no ground truth, with
the detections of every head and each object's grasp menu."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

from ..analysis.document import MenuObject
from ..data.taxonomy import CATEGORIES, Category
from ..inference.detect import FrameDetections
from ..predictions.detections import Result, rle_for_pycocotools
from .analysis import menu_detail, menu_label, menus_md
from .frames import Frame, Frames, log_frames
from .layout import Drawn, ImageGrid, make_layer
from .legend import legend_rows, legend_view, log_legend
from .save import PANELS, Destination, new_recording, save
from .style import INFO, layer_contents, log_contexts, pred_path

LEGEND_ROWS = legend_rows(())
IMAGE_GRID = ImageGrid(views=len(CATEGORIES) + 1, columns=2, shares=(1, 0))  # the menus: a fourth view


def detect_blueprint() -> rrb.Blueprint:
    views = [
        rrb.Spatial2DView(
            name="objects and grasp menus" if c is Category.OBJECTS else c.value,
            origin="/",
            contents=layer_contents(pred_path(c)),
        )
        for c in CATEGORIES
    ]
    side = rrb.Horizontal(
        rrb.TextDocumentView(origin=f"/{INFO}", name="grasp menus"), legend_view(LEGEND_ROWS)
    )
    return rrb.Blueprint(rrb.Grid(*views, side, grid_columns=IMAGE_GRID.columns), *PANELS)


def _drawn(r: Result, menu: MenuObject | None, k: int = 0) -> Drawn:
    """A detection ready to draw: an object with its menu, ``k``-th in the menu list, is labelled
    ``#k class score`` with the menu in its details (shown when selected); anything else has its
    score there."""
    x, y, bw, bh = r.bbox or (0.0, 0.0, 0.0, 0.0)
    shape = rle_for_pycocotools(r.segmentation) if r.segmentation is not None else None
    box = (x, y, x + bw, y + bh)
    if menu is None:
        return Drawn(r.category_id - 1, box, shape, detail=f"{r.score:.2f}", rank=r.score)
    return Drawn(
        r.category_id - 1,
        box,
        shape,
        detail=menu_detail(menu),
        shown=f"#{k} {menu_label(menu)}",
        rank=r.score,
    )


def menus_markdown(fd: FrameDetections) -> str:
    counts = " | ".join(f"{c.value}: {len(fd.results.get(c, []))}" for c in CATEGORIES)
    head = [f"`{fd.frame.name}` ({fd.frame.rgb.shape[1]}x{fd.frame.rgb.shape[0]})", "", counts, ""]
    return "\n".join(head) + "\n" + menus_md(fd.menus)


def record_detections(
    out: str | Path | Destination,
    frames: Iterable[FrameDetections],
    key: str,
    progress: Callable[[int], object] | None = None,
) -> int:
    """Recording of ``frames`` (consumed as they come: a video need not fit in memory); objects are
    labelled ``class score`` with their grasp menus in the panel and in their details, grasp types
    and task regions with their scores in theirs.
    ``key`` fixes the recording id. Returns the frames logged."""
    rec = new_recording("detect", key)
    n = 0

    def frame(fd: FrameDetections) -> Frame:
        h, w = fd.frame.rgb.shape[:2]
        objs = [r for r in fd.results.get(Category.OBJECTS, []) if r.segmentation is not None]
        menus = {id(r): (m, k) for k, (r, m) in enumerate(zip(objs, fd.menus, strict=True), 1)}
        scale = IMAGE_GRID.scale(w, h)
        layers = [
            make_layer(
                pred_path(c), c, w, h,
                [_drawn(r, *menus.get(id(r), (None, 0))) for r in fd.results.get(c, [])],
                labelled=c is Category.OBJECTS, scale=scale,
            )
            for c in CATEGORIES
        ]  # fmt: skip
        return Frame(fd.frame.encoded, menus_markdown(fd), layers)

    def fill(rec: rr.RecordingStream, rows: Frames) -> None:
        nonlocal n
        log_contexts(rec)
        log_legend(rec, ())
        n = log_frames(rows, map(frame, frames), 0, progress)  # a stream: painted in line

    save(Destination.of(out), rec, detect_blueprint(), fill)
    return n
