"""Everything Rerun: entity paths, blueprints, and logging functions that take computed data.

Recordings hold one sequence timeline ``image`` over the images shown (several splits follow each
other on it; each image's ``info`` document names its split). Entity tree::

    /image                          the JPEG bytes as on disk (EncodedImage)
    /info                           per-image markdown: split, file name, id, counts
    /<category>                     static AnnotationContext (class names, colours)
    /<category>/gt/outlines|boxes   ground truth (overlap-safe outlines + boxes)
    /<category>/gt/missed           evaluation: ground truth no prediction matched (FN)
    /<category>/pred/outlines|boxes evaluation: predictions, labelled "class score TP|FP"
    /<category>/check               view --check: annotations with findings
    /pr/<bbox|segm>/<category>/<split>  PR curves as x-y line plots (recall right, precision up)
    /tables, /findings              markdown documents

Rerun stamps every row with a time-based unique id, so two recordings of the same data differ in
those ids only: the recording id, the timeline and every logged value are fixed.
"""

from __future__ import annotations

import hashlib
import logging
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb
from pycocotools import mask as mask_utils

from .dataset import ImageRecord, Instance, SplitData, load_split
from .detections import MatchBy, Result, read_results, rle_for_pycocotools
from .geometry import mask_to_polygons
from .io import atomic_path
from .taxonomy import CATEGORIES, CLASSES, COLORS, Category, Split, parse_split

log = logging.getLogger(__name__)

APP_ID = "momaviz"
TIMELINE = "image"
IMAGE = "image"
INFO = "info"
TABLES = "tables"
FINDINGS = "findings"
PR_ROOT = "pr"
FN_COLOR = (255, 40, 40)
FP_COLOR = (255, 160, 0)
PLOT = 100.0  # PR plots are drawn on a 0..100 square


def gt_path(c: Category) -> str:
    return f"{c.value}/gt"


def pred_path(c: Category) -> str:
    return f"{c.value}/pred"


def pr_path(iou_type: str, c: Category, split: Split) -> str:
    return f"{PR_ROOT}/{iou_type}/{c.value}/{split.value}"


def new_recording(kind: str, key: str) -> rr.RecordingStream:
    """A recording with a fixed id derived from ``key`` and no wall-clock or tick timelines."""
    rid = hashlib.sha256(f"{kind}:{key}".encode()).hexdigest()[:32]
    rec = rr.RecordingStream(APP_ID, recording_id=rid, send_properties=False)
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    return rec


def annotation_context(c: Category) -> rr.AnnotationContext:
    return rr.AnnotationContext(
        [
            rr.ClassDescription(info=rr.AnnotationInfo(id=i + 1, label=name, color=COLORS[c][i]))
            for i, name in enumerate(CLASSES[c])
        ]
    )


def log_contexts(rec: rr.RecordingStream, roots: Iterable[str] = ()) -> None:
    """One static annotation context per category root (and per extra root + category)."""
    for c in CATEGORIES:
        rec.log(c.value, annotation_context(c), static=True)
        for r in roots:
            rec.log(f"{r}/{c.value}", annotation_context(c), static=True)


def _strips(polys: Iterable[np.ndarray]) -> list[np.ndarray]:
    return [np.vstack([p, p[:1]]).astype(np.float32) for p in polys if len(p) >= 2]


def log_instances(
    rec: rr.RecordingStream,
    path: str,
    category: Category,
    instances: Sequence[Instance],
    labels: Sequence[str] | None = None,
    colors: Sequence[tuple[int, int, int]] | None = None,
) -> None:
    """Outlines and boxes of ``category`` instances at ``path`` (logs empty batches when there are none);
    boxes are labelled with ``labels``, or with the class names (shown on hover)."""
    strips, sids, scol = [], [], []
    for j, inst in enumerate(instances):
        for s in _strips(inst.polygons):
            strips.append(s)
            sids.append(inst.class_id + 1)
            if colors is not None:
                scol.append(colors[j])
    rec.log(
        f"{path}/outlines",
        rr.LineStrips2D(strips, class_ids=sids, colors=scol or None, radii=rr.Radius.ui_points(1.5)),
    )
    boxes = np.array([i.bbox_xyxy for i in instances], np.float32).reshape(-1, 4)
    rec.log(
        f"{path}/boxes",
        rr.Boxes2D(
            array=boxes,
            array_format=rr.Box2DFormat.XYXY,
            class_ids=[i.class_id + 1 for i in instances],
            labels=list(labels) if labels is not None else [CLASSES[category][i.class_id] for i in instances],
            colors=list(colors) if colors is not None else None,
            show_labels=labels is not None,
        ),
    )


