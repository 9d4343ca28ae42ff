"""Dataset validation: ``check_dataset`` returns findings (data); the CLI prints them."""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict, dataclass
from enum import StrEnum
from pathlib import Path

import numpy as np
from PIL import Image

from .dataset import (
    ImageRecord,
    Instance,
    SplitData,
    annotation_path,
    available_splits,
    counts,
    load_split,
    read_coco_file,
)
from .errors import DatasetError
from .geometry import polygon_area, rasterize
from .taxonomy import CATEGORIES, CLASSES, Category, Split

# A grasp-type or task region counts as "on an object" when at least this share of it lies inside one.
INSIDE_SHARE = 0.5


class FindingKind(StrEnum):
    MISSING_IMAGE = "missing_image"
    UNREADABLE_IMAGE = "unreadable_image"
    SIZE_MISMATCH = "size_mismatch"
    DUPLICATE_IMAGE_ID = "duplicate_image_id"
    DUPLICATE_ANNOTATION_ID = "duplicate_annotation_id"
    IMAGE_LIST_MISMATCH = "image_list_mismatch"
    UNKNOWN_IMAGE_ID = "unknown_image_id"
    DEGENERATE_POLYGON = "degenerate_polygon"
    OUT_OF_BOUNDS = "out_of_bounds"
    UNKNOWN_CATEGORY = "unknown_category"
    REGION_OUTSIDE_OBJECTS = "region_outside_objects"
    OBJECT_WITHOUT_GRASP_TYPES = "object_without_grasp_types"
    UNANNOTATED_IMAGE = "unannotated_image"


@dataclass(frozen=True)
class Finding:
    """One problem: what, where (split, file, image, annotation) and a human sentence."""

    kind: FindingKind
    split: Split
    file: str
    message: str
    image_id: int | None = None
    annotation_id: int | None = None
    category: Category | None = None

    def to_json(self) -> dict:
        d = asdict(self)
        d["kind"] = self.kind.value
        d["split"] = self.split.value
        d["category"] = self.category.value if self.category else None
        return d


@dataclass(frozen=True)
class SplitReport:
    split: Split
    counts: dict
    findings: tuple[Finding, ...]


@dataclass(frozen=True)
class CheckReport:
    root: Path
    splits: tuple[SplitReport, ...]

    @property
    def findings(self) -> list[Finding]:
        return [f for s in self.splits for f in s.findings]

    @property
    def clean(self) -> bool:
        return not self.findings

    def to_json(self) -> dict:
        return {
            "root": str(self.root),
            "clean": self.clean,
            "splits": [
                {"split": s.split.value, "counts": s.counts, "findings": [f.to_json() for f in s.findings]}
                for s in self.splits
            ],
        }


def _raw_checks(root: Path, split: Split) -> list[Finding]:
    """Checks that need the raw COCO files (duplicates, unknown ids, image-list agreement)."""
    out: list[Finding] = []
    ref_ids: set[int] | None = None
    for c in CATEGORIES:
        path = annotation_path(root, split, c)
        data = read_coco_file(path)
        rel = str(path.relative_to(root))
        img_ids = Counter(im["id"] for im in data["images"])
        for i, n in sorted(img_ids.items()):
            if n > 1:
                out.append(
                    Finding(
                        FindingKind.DUPLICATE_IMAGE_ID,
                        split,
                        rel,
                        f"image id {i} appears {n} times",
                        image_id=i,
                        category=c,
                    )
                )
        ids = set(img_ids)
        if ref_ids is None:
            ref_ids = ids
        elif ids != ref_ids:
            diff = sorted(ids ^ ref_ids)[:5]
            out.append(
                Finding(
                    FindingKind.IMAGE_LIST_MISMATCH,
                    split,
                    rel,
                    f"image list differs from {CATEGORIES[0].value}.json (e.g. ids {diff})",
                    category=c,
                )
            )
        ann_ids = Counter(a["id"] for a in data["annotations"])
        for i, n in sorted(ann_ids.items()):
            if n > 1:
                out.append(
                    Finding(
                        FindingKind.DUPLICATE_ANNOTATION_ID,
                        split,
                        rel,
                        f"annotation id {i} appears {n} times",
                        annotation_id=i,
                        category=c,
                    )
                )
        ncls = len(CLASSES[c])
        for idx, a in enumerate(data["annotations"]):
            if a["image_id"] not in ids:
                out.append(
                    Finding(
                        FindingKind.UNKNOWN_IMAGE_ID,
                        split,
                        rel,
                        f"annotations[{idx}] refers to image id {a['image_id']}, which is not in the file",
                        annotation_id=a["id"],
                        category=c,
                    )
                )
            if not 1 <= a["category_id"] <= ncls:
                out.append(
                    Finding(
                        FindingKind.UNKNOWN_CATEGORY,
                        split,
                        rel,
                        f"annotations[{idx}] has category id {a['category_id']}, expected 1..{ncls}",
                        image_id=a["image_id"],
                        annotation_id=a["id"],
                        category=c,
                    )
                )
    return out


