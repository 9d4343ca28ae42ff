"""The review loop (``momaviz audit apply``): the audit candidates a reviewer accepts, applied to a
corrected copy of the dataset, never in place. ``missing`` adds the detection's mask as a polygon
annotation, ``wrong_class`` relabels, ``bad_location`` takes the suggested geometry, ``spurious``
removes, ``missing_twin`` adds the region again as its twin's class; the other model-free kinds
have no automatic fix (refused: they are fixed by hand). The copy's
``dataset.json`` records every change (rank, kind, where, the annotation id before and after) and
the copy is validated by ``eval``'s rules before it is renamed into place.
"""

from __future__ import annotations

import csv
from collections.abc import Callable, Sequence
from pathlib import Path

from pycocotools import mask as mask_utils

from ..data.dataset import MANIFEST
from ..data.edits import edited_copy
from ..data.findings import Severity
from ..data.geometry import mask_to_polygons
from ..data.taxonomy import CLASSES, Category, Split, parse_split
from ..data.validate import validate_split
from ..errors import DatasetError, UsageError
from ..importers.common import box_and_area
from ..io import sha256_file
from ..predictions.detections import rle_for_pycocotools
from .audit import AuditDoc, Candidate, Kind

FIXABLE = (Kind.MISSING, Kind.WRONG_CLASS, Kind.BAD_LOCATION, Kind.SPURIOUS, Kind.MISSING_TWIN)
_YES, _NO = {"1", "y", "yes", "true", "x", "accept"}, {"0", "n", "no", "false", "", "reject"}


def parse_ranks(spec: str, n: int) -> list[int]:
    """``1,3,7-12`` as ranks (each in 1..``n``), in order, once each."""
    out: list[int] = []
    for part in spec.split(","):
        part = part.strip()
        try:
            lo, _, hi = part.partition("-")
            a, b = int(lo), int(hi or lo)
        except ValueError:
            raise UsageError(
                f"--accept: {part!r} is not a rank or a range of ranks (like 1,3,7-12)"
            ) from None
        if not 1 <= a <= b <= n:
            raise UsageError(f"--accept: {part!r}: the audit has ranks 1..{n}")
        out += [r for r in range(a, b + 1) if r not in out]
    return out


def read_decisions(path: Path, n: int) -> list[int]:
    """The accepted ranks of a ``rank,accept`` CSV (a header row allowed; accept: 1 / yes / x or
    0 / no / empty); a rank the audit does not have, or an answer that is neither, refused by line."""
    try:
        rows = list(csv.reader(path.read_text().splitlines()))
    except (OSError, UnicodeDecodeError) as e:
        raise UsageError(f"{path}: cannot read the decisions ({e})") from None
    out: list[int] = []
    for k, row in enumerate(rows, 1):
        if not row or (k == 1 and row[0].strip().lower() == "rank"):
            continue
        answer = row[1].strip().lower() if len(row) > 1 else ""
        try:
            rank = int(row[0])
        except ValueError:
            raise UsageError(f"{path}:{k}: {row[0]!r} is not a rank") from None
        if not 1 <= rank <= n:
            raise UsageError(f"{path}:{k}: rank {rank}: the audit has ranks 1..{n}")
        if answer not in _YES | _NO:
            raise UsageError(
                f"{path}:{k}: {row[1]!r} is neither an accept (1, yes, x) nor a reject (0, no, empty)"
            )
        if answer in _YES and rank not in out:
            out.append(rank)
    return out


def _polygons(rle: dict) -> list[list[float]]:
    m = mask_utils.decode(rle_for_pycocotools(rle))
    return [[round(float(v), 2) for v in p.reshape(-1)] for p in mask_to_polygons(m)]