def log_image(
    rec: rr.RecordingStream, frame: int, split: Split, data: SplitData, img: ImageRecord, extra_md: str = ""
) -> None:
    """The image (JPEG bytes as they are, no re-encode) and its info document at ``frame``."""
    rec.set_time(TIMELINE, sequence=frame)
    path = data.image_path(img)
    contents = path.read_bytes() if path.is_file() else b""
    if contents:
        rec.log(IMAGE, rr.EncodedImage(contents=contents, media_type="image/jpeg"))
    counts = " | ".join(f"{c.value}: {len(img.of(c))}" for c in CATEGORIES)
    md = f"**{split.display}** `{img.file_name}` (id {img.id}, {img.width}x{img.height})\n\n{counts}\n{extra_md}"
    rec.log(INFO, rr.TextDocument(md, media_type=rr.MediaType.MARKDOWN))


# ------------------------------------------------------------------------------------ blueprints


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


_PANELS = (
    rrb.BlueprintPanel(state="collapsed"),
    rrb.SelectionPanel(state="collapsed"),
    rrb.TimePanel(state="collapsed"),
)


def _pr_views(iou_type: str, splits: Sequence[Split]) -> list:
    bounds = rrb.VisualBounds2D(x_range=[-22, 106], y_range=[-8, 114])
    return [
        rrb.Spatial2DView(
            name=f"{c.value} {s.display}", origin=f"/{pr_path(iou_type, c, s)}", visual_bounds=bounds
        )
        for c in CATEGORIES
        for s in splits
    ]


def eval_blueprint(splits: Sequence[Split]) -> rrb.Blueprint:
    rows = [
        rrb.Horizontal(
            rrb.Spatial2DView(
                name=f"{c.value}: ground truth", origin="/", contents=["/image", f"/{c.value}/gt/**"]
            ),
            rrb.Spatial2DView(
                name=f"{c.value}: predictions", origin="/", contents=["/image", f"/{c.value}/pred/**"]
            ),
        )
        for c in CATEGORIES
    ]
    det = rrb.Horizontal(
        rrb.Vertical(*rows),
        rrb.TextDocumentView(origin=f"/{INFO}", name="image"),
        column_shares=[5, 1],
        name="Detections",
    )
    return rrb.Blueprint(
        rrb.Tabs(
            det,
            rrb.Grid(*_pr_views("bbox", splits), grid_columns=len(splits), name="PR curves (box)"),
            rrb.Grid(*_pr_views("segm", splits), grid_columns=len(splits), name="PR curves (mask)"),
            rrb.TextDocumentView(origin=f"/{TABLES}", name="Tables"),
        ),
        *_PANELS,
    )


# ------------------------------------------------------------------------------------ PR plots


def log_pr_axes(rec: rr.RecordingStream, path: str) -> None:
    """A square frame with ticks at 0, 0.5, 1 (the plot is y-up: precision 1 is drawn at the top)."""
    frame = np.array([[0, 0], [PLOT, 0], [PLOT, PLOT], [0, PLOT], [0, 0]], np.float32)
    grid = [np.array([[x, 0], [x, PLOT]], np.float32) for x in (25, 50, 75)] + [
        np.array([[0, y], [PLOT, y]], np.float32) for y in (25, 50, 75)
    ]
    rec.log(
        f"{path}/axes/frame",
        rr.LineStrips2D([frame], colors=[(200, 200, 200)], radii=rr.Radius.ui_points(1.0)),
        static=True,
    )
    rec.log(
        f"{path}/axes/grid",
        rr.LineStrips2D(grid, colors=[(90, 90, 90)], radii=rr.Radius.ui_points(0.5)),
        static=True,
    )
    ticks = [(v * PLOT, PLOT + 4) for v in (0, 0.5, 1)] + [(-8, PLOT - v * PLOT) for v in (0, 0.5, 1)]
    labels = ["0", "0.5", "recall 1"] + ["0", "0.5", "precision 1"]
    rec.log(
        f"{path}/axes/ticks",
        rr.Points2D(ticks, labels=labels, radii=0.01, colors=[(200, 200, 200)]),
        static=True,
    )


