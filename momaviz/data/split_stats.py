"""What the manifest and ``check`` say of a split (``SplitStatistics``): image and instance counts
per class, the twin share and the instance sizes; typed, written to ``dataset.json`` as they are."""

from __future__ import annotations

from collections.abc import Iterable

import msgspec
import numpy as np
from msgspec import UNSET, UnsetType

from .dataset import ImageRecord
from .taxonomy import CATEGORIES, CLASSES, Category
from .twins import TwinShare, twin_share

SIZE_LIMITS = (64, 256, 1024)  # px²: the two tiny sizes of the size issue, and COCO's "small" (32²)


class SizeStats(msgspec.Struct):
    """The distribution of one category's non-crowd instance areas (px², the annotation's area); a
    category without instances has ``instances`` 0 and nothing else."""

    instances: int
    median_px2: float | UnsetType = UNSET
    p10_px2: float | UnsetType = UNSET
    share_under_64_px2: float | UnsetType = UNSET  # of the instances, 4 decimals
    share_under_256_px2: float | UnsetType = UNSET
    share_under_1024_px2: float | UnsetType = UNSET
    median_px2_per_class: dict[str, float] | UnsetType = UNSET  # classes with instances only


class SplitStatistics(msgspec.Struct):
    """``images``; per category (``objects``, ``grasp_types``, ``task_regions``) the instance count of
    each class by name, in taxonomy order; the twin share; per category the instance sizes."""

    images: int
    objects: dict[str, int]
    grasp_types: dict[str, int]
    task_regions: dict[str, int]
    twins: TwinShare
    sizes: dict[str, SizeStats]

    def per_class(self, category: Category) -> dict[str, int]:
        """Instances of each class of ``category`` (class name -> count)."""
        return getattr(self, category.value)


def instance_counts(images: Iterable[ImageRecord], category: Category) -> dict[str, int]:
    """Per class of ``category`` (by name, taxonomy order), its instances in ``images``."""
    names = CLASSES[category]
    per = dict.fromkeys(names, 0)
    for rec in images:
        for inst in rec.of(category):
            if 0 <= inst.class_id < len(names):
                per[names[inst.class_id]] += 1
    return per


def instance_sizes(images: Iterable[ImageRecord]) -> dict[str, SizeStats]:
    """Per category, the distribution of non-crowd instance areas (px², the annotation's area):
    median, 10th percentile, the share under each of ``SIZE_LIMITS``, and each class's median."""
    images = list(images)
    out: dict[str, SizeStats] = {}
    for c in CATEGORIES:
        areas, cls = [], []
        for rec in images:
            for i in rec.of(c):
                if not i.iscrowd and i.area is not None:
                    areas.append(float(i.area))
                    cls.append(i.class_id)
        a, k = np.array(areas), np.array(cls, int)
        if len(a) == 0:
            out[c.value] = SizeStats(0)
            continue
        share = [round(float((a < t).mean()), 4) for t in SIZE_LIMITS]
        out[c.value] = SizeStats(
            len(a),
            round(float(np.median(a)), 1),
            round(float(np.percentile(a, 10)), 1),
            *share,
            {n: round(float(np.median(a[k == j])), 1) for j, n in enumerate(CLASSES[c]) if (k == j).any()},
        )
    return out


def split_statistics(images: Iterable[ImageRecord]) -> SplitStatistics:
    """What the manifest and ``check`` say of a split."""
    images = list(images)
    per = {c: instance_counts(images, c) for c in CATEGORIES}
    return SplitStatistics(
        len(images),
        per[Category.OBJECTS],
        per[Category.GRASP_TYPES],
        per[Category.TASK_REGIONS],
        twin_share(images),
        instance_sizes(images),
    )
