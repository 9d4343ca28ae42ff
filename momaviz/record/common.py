"""What every recording shares: entity paths, the fixed recording id, annotation contexts, the
per-image rows (``Frames``: sent column-wise), the layers of instances, and the atomic save."""

from __future__ import annotations

import functools
import hashlib
import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, replace
from enum import Enum
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from .. import fills
from ..dataset import ImageRecord, Instance, SplitData
from ..detections import rle_for_pycocotools
from ..errors import OutputError, UsageError
from ..io import atomic_path
from ..taxonomy import CATEGORIES, CLASSES, COLORS, Category, Split

APP_ID = "momaviz"
TIMELINE = "image"
IMAGE = "image"
INFO = "info"
TABLES = "tables"
FINDINGS = "findings"
LEGEND = "legend"
FILL_ROOT = "fill"
# Text drawn in a 2D view (legend names, plot titles and ticks) sits on the viewer's label background:
# (239, 239, 239) in its light theme, (28, 28, 28) in its dark one (the viewer follows the system's
# preference; both read from screenshots). This grey is 3.9:1 against either (dark grey was 12:1 on
# light and 1.2:1, unreadable, on dark).
LABEL_TEXT = (119, 119, 119)
LEGEND_SWATCH_X = 40.0  # a legend's names are centred, and up to 19 characters long (about 27 units
# half-width at a legend view's 2 px a unit): the swatches clear them
SWATCH_RING = (128, 128, 128)  # a frame round each swatch: white and black ones show on either theme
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


CLASS_ID_STRIDE = 100  # category k's classes have recording class ids 100 * k + 1, 100 * k + 2, ...


def recording_class_id(category: Category, class_id: int) -> int:
    """The class id a recording gives a 0-based ``class_id`` of ``category``: unique across the
    categories, so that one annotation context names them all; 0 (no class) when it is not in the
    taxonomy (a dataset with defects)."""
    if not 0 <= class_id < len(CLASSES[category]):
        return 0
    return CLASS_ID_STRIDE * CATEGORIES.index(category) + class_id + 1


def annotation_context() -> rr.AnnotationContext:
    """Every class of every category (``recording_class_id``) with its name and colour."""
    return rr.AnnotationContext(
        [
            rr.ClassDescription(
                info=rr.AnnotationInfo(id=recording_class_id(c, i), label=name, color=COLORS[c][i])
            )
            for c in CATEGORIES
            for i, name in enumerate(CLASSES[c])
        ]
    )


def log_contexts(rec: rr.RecordingStream) -> None:
    """The one static annotation context, at the root: it names the classes of every entity (a
    context per category cost a chunk and a column each)."""
    rec.log("/", annotation_context(), static=True)


@dataclass(frozen=True, eq=False)
class Drawn:
    """One instance as a recording draws it. ``box_xyxy`` in image pixels; ``shape`` its mask
    (``fills.Shape``: polygons or an RLE, painted later) or None for a box only; ``box_code`` and
    ``mask_code`` its standing under box IoU and mask IoU; ``detail`` text in its details (the
    selection panel lists them when it is clicked) besides the class (which the annotation context
    names), ``shown`` a short label drawn on the image (only where it is the news) or None;
    ``rank``: where labels compete for room, the higher keeps its label (a prediction's score)."""

    class_id: int  # 0-based
    box_xyxy: tuple[float, float, float, float]
    shape: fills.Shape | None
    box_code: Code = Code.PLAIN
    mask_code: Code = Code.PLAIN
    detail: str = ""
    shown: str | None = None
    rank: float = 0.0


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
        shape: fills.Shape | None = tuple(inst.polygons)
    elif inst.rle is not None:
        shape = rle_for_pycocotools(inst.rle)
    else:
        shape = None
    detail = "" if 0 <= inst.class_id < len(CLASSES[category]) else class_name(category, inst.class_id)
    return Drawn(inst.class_id, inst.bbox_xyxy, shape, box_code, mask_code, detail, shown)


def _color(category: Category, class_id: int) -> tuple[int, int, int]:
    names = COLORS[category]
    return names[class_id] if 0 <= class_id < len(names) else (128, 128, 128)


# A label is drawn in its box's colour on the viewer's label background (see LABEL_TEXT). Relative
# luminance in [0.133, 0.253] reads at 3:1 or more on both themes' backgrounds; the palette's yellow,
# cyan and green are lighter (1.2-2.5:1 on the light theme).
LABEL_LUMINANCE = (0.133, 0.253)