def _share_inside(region: Instance, objects: list[Instance]) -> list[float]:
    """For each object, the share of ``region``'s pixels that lie inside it (on the region's box)."""
    x, y, w, h = region.bbox_xywh  # type: ignore[misc]
    x0, y0 = int(np.floor(x)), int(np.floor(y))
    W, H = int(np.ceil(x + w)) - x0 + 1, int(np.ceil(y + h)) - y0 + 1
    rm = rasterize(region.polygons, H, W, offset=(x0, y0))
    total = int(rm.sum())
    if total == 0:
        return [0.0] * len(objects)
    return [float((rm & rasterize(o.polygons, H, W, offset=(x0, y0))).sum()) / total for o in objects]


def _record_checks(data: SplitData, rec: ImageRecord, sizes_checked: bool) -> list[Finding]:
    out: list[Finding] = []
    split = data.split
    path = data.image_path(rec)
    rel_img = str(path.relative_to(data.root))
    if sizes_checked:
        if not path.is_file():
            out.append(
                Finding(
                    FindingKind.MISSING_IMAGE,
                    split,
                    rel_img,
                    f"image file {rec.file_name} not found",
                    image_id=rec.id,
                )
            )
        else:
            try:
                with Image.open(path) as im:
                    size = im.size
            except Exception:
                out.append(
                    Finding(
                        FindingKind.UNREADABLE_IMAGE,
                        split,
                        rel_img,
                        "image file cannot be read",
                        image_id=rec.id,
                    )
                )
            else:
                if size != (rec.width, rec.height):
                    out.append(
                        Finding(
                            FindingKind.SIZE_MISMATCH,
                            split,
                            rel_img,
                            f"image is {size[0]}x{size[1]}, annotations say {rec.width}x{rec.height}",
                            image_id=rec.id,
                        )
                    )
    for c in CATEGORIES:
        rel = str(annotation_path(data.root, split, c).relative_to(data.root))
        for inst in rec.of(c):
            for p in inst.polygons:
                if len(p) < 3 or polygon_area(p) <= 0.0:
                    out.append(
                        Finding(
                            FindingKind.DEGENERATE_POLYGON,
                            split,
                            rel,
                            f"annotation {inst.id} on {rec.file_name}: polygon with {len(p)} points and area "
                            f"{polygon_area(p) if len(p) >= 3 else 0.0:g}",
                            rec.id,
                            inst.id,
                            c,
                        )
                    )
                    break
            pts = np.concatenate(inst.polygons) if inst.polygons else np.zeros((0, 2))
            if len(pts) and (pts.min() < 0 or pts[:, 0].max() > rec.width or pts[:, 1].max() > rec.height):
                out.append(
                    Finding(
                        FindingKind.OUT_OF_BOUNDS,
                        split,
                        rel,
                        f"annotation {inst.id} on {rec.file_name}: coordinates outside the {rec.width}x{rec.height} image",
                        rec.id,
                        inst.id,
                        c,
                    )
                )
    objects = [o for o in rec.of(Category.OBJECTS) if o.polygons]
    if not any(rec.of(c) for c in CATEGORIES):
        out.append(
            Finding(
                FindingKind.UNANNOTATED_IMAGE,
                split,
                rel_img,
                f"{rec.file_name} has no annotation",
                image_id=rec.id,
            )
        )
    has_part = [False] * len(objects)
    for c in (Category.GRASP_TYPES, Category.TASK_REGIONS):
        rel = str(annotation_path(data.root, split, c).relative_to(data.root))
        for inst in rec.of(c):
            if not inst.polygons or inst.area == 0:
                continue
            shares = _share_inside(inst, objects) if objects else []
            if not shares or max(shares) < INSIDE_SHARE:
                out.append(
                    Finding(
                        FindingKind.REGION_OUTSIDE_OBJECTS,
                        split,
                        rel,
                        f"annotation {inst.id} on {rec.file_name}: {c.value} region lies outside every object",
                        rec.id,
                        inst.id,
                        c,
                    )
                )
            elif c is Category.GRASP_TYPES:
                for k, s in enumerate(shares):
                    if s >= INSIDE_SHARE:
                        has_part[k] = True
    rel_obj = str(annotation_path(data.root, split, Category.OBJECTS).relative_to(data.root))
    for o, ok in zip(objects, has_part, strict=True):
        if not ok:
            out.append(
                Finding(
                    FindingKind.OBJECT_WITHOUT_GRASP_TYPES,
                    split,
                    rel_obj,
                    f"object annotation {o.id} on {rec.file_name} has no grasp-type region",
                    rec.id,
                    o.id,
                    Category.OBJECTS,
                )
            )
    return out


def check_split(root: Path, split: Split, check_images: bool = True) -> SplitReport:
    findings = _raw_checks(root, split)
    data = load_split(root, split, strict=False)
    for rec in data.images:
        findings.extend(_record_checks(data, rec, check_images))
    return SplitReport(split=split, counts=counts(data.images), findings=tuple(findings))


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
