"""How instances become a layer: the drawn instance (``Drawn``), where its label goes (``label_room``),
the boxes and fill of a layer (``make_layer``), the image grid a blueprint lays out and the image panel."""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from enum import Enum

import numpy as np
import rerun.blueprint as rrb

from ..data.dataset import ImageRecord, Instance
from ..data.taxonomy import CATEGORIES, CLASSES, Category, Split
from ..predictions.detections import rle_for_pycocotools
from . import fills
from .fills import RGB
from .legend import legend_rows, legend_view
from .style import INFO, Code, class_color, class_name, label_color, recording_class_id


@dataclass(frozen=True, eq=False)
class Drawn:
    """One instance as a recording draws it. ``box_xyxy`` in image pixels; ``shape`` its mask
    (``fills.Shape``: polygons or an RLE, painted later) or None for a box only; ``box_code`` and
    ``mask_code`` its standing under box IoU and mask IoU; ``detail`` text in its details (the
    selection panel lists them when it is clicked) besides the class (which the annotation context
    names), ``shown`` a short label drawn on the image (only where it is the news) or None;
    ``rank``: where labels compete for room, the higher keeps its label (a prediction's score);
    ``short``: what is drawn where ``shown`` finds no room (``#3`` for ``#3 cup 0.91``), if it does."""

    class_id: int  # 0-based
    box_xyxy: tuple[float, float, float, float]
    shape: fills.Shape | None
    box_code: Code = Code.PLAIN
    mask_code: Code = Code.PLAIN
    detail: str = ""
    shown: str | None = None
    rank: float = 0.0
    short: str | None = None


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
    """Where a box's label is drawn: under the box (the viewer's own place for it, wrapped to the
    box); under it on one line (where wrapped it would take more than ``MAX_LINES``, or reach past
    the image's side); or, where under it would leave the image, above the box, or inside it along
    its bottom edge; or not at all (no room). All but ``BELOW`` are point labels, kept inside the
    image's width."""

    BELOW = "below"
    UNDER = "under"
    ABOVE = "above"
    INSIDE = "inside"
    NONE = "none"


MAX_LINES = 2  # a label wrapped to its box on more lines than this is drawn on one, under the box


def label_room(
    items: Sequence[tuple[tuple[float, float, float, float], str]],
    scale: float,
    height: float | None = None,
    width: float | None = None,
) -> list[Place]:
    """Where each of ``items`` ((box xyxy in image px, label), in priority order) has its label
    drawn in a view at ``scale`` screen px per image px (``place_labels`` with one text each)."""
    return [p for p, _, _ in place_labels([(box, (text,)) for box, text in items], scale, height, width)]


def place_labels(
    items: Sequence[tuple[tuple[float, float, float, float], Sequence[str]]],
    scale: float,
    height: float | None = None,
    width: float | None = None,
) -> list[tuple[Place, str, float]]:
    """Where each of ``items`` ((box xyxy in image px, its label's texts, longest first), in priority
    order) has its label drawn in a view at ``scale`` screen px per image px, and which text. Its
    place is under its box's bottom edge, centred and wrapped to the box's width; where that would
    reach below an image ``height`` px high, above the box (a point label, not wrapped), or where
    that would leave the image's top, inside the box along its bottom edge; one that would wrap on
    more than ``MAX_LINES`` or cross a side of an image ``width`` px wide goes under the box on one
    line (``Place.UNDER``). The third value is the x its text is centred on (a point label's kept
    inside the width). A text whose place
    overlaps, with ``LABEL_GAP_PX`` to spare, a label kept before it gives way to the item's next,
    shorter text (``#3`` for ``#3 cup 0.91``), and the last to ``(Place.NONE, "")``: its text goes
    to the instance's details. Overlapping labels could not be read anyway; the boxes stay, heavier
    and coded."""
    kept: list[tuple[float, float, float, float]] = []
    out: list[tuple[Place, str, float]] = []
    for box, texts in items:
        got: tuple[Place, str, float] = (Place.NONE, "", 0.0)
        for text in texts:
            place, r = _label_rect(box, text, scale, height, width)
            if all(r[0] >= k[2] or r[2] <= k[0] or r[1] >= k[3] or r[3] <= k[1] for k in kept):
                kept.append(r)
                got = (place, text, (r[0] + r[2]) / 2)
                break
        out.append(got)
    return out


