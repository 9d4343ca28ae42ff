"""What every recording shares: entity paths, the fixed recording id, annotation contexts, the
image and instance loggers, and the atomic save."""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from enum import Enum
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from ..dataset import ImageRecord, Instance, SplitData
from ..detections import rle_for_pycocotools
from ..errors import UsageError
from ..io import atomic_path
from ..taxonomy import CATEGORIES, CLASSES, COLORS, Category, Split
from . import fills

APP_ID = "momaviz"
TIMELINE = "image"
IMAGE = "image"
INFO = "info"
TABLES = "tables"
FINDINGS = "findings"
LEGEND = "legend"
FILL_ROOT = "fill"
LEGEND_TEXT = (40, 40, 40)
LEGEND_SWATCH_X = 26.0
LEGEND_LABEL_DROP = 3.5  # about the label offset, in rows of 10, at a typical legend size


class Code(Enum):
    """How a drawn instance stands at the operating point: one colour each, none of them a class
    colour (the class palette has no white, black or magenta). Fills always carry the class colour;
    the code is the colour of the outline (mask match) and of the box (box match)."""

    PLAIN = "annotation"  # view: outline and box in the class colour
    TP = "match (TP)"
    FP = "false positive (FP)"
    FN = "missed (FN)"
    PROBLEM = "check finding"

    @property
    def color(self) -> tuple[int, int, int] | None:
        return _CODE_COLORS[self]

    @property
    def width(self) -> int:
        """Outline width in fill pixels (errors are drawn heavier)."""
        return 1 if self in (Code.PLAIN, Code.TP) else 2


_CODE_COLORS: dict[Code, tuple[int, int, int] | None] = {
    Code.PLAIN: None,
    Code.TP: (255, 255, 255),
    Code.FP: (255, 0, 255),
    Code.FN: (0, 0, 0),
    Code.PROBLEM: (255, 0, 255),
}
PROBLEM_COLOR = _CODE_COLORS[Code.PROBLEM]


def class_name(category: Category, class_id: int) -> str:
    """The class's name, or what it is when the id is not in the taxonomy (a dataset with defects)."""
    names = CLASSES[category]
    return names[class_id] if 0 <= class_id < len(names) else f"unknown class id {class_id + 1}"


def gt_path(c: Category) -> str:
    return f"{c.value}/gt"


def pred_path(c: Category) -> str:
    return f"{c.value}/pred"


# Chunks are flushed by size only (never by the 200 ms clock): each chunk costs about 1.2 KiB of
# schema, and a slow producer otherwise writes one per entity every 200 ms (measured: 274 chunks
# and 0.35 MiB of schemas in an 80-image evaluation recording).
BATCHER = rr.ChunkBatcherConfig(flush_tick=24 * 3600.0, flush_num_bytes=32 << 20)


def new_recording(kind: str, key: str) -> rr.RecordingStream:
    """A recording with a fixed id derived from ``key`` and no wall-clock or tick timelines."""
    rid = hashlib.sha256(f"{kind}:{key}".encode()).hexdigest()[:32]
    rec = rr.RecordingStream(APP_ID, recording_id=rid, send_properties=False, batcher_config=BATCHER)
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


@dataclass(frozen=True, eq=False)
class Drawn:
    """One instance as a recording draws it. ``box_xyxy`` in image pixels; ``crop`` its mask at the
    fill scale (``fills.polygon_crop`` / ``rle_crop``) or None for a box only; ``box_code`` and
    ``mask_code`` its standing under box IoU and mask IoU; ``hover`` text shown on hover besides the
    class (which the annotation context names), ``shown`` a short label drawn on the image (only
    where it is the news) or None."""

    class_id: int  # 0-based
    box_xyxy: tuple[float, float, float, float]
    crop: tuple[np.ndarray, int, int] | None
    box_code: Code = Code.PLAIN
    mask_code: Code = Code.PLAIN
    hover: str = ""
    shown: str | None = None