def _linear(v: float) -> float:
    return v / 12.92 if v <= 0.04045 else ((v + 0.055) / 1.055) ** 2.4


def _srgb(v: float) -> float:
    return v * 12.92 if v <= 0.0031308 else 1.055 * v ** (1 / 2.4) - 0.055


@functools.cache  # a handful of class colours, asked for by every labelled box
def label_color(rgb: tuple[int, int, int]) -> tuple[int, int, int]:
    """``rgb`` (sRGB, 0-255) in a shade a label drawn in it can be read in on either viewer theme:
    its linear light scaled (hue kept) towards black, or mixed towards white, into ``LABEL_LUMINANCE``;
    a colour already there is returned as it is."""
    lin = [_linear(c / 255) for c in rgb]
    lum = 0.2126 * lin[0] + 0.7152 * lin[1] + 0.0722 * lin[2]
    lo, hi = LABEL_LUMINANCE
    if lo <= lum <= hi:
        return rgb
    if lum > hi:
        target = hi - 0.01
        lin = [c * target / lum for c in lin]
    else:
        t = (lo + 0.01 - lum) / (1 - lum)
        lin = [c + (1 - c) * t for c in lin]
    r, g, b = (round(_srgb(c) * 255) for c in lin)
    return (r, g, b)


def fill_path(path: str) -> str:
    """Where the fills of layer ``path`` live: under ``/fill``, whose transform (one per image,
    ``Frames.fill_scale``) scales the fill canvas back to image pixels (``fill_path("objects/gt")``
    is ``fill/objects/gt``)."""
    return f"{FILL_ROOT}/{path}"


def layer_contents(path: str) -> list[str]:
    """A 2D view's contents for one layer: the image, the layer's boxes, its fills."""
    return [f"/{IMAGE}", f"/{path}/**", f"/{fill_path(path)}"]


@dataclass(frozen=True, eq=False)
class Boxes:
    """One row of a layer's boxes entity: ``xyxy`` (N, 4) float32 in image pixels, ``class_ids``
    (N,) uint16 (``recording_class_id``), ``radii`` (N,) float32 line radii in UI points,
    ``colors`` (N, 3) uint8 or None (the annotation context's class colours), ``labels`` N strings
    drawn on the image under their boxes ("" draws none) or None (no labels on this row),
    ``details`` N strings shown in the details only (selected, not drawn) or None. ``moved``: labels
    that would hang below the image, drawn above their box (or inside it) instead, as text at
    points: (text, (x, y) of the point its label hangs from, colour) each (``label_path``)."""

    path: str
    xyxy: np.ndarray
    class_ids: np.ndarray
    radii: np.ndarray
    colors: np.ndarray | None
    labels: list[str] | None
    details: list[str] | None
    moved: tuple[tuple[str, tuple[float, float], tuple[int, int, int]], ...] = ()

    @property
    def label_path(self) -> str:
        """The entity of the ``moved`` labels: beside the boxes (``layer/labels``)."""
        return self.path.rsplit("/", 1)[0] + "/labels"


@dataclass(frozen=True, eq=False)
class Layer:
    """One layer of an image: what its fill PNG shows (``fills.Fill``, painted by ``log_frames``; None:
    nothing to fill) and its boxes."""

    path: str
    fill: fills.Fill | None
    boxes: Boxes


QUIET_RADIUS = 1.0  # UI points: the box of an instance that is not the news
SHOWN_RADIUS = 2.0  # a labelled one (an error, a finding) is drawn heavier

# A label is about CHAR_PX a character plus LABEL_PAD_PX wide and LABEL_PX high on screen (LINE_PX
# more for each further line), whatever the zoom; the viewer centres a box's label under its bottom
# edge and wraps it to the box's width on screen less 4 px, at least WRAP_MIN_PX (measured in
# screenshots of the web viewer, and so in the viewer's label layout). The blueprints are laid out
# for a VIEWER_PX viewer: the top bar, tab bar and collapsed time panel take CHROME_PX of its
# height, each view's header VIEW_HEADER_PX.
CHAR_PX, LABEL_PAD_PX, LABEL_PX = 6.0, 10.0, 18.0
LINE_PX, WRAP_MIN_PX, LABEL_GAP_PX = 14.0, 60.0, 2.0
VIEWER_PX = (1600.0, 1000.0)
CHROME_PX, VIEW_HEADER_PX = 100.0, 24.0


