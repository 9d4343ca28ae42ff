"""The analysis recording (``momaviz analyze --rrd``): detected objects with their grasp menus."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import replace
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

from ..analysis.document import AnalysisDoc, MenuObject
from ..data.dataset import ImageRecord
from ..data.taxonomy import CLASSES, Category, Split
from ..predictions.detections import Result
from ..scoring.matching import ImageMatch, SplitMatches, image_errors
from .evaluation import EVAL_CODES, drawn_ground_truth, drawn_predictions
from .frames import Frame, Frames, log_frames, read_image
from .layout import Drawn, ImageGrid, image_bounds, image_md, image_view, make_layer
from .legend import legend_rows, legend_view, log_legend
from .plots import Grid, log_grid, slices_grid
from .save import PANELS, Destination, new_recording, save
from .style import INFO, TABLES, Code, gt_path, layer_contents, log_contexts, pred_path

IMAGE_GRID = ImageGrid(views=2, columns=2, shares=(4, 1))


NO_GRASP = "no grasp offered: no grasp region on this object"


def menu_label(o: MenuObject) -> str:
    """The short label drawn on a detected object: ``hammer 0.91``. Its grasp menu goes in its
    details (``menu_detail``) and in the panel: ten overlapping objects' menus drawn on the image
    buried it."""
    return f"{o.object} {o.score:.2f}"


def menu_detail(o: MenuObject) -> str:
    """An object's grasp menu on one line, for its details:
    ``carry: cylindrical, light_tool | handover: hook``."""
    parts = [f"{t}: {', '.join(g.grasp for g in opts)}" for t, opts in o.menu.items() if opts]
    return " | ".join(parts) if parts else NO_GRASP


def numbered(k: int, o: MenuObject) -> str:
    """An object's number and name as the image and the menu list both show it: ``#2 hammer``."""
    return f"#{k} {o.object}"


def menus_md(objs: Sequence[MenuObject], codes: Sequence[str] = ()) -> str:
    """The menu list: each object numbered as on the image (``numbered``), with its score, its
    standing (``TP`` / ``FP``, where known) and, per task, its grasps with their scores."""
    lines = []
    for k, o in enumerate(objs, 1):
        code = f" {codes[k - 1]}" if k - 1 < len(codes) and codes[k - 1] else ""
        lines.append(f"- **{numbered(k, o)}** ({o.score:.2f}){code}")
        for t, opts in o.menu.items():
            grasps = ", ".join(g.grasp + " " + format(g.score, ".2f") for g in opts) or "none"
            lines.append(f"  - {t}: {grasps}")
        if not any(o.menu.values()):
            lines.append(f"  - {NO_GRASP}")
    return "\n".join(lines) or "no object detected"


def _menu_index(objs: Sequence[MenuObject], r: Result) -> int | None:
    """The menu entry (0-based) of detection ``r``: the object of its class and score (the menus are
    built from the same detections, their scores rounded to 4 places)."""
    name = CLASSES[Category.OBJECTS][r.category_id - 1]
    for k, o in enumerate(objs):
        if o.object == name and abs(o.score - r.score) <= 5e-5 + 1e-9:
            return k
    return None


def menu_drawn(
    objs: Sequence[MenuObject], m: ImageMatch | None, img: ImageRecord
) -> tuple[list[Drawn], list[str]]:
    """The detected objects to draw, and each menu entry's standing. With matches ``m`` (a dataset
    with ground truth): the detections coded as ``eval`` codes them (TP white, FP magenta), those
    with a menu labelled with their number (``#2 hammer 0.91``, ``FP #3 cup 0.52``); without: the
    menu's objects as boxes labelled so, in their class colours."""
    obj = Category.OBJECTS
    if m is None:
        drawn = []
        for k, o in enumerate(objs, 1):
            x, y, w, h = o.bbox_xywh
            drawn.append(
                Drawn(CLASSES[obj].index(o.object), (x, y, x + w, y + h), None, detail=menu_detail(o),
                      shown=f"{numbered(k, o)} {o.score:.2f}", rank=o.score)
            )  # fmt: skip
        return drawn, []
    codes = [""] * len(objs)
    out = []
    for d, r in zip(drawn_predictions(img, obj, m), m.detections, strict=True):
        k = _menu_index(objs, r)
        if k is None:
            out.append(d)
            continue
        fp = d.box_code is Code.FP
        codes[k] = "FP" if fp else "TP" if d.box_code is Code.TP else ""
        label = f"{'FP ' if fp else ''}{numbered(k + 1, objs[k])} {r.score:.2f}"
        out.append(
            replace(
                d,
                shown=label,
                short=f"{'FP ' if fp else ''}#{k + 1}",
                detail=f"{d.detail} | {menu_detail(objs[k])}",
            )
        )
    return out, codes


