"""Twin instances: ground-truth instances of different classes of one category whose masks nearly
coincide (a hammer's carry and use regions are the same handle). The thesis's carry AP (0.617 on
Val-S1 boxes, where handover and use are ~0.99) implies that a large share of carry instances have
a use twin; ``twin_share`` measures that share in a dataset (``check`` and the manifest report it)."""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from pycocotools import mask as mask_utils

from .dataset import ImageRecord, counts
from .geometry import polygons_to_rle
from .taxonomy import CATEGORIES, CLASSES, Category

TWIN_IOU = 0.9
CARRY, USE = CLASSES[Category.TASK_REGIONS].index("carry"), CLASSES[Category.TASK_REGIONS].index("use")


def twin_pairs(rec: ImageRecord, c: Category, iou: float = TWIN_IOU) -> list[tuple[int, int]]:
    """Index pairs (i, j), i < j, of instances of ``c`` of different classes with mask IoU >= ``iou``."""
    inst = rec.of(c)
    if len(inst) < 2:
        return []
    rles = [polygons_to_rle(i.polygons, rec.height, rec.width) for i in inst]
    m = np.asarray(mask_utils.iou(rles, rles, [0] * len(rles))).reshape(len(rles), len(rles))
    return [
        (i, j)
        for i in range(len(inst))
        for j in range(i + 1, len(inst))
        if inst[i].class_id != inst[j].class_id and m[i, j] >= iou
    ]


def twin_share(images: Iterable[ImageRecord], iou: float = TWIN_IOU) -> dict:
    """Carry instances, how many have a use twin (task-region mask IoU >= ``iou``), and the share."""
    carry = twinned = 0
    for rec in images:
        inst = rec.of(Category.TASK_REGIONS)
        carry += sum(1 for i in inst if i.class_id == CARRY)
        hit = set()
        for i, j in twin_pairs(rec, Category.TASK_REGIONS, iou):
            a, b = inst[i].class_id, inst[j].class_id
            if {a, b} == {CARRY, USE}:
                hit.add(i if a == CARRY else j)
        twinned += len(hit)
    return {"iou": iou, "carry": carry, "carry_with_use_twin": twinned,
            "share": round(twinned / carry, 4) if carry else None}  # fmt: skip


SIZE_LIMITS = (64, 256, 1024)  # px²: the two tiny sizes, and COCO's "small" (32²)


def instance_sizes(images: Iterable[ImageRecord]) -> dict:
    """Per category, the distribution of non-crowd instance areas (px², the annotation's area):
    median, 10th percentile, the share under each of ``SIZE_LIMITS``, and each class's median."""
    images = list(images)
    out = {}
    for c in CATEGORIES:
        areas, cls = [], []
        for rec in images:
            for i in rec.of(c):
                if not i.iscrowd and i.area is not None:
                    areas.append(float(i.area))
                    cls.append(i.class_id)
        a, k = np.array(areas), np.array(cls, int)
        if len(a) == 0:
            out[c.value] = {"instances": 0}
            continue
        out[c.value] = {
            "instances": len(a),
            "median_px2": round(float(np.median(a)), 1),
            "p10_px2": round(float(np.percentile(a, 10)), 1),
            **{f"share_under_{t}_px2": round(float((a < t).mean()), 4) for t in SIZE_LIMITS},
            "median_px2_per_class": {
                n: round(float(np.median(a[k == j])), 1) for j, n in enumerate(CLASSES[c]) if (k == j).any()
            },
        }
    return out


def split_statistics(images: Iterable[ImageRecord]) -> dict:
    """What the manifest and ``check`` say of a split: image and instance counts, the twin share and
    the instance sizes."""
    images = list(images)
    return {**counts(images), "twins": twin_share(images), "sizes": instance_sizes(images)}
