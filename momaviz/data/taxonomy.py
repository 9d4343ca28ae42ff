"""The MOMA taxonomy: categories, classes (thesis order), ids, colours and split names.

COCO category ids are 1-based, YOLO class ids 0-based; both follow the class order below.
"""

from __future__ import annotations

import re
from enum import StrEnum

from ..errors import UsageError


class Category(StrEnum):
    """The three annotation categories of MOMA."""

    OBJECTS = "objects"
    GRASP_TYPES = "grasp_types"
    TASK_REGIONS = "task_regions"


CATEGORIES: tuple[Category, ...] = (Category.OBJECTS, Category.GRASP_TYPES, Category.TASK_REGIONS)

CLASSES: dict[Category, tuple[str, ...]] = {
    Category.OBJECTS: ("bottle", "cup", "hammer", "knife"),
    Category.GRASP_TYPES: (
        "adducted_thumb",
        "cylindrical",
        "hook",
        "lateral_tripod",
        "light_tool",
        "precision_disk",
        "prismatic_4_finger",
    ),
    Category.TASK_REGIONS: ("carry", "handover", "use"),
}

# Display colours (RGB), one per class, distinct within a category.
_PALETTE: tuple[tuple[int, int, int], ...] = (
    (230, 25, 75),
    (60, 180, 75),
    (255, 225, 25),
    (0, 130, 200),
    (245, 130, 48),
    (145, 30, 180),
    (70, 240, 240),
)
COLORS: dict[Category, tuple[tuple[int, int, int], ...]] = {
    c: tuple(_PALETTE[i] for i in range(len(CLASSES[c]))) for c in CATEGORIES
}


class Split(StrEnum):
    """The five MOMA splits; the value is the on-disk folder name."""

    TRAIN_S = "train-s"
    VAL_S1 = "val-s1"
    VAL_S2 = "val-s2"
    TEST_S = "test-s"
    TEST_I = "test-i"

    @property
    def display(self) -> str:
        """The thesis spelling: Train-S, Val-S1, ..."""
        return _DISPLAY[self]


_DISPLAY = {
    Split.TRAIN_S: "Train-S",
    Split.VAL_S1: "Val-S1",
    Split.VAL_S2: "Val-S2",
    Split.TEST_S: "Test-S",
    Split.TEST_I: "Test-I",
}
SPLITS: tuple[Split, ...] = tuple(Split)
EVAL_SPLITS: tuple[Split, ...] = (Split.VAL_S1, Split.VAL_S2, Split.TEST_S, Split.TEST_I)
VALIDATION_SPLITS: tuple[Split, ...] = (Split.VAL_S1, Split.VAL_S2)
TEST_SPLITS: tuple[Split, ...] = (Split.TEST_S, Split.TEST_I)


def parse_split(name: str) -> Split:
    """Accept either spelling (``Val-S1`` or ``val-s1``, any case)."""
    key = name.strip().lower().replace("_", "-")
    for s in SPLITS:
        if s.value == key:
            return s
    raise UsageError(f"unknown split {name!r}: expected one of {', '.join(s.display for s in SPLITS)}")


def parse_category(name: str) -> Category:
    key = name.strip().lower().replace("-", "_")
    for c in CATEGORIES:
        if c.value == key:
            return c
    raise UsageError(f"unknown category {name!r}: expected one of {', '.join(c.value for c in CATEGORIES)}")


def num_classes(category: Category) -> int:
    return len(CLASSES[category])


def coco_id(category: Category, class_name: str) -> int:
    """1-based COCO category id of ``class_name``."""
    return CLASSES[category].index(class_name) + 1


def class_name(category: Category, coco_category_id: int) -> str:
    return CLASSES[category][coco_category_id - 1]


def coco_categories(category: Category) -> list[dict]:
    """The ``categories`` list of a COCO file for ``category``."""
    return [
        {"id": i + 1, "name": n, "supercategory": category.value} for i, n in enumerate(CLASSES[category])
    ]


def normalise_name(name: str) -> str:
    """A class name as the taxonomy spells it: lower case, runs of spaces and hyphens as ``_``
    (``Adducted Thumb`` and ``prismatic-4-finger`` are ``adducted_thumb``, ``prismatic_4_finger``)."""
    return re.sub(r"[\s\-]+", "_", name.strip().lower())


def find_class(name: str, category: Category | None = None) -> tuple[Category, int] | None:
    """(category, 0-based class) of ``name`` after ``normalise_name``, among ``category``'s classes
    or all three categories' (class names are unique across them); ``None`` if no class has it."""
    key = normalise_name(name)
    for c in (category,) if category is not None else CATEGORIES:
        if key in CLASSES[c]:
            return c, CLASSES[c].index(key)
    return None


def as_dict() -> dict:
    """The taxonomy as plain JSON data (for manifests and checkpoints)."""
    return {c.value: list(CLASSES[c]) for c in CATEGORIES}