def _label_rect(
    box: tuple[float, float, float, float], text: str, scale: float, height: float | None, width: float | None
) -> tuple[Place, tuple[float, float, float, float]]:
    """Where ``text``'s label for ``box`` goes, and the rectangle (image px) it takes there."""
    x0, y0, x1, y1 = box
    wrap = max((x1 - x0) * scale - 4, WRAP_MIN_PX)
    lines = max(1, math.ceil((label_px(text) - LABEL_PAD_PX) / wrap))
    half = (min(label_px(text), wrap + LABEL_PAD_PX) + LABEL_GAP_PX) / 2 / scale
    high = (LABEL_PX + LINE_PX * (lines - 1) + LABEL_GAP_PX) / scale
    cx = (x0 + x1) / 2
    one = (LABEL_PX + LABEL_GAP_PX) / scale  # a point label: one line
    place, top = Place.BELOW, y1
    if lines > MAX_LINES or (width is not None and (cx - half < 0 or cx + half > width)):
        place, high = Place.UNDER, one
    if height is not None and y1 + high > height:
        place, top, high = (Place.ABOVE, y0 - one, one) if y0 - one >= 0 else (Place.INSIDE, y1 - one, one)
    if place is not Place.BELOW:  # a point label: not wrapped, and kept inside the image's width
        half = (label_px(text) + LABEL_GAP_PX) / 2 / scale
        if width is not None:
            cx = min(max(cx, half), max(width - half, half))
    return place, (cx - half, top, cx + half, top + high)


POINT_LABEL_DROP_PX = 3.0  # a point's label hangs about this far below the point (screenshots)


def _fill_of(category: Category, width: int, height: int, items: Sequence[Drawn]) -> fills.Fill | None:
    """The translucent class fills of the items that have a shape, outlined in their mask code."""
    shaped = []
    for d in items:
        if d.shape is None:
            continue
        col = class_color(category, d.class_id)
        shaped.append((d.shape, col, d.mask_code.color or col, d.mask_code.width))
    return fills.Fill(width, height, tuple(shaped), fills.scale_for(width, height)) if shaped else None


def _placed(
    items: Sequence[Drawn], scale: float, height: int, width: int
) -> tuple[list[Drawn], list[Drawn], dict[int, tuple[Place, float]]]:
    """Where each label goes (``label_room``, by rank, ties in ``items``' order): the items (those
    without room unlabelled, their text leading the details), those drawn off their box's top left
    corner, and where (by ``id``: the place and the x the text is centred on)."""
    wanted = sorted((d for d in items if d.shown), key=lambda d: -d.rank)  # stable: ties as given
    texts = [(d.shown or "",) + ((d.short,) if d.short else ()) for d in wanted]
    fits = place_labels([(d.box_xyxy, t) for d, t in zip(wanted, texts, strict=True)], scale, height, width)
    room = {id(d): ok for d, ok in zip(wanted, fits, strict=True)}
    out, moved, places = [], [], {}
    for d in items:
        if id(d) in room:
            at, text, x = room[id(d)]
            if at is Place.NONE:
                d = replace(d, detail=_lead(d.shown or "", d.detail), shown="")  # heavier, unlabelled
            elif text != d.shown:  # only its short text fits: the whole label leads the details
                d = replace(d, detail=_lead(d.shown or "", d.detail), shown=text)
            if at not in (Place.NONE, Place.BELOW):
                moved.append(d)
                places[id(d)] = (at, x)
        out.append(d)
    return out, moved, places


