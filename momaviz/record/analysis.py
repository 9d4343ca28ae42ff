"""The analysis recording (``momaviz analyze --rrd``): detected objects with their grasp menus."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

from ..dataset import load_split
from ..taxonomy import CLASSES, Category, Split
from .common import (
    _PANELS,
    INFO,
    TABLES,
    Drawn,
    Frame,
    Frames,
    ImageGrid,
    _save,
    image_md,
    log_contexts,
    log_frames,
    make_layer,
    new_recording,
    pred_path,
    read_image,
)

IMAGE_GRID = ImageGrid(views=1, columns=1, shares=(3, 1))


def menu_label(o: dict) -> str:
    """The short label drawn on a detected object: ``hammer 0.91``. Its grasp menu goes in its
    details (``menu_detail``) and in the panel: ten overlapping objects' menus drawn on the image
    buried it."""
    return f"{o['object']} {o['score']:.2f}"


def menu_detail(o: dict) -> str:
    """An object's grasp menu on one line, for its details:
    ``carry: cylindrical, light_tool | handover: hook``."""
    parts = [f"{t}: {', '.join(g['grasp'] for g in opts)}" for t, opts in o["menu"].items() if opts]
    return " | ".join(parts) if parts else "no menu"


def menu_drawn(o: dict) -> Drawn:
    """A detected object as a box labelled ``class score``, its grasp menu in its details."""
    x, y, w, h = o["bbox_xywh"]
    return Drawn(
        CLASSES[Category.OBJECTS].index(o["object"]),
        (x, y, x + w, y + h),
        None,
        detail=menu_detail(o),
        shown=menu_label(o),
        rank=o["score"],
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

    def items() -> Iterator[Frame]:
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
                drawn = [menu_drawn(o) for o in objs]
                scale = IMAGE_GRID.scale(img.width, img.height)
                layer = make_layer(pred_path(obj), obj, img.width, img.height, drawn, scale=scale)
                yield Frame(read_image(data, img), image_md(s, img, "\n### Grasp menus\n" + md), [layer])

    def fill(rec: rr.RecordingStream, frames: Frames) -> None:
        nonlocal n
        log_contexts(rec)
        rec.log(TABLES, rr.TextDocument(report_md, media_type=rr.MediaType.MARKDOWN), static=True)
        n = log_frames(frames, items(), 0, progress)  # boxes only: nothing to paint

    bp = rrb.Blueprint(
        rrb.Tabs(
            rrb.Horizontal(
                rrb.Spatial2DView(
                    name="grasp menus", origin="/", contents=["/image", f"/{obj.value}/pred/**"]
                ),
                rrb.TextDocumentView(origin=f"/{INFO}", name="menus"),
                column_shares=list(IMAGE_GRID.shares),
                name="Grasp menus",
            ),
            rrb.TextDocumentView(origin=f"/{TABLES}", name="Report"),
        ),
        *_PANELS,
    )
    _save(Path(out), rec, bp, fill)
    return n
