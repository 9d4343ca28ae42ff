"""The comparison recording (``momaviz compare``): ground truth and two or more models side by side on
the same images, each model's PR curves per class on one plot, and the tables with every model's
row. Takes computed data only."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import rerun.blueprint as rrb

from ..data.dataset import ImageRecord
from ..data.taxonomy import CATEGORIES, CLASSES, Category, Split
from ..scoring.matching import ComparedSplit, ImageMatch, disagreements
from ..scoring.results import ResultsDoc
from ..training.curves import curves_from_doc
from .evaluation import EVAL_CODES, drawn_predictions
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
from .plots import MODEL_COLORS, Cell, Grid, ap_text, fill_columns, loss_grid, pr_line, pr_root
from .save import PANELS, Destination, new_recording
from .style import TABLES, Code, class_name, gt_path, layer_contents


def model_root(k: int) -> str:
    return f"model{k}"


def model_path(k: int, c: Category) -> str:
    """Model ``k``'s layer of ``c``: ``model<k>/<category>/pred``."""
    return f"{model_root(k)}/{c.value}/pred"


def image_grid(models: int) -> ImageGrid:
    """The image views of ``compare_blueprint``: ground truth and each model, per category."""
    return ImageGrid(views=(1 + models) * len(CATEGORIES), columns=1 + models, shares=(5, 1))


def compare_blueprint(
    names: Sequence[str],
    pr: dict[str, list[Grid]],
    loss: Grid | None = None,
    bounds: rrb.VisualBounds2D | None = None,
) -> rrb.Blueprint:
    """Tabs: ground truth and each model per category side by side (every view framed by
    ``bounds``) with the image panel and the legend, the PR curves per IoU type (``pr``: a tab per
    category), the tables and, with ``loss``, the loss curves."""
    views = [
        image_view(f"{c.value}: {n}", layer_contents(path), bounds)
        for c in CATEGORIES
        for n, path in [("ground truth", gt_path(c))] + [(n, model_path(k, c)) for k, n in enumerate(names)]
    ]
    grid = image_grid(len(names))
    det = images_tab(views, grid, EVAL_CODES, "Models side by side")
    kind = {"bbox": "box", "segm": "mask"}
    return rrb.Blueprint(
        rrb.Tabs(
            det,
            *(
                rrb.Tabs(
                    *(g.view(c.value) for g, c in zip(grids, CATEGORIES, strict=True)),
                    name=f"PR curves per class ({kind[t]}): one line per model",
                )
                for t, grids in pr.items()
            ),
            rrb.TextDocumentView(origin=f"/{TABLES}", name="Tables"),
            *([loss.view("Training: loss per epoch")] if loss is not None else []),
        ),
        *PANELS,
    )


def compare_pr_grids(docs: Sequence[ResultsDoc], iou_type: str, splits: Sequence[Split]) -> list[Grid]:
    """A grid per category at ``/pr/<iou_type>/<category>``: a cell per split and class, in that
    order, laid out in as many columns as fill the view best (``fill_columns``: one split's 7 classes
    in 4 x 2, not 7 x 1), a line per model in its colour with its name (the first ``KEY_NAME``
    characters) and AP in the cell's key, the models' names and colours as the legend; a cell without curves says why (no ground truth, or not
    evaluated)."""
    grids = []
    legend = tuple((d.model.name, MODEL_COLORS[k % len(MODEL_COLORS)]) for k, d in enumerate(docs))
    for c in CATEGORIES:
        cells = []
        for s in splits:
            for name in CLASSES[c]:
                cell = Cell(0, 0, f"{name} {s.display}")
                for k, doc in enumerate(docs):
                    block = doc.block(s, c, iou_type)  # type: ignore[arg-type]
                    p = None if block is None else block.precision.get(name)
                    if p is None:
                        continue
                    recall = np.array(doc.protocol.recall_thresholds, np.float64)
                    ap = block.ap[name]  # type: ignore[union-attr]
                    text = ap_text(ap)
                    color = MODEL_COLORS[k % len(MODEL_COLORS)]
                    cell.lines.append((f"{doc.model.name} AP {text}", color, *pr_line(recall, np.array(p))))
                    cell.key.append((f"{_short(doc.model.name)} {text}", color))  # whose AP, named
                if not cell.lines:  # say which (the longer note ran into the y ticks at this zoom)
                    evaluated = any(d.block(s, c, iou_type) is not None for d in docs)  # type: ignore[arg-type]
                    cell.note = "no ground truth" if evaluated else "not evaluated"
                cells.append(cell)
        grids.append(fill_columns(f"{pr_root(iou_type)}/{c.value}", cells, legend))
    return grids


