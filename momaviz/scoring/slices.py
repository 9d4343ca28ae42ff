"""AP by slice: where a model fails, split by what the instances are.

A slice is a part of the ground truth: instance area (COCO's small / medium / large, and bins for
parts), the visible share of the instance (synthesized data writes it: COCO key ``visible``), and
scene crowding (objects in the image), and for grasp types and task regions the object they lie on. Each slice is scored as COCO scores its area ranges: ground
truth outside the slice is ignored (a detection matched to it counts neither way), and so is a
detection outside it that matches nothing where the slice has a rule for detections (area; an
image's crowding takes its detections with it); a detection matches ground truth in the slice by
the engine's own rules. Area slices use the engine's area range; a visible-share slice marks the
ground truth outside it by an area beyond the range (the engine's only ignore for non-crowd
instances); a crowding slice evaluates the images in it alone.

Computation only: ``slice_section`` returns the analysis document's ``slices`` block.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path

from ..analysis.document import NOT_AVAILABLE, SliceAP, SliceKindBlock
from ..data.dataset import SplitData, parent_objects
from ..data.taxonomy import CATEGORIES, CLASSES, Category
from ..errors import UsageError
from ..predictions.detections import Result
from .bootstrap import bootstrap as resample
from .bootstrap import interval
from .engine import gt_dict, prepare_dets, run_engine
from .metric import MetricInputs
from .protocol import IOU_TYPES, RECALL_THRESHOLDS, Protocol

FEW = 10  # a slice with fewer ground-truth instances of a class is marked: its AP means little
OUTSIDE = 1e12  # the area given to ground truth outside a visible-share slice: beyond every range


class SliceKind(StrEnum):
    AREA = "area"  # COCO's small / medium / large (pixels at the dataset's resolution)
    PART_AREA = "part_area"  # finer bins for the small parts (grasp types, task regions)
    VISIBLE = "visible"  # the share of the pasted area left visible (synthesized data)
    CROWDING = "crowding"  # objects (non-crowd) in the image
    PARENT = "parent"  # grasp types, task regions: the class of the object they lie on


@dataclass(frozen=True)
class Slice:
    """One slice: ``kind``, a ``name`` for tables, and its range [``lo``, ``hi``) (area in pixels,
    visible share 0-1, objects per image)."""

    kind: SliceKind
    name: str
    lo: float
    hi: float


SLICES: dict[SliceKind, tuple[Slice, ...]] = {
    SliceKind.AREA: (
        Slice(SliceKind.AREA, "small (< 32²)", 0, 32**2),
        Slice(SliceKind.AREA, "medium (32²-96²)", 32**2, 96**2),
        Slice(SliceKind.AREA, "large (> 96²)", 96**2, 1e10),
    ),
    SliceKind.PART_AREA: (
        Slice(SliceKind.PART_AREA, "< 16²", 0, 16**2),
        Slice(SliceKind.PART_AREA, "16²-32²", 16**2, 32**2),
        Slice(SliceKind.PART_AREA, "32²-64²", 32**2, 64**2),
        Slice(SliceKind.PART_AREA, "> 64²", 64**2, 1e10),
    ),
    SliceKind.VISIBLE: (
        Slice(SliceKind.VISIBLE, "visible < 0.5", 0, 0.5),
        Slice(SliceKind.VISIBLE, "visible 0.5-0.75", 0.5, 0.75),
        Slice(SliceKind.VISIBLE, "visible >= 0.75", 0.75, 1.0 + 1e-9),
    ),
    SliceKind.CROWDING: (
        Slice(SliceKind.CROWDING, "1-2 objects", 1, 3),
        Slice(SliceKind.CROWDING, "3-4 objects", 3, 5),
        Slice(SliceKind.CROWDING, "5+ objects", 5, 1e9),
    ),
    SliceKind.PARENT: tuple(
        Slice(SliceKind.PARENT, f"on a {name}", i, i + 1) for i, name in enumerate(CLASSES[Category.OBJECTS])
    ),
}


def find_slice(spec: str) -> Slice:
    """A slice by ``KIND:NAME`` (``area:small``, ``part_area:< 16²``, ``parent:hammer``,
    ``crowding:5+``): NAME is matched against the start of the slice names (``on a `` may be left
    out); a ``UsageError`` lists the choices."""
    kind_s, _, name = spec.partition(":")
    try:
        kind = SliceKind(kind_s.strip().lower())
    except ValueError:
        raise UsageError(
            f"--rrd-slice {spec!r}: no slice kind {kind_s!r}; the kinds are {', '.join(k.value for k in SliceKind)}"
        ) from None
    want = name.strip().lower()
    found = [
        s for s in SLICES[kind] if s.name.lower().removeprefix("on a ").startswith(want.removeprefix("on a "))
    ]
    if not want or len(found) != 1:
        names = ", ".join(repr(s.name) for s in SLICES[kind])
        raise UsageError(f"--rrd-slice {spec!r}: give one of the {kind.value} slices {names}")
    return found[0]


def slice_images(data: SplitData, sl: Slice) -> list[int]:
    """The images (ids, file order) with an instance in ``sl``: of its categories (``kinds_for``)
    a non-crowd instance whose area, visible share or parent object is in it; for crowding, the
    images with that many objects."""
    cats = [c for c in CATEGORIES if sl.kind in kinds_for(c)]
    parents = {c: parent_objects(data, c) for c in cats} if sl.kind is SliceKind.PARENT else {}
    out = []
    for img in data.images:
        if sl.kind is SliceKind.CROWDING:
            n = sum(1 for o in img.of(Category.OBJECTS) if not o.iscrowd)
            hit = sl.lo <= n < sl.hi
        else:
            hit = False
            for c in cats:
                for inst in img.of(c):
                    if inst.iscrowd:
                        continue
                    if sl.kind in (SliceKind.AREA, SliceKind.PART_AREA):
                        v: float | None = inst.area
                    elif sl.kind is SliceKind.VISIBLE:
                        v = inst.visible
                    else:
                        p = parents[c].get(inst.id)
                        v = None if p is None else float(p)
                    if v is not None and sl.lo <= v < sl.hi:
                        hit = True
        if hit:
            out.append(img.id)
    return out


def _objects_per_image(objects_gt: dict) -> dict[int, int]:
    n = {im["id"]: 0 for im in objects_gt["images"]}
    for a in objects_gt["annotations"]:
        if not a.get("iscrowd", 0) and a["image_id"] in n:
            n[a["image_id"]] += 1
    return n


def _attribute(
    gt: dict, kind: SliceKind, parents: dict[int, int | None] | None
) -> Callable[[dict], float] | None:
    """An annotation's value for an attribute slice (its visible share; its parent object's 0-based
    class, -1 for none), or None where the data does not have it."""
    if kind is SliceKind.VISIBLE:
        anns = [a for a in gt["annotations"] if not a.get("iscrowd", 0)]
        if not anns or any(not isinstance(a.get("visible"), int | float) for a in anns):
            return None
        return lambda a: float(a.get("visible", 1.0))
    if parents is None:
        return None
    return lambda a: -1.0 if parents.get(a["id"]) is None else float(parents[a["id"]])  # type: ignore[arg-type]


def slice_problem(
    gt: dict,
    entries: Sequence[Result],
    sl: Slice,
    objects_gt: dict | None = None,
    parents: dict[int, int | None] | None = None,
) -> tuple[dict, list[Result], tuple[float, float], list[int]] | None:
    """The ground truth, detections and engine area range that score ``sl``, and the in-slice
    non-crowd instances per class (K,); None where the data cannot say (no ``visible`` key, no
    ``parents``: annotation id -> 0-based object class, ``dataset.parent_objects``)."""
    k = len({c["id"] for c in gt["categories"]})
    if sl.kind in (SliceKind.AREA, SliceKind.PART_AREA):
        inside = [a for a in gt["annotations"] if sl.lo <= a.get("area", 0) <= sl.hi]  # COCO's bounds
        g, dets, rng = gt, list(entries), (sl.lo, sl.hi)
    elif sl.kind in (SliceKind.VISIBLE, SliceKind.PARENT):
        value = _attribute(gt, sl.kind, parents)
        if value is None:
            return None
        inside, anns = [], []
        for a in gt["annotations"]:  # a shallow copy: only an outside annotation's area changes
            if sl.lo <= value(a) < sl.hi:
                inside.append(a)
                anns.append(a)
            else:
                anns.append({**a, "area": OUTSIDE})
        g = {**gt, "annotations": anns}
        dets, rng = list(entries), (0.0, 1e10)
    else:
        per = _objects_per_image(objects_gt or gt)
        keep = {i for i, n in per.items() if sl.lo <= n < sl.hi}
        g = {
            **gt,
            "images": [im for im in gt["images"] if im["id"] in keep],
            "annotations": [a for a in gt["annotations"] if a["image_id"] in keep],
        }
        inside = g["annotations"]
        dets, rng = [e for e in entries if e.image_id in keep], (0.0, 1e10)
    n = [0] * k
    for a in inside:
        if not a.get("iscrowd", 0) and 1 <= a["category_id"] <= k:
            n[a["category_id"] - 1] += 1
    return g, dets, rng, n


def slice_ap(
    gt: dict,
    entries: Sequence[Result],
    category: Category,
    sl: Slice,
    iou_type: str,
    protocol: Protocol = Protocol.THESIS,
    objects_gt: dict | None = None,
    parents: dict[int, int | None] | None = None,
    bootstrap: int = 0,
    seed: int = 0,
) -> SliceAP | None:
    """AP at IoU 0.5 per class of ``category`` in slice ``sl`` (None: no instance of the class in
    it), their mean over the classes with instances ("all"), the instances per class, and the
    classes with fewer than ``FEW`` (``few``); None where the data has no such slice. With
    ``bootstrap`` resamples of the split's images (``bootstrap.bootstrap``, seeded with ``seed``),
    95% intervals of each class's AP and of "all" in the slice."""
    prob = slice_problem(gt, entries, sl, objects_gt, parents)
    if prob is None:
        return None
    g, dets, rng, n = prob
    names = CLASSES[category]
    if not g["images"] or not any(n):
        return SliceAP(dict.fromkeys(names), None, dict(zip(names, n, strict=True)), [])
    curves = run_engine(g, prepare_dets(dets, iou_type, protocol), category, iou_type, protocol,  # type: ignore[arg-type]
                        area_rng=rng, records=bootstrap > 0)  # fmt: skip
    ap = {name: (curves.ap50[i] if n[i] else None) for i, name in enumerate(names)}
    vals = [v for v in ap.values() if v is not None]
    out = SliceAP(
        {k: (None if v is None else round(v, 6)) for k, v in ap.items()},
        round(sum(vals) / len(vals), 6) if vals else None,
        dict(zip(names, n, strict=True)),
        [name for name, m in zip(names, n, strict=True) if 0 < m < FEW],
    )
    if bootstrap and curves.records is not None:
        ap_b, all_b = resample(curves.records, RECALL_THRESHOLDS, bootstrap, seed)
        out.ap_ci95 = {
            name: interval(ap_b[:, i]) if ap[name] is not None else None for i, name in enumerate(names)
        }
        out.all_ci95 = interval(all_b) if out.all is not None else None
    return out


