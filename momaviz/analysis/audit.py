"""Likely annotation mistakes, ranked with a model's help (``momaviz audit``): where a confident
model and the ground truth disagree in a way a labelling error explains, and where the ground
truth breaks MOMA's own structure. docs/audit.md says how each score is made.

Per split, category and image, the model's detections are matched to the ground truth as ``eval``
matches them at the operating point (``scoring.matching.match_one``: same class, box IoU >= 0.5,
as ``eval --rrd`` codes the boxes; masks by mask IoU), so a candidate never contradicts what the
recording draws. Then, with the box IoU (and mask IoU) of every detection against every instance of
any class of the category:

- ``missing``: a confident detection that is no true positive and overlaps no instance (mask IoU,
  box IoU without masks, < ``MISSING_IOU``: boxes of objects overlap in clutter, their masks not): an object nobody annotated; or, in grasp types and task regions, where regions
  of two classes coincide by design (a handle's carry and use), one overlapping only an instance of
  another class that its own class's detection matches: the missing twin. Score: its confidence
  times how little it overlaps its own class (1 - IoU / ``MISSING_IOU``), times ``TWIN_SCORE`` for
  a twin; one candidate per object (the best of overlapping ones).
- ``wrong_class``: an instance no detection of its class matches, matched (box IoU >= 0.5) by a
  confident detection of another class that matches nothing else. Score: that confidence times the
  IoU; the suggested class is the detection's.
- ``bad_location``: an instance no detection of its class matches, whose best confident detection
  of its class overlaps its box only partly (IoU in [0.1, 0.5)); or one whose box is matched while
  its mask overlaps the detection's less than ``OFF_MASK_IOU`` (a polygon drawn off the object).
  Score: the confidence times 1 - the box IoU (for the second, times the box IoU less the mask
  IoU); the detection's box and mask are the suggested geometry.
- ``spurious``: an instance nothing overlaps (mask IoU, box IoU without masks, < ``SPURIOUS_IOU``
  with every detection of any class and score >= ``ANY_SCORE``) while the model finds the image's other
  instances. Score: the share of the image's other instances the model matches (the split's share
  when there are none) times 1 - IoU / ``SPURIOUS_IOU``.
- model-free, MOMA's structure (``data.check.structure_checks``): ``region_outside_objects`` (a
  grasp-type or task region less than half inside every object; score 1 - its largest share
  inside one) and ``object_without_grasp_types`` (score ``STRUCTURE_SCORE``).

Every score is in [0, 1]; candidates are ranked across the dataset by score (ties in split,
category, image and annotation order), so the same inputs give the same ranking.
"""

from __future__ import annotations

from collections import Counter, defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path

import msgspec
import numpy as np
from pycocotools import mask as mask_utils

from ..data.check import structure_checks
from ..data.dataset import ImageRecord, Instance, SplitData, share_inside
from ..data.findings import FindingKind
from ..data.taxonomy import CATEGORIES, CLASSES, Category, Split
from ..errors import ResultsError
from ..io import read_json
from ..predictions.detections import Result, rle_for_pycocotools
from ..predictions.store import Predictions
from ..scoring.matching import instance_rle, match_one, result_box_xywh
from ..scoring.protocol import MATCH_IOU, THESIS_SCORE

SCHEMA_VERSION = 1
CONFIDENT = THESIS_SCORE  # a detection the audit trusts: the thesis's operating point
ANY_SCORE = 0.05  # the lowest score a detection still counts as "the model saw something here"
MISSING_IOU = 0.3  # a confident detection overlapping no instance less than this: unannotated
SPURIOUS_IOU = 0.1  # an instance overlapping no detection more than this: a label on nothing
LOCATION_IOU = 0.1  # partial box overlap from here to MATCH_IOU: a badly drawn instance
OFF_MASK_IOU = 0.25  # a matched box whose best mask overlaps less than this: a polygon drawn off
STRUCTURE_SCORE = 0.9  # an object with no grasp-type region: the rule is sure, the fix is not
TWIN_SCORE = 0.9  # a missing twin region: the model's other-class region there is matched, so less sure
TWIN_PAIR_IOU = 0.5  # a region of another class overlapping one this much (mask IoU): its twin
TWIN_USUAL = (
    0.75  # regions of one class on one object class with a twin of one class this often: twins by design
)
TWIN_SUPPORT = 4  # ... among at least this many of them in the split
TWIN_MARGIN = 0.15  # a twin pair overlapping this much less than the median of its kind: shapes disagree


