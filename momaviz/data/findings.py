"""What ``check`` and ``eval`` say about a dataset: a ``Finding`` (kind, where, a sentence) and its
severity. ``validate`` finds the rules' findings, ``check`` MOMA's own."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from enum import StrEnum

from .taxonomy import Category, Split


class Severity(StrEnum):
    ERROR = "error"  # eval refuses the file; check exits 1
    WARNING = "warning"  # scored as COCO scores it; reported once per kind and file with a count


class FindingKind(StrEnum):
    MISSING_IMAGE = "missing_image"
    UNREADABLE_IMAGE = "unreadable_image"
    SIZE_MISMATCH = "size_mismatch"
    BAD_IMAGE_SIZE = "bad_image_size"
    DUPLICATE_IMAGE_ID = "duplicate_image_id"
    DUPLICATE_ANNOTATION_ID = "duplicate_annotation_id"
    BAD_ANNOTATION_ID = "bad_annotation_id"
    IMAGE_LIST_MISMATCH = "image_list_mismatch"
    IMAGE_SIZE_DIFFERS = "image_size_differs"
    UNKNOWN_IMAGE_ID = "unknown_image_id"
    MISSING_FIELD = "missing_field"
    MALFORMED_FIELD = "malformed_field"
    MALFORMED_BOX = "malformed_box"
    MALFORMED_AREA = "malformed_area"
    MALFORMED_RLE = "malformed_rle"
    DEGENERATE_POLYGON = "degenerate_polygon"
    UNKNOWN_CATEGORY = "unknown_category"
    UNKNOWN_CLASS_NAME = "unknown_class_name"
    AMBIGUOUS_CATEGORIES = "ambiguous_categories"
    DUPLICATE_FILE_NAME = "duplicate_file_name"
    CLASSES_REMAPPED = "classes_remapped"
    OUT_OF_BOUNDS = "out_of_bounds"
    BOX_MISMATCH = "box_mismatch"
    CROWD_REGION = "crowd_region"
    NO_ISCROWD = "no_iscrowd"
    REGION_OUTSIDE_OBJECTS = "region_outside_objects"
    OBJECT_WITHOUT_GRASP_TYPES = "object_without_grasp_types"
    UNANNOTATED_IMAGE = "unannotated_image"


WARNING_KINDS = frozenset(
    {
        FindingKind.OUT_OF_BOUNDS,
        FindingKind.BOX_MISMATCH,
        FindingKind.CROWD_REGION,
        FindingKind.NO_ISCROWD,
        FindingKind.REGION_OUTSIDE_OBJECTS,
        FindingKind.OBJECT_WITHOUT_GRASP_TYPES,
        FindingKind.UNANNOTATED_IMAGE,
        FindingKind.CLASSES_REMAPPED,
    }
)


@dataclass(frozen=True)
class Finding:
    """One problem: what, where (split, file, image, annotation) and a human sentence. ``count``:
    how many entries a grouped warning stands for (the message names the first)."""

    kind: FindingKind
    split: Split
    file: str
    message: str
    image_id: int | None = None
    annotation_id: int | None = None
    category: Category | None = None
    count: int = 1

    @property
    def severity(self) -> Severity:
        return Severity.WARNING if self.kind in WARNING_KINDS else Severity.ERROR

    def to_json(self) -> dict:
        d = asdict(self)
        d["kind"] = self.kind.value
        d["severity"] = self.severity.value
        d["split"] = self.split.value
        d["category"] = self.category.value if self.category else None
        return d
