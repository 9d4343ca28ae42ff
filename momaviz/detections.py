"""The one ``Detections`` type, and COCO results JSON reading (validated) and writing.

A COCO results file is a JSON list of ``{image_id, category_id, score, bbox: [x, y, w, h],
segmentation: RLE}``; ``category_id`` is 1-based, boxes are xywh in pixels.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path

import numpy as np

from .dataset import SplitData
from .errors import PredictionsError
from .io import read_json, write_json_atomic
from .taxonomy import CLASSES, Category


class MatchBy(StrEnum):
    IMAGE_ID = "image_id"
    FILE_NAME = "file_name"


@dataclass(frozen=True, eq=False)
class Detections:
    """Detections of one category on one image.

    ``boxes_xyxy``: (N, 4) float64 pixels; ``labels``: (N,) int64 0-based class ids; ``scores``:
    (N,) float64; ``masks_rle``: N COCO RLEs (``counts`` str) or None for box-only detections.
    """

    image_id: int
    category: Category
    boxes_xyxy: np.ndarray
    labels: np.ndarray
    scores: np.ndarray
    masks_rle: tuple[dict, ...] | None = None
    extra: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        b = np.asarray(self.boxes_xyxy, dtype=np.float64).reshape(-1, 4)
        lab = np.asarray(self.labels, dtype=np.int64).reshape(-1)
        s = np.asarray(self.scores, dtype=np.float64).reshape(-1)
        object.__setattr__(self, "boxes_xyxy", b)
        object.__setattr__(self, "labels", lab)
        object.__setattr__(self, "scores", s)
        n = len(b)
        if len(lab) != n or len(s) != n:
            raise ValueError(
                f"Detections: expected {n} labels and scores for {n} boxes, got {len(lab)} and {len(s)}"
            )
        k = len(CLASSES[self.category])
        if n and (lab.min() < 0 or lab.max() >= k):
            raise ValueError(
                f"Detections: labels must be in 0..{k - 1} for {self.category.value}, got {lab.min()}..{lab.max()}"
            )
        if self.masks_rle is not None and len(self.masks_rle) != n:
            raise ValueError(f"Detections: expected {n} masks, got {len(self.masks_rle)}")

    def __len__(self) -> int:
        return len(self.boxes_xyxy)

    @classmethod
    def empty(cls, image_id: int, category: Category, with_masks: bool = True) -> Detections:
        return cls(
            image_id,
            category,
            np.zeros((0, 4)),
            np.zeros(0, np.int64),
            np.zeros(0),
            () if with_masks else None,
        )

    def filter(self, keep: np.ndarray) -> Detections:
        idx = np.flatnonzero(keep)
        masks = tuple(self.masks_rle[i] for i in idx) if self.masks_rle is not None else None
        return Detections(
            self.image_id, self.category, self.boxes_xyxy[idx], self.labels[idx], self.scores[idx], masks
        )

    def to_coco(self) -> list[dict]:
        """COCO results entries (bbox xywh, rounded to 0.01 px; score to 1e-6)."""
        out = []
        for i in range(len(self)):
            x0, y0, x1, y1 = self.boxes_xyxy[i]
            e = {
                "image_id": self.image_id,
                "category_id": int(self.labels[i]) + 1,
                "bbox": [
                    round(float(x0), 2),
                    round(float(y0), 2),
                    round(float(x1 - x0), 2),
                    round(float(y1 - y0), 2),
                ],
                "score": round(float(self.scores[i]), 6),
            }
            if self.masks_rle is not None:
                e["segmentation"] = self.masks_rle[i]
            out.append(e)
        return out


def write_results(path: str | Path, detections: Iterable[Detections]) -> int:
    """Write one COCO results file (atomically); returns the number of entries."""
    entries = [e for d in detections for e in d.to_coco()]
    write_json_atomic(path, entries)
    return len(entries)


def _finite(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def validate_results(
    path: Path, data: object, split: SplitData, category: Category, match_by: MatchBy = MatchBy.IMAGE_ID
) -> list[dict]:
    """Check a loaded results list against ``split``; returns entries keyed by ``image_id``.

    Raises ``PredictionsError`` naming the file and the first offending entry.
    """
    if not isinstance(data, list):
        raise PredictionsError(f"{path}: not a COCO results file (expected a JSON list of detections)")
    images = split.by_id()
    by_name: dict[str, int] = {}
    if match_by is MatchBy.FILE_NAME:
        for r in split.images:
            by_name[r.file_name] = r.id
            by_name.setdefault(r.stem, r.id)
    k = len(CLASSES[category])
    out = []
    for i, e in enumerate(data):
        where = f"{path}: entry {i}"
        if not isinstance(e, dict):
            raise PredictionsError(f"{where}: not an object")
        if match_by is MatchBy.FILE_NAME:
            key = e.get("file_name", e.get("image_id"))
            if not isinstance(key, str) or key not in by_name:
                raise PredictionsError(f"{where}: file name {key!r} is not an image of {split.split.display}")
            iid = by_name[key]
        else:
            iid = e.get("image_id")
            if not isinstance(iid, int) or isinstance(iid, bool):
                raise PredictionsError(
                    f"{where}: 'image_id' missing or not an integer (use --match-by file_name for names)"
                )
            if iid not in images:
                raise PredictionsError(f"{where}: unknown image id {iid} (not in {split.split.display})")
        cid = e.get("category_id")
        if not isinstance(cid, int) or isinstance(cid, bool) or not 1 <= cid <= k:
            raise PredictionsError(
                f"{where}: category id {cid!r} is not in the taxonomy (expected 1..{k} for {category.value})"
            )
        if "score" not in e:
            raise PredictionsError(f"{where}: 'score' missing")
        if not _finite(e["score"]):
            raise PredictionsError(f"{where}: 'score' is not a finite number ({e['score']!r})")
        bbox = e.get("bbox")
        seg = e.get("segmentation")
        if bbox is None and seg is None:
            raise PredictionsError(f"{where}: needs a 'bbox' or a 'segmentation'")
        if bbox is not None:
            if not isinstance(bbox, list) or len(bbox) != 4 or not all(_finite(v) for v in bbox):
                raise PredictionsError(f"{where}: 'bbox' must be 4 finite numbers [x, y, w, h], got {bbox!r}")
            if bbox[2] < 0 or bbox[3] < 0:
                raise PredictionsError(
                    f"{where}: 'bbox' has a negative width or height ({bbox[2]}, {bbox[3]})"
                )
        rec = images[iid]
        if seg is not None:
            if not isinstance(seg, dict) or "counts" not in seg or "size" not in seg:
                raise PredictionsError(f"{where}: 'segmentation' must be an RLE {{size, counts}}")
            if list(seg["size"]) != [rec.height, rec.width]:
                raise PredictionsError(
                    f"{where}: RLE size {list(seg['size'])} differs from image {rec.file_name} "
                    f"({rec.height}x{rec.width}, [h, w])"
                )
            if not isinstance(seg["counts"], str | list):
                raise PredictionsError(f"{where}: RLE 'counts' must be a string or a list")
        entry = {"image_id": iid, "category_id": cid, "score": float(e["score"])}
        if bbox is not None:
            entry["bbox"] = [float(v) for v in bbox]
        if seg is not None:
            entry["segmentation"] = {"size": [rec.height, rec.width], "counts": seg["counts"]}
        out.append(entry)
    return out


def read_results(
    path: str | Path, split: SplitData, category: Category, match_by: MatchBy = MatchBy.IMAGE_ID
) -> list[dict]:
    path = Path(path)
    return validate_results(
        path, read_json(path, PredictionsError, "COCO results file"), split, category, match_by
    )


def results_to_detections(
    entries: Sequence[dict], category: Category, image_ids: Iterable[int]
) -> dict[int, Detections]:
    """Group validated entries into per-image ``Detections`` (every id in ``image_ids`` present)."""
    per: dict[int, list[dict]] = {i: [] for i in image_ids}
    for e in entries:
        per.setdefault(e["image_id"], []).append(e)
    out = {}
    has_masks = all("segmentation" in e for e in entries)
    for iid, es in per.items():
        boxes = np.array(
            [[b[0], b[1], b[0] + b[2], b[1] + b[3]] for b in (e.get("bbox", [0, 0, 0, 0]) for e in es)],
            dtype=np.float64,
        ).reshape(-1, 4)
        out[iid] = Detections(
            iid,
            category,
            boxes,
            np.array([e["category_id"] - 1 for e in es], np.int64),
            np.array([e["score"] for e in es], np.float64),
            tuple(e["segmentation"] for e in es) if has_masks else None,
        )
    return out