class Kind(StrEnum):
    MISSING = "missing"
    WRONG_CLASS = "wrong_class"
    BAD_LOCATION = "bad_location"
    SPURIOUS = "spurious"
    REGION_OUTSIDE_OBJECTS = "region_outside_objects"
    OBJECT_WITHOUT_GRASP_TYPES = "object_without_grasp_types"
    MISSING_TWIN = "missing_twin"
    TWINS_DISAGREE = "twins_disagree"


class Evidence(msgspec.Struct, omit_defaults=True):
    """What made a candidate: the detection's score, its box IoU with the instance (for
    ``missing`` and ``spurious``: the largest mask IoU, the box's without masks; for the twin kinds:
    the mask IoU with the closest region of the twin's class), its mask IoU, the model's share of
    the image's other instances, the region's largest share inside an object; for the twin kinds,
    the share of the split's regions of its class on its object class that have a twin of that
    class, and those twins' median mask IoU, the twin's class and the object class it lies on."""

    detection_score: float | None = None
    iou: float | None = None
    mask_iou: float | None = None
    reliability: float | None = None
    inside_share: float | None = None
    twin_share: float | None = None
    twin_iou: float | None = None
    twin_class: str | None = None
    on_object: str | None = None


class Candidate(msgspec.Struct, omit_defaults=True):
    """One likely mistake. ``bbox`` xywh pixels: the annotation's, or the detection's for
    ``missing`` (``annotation_id`` None); ``suggested_*``: what the model proposes (a class, a box
    xywh, a COCO RLE)."""

    rank: int
    score: float
    kind: str
    split: str
    category: str
    image_id: int
    file_name: str
    annotation_id: int | None
    class_name: str
    bbox: list[float]
    evidence: Evidence
    suggested_class: str | None = None
    suggested_bbox: list[float] | None = None
    suggested_segmentation: dict | None = None


class AuditSource(msgspec.Struct, omit_defaults=True):
    """Where the audited data came from: the dataset (its manifest's sha256), the prediction files
    (path -> sha256) or the checkpoints, the model's name."""

    dataset: str
    dataset_sha256: str | None
    model: str
    predictions: dict[str, str] = {}
    checkpoints: list[str] = []


class AuditDoc(msgspec.Struct):
    schema_version: int
    source: AuditSource
    splits: list[str]
    categories: list[str]
    thresholds: dict[str, float]
    counts: dict[str, int]  # candidates per kind
    candidates: list[Candidate]


THRESHOLDS = {"confident": CONFIDENT, "any_score": ANY_SCORE, "match_iou": MATCH_IOU,
              "missing_iou": MISSING_IOU, "spurious_iou": SPURIOUS_IOU, "location_iou": LOCATION_IOU,
              "off_mask_iou": OFF_MASK_IOU, "twin_pair_iou": TWIN_PAIR_IOU, "twin_usual": TWIN_USUAL,
              "twin_support": TWIN_SUPPORT, "twin_margin": TWIN_MARGIN}  # fmt: skip


def _order(c: Candidate) -> tuple:
    """Ranking order: score, highest first, ties in kind, split, category, image, annotation order."""
    return (-c.score, list(Kind).index(Kind(c.kind)), c.split, c.category, c.image_id, c.annotation_id or 0)


def _r(v: float) -> float:
    return round(float(v), 6)


def _ious(
    gts: Sequence[Instance], dets: Sequence[Result], rles: Sequence[dict] | None
) -> tuple[np.ndarray, np.ndarray]:
    """(D, G) float64 box IoUs and mask IoUs of every detection against every instance, classes
    ignored (``rles``: the instances' masks; without them the mask IoUs are the box's)."""
    if not gts or not dets:
        z = np.zeros((len(dets), len(gts)))
        return z, z
    crowd = [0] * len(gts)
    gb = [list(g.bbox_xywh) for g in gts]  # type: ignore[arg-type]
    db = [list(result_box_xywh(d)) for d in dets]
    box = np.asarray(mask_utils.iou(db, gb, crowd), np.float64).reshape(len(dets), len(gts))
    if rles is None:
        return box, box
    m = mask_utils.iou([rle_for_pycocotools(d.segmentation) for d in dets], list(rles), crowd)
    return box, np.asarray(m, np.float64).reshape(len(dets), len(gts))


