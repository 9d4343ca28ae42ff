"""The audit recording (``momaviz audit --rrd``): one frame per candidate in rank order, opening on
rank 1. Beside each other, the candidate's category annotated (every instance quiet, the suspect
one drawn apart in the problem colour with a label naming the kind) and the model's confident
detections (the one the candidate rests on drawn apart too); the panel says in words why. Takes
computed data only (the audit document, the loaded splits, the predictions)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

import rerun.blueprint as rrb
from pycocotools import mask as mask_utils

from ..analysis.audit import CONFIDENT, AuditDoc, Candidate, Kind
from ..data.dataset import ImageRecord, SplitData
from ..data.taxonomy import CLASSES, Category, Split
from ..predictions.detections import Result, rle_for_pycocotools
from ..predictions.store import Predictions
from ..report.text import why
from ..scoring.matching import result_box_xywh
from .frames import Frame, read_image
from .layout import (
    Drawn,
    ImageGrid,
    drawn_from_instance,
    image_bounds,
    image_md,
    image_view,
    images_tab,
    make_layer,
)
from .matched import save_matched
from .save import PANELS, Destination, new_recording
from .style import TABLES, Code, layer_contents

GT, PRED = "audit/gt", "audit/pred"
AUDIT_GRID = ImageGrid(views=2, columns=2, shares=(4, 1))
AUDIT_CODES = (Code.SUSPECT, Code.PLAIN)


def audit_blueprint(bounds: rrb.VisualBounds2D | None = None) -> rrb.Blueprint:
    """Tabs: the candidates (annotations | model, both framed by ``bounds``, the panel and the legend
    beside) and the list."""
    views = [
        image_view("annotations", layer_contents(GT), bounds),
        image_view("model", layer_contents(PRED), bounds),
    ]
    cand = images_tab(views, AUDIT_GRID, AUDIT_CODES, "Candidates", info="why", row_shares=[2, 1])
    return rrb.Blueprint(rrb.Tabs(cand, rrb.TextDocumentView(origin=f"/{TABLES}", name="List")), *PANELS)


def _label(c: Candidate) -> str:
    """Short enough to stay on a line or two: rank, kind, class (and the suggested one)."""
    join = "+" if c.kind == Kind.MISSING_TWIN else ">"  # a twin to add, or the class to take
    what = f"{c.class_name}{join}{c.suggested_class}" if c.suggested_class else c.class_name
    return f"#{c.rank} {c.kind}: {what}"


def _evidence(c: Candidate, dets: Sequence[Result]) -> int | None:
    """The detection the candidate rests on: the one at its suggested box, or for a wrong class
    the suggested class's best overlapping the annotation."""
    if c.kind not in (Kind.MISSING, Kind.WRONG_CLASS, Kind.BAD_LOCATION) or not dets:
        return None
    ref = c.suggested_bbox or c.bbox
    ious = mask_utils.iou([list(result_box_xywh(d)) for d in dets], [ref], [0]).ravel()
    best = max(range(len(dets)), key=lambda i: ious[i], default=None)
    return best if best is not None and ious[best] > 0 else None


def _drawn(
    c: Candidate, img: ImageRecord, cat: Category, dets: Sequence[Result]
) -> tuple[list[Drawn], list[Drawn]]:
    """(annotations, model) of one candidate's image and category."""
    gt = []
    for g in img.of(cat):
        suspect = c.annotation_id == g.id
        code = Code.SUSPECT if suspect else Code.PLAIN
        gt.append(
            drawn_from_instance(cat, g, img.width, img.height, code, code, _label(c) if suspect else None)
        )
    hit = _evidence(c, dets)
    pred = []
    for i, d in enumerate(dets):
        x, y, w, h = result_box_xywh(d)
        code = Code.SUSPECT if i == hit else Code.PLAIN
        shape = rle_for_pycocotools(d.segmentation) if d.segmentation is not None else None
        shown = None
        if i == hit:
            shown = (
                _label(c)
                if c.kind == Kind.MISSING
                else f"model: {CLASSES[cat][d.category_id - 1]} {d.score:.2f}"
            )
        pred.append(
            Drawn(
                d.category_id - 1, (x, y, x + w, y + h), shape, code, code, f"{d.score:.2f}", shown, d.score
            )
        )
    return gt, pred


def record_audit(
    out: str | Path | Destination,
    doc: AuditDoc,
    datas: Mapping[Split, SplitData],
    preds: Predictions,
    list_md: str,
    top: int = 200,
    progress: Callable[[int], object] | None = None,
    tab: str | None = None,
) -> int:
    """The candidates of ``doc`` (the first ``top``) as frames in rank order, the viewer opening on
    rank 1; the list (``list_md``) in its own tab. Returns the frames logged."""
    cands = doc.candidates[:top]
    by_id = {s: d.by_id() for s, d in datas.items()}
    rec = new_recording("audit", f"{doc.source.dataset}|{doc.source.model}|{top}")

    def frame(job: tuple[int, Candidate]) -> Frame:
        k, c = job
        s, cat = Split(c.split), Category(c.category)
        img = by_id[s][c.image_id]
        dets = [d for d in preds.get(s, cat) or [] if int(d.image_id) == img.id and d.score >= CONFIDENT]
        gt, pred = _drawn(c, img, cat, dets)
        scale = AUDIT_GRID.scale(img.width, img.height)
        layers = [make_layer(GT, cat, img.width, img.height, gt, scale=scale),
                  make_layer(PRED, cat, img.width, img.height, pred, scale=scale)]  # fmt: skip
        md = (f"**#{c.rank} of {len(doc.candidates)}**: {c.kind} (score {c.score:.3f}), {cat.value}"
              f" (back in time: the next)\n\n{why(c)}.\n\n")  # fmt: skip
        return Frame(read_image(datas[s], img), md + image_md(s, img), layers)

    sizes = (
        (by_id[Split(c.split)][c.image_id].width, by_id[Split(c.split)][c.image_id].height) for c in cands
    )
    return save_matched(out, rec, audit_blueprint(image_bounds(sizes)), AUDIT_CODES, [], list_md, cands, frame,
                        progress, tab, opens_on_first=True)  # fmt: skip
