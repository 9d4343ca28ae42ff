"""Dataset validation: ``check_dataset`` returns findings (data); the CLI prints them.

The per-file rules are ``validate``'s (the ones ``eval`` refuses by); on top of them ``check`` opens
the images (existence, size) and checks MOMA's own consistency (regions inside objects)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import msgspec

from ..errors import DatasetError
from . import upright
from .dataset import (
    ImageRecord,
    SplitData,
    annotation_path,
    available_splits,
    load_split,
    read_split_bytes,
    shares_inside,
)
from .findings import Finding, FindingKind, Severity
from .split_stats import SplitStatistics, split_statistics
from .taxonomy import CATEGORIES, Category, Split
from .validate import validate_split

__all__ = ["CheckReport", "Finding", "FindingKind", "Severity", "SplitReport", "check_dataset", "check_split"]

# A grasp-type or task region counts as "on an object" when at least this share of it lies inside one.
INSIDE_SHARE = 0.5


@dataclass(frozen=True)
class SplitReport:
    split: Split
    counts: SplitStatistics
    findings: tuple[Finding, ...]
    data: SplitData | None = field(default=None, compare=False, repr=False)  # the records checked


@dataclass(frozen=True)
class CheckReport:
    root: Path
    splits: tuple[SplitReport, ...]

    @property
    def findings(self) -> list[Finding]:
        return [f for s in self.splits for f in s.findings]

    @property
    def errors(self) -> list[Finding]:
        return [f for f in self.findings if f.severity is Severity.ERROR]

    @property
    def warnings(self) -> list[Finding]:
        return [f for f in self.findings if f.severity is Severity.WARNING]

    @property
    def clean(self) -> bool:
        """No errors (warnings may remain: they do not change a number)."""
        return not self.errors

    def to_json(self) -> dict:
        return {
            "root": str(self.root),
            "clean": self.clean,
            "errors": len(self.errors),
            "warnings": len(self.warnings),
            "splits": [
                {
                    "split": s.split.value,
                    "counts": msgspec.to_builtins(s.counts),
                    "findings": [f.to_json() for f in s.findings],
                }
                for s in self.splits
            ],
        }


def _image_file_checks(data: SplitData, rec: ImageRecord) -> list[Finding]:
    """The image file of ``rec``: there, readable, and of the size the annotation files give."""
    path = data.image_path(rec)
    rel_img = str(path.relative_to(data.root))
    if not path.is_file():
        return [Finding(FindingKind.MISSING_IMAGE, data.split, rel_img, f"image file {rec.file_name} not found",
                        image_id=rec.id)]  # fmt: skip
    try:
        size, stored, turned = upright.sizes(path)
    except DatasetError:
        return [
            Finding(
                FindingKind.UNREADABLE_IMAGE,
                data.split,
                rel_img,
                "image file cannot be read",
                image_id=rec.id,
            )
        ]
    if size != (rec.width, rec.height):
        return [Finding(FindingKind.SIZE_MISMATCH, data.split, rel_img,
                        upright.size_mismatch(size, stored, turned, (rec.width, rec.height)), image_id=rec.id)]  # fmt: skip
    return []


def structure_checks(data: SplitData, rec: ImageRecord) -> list[Finding]:
    """MOMA's own consistency on one image: annotated at all, every grasp-type and task region
    (mostly) inside an object (``INSIDE_SHARE`` of it), every object carrying a grasp-type region."""
    out: list[Finding] = []
    split = data.split
    objects = [o for o in rec.of(Category.OBJECTS) if o.polygons]
    if not any(rec.of(c) for c in CATEGORIES):
        rel_img = str(data.image_path(rec).relative_to(data.root))
        out.append(Finding(FindingKind.UNANNOTATED_IMAGE, split, rel_img, f"{rec.file_name} has no annotation",
                           image_id=rec.id))  # fmt: skip
    has_part = [False] * len(objects)
    for c in (Category.GRASP_TYPES, Category.TASK_REGIONS):
        rel = str(annotation_path(data.root, split, c).relative_to(data.root))
        regions = [g for g in rec.of(c) if g.polygons and g.area != 0]
        for inst, shares in zip(regions, shares_inside(regions, objects), strict=True):
            if not shares or max(shares) < INSIDE_SHARE:
                out.append(Finding(FindingKind.REGION_OUTSIDE_OBJECTS, split, rel,
                                   f"annotation {inst.id} on {rec.file_name}: {c.value} region lies outside every object",
                                   rec.id, inst.id, c))  # fmt: skip
            elif c is Category.GRASP_TYPES:
                for k, s in enumerate(shares):
                    if s >= INSIDE_SHARE:
                        has_part[k] = True
    rel_obj = str(annotation_path(data.root, split, Category.OBJECTS).relative_to(data.root))
    out += [
        Finding(FindingKind.OBJECT_WITHOUT_GRASP_TYPES, split, rel_obj,
                f"object annotation {o.id} on {rec.file_name} has no grasp-type region", rec.id, o.id, Category.OBJECTS)
        for o, ok in zip(objects, has_part, strict=True) if not ok
    ]  # fmt: skip
    return out


def _record_checks(data: SplitData, rec: ImageRecord, sizes_checked: bool) -> list[Finding]:
    return (_image_file_checks(data, rec) if sizes_checked else []) + structure_checks(data, rec)


def check_split(root: Path, split: Split, check_images: bool = True) -> SplitReport:
    raw = read_split_bytes(root, split)  # each file read once, decoded by both
    findings = validate_split(root, split, raw=raw)[1]  # the rules eval refuses by
    data = load_split(root, split, strict=False, raw=raw)
    for rec in data.images:
        findings.extend(_record_checks(data, rec, check_images))
    return SplitReport(split=split, counts=split_statistics(data.images), findings=tuple(findings), data=data)


def check_dataset(
    root: str | Path, splits: list[Split] | None = None, check_images: bool = True
) -> CheckReport:
    """Validate the given splits (default: all present) of the dataset at ``root``."""
    root = Path(root)
    if not root.is_dir():
        raise DatasetError(f"{root}: dataset folder not found")
    present = available_splits(root)
    if splits is None:
        splits = present
        if not splits:
            raise DatasetError(f"{root}: no MOMA split found (expected e.g. {root}/val-s1/annotations/)")
    for s in splits:
        if s not in present:
            raise DatasetError(f"{root}/{s.value}/annotations: split {s.display} not found")
    return CheckReport(root=root, splits=tuple(check_split(root, s, check_images) for s in splits))
