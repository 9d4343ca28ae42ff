"""The detection recording (``momaviz detect``): a user's own images or video, no ground truth, with
the detections of every head and each object's grasp menu."""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterable
from dataclasses import replace
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

from ..analysis.document import MenuObject
from ..data.taxonomy import CATEGORIES, Category
from ..inference.detect import FrameDetections
from ..predictions.detections import Result, rle_for_pycocotools
from .analysis import menu_detail, menu_label, menus_md
from .frames import Frame, Frames, log_frames
from .layout import Drawn, ImageGrid, image_bounds, image_view, make_layer
from .legend import legend_rows, legend_view, log_legend
from .save import PANELS, Destination, new_recording, save
from .style import INFO, layer_contents, log_contexts, pred_path

LEGEND_ROWS = legend_rows(())
IMAGE_GRID = ImageGrid(views=len(CATEGORIES) + 1, columns=2, shares=(1, 0))  # the menus: a fourth view


def detect_blueprint(bounds: rrb.VisualBounds2D | None = None) -> rrb.Blueprint:
    """The views of every head (framed by ``bounds``), the grasp menus and the legend beside."""
    views = [
        image_view("objects and grasp menus" if c is Category.OBJECTS else c.value, layer_contents(pred_path(c)),
                   bounds)
        for c in CATEGORIES
    ]  # fmt: skip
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
        short=f"#{k}",  # where the label finds no room: its number, as in the menu list
    )


def menus_markdown(fd: FrameDetections) -> str:
    counts = " | ".join(f"{c.value}: {len(fd.results.get(c, []))}" for c in CATEGORIES)
    head = [f"`{fd.frame.name}` ({fd.frame.rgb.shape[1]}x{fd.frame.rgb.shape[0]})", "", counts, ""]
    return "\n".join(head) + "\n" + menus_md(fd.menus)


RANK_MAX = 200  # photos ranked by their detections: their recording frames are held until all are made


def record_detections(
    out: str | Path | Destination,
    frames: Iterable[FrameDetections],
    key: str,
    progress: Callable[[int], object] | None = None,
    ranked: bool = False,
) -> int:
    """Recording of ``frames``; objects are labelled ``class score`` with their grasp menus in the
    panel and in their details, grasp types and task regions with their scores in theirs.
    ``ranked`` (photos, at most ``RANK_MAX``): the frames are held (drawn, not their pixels) and
    logged by their detections, most first (ties in file order), the viewer opening on the first;
    else they are logged as they come (a video need not fit in memory), framed by the first's size.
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

    it = iter(frames)
    held: list[tuple[int, tuple[int, int], Frame]] = []
    if ranked:  # the detections first (the progress counts them), then the frames in their order
        for fd in it:
            held.append((_count(fd), (fd.frame.rgb.shape[1], fd.frame.rgb.shape[0]), frame(fd)))
            if progress:
                progress(1)
        held.sort(key=lambda h: -h[0])
        items: Iterable[Frame] = (_ranked(f, k, len(held)) for k, (_, _, f) in enumerate(held))
        bounds = image_bounds(size for _, size, _ in held)
    else:
        first = next(it, None)
        items = map(frame, itertools.chain([first] if first is not None else [], it))
        bounds = image_bounds(
            [(first.frame.rgb.shape[1], first.frame.rgb.shape[0])] if first is not None else []
        )

    def fill(rec: rr.RecordingStream, rows: Frames) -> None:
        nonlocal n
        log_contexts(rec)
        log_legend(rec, ())
        n = log_frames(rows, items, 0, None if ranked else progress, len(held) if ranked else None)  # in line

    save(Destination.of(out), rec, detect_blueprint(bounds), fill)
    return n


def _count(fd: FrameDetections) -> int:
    """A frame's detections, all heads."""
    return sum(len(v) for v in fd.results.values())


def _ranked(f: Frame, k: int, n: int) -> Frame:
    return replace(
        f, info_md=f"**#{k + 1} of {n}** by detections, most first (back in time: the next)\n\n{f.info_md}"
    )