def log_pr_curves(rec: rr.RecordingStream, doc: dict, splits: Sequence[Split]) -> None:
    """Per split x category x IoU type: one line per class (the results file's 101-point curve)."""
    recall = np.array(doc["protocol"]["recall_thresholds"], np.float32)
    for s in splits:
        sb = doc["splits"].get(s.value, {})
        for c in CATEGORIES:
            for t in ("bbox", "segm"):
                path = pr_path(t, c, s)
                log_pr_axes(rec, path)
                block = sb.get(c.value, {}).get(t)
                if block is None:
                    rec.log(
                        f"{path}/note",
                        rr.Points2D([(50, 50)], labels=["not evaluated"], radii=0.01),
                        static=True,
                    )
                    continue
                strips, ids, labels = [], [], []
                for k, name in enumerate(CLASSES[c]):
                    p = block["precision"].get(name)
                    if p is None:
                        continue
                    strips.append(
                        np.stack([recall * PLOT, PLOT - np.clip(np.array(p, np.float32), 0, 1) * PLOT], 1)
                    )
                    ids.append(k + 1)
                    ap = block["ap"][name]
                    labels.append(f"{name} {ap:.3f}" if ap is not None else name)
                rec.log(
                    f"{path}/curves",
                    rr.LineStrips2D(
                        strips, class_ids=ids, labels=labels, show_labels=True, radii=rr.Radius.ui_points(2.0)
                    ),
                    static=True,
                )


# ------------------------------------------------------------------------------------ entry points


