"""Per-pixel maps and the thesis's per-image mIoU (Eq. 3.5, Sec. 3.1.2) for one category.

Task regions overlap on purpose (carry and use share a handle's pixels) and predicted instances
overlap, so one label per pixel cannot hold them: a map here is one binary mask per class, (C, H, W)
bool, and "background" is the pixels no class covers. Eq. 3.5 then reads, per image n,

    mIoU_n = 1/C * sum_c |P_c & G_c| / |P_c | G_c|

over all C classes of the category. A class absent from both the prediction and the ground truth
has 0/0: it is counted as 1 (prediction and truth agree there is none), which is how absent classes
and the background lift a per-image mIoU; the "present" variant averages only over the classes in
the image's prediction or ground truth. Each is given with and without the background as a class.
Pixel accuracy: the share of pixels whose predicted class set equals the true one.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from ..data.dataset import ImageRecord, Instance
from ..data.geometry import polygons_to_rle
from ..data.taxonomy import CLASSES, Category
from ..predictions.detections import Result, rle_for_pycocotools
from .metric import MetricInputs

VARIANTS = ("eq35", "eq35_bg", "present", "present_bg")


def instance_maps(instances: Sequence[Instance], category: Category, height: int, width: int) -> np.ndarray:
    """(C, H, W) bool: the union of each class's ground-truth instances (crowd regions included)."""
    from pycocotools import mask as mask_utils

    out = np.zeros((len(CLASSES[category]), height, width), bool)
    for i in instances:
        if not 0 <= i.class_id < len(out):
            continue
        rle = rle_for_pycocotools(i.rle) if i.rle is not None else polygons_to_rle(i.polygons, height, width)
        out[i.class_id] |= mask_utils.decode(rle).astype(bool)
    return out


def result_maps(
    results: Iterable[Result], category: Category, height: int, width: int, score_threshold: float = 0.5
) -> np.ndarray:
    """(C, H, W) bool: the union of each class's predicted masks at ``score`` >= the threshold."""
    from pycocotools import mask as mask_utils

    out = np.zeros((len(CLASSES[category]), height, width), bool)
    for r in results:
        if r.score >= score_threshold and r.segmentation is not None and 1 <= r.category_id <= len(out):
            out[r.category_id - 1] |= mask_utils.decode(rle_for_pycocotools(r.segmentation)).astype(bool)
    return out


def image_scores(pred: np.ndarray, gt: np.ndarray) -> dict[str, float]:
    """Eq. 3.5 and its variants (``VARIANTS``) and pixel accuracy of one image's (C, H, W) maps."""
    if pred.shape != gt.shape:
        raise ValueError(f"prediction maps {pred.shape} and ground truth maps {gt.shape} differ")
    bg_p, bg_g = ~pred.any(0), ~gt.any(0)
    p = np.concatenate([pred, bg_p[None]]).reshape(pred.shape[0] + 1, -1)
    g = np.concatenate([gt, bg_g[None]]).reshape(gt.shape[0] + 1, -1)
    inter = (p & g).sum(1).astype(np.float64)
    union = (p | g).sum(1).astype(np.float64)
    iou = np.where(union > 0, inter / np.where(union > 0, union, 1), 1.0)  # 0/0: both say "none"
    present = union > 0
    k = pred.shape[0]
    out = {
        "eq35": float(iou[:k].mean()),
        "eq35_bg": float(iou.mean()),
        "present": float(iou[:k][present[:k]].mean()) if present[:k].any() else 1.0,
        "present_bg": float(iou[present].mean()) if present.any() else 1.0,
        "pixel_accuracy": float((pred == gt).all(0).mean()),
    }
    return out


@dataclass
class SemanticScores:
    """Per-image scores of one split x category, averaged over its images (each at its own size)."""

    images: int
    mean: dict[str, float]

    @classmethod
    def of(cls, rows: Sequence[dict[str, float]]) -> SemanticScores:
        """The mean of per-image ``image_scores`` rows (NaN without images)."""
        keys = (*VARIANTS, "pixel_accuracy")
        return cls(
            len(rows), {k: float(np.mean([r[k] for r in rows])) if rows else float("nan") for k in keys}
        )

    def to_json(self) -> dict:
        return {"images": self.images, **{k: round(v, 6) for k, v in self.mean.items()}}


def split_scores(
    images: Sequence[ImageRecord], category: Category, results: Sequence[Result], score_threshold: float = 0.5
) -> SemanticScores:
    """Instance predictions turned into maps against the ground truth's maps, image by image."""
    per: dict[int, list[Result]] = {}
    for r in results:
        per.setdefault(int(r.image_id), []).append(r)
    rows = []
    for img in images:
        gt = instance_maps(img.of(category), category, img.height, img.width)
        pred = result_maps(per.get(img.id, []), category, img.height, img.width, score_threshold)
        rows.append(image_scores(pred, gt))
    return SemanticScores.of(rows)


@dataclass(frozen=True)
class Semantic:
    """The ``Metric`` of per-pixel maps from instance masks (``ResultsDoc.semantic``, ``eval
    --semantic``): the masks at score >= the operating point as per-class maps against the ground
    truth's, Eq. 3.5 and its variants averaged over images (``x.data`` without the classes not
    evaluated)."""

    key: str = "semantic"

    def compute(self, x: MetricInputs) -> SemanticScores:
        return split_scores(x.data.images, x.category, x.entries, x.score_threshold)


SEMANTIC = Semantic()
