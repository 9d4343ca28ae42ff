"""The analysis document (``momaviz analyze -o FILE``), typed: what ``analyze`` computes and the
report, the tables and the recording read, by attribute. Read and written here only
(``read_analysis_file``, ``analysis_json``). ``schema_version`` 1; a file without slices (written
before they existed) still loads, with none."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import msgspec

from ..data.taxonomy import Category
from ..errors import UsageError
from ..io import dumps_json

SCHEMA_VERSION = 1
NOT_AVAILABLE = "not available"  # a slice kind the data cannot cut (imported data without `visible`)


class ErrorBreakdown(msgspec.Struct):
    """TIDE's error kinds at IoU 0.5: ``counts`` and ``delta_ap`` (the AP each costs) by kind."""

    ap: float | None
    counts: dict[str, int]
    delta_ap: dict[str, float]


class Confusion(msgspec.Struct):
    """Rows ground-truth class (+ background), columns predicted class (+ background), boxes at IoU 0.5."""

    labels: list[str]
    matrix: list[list[int]]


class Rate(msgspec.Struct):
    """Recall per class (None: no instance), over all of them, and the instances counted."""

    per_class: dict[str, float | None]
    all: float | None
    n: int


class PairsFound(msgspec.Struct):
    none: int
    one: int
    both: int


class TwinsAt(msgspec.Struct):
    """At one score threshold: recall on twin instances and on the rest, and twin pairs found."""

    twin: Rate
    rest: Rate
    pairs_found: PairsFound


class Twins(msgspec.Struct):
    """Twin instances (one region, two classes): ``per_threshold`` keyed by the threshold as text."""

    thresholds: list[float]
    pairs: int
    per_threshold: dict[str, TwinsAt]
    verdict: str = ""


class SliceAP(msgspec.Struct, omit_defaults=True):
    """One slice and IoU type: AP at IoU 0.5 per class (None: no instance in it), their mean over
    the classes with instances (``all``), the instances per class and the classes with too few;
    with ``analyze --bootstrap``, 95% intervals of each class's AP and of ``all``."""

    ap: dict[str, float | None]
    all: float | None
    instances: dict[str, int]
    few: list[str]
    ap_ci95: dict[str, list[float] | None] | None = None
    all_ci95: list[float] | None = None


SliceKindBlock = dict[str, dict[str, SliceAP]] | str
"""Per slice name, per IoU type (``bbox``, ``segm``); or ``NOT_AVAILABLE``."""


class CategoryAnalysis(msgspec.Struct):
    """One split and category: ``errors`` per IoU type, ``confusion``, ``twins`` (None for objects)
    and ``slices`` per slice kind."""

    errors: dict[str, ErrorBreakdown]
    confusion: Confusion
    twins: Twins | None
    slices: dict[str, SliceKindBlock] = {}


class MenuOption(msgspec.Struct):
    grasp: str
    score: float


Menu = dict[str, list[MenuOption]]
"""Per task region: the grasp types offered, best first."""


class MenuExample(msgspec.Struct):
    image_id: int
    object: str
    predicted: Menu
    ground_truth: Menu


class MenuObject(msgspec.Struct):
    """A predicted object of a recorded image with its menu; ``bbox_xywh`` in image pixels."""

    object: str
    score: float
    menu: Menu
    bbox_xywh: list[float]


class MenuScores(msgspec.Struct, omit_defaults=True):
    """Predicted menus against the ground truth's: precision and recall of (task, grasp type) pairs
    over the ground-truth objects; ``menus``: the predicted menus of the images a recording shows
    (image id -> objects; not written to the file)."""

    objects_gt: int
    precision: float | None
    recall: float | None
    max_grasps: int
    examples: list[MenuExample]
    menus: dict[int, list[MenuObject]] | None = None


class SplitAnalysis(msgspec.Struct, omit_defaults=True):
    """One split: a ``CategoryAnalysis`` per category with predictions, the grasp menu with all three."""

    objects: CategoryAnalysis | None = None
    grasp_types: CategoryAnalysis | None = None
    task_regions: CategoryAnalysis | None = None
    grasp_menu: MenuScores | None = None

    def of(self, c: Category) -> CategoryAnalysis | None:
        return getattr(self, c.value)


class ClassNamesInfo(msgspec.Struct):
    """A model's own class list: its path, the MOMA classes it lacks (not evaluated), what was dropped."""

    path: str
    not_evaluated: dict[str, list[str]]
    dropped: dict[str, Any]


class AnalysisDoc(msgspec.Struct, omit_defaults=True):
    """The whole analysis of one model: per split (``Split`` value) a ``SplitAnalysis``."""

    twin_iou: float
    splits: dict[str, SplitAnalysis]
    schema_version: int = SCHEMA_VERSION
    model: str | None = None
    class_names: ClassNamesInfo | None = None

    def of(self, split: str, c: Category) -> CategoryAnalysis | None:
        sb = self.splits.get(split)
        return sb.of(c) if sb is not None else None


_FIELD_ORDER = ("schema_version", "twin_iou", "splits", "model", "class_names")


def analysis_json(doc: AnalysisDoc) -> bytes:
    """The file's bytes: indented JSON, ``schema_version`` first; the recording's menus left out."""

    raw = msgspec.to_builtins(doc)
    for sb in raw["splits"].values():
        if "grasp_menu" in sb:
            sb["grasp_menu"].pop("menus", None)
    raw["schema_version"] = doc.schema_version  # (omitted by msgspec as the default)
    ordered = {k: raw[k] for k in _FIELD_ORDER if k in raw}
    return (dumps_json(ordered, 1) + "\n").encode()


def read_analysis_file(path: Path) -> AnalysisDoc:
    """An analysis file; one that is not one (or of a newer schema) is a ``UsageError`` naming it."""
    path = Path(path)
    if not path.is_file():
        raise UsageError(f"{path}: analysis file not found")
    try:
        doc = msgspec.json.decode(path.read_bytes(), type=AnalysisDoc)
    except msgspec.ValidationError as e:
        raise UsageError(f"{path}: not an analysis file (momaviz analyze -o FILE writes one): {e}") from None
    except msgspec.DecodeError as e:
        raise UsageError(f"{path}: malformed JSON ({e})") from None
    if doc.schema_version > SCHEMA_VERSION:
        raise UsageError(
            f"{path}: analysis schema version {doc.schema_version}, this momaviz reads up to {SCHEMA_VERSION}"
        )
    return doc


__all__ = [
    "AnalysisDoc",
    "CategoryAnalysis",
    "ClassNamesInfo",
    "Confusion",
    "ErrorBreakdown",
    "MenuExample",
    "MenuObject",
    "MenuOption",
    "MenuScores",
    "PairsFound",
    "Rate",
    "SliceAP",
    "SplitAnalysis",
    "Twins",
    "TwinsAt",
    "analysis_json",
    "read_analysis_file",
]