def drawn_compared_truth(
    img: ImageRecord, c: Category, ms: Sequence[ImageMatch], names: Sequence[str]
) -> list[Drawn]:
    """``img``'s ground truth of ``c`` as ``eval`` codes it, against every model at once: found by
    all white; missed by any black, labelled with its class and who missed it (``FN cup: oracle-b``,
    or ``FN cup: all``);
    the outline by the mask matches likewise (crowd plain)."""
    out = []
    for j, g in enumerate(img.of(c)):
        if g.iscrowd:
            out.append(drawn_from_instance(c, g, img.width, img.height))
            continue
        missed = [n for n, m in zip(names, ms, strict=True) if not m.gt_matched[j]]
        masks = [m.gt_matched_mask if m.gt_matched_mask is not None else m.gt_matched for m in ms]
        box = Code.FN if missed else Code.TP
        mask = Code.FN if not all(gm[j] for gm in masks) else Code.TP
        who = "all" if len(missed) == len(names) and len(names) > 1 else ", ".join(missed)
        shown = f"FN {class_name(c, g.class_id)}: {who}" if missed else None
        detail = f"missed by {', '.join(missed)}" if missed else "found by every model"
        d = drawn_from_instance(c, g, img.width, img.height, box, mask, shown)
        out.append(replace(d, detail=_join(d.detail, detail)))
    return out


KEY_NAME = 10  # characters of a model's name in a PR cell's key (the legend has it whole)


def _short(name: str) -> str:
    return name if len(name) <= KEY_NAME else name[: KEY_NAME - 1] + "…"


def _join(*parts: str) -> str:
    return "; ".join(p for p in parts if p)


def compare_summary(cs: ComparedSplit, img: ImageRecord, names: Sequence[str]) -> str:
    """The per-image panel: the disagreements, then box TP / FP / FN per model (a line each, its
    name whole) and category."""
    lines = []
    for k, name in enumerate(names):
        cells = [
            f"{c.value} {'/'.join(str(v) for v in cs.models[k][(img.id, c)].errors('bbox'))}"
            for c in CATEGORIES
        ]
        lines.append(f"- **{name}**: " + " · ".join(cells))
    d = disagreements(cs.models, img, CATEGORIES)
    return (
        f"\n**{d} disagreement{'s' if d != 1 else ''}**: ground-truth instances one model finds and "
        "another misses (box IoU 0.5, operating point); on the ground truth's panel each miss says "
        "whose it is\n\nbox TP/FP/FN per model:\n\n" + "\n".join(lines)
    )


def record_comparison(
    out: str | Path | Destination,
    docs: Sequence[ResultsDoc],
    compared: Sequence[ComparedSplit],
    tables_md: str,
    progress: Callable[[int], object] | None = None,
    tab: str | None = None,
    ranked: bool = False,
) -> int:
    """Comparison recording of ``docs`` (one per model, in the order of ``ComparedSplit.models``) on
    the images of ``compared``, in the order given; returns the images logged. ``ranked``: the
    order is a ranking (disagreements, errors): the viewer opens on its first image."""
    names = [d.model.name for d in docs]
    root = Path(compared[0].data.root) if compared else Path(".")
    splits = [cs.split for cs in compared]
    rec = new_recording("compare", f"{root.resolve()}|{'|'.join(names)}")
    curves, colors = [], []
    for k, d in enumerate(docs):  # each model's loss history, in its line colour
        for c in curves_from_doc(d):
            curves.append(c)
            colors.append(MODEL_COLORS[k % len(MODEL_COLORS)])
    pr = {t: compare_pr_grids(docs, t, splits) for t in ("bbox", "segm")}
    loss = loss_grid(curves, colors) if curves else None
    jobs = [(cs, img) for cs in compared for img in cs.images]

    def frame(job: tuple[int, tuple[ComparedSplit, ImageRecord]]) -> Frame:
        k0, (cs, img) = job
        rank = f"**#{k0 + 1} of {len(jobs)}** (back in time: the next)\n\n" if ranked else ""
        layers = []
        scale = image_grid(len(names)).scale(img.width, img.height)
        for c in CATEGORIES:
            ms = [m[(img.id, c)] for m in cs.models]
            gt = drawn_compared_truth(img, c, ms, names)
            layers.append(make_layer(gt_path(c), c, img.width, img.height, gt, scale=scale))
            for k, m in enumerate(ms):
                drawn = drawn_predictions(img, c, m)
                layers.append(make_layer(model_path(k, c), c, img.width, img.height, drawn, scale=scale))
        return Frame(
            read_image(cs.data, img), rank + image_md(cs.split, img, compare_summary(cs, img, names)), layers
        )

    grids = [*pr["bbox"], *pr["segm"], *([loss] if loss is not None else [])]
    bp = compare_blueprint(names, pr, loss, image_bounds((img.width, img.height) for _, img in jobs))
    return save_matched(out, rec, bp, EVAL_CODES, grids, tables_md, jobs, frame, progress, tab, ranked)