@dataclass(frozen=True)
class _Image:
    """One image x category as the audit sees it: the instances (crowd regions left out), the
    detections with score >= ``ANY_SCORE``, their box and mask IoUs (D, G) against every instance
    (the box's where there are no masks), which detections are true positives and which instances
    are matched, by box (as ``eval --rrd`` codes the boxes) and by mask."""

    split: Split
    category: Category
    rec: ImageRecord
    gts: tuple[Instance, ...]
    dets: tuple[Result, ...]
    box: np.ndarray
    mask: np.ndarray
    det_tp: np.ndarray
    gt_matched: np.ndarray
    gt_matched_mask: np.ndarray
    masks: bool

    def candidate(self, kind: Kind, score: float, g: Instance | None, d: Result | None, evidence: Evidence,
                  suggest_class: bool = False, suggest_geometry: bool = False) -> Candidate:  # fmt: skip
        names = CLASSES[self.category]
        box = list(g.bbox_xywh) if g is not None else list(result_box_xywh(d))  # type: ignore[arg-type]
        seg = d.segmentation if d is not None and suggest_geometry and d.segmentation is not None else None
        return Candidate(
            0, _r(min(max(score, 0.0), 1.0)), kind.value, self.split.value, self.category.value, self.rec.id,
            self.rec.file_name, g.id if g is not None else None,
            names[g.class_id] if g is not None else names[d.category_id - 1],  # type: ignore[union-attr]
            [_r(v) for v in box], evidence,
            suggested_class=names[d.category_id - 1] if suggest_class and d is not None else None,
            suggested_bbox=[_r(v) for v in result_box_xywh(d)] if suggest_geometry and d is not None else None,
            suggested_segmentation=msgspec.to_builtins(seg) if seg is not None else None,
        )  # fmt: skip


class _Masks:
    """Each instance's mask (``instance_rle``), made once per image and category when first asked."""

    def __init__(self) -> None:
        self._made: dict[tuple[int, Category], list[dict]] = {}

    def of(self, rec: ImageRecord, c: Category) -> list[dict]:
        """The masks of ``rec.of(c)``, in that order."""
        key = (rec.id, c)
        if key not in self._made:
            self._made[key] = [instance_rle(rec, g) for g in rec.of(c)]
        return self._made[key]


def _image(split: Split, c: Category, rec: ImageRecord, dets: Sequence[Result], made: _Masks) -> _Image:
    every = rec.of(c)
    keep = [k for k, g in enumerate(every) if not g.iscrowd]
    gts = tuple(every[k] for k in keep)
    seen = tuple(d for d in dets if d.score >= ANY_SCORE)
    masks = bool(seen) and all(d.segmentation is not None for d in seen)
    rles = made.of(rec, c) if masks else None
    box, mask = _ious(gts, seen, [rles[k] for k in keep] if rles is not None else None)
    conf = [i for i, d in enumerate(seen) if d.score >= CONFIDENT]
    m = match_one(rec, c, [seen[i] for i in conf], rles)  # as eval matches at the operating point
    tp, _, gm = m.outcome("bbox")
    gm_mask = m.outcome("segm")[2] if masks else gm
    det_tp = np.zeros(len(seen), bool)
    det_tp[conf] = tp
    return _Image(
        split, c, rec, gts, seen, box, mask, det_tp, np.asarray(gm)[keep], np.asarray(gm_mask)[keep], masks
    )


