"""The spot-check recording of a dataset (``momaviz view``)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from ..data.dataset import ImageRecord, SplitData
from ..data.findings import Finding
from ..data.taxonomy import CATEGORIES, CLASSES, Category, Split
from ..errors import UsageError
from . import painters
from .frames import Frame, Frames, log_frames, read_image
from .layout import Drawn, ImageGrid, drawn_from_instance, image_md, make_layer
from .legend import legend_rows, legend_view, log_legend
from .plots import Grid, count_grid, log_grid
from .save import PANELS, Destination, new_recording, save
from .style import FINDINGS, INFO, Code, gt_path, layer_contents, log_contexts


def drawn_annotations(c: Category, img: ImageRecord, fs: Sequence[Finding]) -> list[Drawn]:
    """``img``'s annotations of ``c`` in class colours; those with a ``check`` finding in the problem
    style (magenta, heavier), labelled with the finding's kind (a sentence would wrap down a narrow
    box; the image panel beside lists each finding's text)."""
    said: dict[int, str] = {}
    for f in fs:
        if f.category is c and f.annotation_id is not None:
            said.setdefault(f.annotation_id, f.kind.value)
    out = []
    for inst in img.of(c):
        kind = said.get(inst.id)
        code = Code.PLAIN if kind is None else Code.PROBLEM
        out.append(drawn_from_instance(c, inst, img.width, img.height, code, code, kind))
    return out


VIEW_CODES = (Code.PROBLEM,)
COUNTS = "counts"


def instance_counts(datas: Sequence[SplitData]) -> dict[Split, dict[Category, list[int]]]:
    """Non-crowd instances per class, per split and category (class order of the taxonomy)."""
    out: dict[Split, dict[Category, list[int]]] = {}
    for d in datas:
        out[d.split] = {}
        for c in CATEGORIES:
            n = np.zeros(len(CLASSES[c]), np.int64)
            for img in d.images:
                for i in img.of(c):
                    if not i.iscrowd and 0 <= i.class_id < len(n):
                        n[i.class_id] += 1
            out[d.split][c] = n.tolist()
    return out


IMAGE_GRID = ImageGrid(views=len(CATEGORIES) + 1, columns=2, shares=(1, 0))  # the panel: a fourth view


def view_blueprint(check: bool, counts: Grid) -> rrb.Blueprint:
    """Tabs: the annotations (a view per category, the image panel and the class colours' legend
    beside, with ``check`` the problem style's too), the instance counts with the class colours'
    legend (logged with the bars: one entity), and with ``check`` the findings."""
    views = [
        rrb.Spatial2DView(name=c.value, origin="/", contents=layer_contents(gt_path(c))) for c in CATEGORIES
    ]
    info = rrb.TextDocumentView(origin=f"/{INFO}", name="image")
    # the class colours beside the images (one colour stands for a class in each category), and
    # with --check the problem style
    side = rrb.Horizontal(info, legend_view(legend_rows(VIEW_CODES if check else ())))
    tabs: list = [
        rrb.Grid(*views, side, grid_columns=IMAGE_GRID.columns, name="Annotations"),
        counts.view("Instances per class"),
    ]
    if check:
        tabs.append(rrb.TextDocumentView(origin=f"/{FINDINGS}", name="Findings"))
    return rrb.Blueprint(rrb.Tabs(*tabs), *PANELS)


def record_view(
    out: str | Path | Destination,
    datas: Sequence[SplitData],
    limit: int | None = None,
    findings: Sequence | None = None,
    progress: Callable[[int], object] | None = None,
    tab: str | None = None,
) -> int:
    """Spot-check recording of the loaded splits' images with all three annotation layers; returns
    images logged.

    ``findings`` (from ``check``, whose loaded splits these are) are drawn on the images they concern
    and listed in ``/findings``."""
    if not datas:
        raise UsageError("view: no split to record")
    root, splits = datas[0].root, [d.split for d in datas]
    rec = new_recording(
        "view", f"{root.resolve()}|{','.join(s.value for s in splits)}|{limit}|{findings is not None}"
    )
    counts = count_grid(COUNTS, instance_counts(datas))
    n = 0

    def fill(rec: rr.RecordingStream, frames: Frames) -> None:
        nonlocal n
        log_contexts(rec)
        log_legend(rec, VIEW_CODES if findings is not None else ())
        log_grid(rec, counts)
        by_img: dict[tuple[str, int], list] = {}
        for f in findings or []:
            by_img.setdefault((f.split.value, f.image_id), []).append(f)
        if findings is not None:
            rows = "\n".join(
                f"| {f.split.display} | {f.severity.value} | {f.kind.value} | `{f.file}` | {f.message} |"
                for f in findings
            )
            md = "# Findings\n\n" + (
                "Annotations with a finding are drawn in magenta (heavier outline and box) on their image, with the finding as "
                "their label; those that cannot be drawn (no geometry, an image not in the file) are "
                f"only listed here.\n\n| split | severity | kind | file | finding |\n|---|---|---|---|---|\n{rows}"
                if rows
                else "No problems found."
            )
            rec.log(FINDINGS, rr.TextDocument(md, media_type=rr.MediaType.MARKDOWN), static=True)
        jobs = [(s, data, img) for s, data in zip(splits, datas, strict=True) for img in data.images[:limit]]

        def frame(job: tuple[Split, SplitData, ImageRecord]) -> Frame:
            s, data, img = job
            fs = by_img.get((s.value, img.id), [])
            check, scale = findings is not None, IMAGE_GRID.scale(img.width, img.height)
            layers = [
                make_layer(gt_path(c), c, img.width, img.height, drawn_annotations(c, img, fs), check, scale)
                for c in CATEGORIES
            ]
            extra = "\n".join(f"- **{f.kind.value}**: {f.message}" for f in fs)
            return Frame(read_image(data, img), image_md(s, img, extra), layers)

        n = log_frames(frames, map(frame, jobs), painters.workers_for(len(jobs)), progress)

    save(Destination.of(out), rec, view_blueprint(findings is not None, counts), fill, tab)
    return n
