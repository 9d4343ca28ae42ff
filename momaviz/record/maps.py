"""The semantic evaluation recording (``momaviz eval --checkpoint fcn.pt --rrd``): each image with its
ground-truth maps beside the model's predicted maps (one translucent fill per class; overlapping
classes mix), the image's Eq. 3.5 scores, a legend and the tables. Takes computed maps only."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from ..data.dataset import ImageRecord, SplitData
from ..data.taxonomy import COLORS, Category, Split
from . import fills
from .frames import Frames, read_image
from .layout import image_bounds, image_md, image_view
from .legend import legend_rows, legend_view, log_legend
from .save import PANELS, Destination, new_recording, save
from .style import INFO, TABLES, fill_path

GT_MAPS = "maps/gt"
PRED_MAPS = "maps/pred"


@dataclass(frozen=True, eq=False)
class MapFrame:
    """One image's maps: ``gt`` and ``pred`` (C, H, W) bool, and its scores (``semantic.image_scores``)."""

    split: Split
    data: SplitData
    image: ImageRecord
    gt: np.ndarray
    pred: np.ndarray
    scores: dict[str, float]


def maps_png(category: Category, maps: np.ndarray) -> bytes:
    """The fill PNG of (C, H, W) maps: one stamp per class with pixels, in its class colour."""
    scale = fills.scale_for(maps.shape[2], maps.shape[1])
    step = round(1 / scale)
    cw, ch = fills.canvas_size(maps.shape[2], maps.shape[1], scale)
    stamps = [
        fills.Stamp(m[::step, ::step][:ch, :cw], 0, 0, COLORS[category][c], COLORS[category][c])
        for c, m in enumerate(maps)
        if m.any()
    ]
    return fills.paint(maps.shape[2], maps.shape[1], stamps, scale)


def record_semantic(
    out: str | Path | Destination,
    name: str,
    category: Category,
    frames: Sequence[MapFrame],
    tables_md: str,
    progress: Callable[[int], object] | None = None,
) -> int:
    """Ground-truth | predicted maps of ``category`` per image; returns the images logged."""
    rec = new_recording("semantic", f"{name}|{category.value}|{len(frames)}")
    n = 0

    def fill(rec: rr.RecordingStream, rows: Frames) -> None:
        nonlocal n
        log_legend(rec, ())
        rec.log(TABLES, rr.TextDocument(tables_md, media_type=rr.MediaType.MARKDOWN), static=True)
        for f in frames:
            sc = f.scores
            md = (
                f"\n{category.value}: mIoU (Eq. 3.5) {sc['eq35']:.3f}, with background {sc['eq35_bg']:.3f}, "
                f"present classes {sc['present']:.3f} (+ background {sc['present_bg']:.3f}), pixel accuracy "
                f"{sc['pixel_accuracy']:.3f}"
            )
            rows.image(n, read_image(f.data, f.image), image_md(f.split, f.image, md))
            rows.fill_scale(n, fills.scale_for(f.image.width, f.image.height))
            for path, maps in ((GT_MAPS, f.gt), (PRED_MAPS, f.pred)):
                rows.blob(n, fill_path(path), maps_png(category, maps))
            rows.next_frame()
            n += 1
            if progress:
                progress(1)

    bounds = image_bounds((f.image.width, f.image.height) for f in frames)
    bp = rrb.Blueprint(
        rrb.Tabs(
            rrb.Horizontal(
                image_view(
                    f"{category.value}: ground-truth maps", ["/image", f"/{fill_path(GT_MAPS)}"], bounds
                ),
                image_view(
                    f"{category.value}: {name}'s maps", ["/image", f"/{fill_path(PRED_MAPS)}"], bounds
                ),
                rrb.Vertical(
                    rrb.TextDocumentView(origin=f"/{INFO}", name="image"), legend_view(legend_rows(()))
                ),
                column_shares=[2, 2, 1],
                name="Maps",
            ),  # fmt: skip
            rrb.TextDocumentView(origin=f"/{TABLES}", name="Tables"),
        ),
        *PANELS,
    )
    save(Destination.of(out), rec, bp, fill)
    return n