def analysis_blueprint(
    slices: Sequence[tuple[Split, Grid]] = (), bounds: rrb.VisualBounds2D | None = None
) -> rrb.Blueprint:
    """Tabs: the grasp menus (the objects' ground truth coded TP / FN, the detections coded TP / FP
    and numbered as in the menu list beside them, both framed by ``bounds``, with the legend), AP by
    slice (a tab per split), and the report."""
    obj = Category.OBJECTS
    return rrb.Blueprint(
        rrb.Tabs(
            rrb.Horizontal(
                image_view("objects: ground truth", layer_contents(gt_path(obj)), bounds),
                image_view("objects: detected, numbered as in the menus", layer_contents(pred_path(obj)), bounds),
                rrb.Vertical(
                    rrb.TextDocumentView(origin=f"/{INFO}", name="menus"), legend_view(legend_rows(EVAL_CODES))
                ),
                column_shares=[IMAGE_GRID.shares[0] / 2] * 2 + [IMAGE_GRID.shares[1]],  # two views, the panel
                name="Grasp menus",
            ),
            *(
                [rrb.Tabs(*(g.view(s.display) for s, g in slices), name="AP by slice (box)")]
                if slices
                else []
            ),
            rrb.TextDocumentView(origin=f"/{TABLES}", name="Report"),
        ),
        *PANELS,
    )  # fmt: skip


def _menu_images(
    doc: AnalysisDoc, matches: Sequence[SplitMatches], ranked: bool
) -> list[tuple[SplitMatches, ImageRecord, Sequence[MenuObject]]]:
    """(split's matches, image, its menus): in the menus' order where it is ``ranked``, else worst
    first (the objects' FP + FN; ties in the menus' order)."""
    shown = []
    for sm in matches:
        sb = doc.splits.get(sm.split.value)
        by_id = sm.data.by_id()
        menus = sb.grasp_menu.menus if sb is not None and sb.grasp_menu is not None else None
        shown += [(sm, by_id[int(iid)], objs) for iid, objs in (menus or {}).items()]
    if not ranked:  # (an image without matches: none to count)
        obj = Category.OBJECTS
        shown.sort(key=lambda j: -image_errors(j[0], j[1], (obj,)) if (j[1].id, obj) in j[0].matches else 0)
    return shown


def record_analysis(
    out: str | Path | Destination,
    doc: AnalysisDoc,
    report_md: str,
    matches: Sequence[SplitMatches],
    progress: Callable[[int], object] | None = None,
    tab: str | None = None,
    ranked: bool = False,
) -> int:
    """Analysis recording: per image the objects' ground truth and detections, coded by ``matches``
    (``matching.match_splits`` of the loaded splits, as ``eval --rrd`` draws them), the detections
    with a grasp menu numbered as in the menu list beside; AP by slice; and the report (error
    breakdown, confusion matrices, twins) as a document. Needs ``analyze(keep_menus=N)``. ``tab``:
    the tab the viewer opens on; ``ranked``: the menus' order matters (a chosen slice's images
    first): kept; else the images go worst first (the objects' FP + FN at the operating point, ties
    in the menus' order). The viewer opens on the first; each panel says its place."""
    root = Path(matches[0].data.root) if matches else Path(".")
    rec = new_recording("analysis", f"{root.resolve()}|{doc.model}")
    n = 0
    obj = Category.OBJECTS
    grids = [
        (sm.split, g)
        for sm in matches
        if (g := slices_grid(sm.split, doc.splits.get(sm.split.value))) is not None
    ]

    shown = _menu_images(doc, matches, ranked)
    order = "in the chosen slice's order" if ranked else "by errors (objects' FP + FN), most first"

    def items() -> Iterator[Frame]:
        for k, (sm, img, objs) in enumerate(shown):
            m = sm.matches.get((img.id, obj))
            drawn, codes = menu_drawn(objs, m, img)
            scale = IMAGE_GRID.scale(img.width, img.height)
            layers = [make_layer(pred_path(obj), obj, img.width, img.height, drawn, scale=scale)]
            if m is not None:
                gt = drawn_ground_truth(img, obj, m)
                layers.insert(0, make_layer(gt_path(obj), obj, img.width, img.height, gt, scale=scale))
            md = "\n### Grasp menus\n" + menus_md(objs, codes)
            rank = f"**#{k + 1} of {len(shown)}** {order} (back in time: the next)\n\n"
            yield Frame(read_image(sm.data, img), rank + image_md(sm.split, img, md), layers)

    def fill(rec: rr.RecordingStream, frames: Frames) -> None:
        nonlocal n
        log_contexts(rec)
        log_legend(rec, EVAL_CODES)
        rec.log(TABLES, rr.TextDocument(report_md, media_type=rr.MediaType.MARKDOWN), static=True)
        for _, g in grids:
            log_grid(rec, g)
        n = log_frames(frames, items(), 0, progress, len(shown))  # a few: painted in line

    bounds = image_bounds((img.width, img.height) for _, img, _ in shown)
    save(Destination.of(out), rec, analysis_blueprint(grids, bounds), fill, tab)
    return n