def drawn_from_instance(
    category: Category,
    inst: Instance,
    width: int,
    height: int,
    box_code: Code = Code.PLAIN,
    mask_code: Code = Code.PLAIN,
    shown: str | None = None,
) -> Drawn:
    """A ground-truth instance (polygons, or the RLE of a crowd / mask annotation) ready to draw."""
    if inst.polygons:
        crop = fills.polygon_crop(inst.polygons, width, height)
    elif inst.rle is not None:
        crop = fills.rle_crop(rle_for_pycocotools(inst.rle), width, height)
    else:
        crop = None
    hover = "" if 0 <= inst.class_id < len(CLASSES[category]) else class_name(category, inst.class_id)
    return Drawn(inst.class_id, inst.bbox_xyxy, crop, box_code, mask_code, hover, shown)


def _color(category: Category, class_id: int) -> tuple[int, int, int]:
    names = COLORS[category]
    return names[class_id] if 0 <= class_id < len(names) else (128, 128, 128)


EMPTY_PNG = fills.paint(1, 1, [])  # a fully transparent pixel


def fill_path(path: str) -> str:
    """Where the fills of layer ``path`` live: under ``/fill``, whose one static transform scales
    the fill canvas back to image pixels (``fill_path("objects/gt")`` is ``fill/objects/gt``)."""
    return f"{FILL_ROOT}/{path}"


def log_fill_transform(rec: rr.RecordingStream) -> None:
    rec.log(FILL_ROOT, rr.Transform3D(scale=[1 / fills.FILL_SCALE, 1 / fills.FILL_SCALE, 1.0]), static=True)


def layer_contents(path: str) -> list[str]:
    """A 2D view's contents for one layer: the image, the layer's boxes, its fills."""
    return [f"/{IMAGE}", f"/{path}/**", f"/{fill_path(path)}"]


@dataclass(frozen=True, eq=False)
class Layer:
    """One layer ready to log: the fill PNG (None: nothing to fill) and the box archetypes by entity
    path. (Preparing layers in worker threads was measured slower than in line: the GIL.)"""

    path: str
    png: bytes | None
    boxes: tuple[tuple[str, rr.Boxes2D], ...]


def make_layer(
    path: str, category: Category, width: int, height: int, items: Sequence[Drawn], labelled: bool = True
) -> Layer:
    """``items`` as a layer: ``fill_path(path)`` (PNG of translucent class fills with code-coloured
    outlines), ``path/boxes`` (quiet boxes, class and ``hover`` on hover) and, if ``labelled``,
    ``path/errors`` (boxes with a short visible label; a layer that never has any skips it)."""
    stamps = []
    for d in items:
        if d.crop is None:
            continue
        col = _color(category, d.class_id)
        stamps.append(fills.Stamp(*d.crop, color=col, edge=d.mask_code.color or col, width=d.mask_code.width))
    png = fills.paint(width, height, stamps) if stamps else None
    boxes = []
    for part, sel, radius in (("boxes", False, 1.0), ("errors", True, 2.0))[: 2 if labelled else 1]:
        its = [d for d in items if (d.shown is not None) == sel]
        labels = [d.shown if sel else d.hover for d in its]
        arch = rr.Boxes2D(
            array=np.array([d.box_xyxy for d in its], np.float32).reshape(-1, 4),
            array_format=rr.Box2DFormat.XYXY,
            class_ids=[d.class_id + 1 for d in its],
            labels=labels if any(labels) else None,
            colors=[d.box_code.color or _color(category, d.class_id) for d in its]
            if any(d.box_code is not Code.PLAIN for d in its)
            else None,  # plain boxes take the class colour from the annotation context
            radii=rr.Radius.ui_points(radius),
            show_labels=sel,
        )
        boxes.append((f"{path}/{part}", arch))
    return Layer(path, png, tuple(boxes))


def log_layer(rec: rr.RecordingStream, layer: Layer) -> None:
    """Log a layer at the current time; an empty fill is cleared so the previous image's does not linger."""
    if layer.png is not None:
        rec.log(
            fill_path(layer.path), rr.EncodedImage(contents=layer.png, media_type="image/png", draw_order=5.0)
        )
    else:
        rec.log(fill_path(layer.path), rr.Clear(recursive=False))
    for path, arch in layer.boxes:
        rec.log(path, arch)