def _instance_candidates(im: _Image, recall: float) -> tuple[list[Candidate], set[int]]:
    """``wrong_class``, ``bad_location`` and ``spurious`` of one image, and the detections they
    rest on (not also a ``missing``)."""
    out: list[Candidate] = []
    used: set[int] = set()
    conf = np.array([d.score >= CONFIDENT for d in im.dets], bool)
    cls = np.array([d.category_id - 1 for d in im.dets], int)
    for j, g in enumerate(im.gts):
        own = np.flatnonzero(conf & (cls == g.class_id))
        box, mask = im.box[:, j], im.mask[:, j]
        if im.gt_matched[j]:  # its box is matched, as eval --rrd codes it
            if not im.masks or im.gt_matched_mask[j] or not own.size:
                continue
            i = int(own[np.argmax(box[own])])
            if mask[i] >= OFF_MASK_IOU:
                continue  # a mask a little off: the model's imprecision as much as the polygon's
            kind, score, extra = (
                Kind.BAD_LOCATION,
                im.dets[i].score * (box[i] - mask[i]),
                {"suggest_geometry": True},
            )
        else:
            other = np.flatnonzero(conf & (cls != g.class_id) & ~im.det_tp)
            if other.size and box[other].max() >= MATCH_IOU:
                i = int(other[np.argmax(box[other])])
                kind, score, extra = Kind.WRONG_CLASS, im.dets[i].score * box[i], {"suggest_class": True}
            elif own.size and box[own].max() >= LOCATION_IOU:  # drawn beside the object
                i = int(own[np.argmax(box[own])])
                kind, score, extra = (
                    Kind.BAD_LOCATION,
                    im.dets[i].score * (1 - box[i]),
                    {"suggest_geometry": True},
                )
            else:
                top = float(mask.max()) if mask.size else 0.0  # the mask's where masks (a box is loose)
                if top < SPURIOUS_IOU:
                    others = [k for k in range(len(im.gts)) if k != j]
                    r = float(im.gt_matched[others].mean()) if others else recall
                    out.append(im.candidate(Kind.SPURIOUS, r * (1 - top / SPURIOUS_IOU), g, None,
                                            Evidence(iou=_r(top), reliability=_r(r))))  # fmt: skip
                continue
        used.add(i)
        d = im.dets[i]
        ev = Evidence(_r(d.score), _r(box[i]), _r(mask[i]) if im.masks else None)
        out.append(im.candidate(kind, score, g, d, ev, **extra))
    return out, used


def _missing_candidates(im: _Image, used: set[int]) -> list[Candidate]:
    """Confident detections on no instance of their class, one per object (the best of those
    overlapping each other). One lying on an instance of another class counts only where regions
    of two classes coincide by design (a handle's carry and use: grasp types and task regions) and
    that instance is matched by its own class: a missing twin (score x ``TWIN_SCORE``)."""
    order = sorted(
        (i for i, d in enumerate(im.dets) if d.score >= CONFIDENT and not im.det_tp[i] and i not in used),
        key=lambda i: -im.dets[i].score,
    )
    out: list[Candidate] = []
    kept: list[int] = []
    boxes = [list(result_box_xywh(d)) for d in im.dets]
    cls = np.array([g.class_id for g in im.gts], int)
    for i in order:
        d = im.dets[i]
        row = np.where(cls == d.category_id - 1, im.mask[i], 0.0)  # masks: boxes overlap in clutter
        own = float(row.max()) if row.size else 0.0
        other = np.where(cls != d.category_id - 1, im.mask[i], 0.0)
        j = int(np.argmax(other)) if other.size else -1
        twin = j >= 0 and other[j] >= MISSING_IOU
        if own >= MISSING_IOU or (twin and (im.category is Category.OBJECTS or not im.gt_matched[j])):
            continue
        if (
            kept
            and float(np.max(mask_utils.iou([boxes[i]], [boxes[k] for k in kept], [0] * len(kept))))
            >= MATCH_IOU
        ):
            continue  # the same object as a better detection
        kept.append(i)
        score = d.score * (1 - own / MISSING_IOU) * (TWIN_SCORE if twin else 1.0)
        out.append(im.candidate(Kind.MISSING, score, None, d, Evidence(_r(d.score), _r(own if twin else max(own, float(other.max()) if other.size else 0.0))), suggest_geometry=True))  # fmt: skip
    return out


