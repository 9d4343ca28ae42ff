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
from .layout import Drawn, ImageGrid, drawn_from_instance, image_bounds, image_md, image_view, make_layer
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


def _findings_md(findings: Sequence[Finding]) -> str:
    """The Findings tab: every finding, a row each."""
    rows = "\n".join(
        f"| {f.split.display} | {f.severity.value} | {f.kind.value} | `{f.file}` | {f.message} |"
        for f in findings
    )
    if not rows:
        return "# Findings\n\nNo problems found."
    return ("# Findings\n\nAnnotations with a finding are drawn in magenta (heavier outline and box) on their image, "
            "with the finding as their label; those that cannot be drawn (no geometry, an image not in the file) are "
            f"only listed here.\n\n| split | severity | kind | file | finding |\n|---|---|---|---|---|\n{rows}")  # fmt: skip


def _ordered(
    datas: Sequence[SplitData], limit: int | None, findings: Sequence[Finding] | None
) -> tuple[list[tuple[Split, SplitData, ImageRecord]], dict[tuple[str, int], list[Finding]]]:
    """The first ``limit`` images of each split by what they have to show, most first (their
    findings where there are ``findings``, else their instances; ties in file order), and each
    image's findings by (split, image id)."""
    by_img: dict[tuple[str, int], list[Finding]] = {}
    for f in findings or []:
        by_img.setdefault((f.split.value, f.image_id), []).append(f)
    jobs = [(d.split, d, img) for d in datas for img in d.images[:limit]]

    def to_see(j: tuple[Split, SplitData, ImageRecord]) -> int:
        s, _, img = j
        return (
            len(by_img.get((s.value, img.id), []))
            if findings is not None
            else sum(len(img.of(c)) for c in CATEGORIES)
        )

    return sorted(jobs, key=lambda j: -to_see(j)), by_img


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


def view_blueprint(check: bool, counts: Grid, bounds: rrb.VisualBounds2D | None = None) -> rrb.Blueprint:
    """Tabs: the annotations (a view per category, framed by ``bounds``, the image panel and the
    class colours' legend beside, with ``check`` the problem style's too), the instance counts with
    the class colours' legend (logged with the bars: one entity), and with ``check`` the findings."""
    views = [image_view(c.value, layer_contents(gt_path(c)), bounds) for c in CATEGORIES]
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
    """Spot-check recording of the loaded splits' images (the first ``limit`` of each) with all
    three annotation layers; returns images logged.

    ``findings`` (from ``check``, whose loaded splits these are) are drawn on the images they concern
    and listed in ``/findings``. The images are ordered by what there is to see, most first: their
    instances, or with ``findings`` their findings (ties in file order); the viewer opens on the
    first, and each image's panel says its place in that order."""
    if not datas:
        raise UsageError("view: no split to record")
    root, splits = datas[0].root, [d.split for d in datas]
    rec = new_recording(
        "view", f"{root.resolve()}|{','.join(s.value for s in splits)}|{limit}|{findings is not None}"
    )
    counts = count_grid(COUNTS, instance_counts(datas))
    jobs, by_img = _ordered(datas, limit, findings)
    what = "findings" if findings is not None else "instances"
    n = 0

    def fill(rec: rr.RecordingStream, frames: Frames) -> None:
        nonlocal n
        log_contexts(rec)
        log_legend(rec, VIEW_CODES if findings is not None else ())
        log_grid(rec, counts)
        if findings is not None:
            rec.log(
                FINDINGS,
                rr.TextDocument(_findings_md(findings), media_type=rr.MediaType.MARKDOWN),
                static=True,
            )

        def frame(job: tuple[int, tuple[Split, SplitData, ImageRecord]]) -> Frame:
            k, (s, data, img) = job
            fs = by_img.get((s.value, img.id), [])
            check, scale = findings is not None, IMAGE_GRID.scale(img.width, img.height)
            layers = [
                make_layer(gt_path(c), c, img.width, img.height, drawn_annotations(c, img, fs), check, scale)
                for c in CATEGORIES
            ]
            extra = "\n".join(f"- **{f.kind.value}**: {f.message}" for f in fs)
            rank = f"**#{k + 1} of {len(jobs)}** by {what}, most first (back in time: the next)\n\n"
            return Frame(read_image(data, img), rank + image_md(s, img, extra), layers)

        n = log_frames(
            frames, map(frame, enumerate(jobs)), painters.workers_for(len(jobs)), progress, len(jobs)
        )

    bounds = image_bounds((img.width, img.height) for _, _, img in jobs)
    save(Destination.of(out), rec, view_blueprint(findings is not None, counts, bounds), fill, tab)
    return n
