"""Twin instances: ground-truth instances of different classes of one category whose masks nearly
coincide (a hammer's carry and use regions are the same handle). The thesis's carry AP (0.617 on
Val-S1 boxes, where handover and use are ~0.99) implies that a large share of carry instances have
a use twin; ``twin_share`` measures that share in a dataset (``check`` and the manifest report it)."""

from __future__ import annotations

from collections.abc import Iterable

import msgspec
import numpy as np
from pycocotools import mask as mask_utils

from .dataset import ImageRecord
from .geometry import polygons_to_rle
from .taxonomy import CLASSES, Category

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


class TwinShare(msgspec.Struct):
    """Carry instances, how many have a use twin (task-region mask IoU >= ``iou``), and their share
    (4 decimals; ``None`` without carry instances)."""

    iou: float
    carry: int
    carry_with_use_twin: int
    share: float | None


def twin_share(images: Iterable[ImageRecord], iou: float = TWIN_IOU) -> TwinShare:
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
    return TwinShare(iou, carry, twinned, round(twinned / carry, 4) if carry else None)