def _save(
    path: Path, rec: rr.RecordingStream, bp: rrb.Blueprint, fill: Callable[[rr.RecordingStream], None]
) -> None:
    """Write the recording to a temporary file and rename it into place when complete."""
    with atomic_path(path) as tmp:
        rec.save(str(tmp), default_blueprint=bp)
        fill(rec)
        rec.flush()
        rec.disconnect()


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
                f"| {f.split.display} | {f.kind.value} | `{f.file}` | {f.message} |" for f in findings
            )
            md = "# Findings\n\n" + (
                f"| split | kind | file | finding |\n|---|---|---|---|\n{rows}"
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
                        flagged = {
                            f.annotation_id for f in fs if f.category is c and f.annotation_id is not None
                        }
                        bad = [i for i in img.of(c) if i.id in flagged]
                        rec.log(
                            f"{c.value}/check",
                            rr.Boxes2D(
                                array=np.array([i.bbox_xyxy for i in bad], np.float32).reshape(-1, 4),
                                array_format=rr.Box2DFormat.XYXY,
                                colors=[FN_COLOR] * len(bad),
                                labels=[
                                    next(f.kind.value for f in fs if f.annotation_id == i.id) for i in bad
                                ],
                            ),
                        )
                n += 1
                if progress:
                    progress(1)

    _save(Path(out), rec, view_blueprint(findings is not None), fill)
    return n


def _instances_from_results(results: Sequence[Result], h: int, w: int) -> list[Instance]:
    out = []
    for r in results:
        polys: tuple[np.ndarray, ...] = ()
        if r.segmentation is not None:
            m = mask_utils.decode(rle_for_pycocotools(r.segmentation))
            polys = tuple(mask_to_polygons(m, epsilon=0.0, min_area=0.0))
        x, y, bw, bh = (
            r.bbox if r.bbox is not None else mask_utils.toBbox(rle_for_pycocotools(r.segmentation))
        )  # type: ignore[arg-type]
        out.append(Instance(class_id=r.category_id - 1, polygons=polys, bbox_xywh=(x, y, bw, bh)))
    return out


def tables_markdown(doc: dict) -> str:
    """Per-split AP tables of one results document (box and mask), as markdown."""
    lines = [f"# {doc['model']['name']}: AP at IoU 0.5 ({doc['protocol']['name']} protocol)"]
    for c in CATEGORIES:
        names = CLASSES[c]
        for t, label in (("bbox", "box"), ("segm", "mask")):
            lines += [
                f"\n## {c.value} ({label})\n",
                "| split | " + " | ".join(names) + " | all |",
                "|---" * (len(names) + 2) + "|",
            ]
            for s, sb in doc["splits"].items():
                r = sb.get(c.value, {}).get(t)
                if r is None:
                    continue
                vals = [r["ap"][n] for n in names] + [r["all"]]
                lines.append(
                    f"| {parse_split(s).display} | "
                    + " | ".join("n/a" if v is None else f"{v:.3f}" for v in vals)
                    + " |"
                )
            avg = doc["summary"][c.value][t]["average"]
            if avg:
                lines.append(
                    "| Average mAP | "
                    + " | ".join("n/a" if avg[n] is None else f"{avg[n]:.3f}" for n in (*names, "all"))
                    + " |"
                )
    return "\n".join(lines) + "\n"


def record_evaluation(
    out: str | Path,
    root: str | Path,
    doc: dict,
    pred_dir: Path | None,
    preds: dict[tuple[Split, Category], list[Result]] | None,
    splits: Sequence[Split],
    categories: Sequence[Category],
    limit: int,
    match_by: MatchBy = MatchBy.IMAGE_ID,
    extra_tables_md: str = "",
    progress: Callable[[int], None] | None = None,
) -> int:
    """Evaluation recording: GT | predictions per category (TP / FP / FN at the operating point:
    score >= the protocol's threshold, IoU >= 0.5), PR curves of ``doc`` and its tables."""
    from .dataset import annotation_path, read_ground_truth_head
    from .evaluate import SCORE_THRESHOLD, Protocol, match_image

    root = Path(root)
    thr = SCORE_THRESHOLD[Protocol(doc["protocol"]["name"])]
    rec = new_recording("eval", f"{root.resolve()}|{doc['model']['name']}|{limit}")
    n = 0

    def fill(rec: rr.RecordingStream) -> None:
        nonlocal n
        log_contexts(rec, roots=[f"{PR_ROOT}/bbox", f"{PR_ROOT}/segm"])
        log_pr_curves(rec, doc, splits)
        rec.log(
            TABLES,
            rr.TextDocument(tables_markdown(doc) + extra_tables_md, media_type=rr.MediaType.MARKDOWN),
            static=True,
        )
        for s in splits:
            data = load_split(root, s)
            per: dict[Category, dict[int, list[Result]]] = {}
            for c in categories:
                if preds is not None:
                    res = preds.get((s, c)) or []
                else:
                    from .evaluate import predictions_file

                    f = predictions_file(pred_dir, s, c) if pred_dir else None  # type: ignore[arg-type]
                    res = (
                        read_results(
                            f, read_ground_truth_head(annotation_path(root, s, c), c), s, c, match_by
                        )
                        if f
                        else []
                    )
                per[c] = {}
                for r in res:
                    if r.score >= thr:
                        per[c].setdefault(int(r.image_id), []).append(r)
            for img in data.images[:limit]:
                log_image(rec, n, s, data, img)
                for c in CATEGORIES:
                    gts = list(img.of(c))
                    dets = per.get(c, {}).get(img.id, [])
                    dinst = _instances_from_results(dets, img.height, img.width)
                    tp, matched = match_image(
                        np.array([g.bbox_xywh for g in gts], np.float64).reshape(-1, 4),
                        np.array([g.class_id for g in gts]),
                        np.array([g.iscrowd for g in gts]),
                        np.array([d.bbox_xywh for d in dinst], np.float64).reshape(-1, 4),
                        np.array([d.class_id for d in dinst]),
                        np.array([d.score for d in dets]),
                    )
                    log_instances(
                        rec, gt_path(c), c, [g for g, m in zip(gts, matched, strict=True) if m or g.iscrowd]
                    )
                    missed = [g for g, m in zip(gts, matched, strict=True) if not m and not g.iscrowd]
                    log_instances(
                        rec,
                        f"{gt_path(c)}/missed",
                        c,
                        missed,
                        labels=[f"FN {CLASSES[c][g.class_id]}" for g in missed],
                        colors=[FN_COLOR] * len(missed),
                    )
                    labels = [
                        f"{CLASSES[c][d.class_id]} {r.score:.2f} {'TP' if t else 'FP'}"
                        for d, r, t in zip(dinst, dets, tp, strict=True)
                    ]
                    cols = [COLORS[c][d.class_id] if t else FP_COLOR for d, t in zip(dinst, tp, strict=True)]
                    log_instances(rec, pred_path(c), c, dinst, labels=labels, colors=cols)
                n += 1
                if progress:
                    progress(1)

    _save(Path(out), rec, eval_blueprint(splits), fill)
    return n


def menu_label(o: dict) -> str:
    """``hammer 0.91 | carry: cylindrical, light_tool | handover: hook``"""
    parts = [f"{t}: {', '.join(g['grasp'] for g in opts)}" for t, opts in o["menu"].items() if opts]
    return (
        " | ".join([f"{o['object']} {o['score']:.2f}", *parts])
        if parts
        else f"{o['object']} {o['score']:.2f} (no menu)"
    )


def record_analysis(
    out: str | Path,
    root: str | Path,
    doc: dict,
    report_md: str,
    splits: Sequence[Split],
    progress: Callable[[int], None] | None = None,
) -> int:
    """Analysis recording: per image the detected objects labelled with their grasp menus, and the
    report (error breakdown, confusion matrices, twins) as a document. Needs ``analyze(keep_menus=N)``."""
    root = Path(root)
    rec = new_recording("analysis", f"{root.resolve()}|{doc.get('model')}")
    n = 0
    obj = Category.OBJECTS

    def fill(rec: rr.RecordingStream) -> None:
        nonlocal n
        log_contexts(rec)
        rec.log(TABLES, rr.TextDocument(report_md, media_type=rr.MediaType.MARKDOWN), static=True)
        for s in splits:
            menus = doc["splits"].get(s.value, {}).get("grasp_menu", {}).get("menus", {})
            if not menus:
                continue
            data = load_split(root, s)
            by_id = data.by_id()
            for iid, objs in menus.items():
                img = by_id[int(iid)]
                md = (
                    "\n".join(
                        f"- **{o['object']}** ({o['score']:.2f})"
                        + "".join(
                            f"\n  - {t}: {', '.join(g['grasp'] + ' ' + format(g['score'], '.2f') for g in opts) or 'none'}"
                            for t, opts in o["menu"].items()
                        )
                        for o in objs
                    )
                    or "no object detected"
                )
                log_image(rec, n, s, data, img, "\n### Grasp menus\n" + md)
                log_instances(rec, gt_path(obj), obj, img.of(obj))
                inst = [
                    Instance(class_id=CLASSES[obj].index(o["object"]), bbox_xywh=tuple(o["bbox_xywh"]))
                    for o in objs
                ]
                log_instances(rec, pred_path(obj), obj, inst, labels=[menu_label(o) for o in objs])
                n += 1
                if progress:
                    progress(1)

    bp = rrb.Blueprint(
        rrb.Tabs(
            rrb.Horizontal(
                rrb.Spatial2DView(
                    name="grasp menus", origin="/", contents=["/image", f"/{obj.value}/pred/**"]
                ),
                rrb.TextDocumentView(origin=f"/{INFO}", name="menus"),
                column_shares=[3, 1],
                name="Grasp menus",
            ),
            rrb.TextDocumentView(origin=f"/{TABLES}", name="Report"),
        ),
        *_PANELS,
    )
    _save(Path(out), rec, bp, fill)
    return n
