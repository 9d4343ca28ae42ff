"""Entity paths, recording class ids and the colour code: what every recording names and paints alike."""

from __future__ import annotations

import functools
from enum import Enum

import rerun as rr

from ..data.taxonomy import CATEGORIES, CLASSES, COLORS, Category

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
    SUSPECT = "audit candidate"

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
    Code.SUSPECT: (255, 0, 255),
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


def class_color(category: Category, class_id: int) -> tuple[int, int, int]:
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
