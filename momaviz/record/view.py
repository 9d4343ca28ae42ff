"""The spot-check recording of a dataset (``momaviz view``)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

from ..dataset import Instance, load_split
from ..taxonomy import CATEGORIES, Category, Split
from ..validate import Finding
from .common import (
    _PANELS,
    FINDINGS,
    INFO,
    PROBLEM_COLOR,
    _save,
    gt_path,
    log_contexts,
    log_image,
    log_instances,
    new_recording,
)


def log_problems(
    rec: rr.RecordingStream, c: Category, instances: Sequence[Instance], fs: Sequence[Finding]
) -> None:
    """The annotations of one image and category that have findings, in the problem style (magenta
    outline and box, the finding's kind as the label: a long sentence would wrap down a narrow box;
    the image panel beside lists each finding's text); ones without geometry are only listed."""
    said: dict[int, str] = {}
    for f in fs:
        if f.category is c and f.annotation_id is not None:
            said.setdefault(f.annotation_id, f.kind.value)  # the text is in the image panel beside
    bad = [i for i in instances if i.id in said and (i.polygons or i.bbox_xywh != (0.0, 0.0, 0.0, 0.0))]
    log_instances(
        rec, f"{c.value}/check", c, bad, labels=[said[i.id] for i in bad], colors=[PROBLEM_COLOR] * len(bad)
    )


def view_blueprint(check: bool) -> rrb.Blueprint:
    views = [
        rrb.Spatial2DView(name=c.value, origin="/", contents=["/image", f"/{c.value}/**"]) for c in CATEGORIES
    ]
    tabs: list = [
        rrb.Grid(
            *views, rrb.TextDocumentView(origin=f"/{INFO}", name="image"), grid_columns=2, name="Annotations"
        )
    ]
    if check:
        tabs.append(rrb.TextDocumentView(origin=f"/{FINDINGS}", name="Findings"))
    return rrb.Blueprint(rrb.Tabs(*tabs), *_PANELS)


def record_view(
    out: str | Path,
    root: str | Path,
    splits: Sequence[Split],
    limit: int | None = None,
    findings: Sequence | None = None,
    progress: Callable[[int], None] | None = None,
) -> int:
    """Spot-check recording of the splits' images with all three annotation layers; returns images logged.

    ``findings`` (from ``check``) are drawn on the images they concern and listed in ``/findings``."""
    root = Path(root)
    datas = [load_split(root, s, strict=findings is None) for s in splits]
    rec = new_recording(
        "view", f"{root.resolve()}|{','.join(s.value for s in splits)}|{limit}|{findings is not None}"
    )
    n = 0

    def fill(rec: rr.RecordingStream) -> None:
        nonlocal n
        log_contexts(rec)
        by_img: dict[tuple[str, int], list] = {}
        for f in findings or []:
            by_img.setdefault((f.split.value, f.image_id), []).append(f)
        if findings is not None:
            rows = "\n".join(
                f"| {f.split.display} | {f.severity.value} | {f.kind.value} | `{f.file}` | {f.message} |"
                for f in findings
            )
            md = "# Findings\n\n" + (
                "Annotations with a finding are drawn in magenta on their image, with the finding as "
                "their label; those that cannot be drawn (no geometry, an image not in the file) are "
                f"only listed here.\n\n| split | severity | kind | file | finding |\n|---|---|---|---|---|\n{rows}"
                if rows
                else "No problems found."
            )
            rec.log(FINDINGS, rr.TextDocument(md, media_type=rr.MediaType.MARKDOWN), static=True)
        for s, data in zip(splits, datas, strict=True):
            for img in data.images[:limit]:
                fs = by_img.get((s.value, img.id), [])
                extra = "\n".join(f"- **{f.kind.value}**: {f.message}" for f in fs)
                log_image(rec, n, s, data, img, extra)
                for c in CATEGORIES:
                    log_instances(rec, gt_path(c), c, img.of(c))
                    if findings is not None:
                        log_problems(rec, c, img.of(c), fs)
                n += 1
                if progress:
                    progress(1)

    _save(Path(out), rec, view_blueprint(findings is not None), fill)
    return n