def _moved_labels(moved: list[Drawn], places: dict[int, tuple[Place, float]], color_of: dict[int, RGB],
                  scale: float | None) -> tuple[tuple[str, tuple[float, float], RGB], ...]:  # fmt: skip
    """(text, anchor xy in image px, colour) of the labels drawn as point labels: above their box,
    inside it along its bottom edge, or under it (a point's label hangs below the point)."""
    lift = POINT_LABEL_DROP_PX / scale if scale else 0.0
    px = 1 / (scale or 1.0)
    out = []
    for d in moved:
        at, x = places[id(d)]
        if at is Place.UNDER:
            y = d.box_xyxy[3] + LABEL_GAP_PX * px - lift
        else:
            y = (
                (d.box_xyxy[1] if at is Place.ABOVE else d.box_xyxy[3])
                - (LABEL_PX + LABEL_GAP_PX) * px
                - lift
            )
        out.append((d.shown or "", (x, y), color_of[id(d)]))
    return tuple(out)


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
    fill = _fill_of(category, width, height, items)
    moved: list[Drawn] = []
    places: dict[int, tuple[Place, float]] = {}
    if labelled and scale is not None:
        items, moved, places = _placed(items, scale, height, width)
    its = sorted(items, key=lambda d: labelled and d.shown is not None)  # stable: quiet, then shown
    shown = [(d.shown or "") if labelled and id(d) not in places else "" for d in its]

    def box_color(d: Drawn, label: str) -> RGB:
        # a label in the class colour is drawn in its readable shade, and so is its box
        if d.box_code.color is not None:
            return d.box_code.color
        col = class_color(category, d.class_id)
        return label_color(col) if label else col

    colors = [
        box_color(d, t or (d.shown if id(d) in places else "")) for d, t in zip(its, shown, strict=True)
    ]
    color_of = {id(d): c for d, c in zip(its, colors, strict=True)}
    # a code's colour is never a class colour: any box not in its class colour needs the column
    coded = any(c != class_color(category, d.class_id) for d, c in zip(its, colors, strict=True))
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
        _moved_labels(moved, places, color_of, scale),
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


def image_bounds(sizes: Iterable[tuple[int, int]]) -> rrb.VisualBounds2D | None:
    """The visual bounds every image view of a recording shares: the images' (width, height), all of
    them inside (0 .. the widest, 0 .. the tallest), whatever else is drawn; None without images.

    Without them the viewer fits each view to its own contents, so a view whose labels or boxes
    reach past the image (a prediction's label above its box) frames the same image smaller and
    lower than the view beside it."""
    got = list(sizes)
    if not got:
        return None
    return rrb.VisualBounds2D(
        x_range=[0.0, float(max(w for w, _ in got))], y_range=[0.0, float(max(h for _, h in got))]
    )


def images_tab(
    views: Sequence[rrb.View],
    grid: ImageGrid,
    codes: Sequence[Code],
    name: str,
    info: str = "image",
    row_shares: Sequence[float] | None = None,
) -> rrb.Horizontal:
    """A tab of image ``views`` laid out as ``grid``, with the per-image panel (named ``info``) above
    the legend of ``codes`` beside them (``row_shares``: panel to legend)."""
    side = rrb.Vertical(
        rrb.TextDocumentView(origin=f"/{INFO}", name=info),
        legend_view(legend_rows(codes)),
        row_shares=list(row_shares) if row_shares is not None else None,
    )
    return rrb.Horizontal(
        rrb.Grid(*views, grid_columns=grid.columns), side, column_shares=list(grid.shares), name=name
    )


def image_view(name: str, contents: Sequence[str], bounds: rrb.VisualBounds2D | None,
               origin: str = "/") -> rrb.Spatial2DView:  # fmt: skip
    """A 2D view of an image and its layers (``contents``) framed by ``bounds`` (``image_bounds``)."""
    return rrb.Spatial2DView(name=name, origin=origin, contents=list(contents), visual_bounds=bounds)