def log_legend(rec: rr.RecordingStream, codes: Sequence[Code]) -> None:
    """A static legend (``/legend``): the code colours, then each category's class colours under a
    heading; names centred on x = 0 (Rerun centres labels on their point), swatches to the right."""
    rows: list[tuple[str, tuple[int, int, int] | None]] = [
        (c.value, c.color or (200, 200, 200)) for c in codes
    ]
    for cat in CATEGORIES:
        rows.append((cat.value.upper().replace("_", " "), None))
        rows += [(n, COLORS[cat][i]) for i, n in enumerate(CLASSES[cat])]
    ys = np.arange(len(rows), dtype=np.float32) * 10
    sw = [(y, c) for y, (_, c) in zip(ys, rows, strict=True) if c is not None]
    rec.log(
        LEGEND,
        rr.Boxes2D(
            centers=[(LEGEND_SWATCH_X, y) for y, _ in sw],
            half_sizes=[(3, 3)] * len(sw),
            colors=[c for _, c in sw],
            radii=rr.Radius.ui_points(4.0),
        ),
        rr.Points2D(
            np.stack([np.zeros_like(ys), ys - LEGEND_LABEL_DROP], 1),  # Rerun draws a label below its point
            labels=[n for n, _ in rows],
            colors=[LEGEND_TEXT] * len(rows),
            radii=0.01,
            show_labels=True,
        ),
        static=True,
    )


def legend_view(rows: int) -> rrb.Spatial2DView:
    return rrb.Spatial2DView(
        name="legend",
        origin=f"/{LEGEND}",
        visual_bounds=rrb.VisualBounds2D(x_range=[-28, LEGEND_SWATCH_X + 6], y_range=[-10, rows * 10]),
    )


def read_image(data: SplitData, img: ImageRecord) -> bytes:
    """The image file's bytes (empty when it is missing: a dataset with defects)."""
    path = data.image_path(img)
    return path.read_bytes() if path.is_file() else b""


def log_image(
    rec: rr.RecordingStream,
    frame: int,
    split: Split,
    data: SplitData,
    img: ImageRecord,
    extra_md: str = "",
    contents: bytes | None = None,
) -> None:
    """The image (JPEG bytes as they are, no re-encode; ``contents`` if already read) and its info
    document at ``frame``."""
    rec.set_time(TIMELINE, sequence=frame)
    if contents is None:
        contents = read_image(data, img)
    if contents:
        rec.log(IMAGE, rr.EncodedImage(contents=contents, media_type="image/jpeg"))
    counts = " | ".join(f"{c.value}: {len(img.of(c))}" for c in CATEGORIES)
    md = f"**{split.display}** `{img.file_name}` (id {img.id}, {img.width}x{img.height})\n\n{counts}\n{extra_md}"
    rec.log(INFO, rr.TextDocument(md, media_type=rr.MediaType.MARKDOWN))


_PANELS = (
    rrb.BlueprintPanel(state="collapsed"),
    rrb.SelectionPanel(state="collapsed"),
    rrb.TimePanel(state="collapsed"),
)


def _save(
    path: Path,
    rec: rr.RecordingStream,
    bp: rrb.Blueprint,
    fill: Callable[[rr.RecordingStream], None],
    tab: str | None = None,
) -> None:
    """Write the recording to a temporary file and rename it into place when complete; ``tab``: the
    name of the tab the viewer opens on (default: the first)."""
    if tab is not None:
        names = [str(getattr(v, "name", "")) for v in getattr(bp.root_container, "contents", [])]
        if tab not in names:
            raise UsageError(f"--open-tab {tab!r}: this recording's tabs are {', '.join(map(repr, names))}")
        bp.root_container.active_tab = names.index(tab)  # type: ignore[union-attr]  (by name: views only)
    with atomic_path(path) as tmp:
        rec.save(str(tmp), default_blueprint=bp)
        fill(rec)
        rec.flush()
        rec.disconnect()