def kinds_for(category: Category) -> tuple[SliceKind, ...]:
    """The slice kinds of a category: parts get the finer area bins."""
    if category is Category.OBJECTS:
        return (SliceKind.AREA, SliceKind.VISIBLE, SliceKind.CROWDING)
    return (SliceKind.AREA, SliceKind.PART_AREA, SliceKind.VISIBLE, SliceKind.CROWDING, SliceKind.PARENT)


def slice_section(
    gt: dict | Path,
    objects_gt: dict | Path,
    entries: Sequence[Result],
    category: Category,
    data: SplitData | None = None,
    bootstrap: int = 0,
    seed: int = 0,
    drop: Sequence[int] = (),
) -> dict[str, SliceKindBlock]:
    """The ``slices`` block of one split and category: per slice kind, per slice, per IoU type,
    ``slice_ap``'s result (a kind the data cannot slice: ``"not available"``). ``data``: the split,
    for the parent objects of grasp types and task regions; ``bootstrap``, ``seed``: ``slice_ap``'s;
    ``drop``: 0-based classes left out (a model's class list lacks them: not evaluated, so no AP
    and not in "all")."""
    gt = gt_dict(gt, category)  # a COCO dict (``SplitData.coco``) or its file
    if drop:
        gt = {**gt, "annotations": [a for a in gt["annotations"] if a["category_id"] - 1 not in drop]}
    objects_gt = gt_dict(objects_gt, Category.OBJECTS)
    parents = (
        parent_objects(data, category) if data is not None and category is not Category.OBJECTS else None
    )
    out: dict = {}
    for kind in kinds_for(category):
        block: SliceKindBlock = {}
        for sl in SLICES[kind]:
            per = {
                t: slice_ap(
                    gt,
                    entries,
                    category,
                    sl,
                    t,
                    objects_gt=objects_gt,
                    parents=parents,
                    bootstrap=bootstrap,
                    seed=seed,
                )  # fmt: skip
                for t in IOU_TYPES
            }
            if any(v is None for v in per.values()):
                block = NOT_AVAILABLE
                break
            block[sl.name] = per
        out[kind.value] = block
    return out


@dataclass(frozen=True)
class Slices:
    """The ``Metric`` of AP by slice (``CategoryAnalysis.slices``), with intervals when asked."""

    key: str = "slices"

    def compute(self, x: MetricInputs) -> dict[str, SliceKindBlock]:
        return slice_section(x.gt, x.objects_gt, x.entries, x.category, x.data, x.bootstrap, x.seed, x.drop)


AP_BY_SLICE = Slices()