def _structure_candidates(
    data: SplitData, rec: ImageRecord, categories: Sequence[Category]
) -> list[Candidate]:
    """MOMA's own rules, no model: regions on no object, objects with no grasp-type region."""
    out: list[Candidate] = []
    by_id = {(c, g.id): g for c in CATEGORIES for g in rec.of(c)}
    objects = [o for o in rec.of(Category.OBJECTS) if o.polygons]
    for f in structure_checks(data, rec):
        if f.category is None or f.category not in categories or f.annotation_id is None:
            continue
        g = by_id[(f.category, f.annotation_id)]
        names = CLASSES[f.category]
        if f.kind is FindingKind.REGION_OUTSIDE_OBJECTS:
            share = max(share_inside(g, objects), default=0.0) if objects else 0.0
            kind, score, ev = Kind.REGION_OUTSIDE_OBJECTS, 1 - share, Evidence(inside_share=_r(share))
        elif f.kind is FindingKind.OBJECT_WITHOUT_GRASP_TYPES:
            kind, score, ev = Kind.OBJECT_WITHOUT_GRASP_TYPES, STRUCTURE_SCORE, Evidence()
        else:
            continue
        out.append(Candidate(0, _r(score), kind.value, data.split.value, f.category.value, rec.id, rec.file_name,
                                    g.id, names[g.class_id], [_r(v) for v in g.bbox_xywh], ev))  # type: ignore[union-attr]  # fmt: skip
    return out


@dataclass(frozen=True)
class _Region:
    """A grasp-type or task region as the twin checks see it: the object class it lies on (the
    object holding the most of its mask, at least half) and, per class of its category, the mask IoU
    of the closest region of that class on the image (0 where none) and that region's id (-1)."""

    rec: ImageRecord
    inst: Instance
    on: int
    closest: np.ndarray  # (K,) float64, K = the category's classes
    partner: np.ndarray  # (K,) int64 annotation ids


def _regions(data: SplitData, c: Category, made: _Masks) -> list[_Region]:
    out: list[_Region] = []
    n_cls = len(CLASSES[c])
    for rec in data.images:
        regs = [(g, m) for g, m in zip(rec.of(c), made.of(rec, c), strict=True) if not g.iscrowd]
        objs = [(o, m) for o, m in zip(rec.of(Category.OBJECTS), made.of(rec, Category.OBJECTS), strict=True)
                if not o.iscrowd]  # fmt: skip
        if not regs or not objs:
            continue
        rl = [m for _, m in regs]
        crowd = [1] * len(objs)  # pycocotools' IoU with a crowd region: |R & O| / |R|, the share inside
        inside = np.asarray(mask_utils.iou(rl, [m for _, m in objs], crowd)).reshape(len(rl), len(objs))
        pair = np.asarray(mask_utils.iou(rl, rl, [0] * len(rl))).reshape(len(rl), len(rl))
        cls = np.array([g.class_id for g, _ in regs])
        for a, (g, _) in enumerate(regs):
            o = int(np.argmax(inside[a]))
            if inside[a, o] < 0.5:
                continue  # on no object: region_outside_objects says so
            closest, partner = np.zeros(n_cls), np.full(n_cls, -1, np.int64)
            for b in np.flatnonzero(cls != g.class_id):
                if pair[a, b] > closest[cls[b]]:
                    closest[cls[b]], partner[cls[b]] = pair[a, b], regs[b][0].id
            out.append(_Region(rec, g, objs[o][0].class_id, closest, partner))
    return out


