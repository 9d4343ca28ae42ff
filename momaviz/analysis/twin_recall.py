"""Recall on twin instances (``CategoryAnalysis.twins``): instances of different classes whose masks
nearly coincide (``data.twins``) against the rest, per class and score threshold, and how many of
each twin pair are found; with a verdict in words."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..data.dataset import ImageRecord, SplitData
from ..data.geometry import polygons_to_rle
from ..data.taxonomy import CLASSES, Category
from ..data.twins import TWIN_IOU, twin_pairs
from ..predictions.detections import Result
from ..scoring.matching import match_image
from ..scoring.metric import MetricInputs
from ..scoring.protocol import ANALYSIS_THRESHOLDS
from .document import PairsFound, Rate, Twins, TwinsAt

THRESHOLDS = ANALYSIS_THRESHOLDS


def _gt_rles(rec: ImageRecord, c: Category) -> list[dict]:
    return [polygons_to_rle(i.polygons, rec.height, rec.width) for i in rec.of(c)]


def _twin_counts(rec: ImageRecord, c: Category, dets: list[Result], thresholds: Sequence[float], iou: float,
                 drop: Sequence[int], acc: dict[float, dict[str, Any]]) -> int:  # fmt: skip
    """Add one image's found / present instances (twins and the rest, per class) and pairs found
    (0, 1 or 2 members) per threshold to ``acc``; returns the image's number of twin pairs."""
    inst = rec.of(c)
    twins = twin_pairs(rec, c, iou)
    in_twin = {i for p in twins for i in p}
    rles = _gt_rles(rec, c)
    gl = np.array([i.class_id + 1 for i in inst])
    crowd = np.array([int(i.iscrowd) for i in inst])
    for t in thresholds:
        ds = [d for d in dets if d.score >= t and d.segmentation is not None]
        matched = match_image(np.zeros((len(inst), 4)), gl, crowd, np.zeros((len(ds), 4)),
                              np.array([d.category_id for d in ds]), np.array([d.score for d in ds]),
                              gt_rles=rles, det_rles=[d.segmentation for d in ds]).gt_matched  # fmt: skip
        a = acc[t]
        for k, g in enumerate(inst):
            if g.class_id in drop:
                continue
            key = "twin" if k in in_twin else "rest"
            a[key][g.class_id, 0] += 1
            a[key][g.class_id, 1] += int(matched[k])
        for i, j in twins:
            a["pairs"][int(matched[i]) + int(matched[j])] += 1
    return len(twins)


def _rate(arr: np.ndarray, names: Sequence[str]) -> Rate:
    """Found / present (``arr`` (K, 2): present, found per class) per class and over all."""
    per = {n: (float(arr[k, 1] / arr[k, 0]) if arr[k, 0] else None) for k, n in enumerate(names)}
    tot = arr.sum(0)
    return Rate(per, float(tot[1] / tot[0]) if tot[0] else None, int(tot[0]))


def twin_recall(
    data: SplitData,
    entries: Sequence[Result],
    c: Category,
    thresholds: Sequence[float] = THRESHOLDS,
    iou: float = TWIN_IOU,
    drop: Sequence[int] = (),
) -> Twins:
    """Recall (mask IoU >= 0.5, same class) on twin instances vs the rest, per class and threshold,
    and per twin pair how many members are found; instances of ``drop`` (0-based classes the model
    lacks) are not counted."""
    names = CLASSES[c]
    by_img: dict[int, list[Result]] = {}
    for e in entries:
        by_img.setdefault(int(e.image_id), []).append(e)
    out = Twins(list(thresholds), 0, {})
    acc: dict[float, dict[str, Any]] = {t: {"twin": np.zeros((len(names), 2), int), "rest": np.zeros((len(names), 2), int), "pairs": [0, 0, 0]}
           for t in thresholds}  # fmt: skip
    for rec in data.images:
        if rec.of(c):
            out.pairs += _twin_counts(rec, c, by_img.get(rec.id, []), thresholds, iou, drop, acc)
    for t, a in acc.items():
        out.per_threshold[str(t)] = TwinsAt(
            _rate(a["twin"], names), _rate(a["rest"], names), PairsFound(*a["pairs"])
        )
    out.verdict = twin_verdict(out)
    return out


def twin_verdict(tw: Twins) -> str:
    """Which explanation the numbers support, from the twin pairs with at least one member found:
    if both members are found much more often at a low score threshold than at the thesis's 0.5, the
    second detection exists with a split score (a softmax head shares one proposal's probability
    between the two classes); if not, it is never produced (e.g. dropped by NMS)."""
    if tw.pairs == 0:
        return "no twin instances in these ground truths"
    hi_t, lo_t = max(tw.thresholds), min(tw.thresholds)
    hi, lo = tw.per_threshold[str(hi_t)].pairs_found, tw.per_threshold[str(lo_t)].pairs_found

    def both_share(f: PairsFound) -> float | None:
        found = f.one + f.both
        return f.both / found if found else None

    sh, sl = both_share(hi), both_share(lo)
    if sh is None:
        return f"no twin pair has a member found at score >= {hi_t}"
    if sh >= 0.8:
        return f"of the twin pairs found at score >= {hi_t}, {sh:.0%} have both members: no twin problem"
    if sl is not None and sl >= sh + 0.2:
        return (
            f"both twins are found in {sh:.0%} of the found pairs at score >= {hi_t} but {sl:.0%} at >= {lo_t}: "
            "the second twin is there with a split score, as a softmax head gives (one proposal cannot score "
            "two classes >= 0.5)"
        )
    lo_txt = "n/a" if sl is None else f"{sl:.0%}"
    if sh >= 0.5:
        return (
            f"both twins are found in most found pairs ({sh:.0%} at score >= {hi_t}, {lo_txt} at >= {lo_t}): "
            "a mild twin deficit"
        )
    return (
        f"both twins are found in {sh:.0%} of the found pairs at score >= {hi_t} and {lo_txt} at >= {lo_t}: the "
        "second twin is not produced even at low scores, which points at the detection being suppressed (NMS) "
        "rather than at softmax score splitting"
    )


@dataclass(frozen=True)
class TwinRecall:
    """The ``Metric`` of twin recall: grasp types and task regions (objects have no twins: ``None``)."""

    key: str = "twins"

    def compute(self, x: MetricInputs) -> Twins | None:
        if x.category is Category.OBJECTS:
            return None
        return twin_recall(x.data, x.entries, x.category, drop=x.drop)


TWINS = TwinRecall()