def _apply(doc: dict, cands: Sequence[Candidate], category: Category) -> list[dict[str, object]]:
    """The accepted candidates of one annotation file applied to it (a COCO dict, in place)."""
    anns = {a["id"]: a for a in doc["annotations"]}
    names = CLASSES[category]
    changes: list[dict[str, object]] = []
    next_id = max(anns, default=0) + 1
    for c in cands:
        where = f"rank {c.rank} ({c.kind}, {c.file_name})"
        a = anns.get(c.annotation_id) if c.annotation_id is not None else None
        if c.annotation_id is not None and a is None:
            raise DatasetError(
                f"{where}: annotation {c.annotation_id} is not in the dataset's {category.value} file"
            )
        after: int | None = c.annotation_id
        if c.kind in (Kind.MISSING, Kind.BAD_LOCATION):
            if c.suggested_segmentation is None:
                raise UsageError(f"{where}: the audit suggests no geometry (predictions without masks)")
            seg = _polygons(c.suggested_segmentation)
            if not seg:
                raise UsageError(f"{where}: the suggested mask is empty")
            box, area = box_and_area(seg)
            if c.kind == Kind.MISSING:
                a = {"id": next_id, "image_id": c.image_id, "category_id": names.index(c.class_name) + 1,
                     "segmentation": seg, "bbox": box, "area": area, "iscrowd": 0}  # fmt: skip
                doc["annotations"].append(a)
                after, next_id = next_id, next_id + 1
            else:
                a.update(segmentation=seg, bbox=box, area=area)  # type: ignore[union-attr]
        elif c.kind == Kind.MISSING_TWIN:  # the region again, as its twin's class
            twin = dict(a, id=next_id, category_id=names.index(c.suggested_class or c.class_name) + 1)  # type: ignore[arg-type]
            doc["annotations"].append(twin)
            after, next_id = next_id, next_id + 1
        elif c.kind == Kind.WRONG_CLASS:
            a["category_id"] = names.index(c.suggested_class or c.class_name) + 1  # type: ignore[index]
        elif c.kind == Kind.SPURIOUS:
            doc["annotations"] = [x for x in doc["annotations"] if x["id"] != c.annotation_id]
            after = None
        changes.append({"rank": c.rank, "kind": c.kind, "split": c.split, "category": c.category,
                        "image_id": c.image_id, "annotation_id_before": c.annotation_id, "annotation_id_after": after})  # fmt: skip
    return changes


def apply_audit(
    root: str | Path,
    audit_path: Path,
    doc: AuditDoc,
    ranks: Sequence[int],
    out: str | Path,
    overwrite: bool = False,
    progress: Callable[[int], object] | None = None,
) -> list[dict[str, object]]:
    """Write the dataset at ``root`` with the candidates of ``ranks`` applied to ``out``; returns
    the changes (as the copy's ``dataset.json`` records them)."""
    root, out = Path(root), Path(out)
    manifest = root / MANIFEST
    have = sha256_file(manifest) if manifest.is_file() else None
    if doc.source.dataset_sha256 != have:
        raise UsageError(f"{audit_path}: audits another dataset (its dataset.json sha256 {doc.source.dataset_sha256}, "
                         f"{manifest}'s {have})")  # fmt: skip
    by_rank = {c.rank: c for c in doc.candidates}
    chosen = [by_rank[r] for r in ranks]
    if not chosen:
        raise UsageError("no candidate accepted: nothing to apply")
    for c in chosen:
        if Kind(c.kind) not in FIXABLE:
            raise UsageError(f"rank {c.rank} ({c.kind}, {c.file_name}) has no automatic fix: fix it by hand")
    changes: list[dict[str, object]] = []

    def edit(s: Split, cat: Category, coco: dict) -> None:
        changes.extend(
            _apply(coco, [c for c in chosen if c.split == s.value and c.category == cat.value], cat)
        )

    def finish(tmp: Path) -> None:
        for s in {parse_split(c.split) for c in chosen}:
            errors = [f for f in validate_split(tmp, s)[1] if f.severity is Severity.ERROR]
            if errors:
                raise DatasetError(
                    f"the fixed {s.display} does not pass check: {errors[0].file}: {errors[0].message}"
                )

    record = lambda: {"audit_applied": {"source": str(root), "audit": str(audit_path),  # noqa: E731
                                        "audit_sha256": sha256_file(audit_path), "changes": changes}}  # fmt: skip
    edited_copy(root, out, edit, record, overwrite, progress, finish)
    return changes
