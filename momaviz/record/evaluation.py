"""The evaluation recording (``momaviz eval --rrd``): ground truth | predictions per category with
TP / FP / FN at the operating point, PR curves and tables. Takes computed data only."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

import rerun.blueprint as rrb

from ..data.dataset import ImageRecord
from ..data.taxonomy import CATEGORIES, CLASSES, Category
from ..predictions.detections import rle_for_pycocotools
from ..scoring.matching import ImageMatch, SplitMatches, image_errors
from ..scoring.protocol import IOU_TYPES
from ..scoring.results import ResultsDoc
from ..training.curves import curves_from_doc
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
from .plots import MODEL_COLORS, Grid, loss_grid, pr_grid
from .save import PANELS, Destination, new_recording
from .style import TABLES, Code, class_name, gt_path, layer_contents, pred_path

IMAGE_GRID = ImageGrid(views=2 * len(CATEGORIES), columns=2, shares=(4, 1))


def eval_blueprint(
    box: Grid, mask: Grid, loss: Grid | None = None, bounds: rrb.VisualBounds2D | None = None
) -> rrb.Blueprint:
    """Tabs: ground truth | predictions per category (a 3 x 2 grid, every view framed by ``bounds``)
    with the image panel and the legend beside, the PR curves (``box``, ``mask``), the tables and,
    with ``loss``, the loss curves."""
    views = [
        image_view(f"{c.value}: {side}", layer_contents(path(c)), bounds)
        for c in CATEGORIES
        for side, path in (("ground truth", gt_path), ("predictions", pred_path))
    ]
    det = images_tab(views, IMAGE_GRID, EVAL_CODES, "Detections", row_shares=[1, 1])
    return rrb.Blueprint(
        rrb.Tabs(
            det,
            box.view("PR curves (box)"),
            mask.view("PR curves (mask)"),
            rrb.TextDocumentView(origin=f"/{TABLES}", name="Tables"),
            *([loss.view("Training: loss per epoch")] if loss is not None else []),
        ),
        *PANELS,
    )


def _code(ok: bool, miss: Code) -> Code:
    return Code.TP if ok else miss


def drawn_ground_truth(img: ImageRecord, c: Category, m: ImageMatch) -> list[Drawn]:
    """``img``'s ground truth of ``c`` coded by ``m``: matched white, missed black (crowd plain); the
    mask outline follows the mask match (the box match when the predictions have no masks)."""
    gm_mask = m.gt_matched_mask if m.gt_matched_mask is not None else m.gt_matched
    out = []
    for g, ok_box, ok_mask in zip(img.of(c), m.gt_matched, gm_mask, strict=True):
        if g.iscrowd:
            out.append(drawn_from_instance(c, g, img.width, img.height))
            continue
        # the miss named, as a false positive is (a miss under mask IoU only: the black outline, no label)
        shown = None if ok_box else f"FN {class_name(c, g.class_id)}"
        out.append(
            drawn_from_instance(
                c,
                g,
                img.width,
                img.height,
                _code(bool(ok_box), Code.FN),
                _code(bool(ok_mask), Code.FN),
                shown,
            )
        )
    return out


def _det_code(tp: bool, ignored: bool) -> Code:
    return Code.TP if tp else Code.PLAIN if ignored else Code.FP


IGNORED = "ignored (on a crowd region, or past the 100 best of its class: COCO does not count it)"


def drawn_predictions(img: ImageRecord, c: Category, m: ImageMatch) -> list[Drawn]:
    """The kept detections coded by ``m``: TP white, FP magenta, box and mask each by its own match;
    one COCO ignores (a crowd region's, or past the 100 best) plain in its class colour. The score
    is in every one's details and drawn only on false positives."""
    tp_box, ign_box, _ = m.outcome("bbox")
    tp_mask, ign_mask, _ = m.outcome("segm")
    out = []
    for r, box, tb, ib, tm, im in zip(m.detections, m.det_boxes_xywh, tp_box, ign_box, tp_mask, ign_mask,
                                      strict=True):  # fmt: skip
        shape = rle_for_pycocotools(r.segmentation) if r.segmentation is not None else None
        bc, mc = _det_code(bool(tb), bool(ib)), _det_code(bool(tm), bool(im))
        x, y, w, h = (float(v) for v in box)
        detail = f"{r.score:.2f}" + ("" if tm or im else " (mask FP)")  # the class: from the context
        if ib:
            detail += f" {IGNORED}"
        fp = not tb and not ib
        # what was predicted, named: the box's colour says it only to who knows the palette
        shown = f"FP {CLASSES[c][r.category_id - 1]} {r.score:.2f}" if fp else None
        out.append(Drawn(r.category_id - 1, (x, y, x + w, y + h), shape, bc, mc, detail, shown, r.score))
    return out


def image_summary(sm: SplitMatches, img: ImageRecord) -> str:
    """The per-image panel's table: what went wrong on this image, per category and IoU type."""
    rows = []
    for c in CATEGORIES:
        m = sm.matches[(img.id, c)]
        cells = [str(sum(not g.iscrowd for g in img.of(c)))]
        for t in IOU_TYPES:
            tp, fp, fn = m.errors(t)
            cells.append(f"{tp}/{fp}/{fn}" if t == "bbox" or m.det_tp_mask is not None else "-")
        rows.append(f"| {c.value} | " + " | ".join(cells) + " |")
    errs = image_errors(sm, img, CATEGORIES)
    return (
        f"\n**{errs} error{'s' if errs != 1 else ''}** (FP + FN, box IoU 0.5, all categories)\n\n"
        "| | GT | box | mask |\n|---|---|---|---|\n" + "\n".join(rows) + "\n\nbox, mask: TP/FP/FN"
    )


EVAL_CODES = (Code.TP, Code.FP, Code.FN)


def record_evaluation(
    out: str | Path | Destination,
    doc: ResultsDoc,
    matches: Sequence[SplitMatches],
    tables_md: str,
    limit: int,
    progress: Callable[[int], object] | None = None,
    tab: str | None = None,
    ranked: bool = False,
    opens_on_first: bool = False,
    first_note: str = "",
) -> int:
    """Evaluation recording: GT | predictions per category coded by ``matches`` (the images in the
    order given), the PR curves of ``doc`` and ``tables_md``; returns the images logged. ``ranked``:
    the order is a ranking (worst first): the viewer opens on its first image (``log_frames``), as
    it does with ``opens_on_first`` for an order that is not one; ``first_note``: markdown that
    heads the first image's info panel (why the recording opens there)."""
    root = Path(matches[0].data.root) if matches else Path(".")
    splits = [m.split for m in matches]
    rec = new_recording("eval", f"{root.resolve()}|{doc.model.name}|{limit}")
    curves = curves_from_doc(doc)
    box, mask = (pr_grid(doc, t, splits) for t in ("bbox", "segm"))
    loss = loss_grid(curves, MODEL_COLORS) if curves else None
    jobs = [(sm, img) for sm in matches for img in sm.images]

    def frame(job: tuple[int, tuple[SplitMatches, ImageRecord]]) -> Frame:
        k, (sm, img) = job
        rank = f"**#{k + 1} of {len(jobs)}** by errors (back in time: the next)\n\n" if ranked else ""
        rank = first_note + rank if k == 0 else rank
        layers = []
        scale = IMAGE_GRID.scale(img.width, img.height)
        for c in CATEGORIES:
            m = sm.matches[(img.id, c)]
            gt, pred = drawn_ground_truth(img, c, m), drawn_predictions(img, c, m)
            layers.append(make_layer(gt_path(c), c, img.width, img.height, gt, scale=scale))
            layers.append(make_layer(pred_path(c), c, img.width, img.height, pred, scale=scale))
        return Frame(read_image(sm.data, img), rank + image_md(sm.split, img, image_summary(sm, img)), layers)

    grids = [g for g in (box, mask, loss) if g is not None]
    bp = eval_blueprint(box, mask, loss, image_bounds((img.width, img.height) for _, img in jobs))
    return save_matched(out, rec, bp, EVAL_CODES, grids, tables_md, jobs, frame, progress, tab,
                        ranked or opens_on_first)  # fmt: skip