def label_px(text: str) -> float:
    """About the width on screen of ``text``'s label on one line, background included (px)."""
    return CHAR_PX * len(text) + LABEL_PAD_PX


@dataclass(frozen=True)
class ImageGrid:
    """How a blueprint lays out its image views: ``views`` in a grid of ``columns``, the grid
    beside the panels at ``shares`` (grid, panels) of the viewer's width."""

    views: int
    columns: int
    shares: tuple[int, int]

    def scale(self, width: int, height: int) -> float:
        """Screen px per image px of a ``width`` x ``height`` image fitted into one of the views
        (``eval``'s 6 views in 2 columns at 4:1: 640 x 276 px each, a 480x270 image at 1.02)."""
        rows = -(-self.views // self.columns)
        vw = VIEWER_PX[0] * self.shares[0] / sum(self.shares) / self.columns
        vh = (VIEWER_PX[1] - CHROME_PX) / rows - VIEW_HEADER_PX
        return min(vw / max(width, 1), vh / max(height, 1))


class Place(Enum):
    """Where a box's label is drawn: under the box (the viewer's own place for it), or, where that
    would leave the image, above the box, or inside it along its bottom edge; or not at all (no room)."""

    BELOW = "below"
    ABOVE = "above"
    INSIDE = "inside"
    NONE = "none"


def label_room(
    items: Sequence[tuple[tuple[float, float, float, float], str]],
    scale: float,
    height: float | None = None,
) -> list[Place]:
    """Where each of ``items`` ((box xyxy in image px, label), in priority order) has its label
    drawn in a view at ``scale`` screen px per image px. Its place is under its box's bottom edge,
    centred and wrapped to the box's width; where that would reach below an image ``height`` px
    high, above the box (a point label, not wrapped), or where that would leave the image's top,
    inside the box along its bottom edge. A label whose place overlaps, with ``LABEL_GAP_PX`` to
    spare, one kept before it is not drawn (``Place.NONE``: its text goes to the instance's
    details). Overlapping labels could not be read anyway; the boxes stay, heavier and coded."""
    kept: list[tuple[float, float, float, float]] = []
    out = []
    for (x0, y0, x1, y1), text in items:
        wrap = max((x1 - x0) * scale - 4, WRAP_MIN_PX)
        lines = max(1, math.ceil((label_px(text) - LABEL_PAD_PX) / wrap))
        half = (min(label_px(text), wrap + LABEL_PAD_PX) + LABEL_GAP_PX) / 2 / scale
        high = (LABEL_PX + LINE_PX * (lines - 1) + LABEL_GAP_PX) / scale
        cx = (x0 + x1) / 2
        place, top = Place.BELOW, y1
        if height is not None and y1 + high > height:
            one = (LABEL_PX + LABEL_GAP_PX) / scale  # a point label: one line
            half = (label_px(text) + LABEL_GAP_PX) / 2 / scale
            place, top, high = (
                (Place.ABOVE, y0 - one, one) if y0 - one >= 0 else (Place.INSIDE, y1 - one, one)
            )
        r = (cx - half, top, cx + half, top + high)
        free = all(r[0] >= k[2] or r[2] <= k[0] or r[1] >= k[3] or r[3] <= k[1] for k in kept)
        if free:
            kept.append(r)
        out.append(place if free else Place.NONE)
    return out


POINT_LABEL_DROP_PX = 3.0  # a point's label hangs about this far below the point (screenshots)


def make_layer(
    path: str,
    category: Category,
    width: int,
    height: int,
    items: Sequence[Drawn],
    labelled: bool = True,
    scale: float | None = None,
) -> Layer:
    """``items`` as a layer: ``fill_path(path)`` (translucent class fills with code-coloured
    outlines) and ``path/boxes``: one entity for all the boxes (one chunk and one schema, not two),
    the quiet ones first, then, if ``labelled``, those with a short visible label (``Drawn.shown``),
    heavier and on top (in their class colour's ``label_color`` shade, so the label reads); the class
    (from the annotation context) and ``detail`` in its details (shown when selected). With
    ``scale`` (screen px per image px of the view, ``ImageGrid.scale``), a label that would overlap
    one of a higher ``rank`` (or, at equal rank, earlier in ``items``) is not drawn: ``label_room``;
    its text leads its details instead."""
    shaped = []
    for d in items:
        if d.shape is None:
            continue
        col = _color(category, d.class_id)
        shaped.append((d.shape, col, d.mask_code.color or col, d.mask_code.width))
    fill = fills.Fill(width, height, tuple(shaped), fills.scale_for(width, height)) if shaped else None
    moved: list[Drawn] = []
    places: dict[int, Place] = {}
    if labelled and scale is not None:
        wanted = sorted((d for d in items if d.shown), key=lambda d: -d.rank)  # stable: ties as given
        fits = label_room([(d.box_xyxy, d.shown or "") for d in wanted], scale, height)
        room = {id(d): ok for d, ok in zip(wanted, fits, strict=True)}
        out = []
        for d in items:
            at = room.get(id(d), Place.BELOW)
            if at is Place.NONE:
                d = replace(d, detail=_lead(d.shown or "", d.detail), shown="")  # heavier, unlabelled
            elif at is not Place.BELOW:
                moved.append(d)
                places[id(d)] = at
            out.append(d)
        items = out
    its = sorted(items, key=lambda d: labelled and d.shown is not None)  # stable: quiet, then shown
    shown = [(d.shown or "") if labelled and id(d) not in places else "" for d in its]

    def box_color(d: Drawn, label: str) -> tuple[int, int, int]:
        # a label in the class colour is drawn in its readable shade, and so is its box
        if d.box_code.color is not None:
            return d.box_code.color
        col = _color(category, d.class_id)
        return label_color(col) if label else col

    colors = [
        box_color(d, t or (d.shown if id(d) in places else "")) for d, t in zip(its, shown, strict=True)
    ]
    color_of = {id(d): c for d, c in zip(its, colors, strict=True)}
    lift = POINT_LABEL_DROP_PX / scale if scale else 0.0
    moved_labels = tuple(
        (
            d.shown or "",
            (
                (d.box_xyxy[0] + d.box_xyxy[2]) / 2,
                (d.box_xyxy[1] if places[id(d)] is Place.ABOVE else d.box_xyxy[3])
                - (LABEL_PX + LABEL_GAP_PX) / (scale or 1.0)
                - lift,
            ),
            color_of[id(d)],
        )
        for d in moved
    )
    # a code's colour is never a class colour: any box not in its class colour needs the column
    coded = any(c != _color(category, d.class_id) for d, c in zip(its, colors, strict=True))
    boxes = Boxes(
        f"{path}/boxes",
        np.array([d.box_xyxy for d in its], np.float32).reshape(-1, 4),
        np.array([recording_class_id(category, d.class_id) for d in its], np.uint16),
        np.array(
            [SHOWN_RADIUS if labelled and d.shown is not None else QUIET_RADIUS for d in its], np.float32
        ),
        # plain boxes take the class colour from the annotation context
        np.array(colors, np.uint8).reshape(-1, 3) if coded else None,
        shown if any(shown) else None,
        [d.detail for d in its] if any(d.detail for d in its) else None,
        moved_labels,
    )
    return Layer(path, fill, boxes)


def _lead(label: str, detail: str) -> str:
    """An undrawn label leading the details: ``FP 0.63`` (the score already in it), or
    ``bottle 0.79 | carry: cylindrical``."""
    return label if not detail or detail in label else f"{label} | {detail}"


def image_md(split: Split, img: ImageRecord, extra_md: str = "") -> str:
    """The per-image panel: split, file, id, size, instances per category, then ``extra_md``."""
    counts = " | ".join(f"{c.value}: {len(img.of(c))}" for c in CATEGORIES)
    return f"**{split.display}** `{img.file_name}` (id {img.id}, {img.width}x{img.height})\n\n{counts}\n{extra_md}"


FRAME_BATCH = 64  # images per column-wise send: one chunk per entity and batch
IMAGE_DRAW_ORDER = -20.0  # under encoded images' default (-10): one column on /image, not on every fill
DETAIL = "detail"  # a box's text shown when it is selected, not drawn (an AnyValues component)


class Frames:
    """The per-image rows of a recording, buffered and sent column-wise (``send_columns``) every
    ``FRAME_BATCH`` images: a chunk per entity and batch instead of an archetype per row.

    The viewer reads each component at its latest time, so once an entity has had a component
    (colours, labels, details), every later row states it (an empty list where it has none):
    a row without would show the previous image's. A component no row has had yet is not sent at
    all (every one costs a column in each chunk and in the file's schema), but ``show_labels``
    always is: off on a row without labels, else the viewer would label the boxes with their
    class names. A row with no image or no fill is a ``Clear`` (nothing lingers either). Encoded
    images go without a media type: the viewer reads it from the bytes (JPEG, PNG)."""

    def __init__(self, rec: rr.RecordingStream) -> None:
        self.rec = rec
        self._blobs: dict[str, list[tuple[int, bytes | None, float | None]]] = {}
        self._texts: dict[str, list[tuple[int, str]]] = {}
        self._boxes: dict[str, list[tuple[int, Boxes]]] = {}
        self._scales: list[tuple[int, float]] = []
        self._had: set[tuple[str, str]] = set()  # (entity, optional component) sent so far
        self._pending = 0

    def blob(self, frame: int, path: str, blob: bytes | None, draw_order: float | None = None) -> None:
        """An encoded image (JPEG, PNG) at ``frame``; None or empty: a ``Clear``."""
        self._blobs.setdefault(path, []).append((frame, blob or None, draw_order))

    def text(self, frame: int, path: str, md: str) -> None:
        """A markdown document at ``frame``."""
        self._texts.setdefault(path, []).append((frame, md))

    def image(self, frame: int, contents: bytes | None, info_md: str) -> None:
        """The image as its file's bytes (no re-encode), drawn under everything (``IMAGE_DRAW_ORDER``:
        the fills, encoded images too, keep the default order above it, the boxes theirs above
        those), and its info panel."""
        self.blob(frame, IMAGE, contents, IMAGE_DRAW_ORDER)
        self.text(frame, INFO, info_md)

    def fill_scale(self, frame: int, scale: float) -> None:
        """The scale of ``frame``'s fill canvases (``fills.scale_for`` of its image): ``/fill``'s
        transform at that frame scales them back to image pixels."""
        self._scales.append((frame, scale))

    def layer(self, frame: int, layer: Layer, png: bytes | None) -> None:
        """A layer's fill (``png``, painted from ``layer.fill``) and boxes at ``frame``."""
        self.blob(frame, fill_path(layer.path), png)
        b = layer.boxes
        self._boxes.setdefault(b.path, []).append((frame, b))

    def next_frame(self) -> None:
        self._pending += 1
        if self._pending >= FRAME_BATCH:
            self.flush()

    def _send(self, path: str, frames: Sequence[int], columns: Iterable[rr.ComponentColumn]) -> None:
        self.rec.send_columns(path, indexes=[rr.TimeColumn(TIMELINE, sequence=frames)], columns=columns)

    def _has(self, path: str, part: str, rows: Sequence[object | None]) -> bool:
        """Whether ``path`` sends its optional ``part`` in this batch: some row has it, or an earlier
        batch sent it."""
        if any(r is not None for r in rows):
            self._had.add((path, part))
        return (path, part) in self._had

    def flush(self) -> None:
        """Send every buffered row."""
        if self._scales:
            cols = rr.Transform3D.columns(scale=[(1 / k, 1 / k, 1.0) for _, k in self._scales])
            self._send(FILL_ROOT, [f for f, _ in self._scales], cols)
        for path, rows in self._blobs.items():
            full = [r for r in rows if r[1] is not None]
            if full:
                orders = [r[2] for r in full]
                cols = rr.EncodedImage.columns(
                    blob=[r[1] for r in full], draw_order=orders if None not in orders else None
                )
                self._send(path, [r[0] for r in full], cols)
            empty = [r[0] for r in rows if r[1] is None]
            if empty:
                self._send(path, empty, rr.Clear.columns(is_recursive=[False] * len(empty)))
        for path, trows in self._texts.items():
            cols = rr.TextDocument.columns(
                text=[t for _, t in trows], media_type=[rr.MediaType.MARKDOWN] * len(trows)
            )
            self._send(path, [f for f, _ in trows], cols)
        for path, brows in self._boxes.items():
            bs = [b for _, b in brows]
            n = [len(b.xyxy) for b in bs]
            xyxy = np.concatenate([b.xyxy for b in bs])
            cols = list(
                rr.Boxes2D.columns(
                    centers=(xyxy[:, :2] + xyxy[:, 2:]) / 2,
                    half_sizes=(xyxy[:, 2:] - xyxy[:, :2]) / 2,
                    class_ids=np.concatenate([b.class_ids for b in bs]),
                    radii=rr.Radius.ui_points(np.concatenate([b.radii for b in bs])),
                ).partition(n)
            )
            if self._has(path, "colors", [b.colors for b in bs]):
                colors = [b.colors for b in bs if b.colors is not None]
                cols += rr.Boxes2D.columns(
                    colors=np.concatenate(colors) if colors else np.zeros((0, 3), np.uint8)
                ).partition(_lengths(n, [b.colors for b in bs]))
            # always said: without it the viewer shows the class names of up to 30 boxes (its fallback)
            cols += rr.Boxes2D.columns(show_labels=np.array([b.labels is not None for b in bs]))
            if self._has(path, "labels", [b.labels for b in bs]):
                cols += rr.Boxes2D.columns(labels=[t for b in bs for t in b.labels or []]).partition(
                    _lengths(n, [b.labels for b in bs])
                )
            if self._has(path, DETAIL, [b.details for b in bs]):
                cols += rr.AnyValues.columns(**{DETAIL: [t for b in bs for t in b.details or []]}).partition(
                    _lengths(n, [b.details for b in bs])
                )
            self._send(path, [f for f, _ in brows], cols)
            self._moved(bs[0].label_path, [f for f, _ in brows], [b.moved for b in bs])
        self._blobs, self._texts, self._boxes, self._scales = {}, {}, {}, []
        self._pending = 0

    def _moved(self, path: str, frames: Sequence[int], rows: Sequence[tuple]) -> None:
        """The labels drawn above (or inside) their boxes (``Boxes.moved``) as text at invisible
        points, once the entity has had any (a row with none then says so: an empty list)."""
        if not self._has(path, "points", [r or None for r in rows]):
            return
        n = [len(r) for r in rows]
        flat = [m for r in rows for m in r]
        cols = list(
            rr.Points2D.columns(
                positions=np.array([xy for _, xy, _ in flat], np.float32).reshape(-1, 2),
                labels=[t for t, _, _ in flat],
                colors=np.array([c for _, _, c in flat], np.uint8).reshape(-1, 3),
                radii=np.full(len(flat), 0.01, np.float32),  # the point itself: not seen
            ).partition(n)
        )
        cols += rr.Points2D.columns(show_labels=np.ones(len(rows), bool))
        self._send(path, frames, cols)


def _lengths(n: Sequence[int], parts: Sequence[object | None]) -> list[int]:
    """Each row's count of an optional per-instance component: its boxes where it has it, else 0."""
    return [k if p is not None else 0 for k, p in zip(n, parts, strict=True)]


@dataclass(frozen=True, eq=False)
class Frame:
    """One image as a recording logs it: the file's bytes (JPEG or PNG), the info panel's markdown
    and the layers."""

    contents: bytes | None
    info_md: str
    layers: Sequence[Layer]


def log_frames(
    frames: Frames,
    items: Iterable[Frame],
    workers: int = 0,
    progress: Callable[[int], None] | None = None,
    opens_on_first: int | None = None,
) -> int:
    """Log ``items`` at frames 0, 1, ... with their layers' fills painted (``fills.render_stream``:
    in ``workers`` processes, or in line for 0); returns the images logged.

    The viewer opens a recording on the last frame of its timeline. With ``opens_on_first`` (the
    number of items) they are logged the other way round, the first item at the last frame: the
    image an order puts first (the most errors) is the one the viewer opens on, and stepping back
    through the timeline reads the order on from there."""
    n = 0
    for fr, pngs in fills.render_stream(((f, [la.fill for la in f.layers]) for f in items), workers):
        at = n if opens_on_first is None else opens_on_first - 1 - n
        frames.image(at, fr.contents, fr.info_md)
        scale = next((la.fill.scale for la in fr.layers if la.fill is not None), None)
        if scale is not None:  # (a frame without fills has nothing to scale)
            frames.fill_scale(at, scale)
        for layer, png in zip(fr.layers, pngs, strict=True):
            frames.layer(at, layer, png)
        frames.next_frame()
        n += 1
        if progress:
            progress(1)
    return n


@dataclass(frozen=True, eq=False)
class LegendMarks:
    """A legend as marks in a 2D scene: ``swatch_centers`` (K, 2) float32 with ``swatch_colors`` K
    RGB (half size ``LEGEND_SWATCH_HALF``), and ``name_points`` (R, 2) float32 with ``names`` R
    (headings included), labels centred on their point."""

    swatch_centers: np.ndarray
    swatch_colors: list[tuple[int, int, int]]
    name_points: np.ndarray
    names: list[str]


LEGEND_SWATCH_HALF = 3.5


def swatch_boxes(
    m: LegendMarks, scale: float = 1.0
) -> tuple[np.ndarray, list[tuple[int, int, int]], np.ndarray]:
    """Boxes2D arrays drawing ``m``'s swatches as solid squares (half size ``LEGEND_SWATCH_HALF *
    scale``, in scene units, so they scale with the view like the rows) each in a thin grey frame:
    (2K, 4) float32 XYWH boxes (frames first), their 2K colours, and their (2K,) float32 radii in
    scene units (an outline of radius r round a box of half size r fills it)."""
    h = LEGEND_SWATCH_HALF * scale / 2  # fill: box and line of half the swatch's half size
    ring_half, ring_r = LEGEND_SWATCH_HALF * scale + 0.5 * scale, 0.5 * scale
    c = m.swatch_centers.reshape(-1, 2)
    boxes = np.concatenate(
        [
            np.hstack([c - ring_half, np.full_like(c, 2 * ring_half)]),
            np.hstack([c - h, np.full_like(c, 2 * h)]),
        ]
    )
    radii = np.array([ring_r] * len(c) + [h] * len(c), np.float32)
    return boxes.astype(np.float32), [SWATCH_RING] * len(c) + list(m.swatch_colors), radii


LegendEntry = tuple[str, tuple[int, int, int] | None]
"""A legend row: its name and its swatch's colour (None: a heading, no swatch)."""


CODE_PARTS = ("box colour: box IoU", "outline: mask IoU", "fill: its class")
"""What each part of a drawn instance is coloured by, in an evaluation's legend (a white box with a
magenta outline: a box match whose mask is a false positive)."""


def legend_entries(codes: Sequence[Code]) -> list[LegendEntry]:
    """The legend of ``codes`` and the class colours: the codes (after the match codes, what the box,
    outline and fill each show: ``CODE_PARTS``), then each category's heading and classes."""
    rows: list[LegendEntry] = [(c.value, c.color or (200, 200, 200)) for c in codes]
    if {Code.TP, Code.FP, Code.FN} & set(codes):  # a box and its outline are coded apart
        rows += [(n, None) for n in CODE_PARTS]
    for cat in CATEGORIES:
        rows.append((cat.value.upper().replace("_", " "), None))
        rows += [(n, COLORS[cat][i]) for i, n in enumerate(CLASSES[cat])]
    return rows


def legend_rows(codes: Sequence[Code]) -> int:
    """Rows of the legend of ``codes`` (``legend_entries``)."""
    return len(legend_entries(codes))


def legend_marks(
    rows: Sequence[LegendEntry], x0: float = 0.0, scale: float = 1.0, swatch_x: float = LEGEND_SWATCH_X
) -> LegendMarks:
    """``rows`` as marks, a row every ``10 * scale`` units from y = 0; names centred on x = ``x0``
    (Rerun centres labels on their point), swatches ``swatch_x * scale`` to the right (half size
    ``LEGEND_SWATCH_HALF * scale``). Labels keep their screen size: ``scale`` fits the rows to the
    view's zoom, and ``swatch_x`` clears the longest name at that zoom."""
    ys = np.arange(len(rows), dtype=np.float32) * 10 * scale
    sw = [(y, c) for y, (_, c) in zip(ys, rows, strict=True) if c is not None]
    return LegendMarks(
        np.array([(x0 + swatch_x * scale, y) for y, _ in sw], np.float32).reshape(-1, 2),
        [c for _, c in sw],
        np.stack(
            [np.full_like(ys, x0), ys - LEGEND_LABEL_DROP * scale], 1
        ),  # a label is drawn below its point
        [n for n, _ in rows],
    )


def log_legend(rec: rr.RecordingStream, codes: Sequence[Code]) -> None:
    """A static legend of ``codes`` and the class colours at ``/legend`` (``legend_marks``)."""
    m = legend_marks(legend_entries(codes))
    boxes, colors, radii = swatch_boxes(m)
    rec.log(
        LEGEND,
        rr.Boxes2D(array=boxes, array_format=rr.Box2DFormat.XYWH, colors=colors, radii=radii),
        rr.Points2D(
            m.name_points, labels=m.names, colors=[LABEL_TEXT] * len(m.names), radii=0.01, show_labels=True
        ),
        static=True,
    )


def legend_view(rows: int) -> rrb.Spatial2DView:
    """A view of the ``/legend`` of ``rows`` rows."""
    return rrb.Spatial2DView(
        name="legend",
        origin=f"/{LEGEND}",
        visual_bounds=rrb.VisualBounds2D(x_range=[-30, LEGEND_SWATCH_X + 8], y_range=[-10, rows * 10]),
    )


def read_image(data: SplitData, img: ImageRecord) -> bytes:
    """The image file's bytes (empty when it is missing: a dataset with defects)."""
    path = data.image_path(img)
    return path.read_bytes() if path.is_file() else b""


_PANELS = (
    rrb.BlueprintPanel(state="collapsed"),
    rrb.SelectionPanel(state="collapsed"),
    rrb.TimePanel(state="collapsed"),
)


def _save(
    path: Path,
    rec: rr.RecordingStream,
    bp: rrb.Blueprint,
    fill: Callable[[rr.RecordingStream, Frames], None],
    tab: str | None = None,
) -> None:
    """Write the recording to a temporary file and rename it into place when complete: ``fill``
    logs the static entities to the stream and the per-image rows to the ``Frames`` (sent as they
    fill up, and the rest at the end); ``tab``: the name of the tab the viewer opens on (default:
    the first; ``outer/inner`` for a tab in a tab)."""
    if tab is not None:
        tabs = bp.root_container
        for part in tab.split("/"):
            names = [str(getattr(v, "name", "")) for v in getattr(tabs, "contents", [])]
            if part not in names:
                raise UsageError(
                    f"--open-tab {tab!r}: no tab {part!r} here; its tabs are {', '.join(map(repr, names))}"
                )
            tabs.active_tab = names.index(part)  # type: ignore[union-attr]
            tabs = tabs.contents[names.index(part)]  # type: ignore[union-attr]
    with atomic_path(path, "the recording") as tmp:
        try:
            rec.save(str(tmp), default_blueprint=bp)
            frames = Frames(rec)
            fill(rec, frames)
            frames.flush()
            _flush(rec, tmp)
            rec.disconnect()
        except RuntimeError as e:  # Rust's file writer stopped; it does not say why: ask the disk
            rr.unregister_shutdown()  # its at-exit flush of this stream would wait for ever too
            raise _writer_failed(Path(path), tmp, e) from None


FLUSH_STEP = 1.0  # s: rerun's flush is asked this long at a time
FLUSH_STALL = 60.0  # s of flushing without the file growing: its writer is gone


def _disk_full(tmp: Path) -> bool:
    import shutil

    try:
        return shutil.disk_usage(tmp.parent).free < (1 << 20)
    except OSError:
        return False


def _flush(rec: rr.RecordingStream, tmp: Path) -> None:
    """``rec.flush()`` with a bound. Once rerun's file writer has died (a full disk) its flush can
    wait for ever (seen in a test process, racing with the writer's end); so it is asked a second
    at a time, and a full disk, or a minute without the file growing, ends it (``RuntimeError``)."""
    import time

    last, since = -1, time.monotonic()
    while True:
        try:
            rec.flush(timeout_sec=FLUSH_STEP)
            return
        except Exception as e:  # noqa: BLE001  (a timeout, or the writer stopped: rerun's own errors)
            if "shut down" in str(e) or _disk_full(tmp):
                raise RuntimeError(str(e)) from None
            size = tmp.stat().st_size if tmp.exists() else -1
            if size != last:
                last, since = size, time.monotonic()
            elif time.monotonic() - since > FLUSH_STALL:
                raise RuntimeError("its file writer stopped writing") from None


def _writer_failed(path: Path, tmp: Path, e: RuntimeError) -> OutputError:
    """The one line for a recording whose file writer stopped (a full disk, as a rule)."""
    reason = "no space left on device" if _disk_full(tmp) else f"the file writer stopped ({e})"
    return OutputError(f"{path}: cannot write the recording: {reason}")