def _twin_candidates(data: SplitData, c: Category, made: _Masks) -> list[Candidate]:
    """Twins by design (regions of class A on objects of class O that have a region of class B
    over them, mask IoU >= ``TWIN_PAIR_IOU``, at least ``TWIN_USUAL`` of the time, among at least
    ``TWIN_SUPPORT``): one without its twin (``missing_twin``, score: that share), and a pair
    overlapping ``TWIN_MARGIN`` less than the median of its kind (``twins_disagree``, once a pair)."""
    regions = _regions(data, c, made)
    count = Counter((r.on, r.inst.class_id) for r in regions)
    ious: dict[tuple[int, int, int], list[float]] = defaultdict(list)
    for r in regions:
        for b in np.flatnonzero(r.closest >= TWIN_PAIR_IOU):
            ious[(r.on, r.inst.class_id, int(b))].append(float(r.closest[b]))
    usual: dict[tuple[int, int], list[tuple[int, float, float]]] = defaultdict(list)
    for (o, a, b), v in sorted(ious.items()):
        if count[(o, a)] >= TWIN_SUPPORT and len(v) / count[(o, a)] >= TWIN_USUAL:
            usual[(o, a)].append((b, len(v) / count[(o, a)], float(np.median(v))))
    names, objects = CLASSES[c], CLASSES[Category.OBJECTS]
    out: list[Candidate] = []
    flagged: set[frozenset[int]] = set()
    for r in regions:
        g = r.inst
        for b, share, med in usual[(r.on, g.class_id)]:
            x = float(r.closest[b])
            ev = Evidence(iou=_r(x), twin_share=_r(share), twin_iou=_r(med), twin_class=names[b],
                          on_object=objects[r.on])  # fmt: skip
            if x < TWIN_PAIR_IOU:
                kind, score, suggest = Kind.MISSING_TWIN, share, names[b]
            elif x < med - TWIN_MARGIN and frozenset((g.id, int(r.partner[b]))) not in flagged:
                flagged.add(frozenset((g.id, int(r.partner[b]))))
                kind, score, suggest = (
                    Kind.TWINS_DISAGREE,
                    share * min(1.0, (med - x) / (med - TWIN_PAIR_IOU)),
                    None,
                )
            else:
                continue
            out.append(Candidate(0, _r(score), kind.value, data.split.value, c.value, r.rec.id, r.rec.file_name, g.id,
                                 names[g.class_id], [_r(v) for v in g.bbox_xywh], ev, suggested_class=suggest))  # type: ignore[union-attr]  # fmt: skip
    return out


def audit_split(data: SplitData, preds: Predictions, categories: Sequence[Category]) -> list[Candidate]:
    """The candidates of one split, unranked (rank 0), for the categories with predictions (the
    structural ones for every category asked)."""
    found: list[Candidate] = []
    made = _Masks()
    for c in categories:
        entries = preds.get(data.split, c)
        if entries is None:
            continue
        by_img: dict[int, list[Result]] = {}
        for e in entries:
            by_img.setdefault(int(e.image_id), []).append(e)
        images = [_image(data.split, c, rec, by_img.get(rec.id, []), made) for rec in data.images]
        n = sum(len(im.gts) for im in images)
        recall = sum(int(im.gt_matched.sum()) for im in images) / n if n else 0.0
        for im in images:
            inst, used = _instance_candidates(im, recall)
            found += inst + _missing_candidates(im, used)
    for rec in data.images:
        found += _structure_candidates(data, rec, categories)
    for c in (Category.GRASP_TYPES, Category.TASK_REGIONS):
        if c in categories:
            found += _twin_candidates(data, c, made)
    return found


def rank(candidates: Sequence[Candidate]) -> list[Candidate]:
    """Candidates by score, highest first (ties in split, category, image, annotation order),
    numbered from 1."""
    return [msgspec.structs.replace(c, rank=k) for k, c in enumerate(sorted(candidates, key=_order), 1)]


def audit(
    datas: Sequence[SplitData], preds: Predictions, categories: Sequence[Category], source: AuditSource
) -> AuditDoc:
    """The audit document of ``datas`` (loaded splits) with ``preds``: ranked candidates."""
    cands = rank([c for d in datas for c in audit_split(d, preds, categories)])
    counts = {k.value: sum(c.kind == k.value for c in cands) for k in Kind}
    return AuditDoc(SCHEMA_VERSION, source, [d.split.value for d in datas], [c.value for c in categories],
                    dict(THRESHOLDS), counts, cands)  # fmt: skip


def audit_json(doc: AuditDoc) -> bytes:
    """The audit file's bytes (indented JSON, one key order)."""
    return msgspec.json.format(msgspec.json.encode(doc), indent=1) + b"\n"


def read_audit_file(path: Path) -> AuditDoc:
    """An audit file, typed; one line naming the file and what is wrong otherwise."""
    raw = read_json(path, ResultsError, "audit file")
    try:
        return msgspec.convert(raw, AuditDoc)
    except msgspec.ValidationError as e:
        raise ResultsError(f"{path}: not a momaviz audit file ({e})") from None
