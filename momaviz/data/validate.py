"""The one set of rules for a ground-truth COCO file: ``check`` reports by them, ``eval`` and
``analyze`` refuse by them, so the two never disagree about a file.

``validate_coco_file`` decodes a file once (typed, msgspec), checks every entry with array
operations and returns its findings and the ``GroundTruthHead`` evaluation needs. A *structural*
defect (malformed JSON, a key of the wrong type) stops the read: ``DatasetError``, one line naming
the file and the entry. The other defects are ``Finding``s: **errors** change a number or make it
meaningless (eval refuses: missing or malformed ``segmentation`` / ``bbox`` / ``area``, annotations
on images the file does not list, degenerate polygons, unknown class ids, duplicate ids, malformed
RLE, image sizes or lists that differ between a split's three files); **warnings** are scored as
COCO scores them and reported with a count (crowd regions, geometry spilling past the image border,
no ``iscrowd`` key, and ``check``'s MOMA-specific findings such as regions outside every object).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from itertools import chain, repeat
from operator import attrgetter
from pathlib import Path

import msgspec
import numpy as np

from ..errors import DatasetError
from ..io import gc_paused
from .class_ids import ClassIds, class_ids_of
from .dataset import GroundTruthHead, annotation_path, read_coco_file
from .findings import Finding, FindingKind, Severity
from .rle import bad_rle_counts, bad_rle_lists, rows_of
from .taxonomy import CATEGORIES, CLASSES, Category, Split

BOX_MISMATCH_IOU = 0.9  # a box farther than this from its polygon's extent is reported


class _Image(msgspec.Struct, gc=False):
    id: int
    file_name: str
    width: int
    height: int


class _Rle(msgspec.Struct, gc=False):
    size: list[int]
    counts: str | list[int]


class _Ann(msgspec.Struct, gc=False):
    id: int
    image_id: int
    category_id: int
    segmentation: list[list[float]] | _Rle | None = None
    bbox: list[float] | None = None
    area: float | None = None
    iscrowd: int = -1  # -1: no key (a null is a type error)


class _Cat(msgspec.Struct, gc=False):
    id: int
    name: str | None = None


class _Coco(msgspec.Struct, gc=False):
    images: list[_Image]
    annotations: list[_Ann]
    categories: list[_Cat]


_DECODER = msgspec.json.Decoder(_Coco)


_AT = re.compile(r" - at `\$\.(\w+)\[(\d+)\](?:\.(\w+))?")


def _decode(path: Path, raw: bytes | None = None) -> _Coco:
    if raw is None:
        try:
            raw = path.read_bytes()
        except FileNotFoundError:
            raise DatasetError(f"{path}: COCO annotation file not found") from None
    try:
        with gc_paused():  # a million small acyclic objects: no collection passes meanwhile
            return _DECODER.decode(raw)
    except msgspec.ValidationError as e:
        msg = str(e)
        m = _AT.search(msg)
        text = msg.split(" - at ")[0]
        missing = re.match(r"Object missing required field `(\w+)`", text)
        if missing:
            text = f"'{missing.group(1)}' missing"
        elif m and m.group(3):
            text = f"'{m.group(3)}': {text[0].lower()}{text[1:]}"
        where = f"{m.group(1)}[{m.group(2)}]: " if m else ""
        raise DatasetError(f"{path}: not a COCO instances file: {where}{text}") from None
    except msgspec.DecodeError:
        read_coco_file(path, raw=raw)  # raises the precise malformed-JSON message (line, column)
        raise DatasetError(f"{path}: malformed JSON") from None


@dataclass
class CocoFile:
    """A validated ground-truth file: its findings and what evaluation needs."""

    head: GroundTruthHead
    findings: list[Finding] = field(default_factory=list)
    sizes: dict[int, tuple[int, int]] = field(default_factory=dict)  # image id -> (w, h)

    @property
    def errors(self) -> list[Finding]:
        return [f for f in self.findings if f.severity is Severity.ERROR]


def _polygon_stats(segs: list[list[list[float]]]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per annotation with polygons: fewest points of its polygons, smallest |area|, and the
    coordinate extremes (N, 4) = (min x, min y, max x, max y); odd-length polygons get -1 points."""
    n = len(segs)
    npoly = np.fromiter(map(len, segs), np.int64, n)
    polys = list(chain.from_iterable(segs))
    plen = np.fromiter(map(len, polys), np.int64, len(polys))
    owner = np.repeat(np.arange(n), npoly)
    pts = np.where(plen % 2 == 0, plen // 2, -1)
    fewest = np.full(n, np.iinfo(np.int64).max)
    np.minimum.at(fewest, owner, pts)
    fewest[npoly == 0] = 0
    even = np.flatnonzero((plen >= 6) & (plen % 2 == 0))
    areas = np.full(len(polys), 0.0)
    ext = np.tile([np.inf, np.inf, -np.inf, -np.inf], (n, 1))
    if even.size:
        chosen = polys if even.size == len(polys) else [polys[i] for i in even]
        flat = np.fromiter(chain.from_iterable(chosen), np.float64, int(plen[even].sum()))
        xy = flat.reshape(-1, 2)
        cnt = plen[even] // 2
        start = np.cumsum(cnt) - cnt
        nxt = np.arange(len(xy)) + 1
        nxt[start + cnt - 1] = start  # wrap each ring
        cross = xy[:, 0] * xy[nxt, 1] - xy[nxt, 0] * xy[:, 1]
        areas[even] = np.abs(np.add.reduceat(cross, start)) / 2
        pid = np.repeat(owner[even], cnt)
        np.minimum.at(ext[:, 0], pid, xy[:, 0])
        np.minimum.at(ext[:, 1], pid, xy[:, 1])
        np.maximum.at(ext[:, 2], pid, xy[:, 0])
        np.maximum.at(ext[:, 3], pid, xy[:, 1])
    smallest = np.full(n, np.inf)
    np.minimum.at(smallest, owner, areas)
    return fewest, smallest, ext


@dataclass
class _Report:
    """The findings of one file, in the order they are found."""

    split: Split
    rel: str
    category: Category
    out: list[Finding] = field(default_factory=list)

    def add(
        self,
        kind: FindingKind,
        msg: str,
        image_id: int | None = None,
        ann_id: int | None = None,
        count: int = 1,
    ) -> None:
        self.out.append(Finding(kind, self.split, self.rel, msg, image_id, ann_id, self.category, count))


@dataclass
class _Columns:
    """The annotations of one file as arrays (N,), each row an entry of ``anns``: ids, image ids,
    raw and taxonomy class ids (0: not in the file's names), ``iscrowd`` (-1: no key), the row of
    its image in ``images`` (-1: unknown) and that image's width and height (0 if unknown)."""

    anns: list[_Ann]
    ids: np.ndarray
    iid: np.ndarray
    cid: np.ndarray
    isc: np.ndarray
    row: np.ndarray
    W: np.ndarray
    H: np.ndarray

    @property
    def n(self) -> int:
        return len(self.anns)

    @property
    def known(self) -> np.ndarray:
        return self.row >= 0

    @property
    def crowd(self) -> np.ndarray:
        return self.isc == 1

    def each(self, rep: _Report, kind: FindingKind, bad: np.ndarray, text: object) -> None:
        """One finding per annotation where ``bad``; ``text`` a message or ``j -> message``."""
        anns = self.anns
        for j in np.flatnonzero(bad):
            msg = text(int(j)) if callable(text) else text
            rep.add(kind, f"annotations[{j}] (id {anns[j].id}, image {anns[j].image_id}): {msg}",
                    int(anns[j].image_id), int(anns[j].id))  # fmt: skip

    def first(self, rep: _Report, kind: FindingKind, mask: np.ndarray, what: str) -> None:
        """One finding for all annotations where ``mask``, naming the first, with their count."""
        idx = np.flatnonzero(mask)
        if idx.size:
            j, anns = int(idx[0]), self.anns
            more = f" ({idx.size} annotations; the first)" if idx.size > 1 else ""
            rep.add(kind, f"annotations[{j}] (id {anns[j].id}, image {anns[j].image_id}): {what}{more}",
                    int(anns[j].image_id), int(anns[j].id), count=int(idx.size))  # fmt: skip


def _check_categories(rep: _Report, class_ids: ClassIds) -> None:
    for problem in class_ids.ambiguous:
        rep.add(FindingKind.AMBIGUOUS_CATEGORIES, problem)
    for problem in class_ids.problems:
        rep.add(FindingKind.UNKNOWN_CLASS_NAME, problem)
    if class_ids.remap is not None:
        rep.add(FindingKind.CLASSES_REMAPPED, "'categories' give the taxonomy's classes other ids "
                f"({class_ids.describe(rep.category)}): annotations are scored by their class names")  # fmt: skip


def _check_images(rep: _Report, ims: list[_Image]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Duplicate ids and file names, sizes < 1; returns (ids, widths, heights), each (M,) int64."""
    img_ids = np.fromiter((im.id for im in ims), np.int64, len(ims))
    widths = np.fromiter((im.width for im in ims), np.int64, len(ims))
    heights = np.fromiter((im.height for im in ims), np.int64, len(ims))
    uniq, cnt = np.unique(img_ids, return_counts=True)
    for i, c in zip(uniq[cnt > 1].tolist(), cnt[cnt > 1].tolist(), strict=True):
        rep.add(FindingKind.DUPLICATE_IMAGE_ID, f"image id {i} appears {c} times in 'images'", image_id=i)
    first_of: dict[str, int] = {}
    for j, im in enumerate(ims):
        if im.file_name in first_of and ims[first_of[im.file_name]].id != im.id:
            rep.add(FindingKind.DUPLICATE_FILE_NAME, f"images[{j}] (id {im.id}) and images[{first_of[im.file_name]}] "
                    f"(id {ims[first_of[im.file_name]].id}) are both {im.file_name!r}: one file, two images", image_id=im.id)  # fmt: skip
        first_of.setdefault(im.file_name, j)
    for j in np.flatnonzero((widths < 1) | (heights < 1)):
        rep.add(FindingKind.BAD_IMAGE_SIZE, f"images[{j}] (id {ims[j].id}) is {ims[j].width}x{ims[j].height}",
                image_id=ims[j].id)  # fmt: skip
    return img_ids, widths, heights


def _columns(
    anns: list[_Ann], class_ids: ClassIds, images: tuple[np.ndarray, np.ndarray, np.ndarray]
) -> _Columns:
    n = len(anns)
    ids, iid, raw_cid, isc = (np.fromiter(map(attrgetter(f), anns), np.int64, n)
                              for f in ("id", "image_id", "category_id", "iscrowd"))  # fmt: skip
    img_ids, widths, heights = images
    row = rows_of(iid, img_ids)
    known = row >= 0
    W, H = np.where(known, widths[row], 0), np.where(known, heights[row], 0)
    return _Columns(anns, ids, iid, class_ids.lookup(raw_cid), isc, row, W, H)


def _check_ids(rep: _Report, a: _Columns, class_ids: ClassIds) -> None:
    """Duplicate and < 1 annotation ids, bad ``iscrowd``, unknown image and class ids."""
    anns, k = a.anns, len(CLASSES[rep.category])
    uniq, cnt = np.unique(a.ids, return_counts=True)
    for i, c in zip(uniq[cnt > 1].tolist(), cnt[cnt > 1].tolist(), strict=True):
        rep.add(FindingKind.DUPLICATE_ANNOTATION_ID, f"annotation id {i} appears {c} times", ann_id=i)
    a.each(rep, FindingKind.MALFORMED_FIELD, (a.isc != -1) & (a.isc != 0) & ~a.crowd,
           lambda j: f"'iscrowd' is {anns[j].iscrowd}, expected 0 or 1")  # fmt: skip
    # COCO engines mark "no match" with id 0 (pycocotools' gtm/dtm): an id < 1 corrupts matching
    a.each(rep, FindingKind.BAD_ANNOTATION_ID, a.ids < 1, lambda j: f"annotation id {anns[j].id} is not >= 1 "
           "(COCO engines read id 0 as 'unmatched')")  # fmt: skip
    a.each(
        rep,
        FindingKind.UNKNOWN_IMAGE_ID,
        ~a.known,
        lambda j: f"image id {anns[j].image_id} is not in 'images'",
    )
    if class_ids.remap is None:
        a.each(rep, FindingKind.UNKNOWN_CATEGORY, (a.cid < 1) | (a.cid > k),
               lambda j: f"category id {anns[j].category_id} is not a {rep.category.value} class (expected 1..{k})")  # fmt: skip
    else:
        a.each(rep, FindingKind.UNKNOWN_CATEGORY, a.cid == 0,
               lambda j: f"category id {anns[j].category_id} is not in the file's 'categories'")  # fmt: skip


def _check_segmentation(rep: _Report, a: _Columns) -> np.ndarray:
    """Missing segmentations, degenerate polygons, malformed RLE; returns the polygons' extents
    (N, 4) xyxy (inf / -inf where an annotation has no usable polygon)."""
    anns, n = a.anns, a.n
    segs = list(map(attrgetter("segmentation"), anns))
    is_poly = np.fromiter(map(isinstance, segs, repeat(list)), bool, n)
    is_rle = np.fromiter(map(isinstance, segs, repeat(_Rle)), bool, n) if not is_poly.all() else ~is_poly
    seg_kind = np.where(is_poly, 1, np.where(is_rle, 2, 0))
    a.each(rep, FindingKind.MISSING_FIELD, seg_kind == 0, "no 'segmentation'")
    poly = np.flatnonzero(seg_kind == 1)
    ext = np.tile([np.inf, np.inf, -np.inf, -np.inf], (n, 1))
    if poly.size:
        fewest, smallest, pext = _polygon_stats(segs if poly.size == n else [segs[j] for j in poly])  # type: ignore[misc]
        ext[poly] = pext
        odd = np.zeros(n, bool)
        odd[poly] = fewest < 0
        a.each(rep, FindingKind.DEGENERATE_POLYGON, odd, "a polygon with an odd number of coordinates")
        deg = np.zeros(n, bool)
        deg[poly] = (fewest >= 0) & ((fewest < 3) | (smallest <= 0))
        a.each(rep, FindingKind.DEGENERATE_POLYGON, deg, lambda j: (
            "a polygon with fewer than 3 points" if not anns[j].segmentation or
            min(len(p) for p in anns[j].segmentation) < 6 else "a polygon of zero area"))  # type: ignore[union-attr]  # fmt: skip
    rle = np.flatnonzero(seg_kind == 2)
    if rle.size:
        _check_rle(rep, a, rle)
    return ext


def _check_rle(rep: _Report, a: _Columns, rle: np.ndarray) -> None:
    """RLE sizes against the image's and counts against its h * w pixels, for the rows ``rle``."""
    anns, n, H, W = a.anns, a.n, a.H, a.W
    sizes = [anns[j].segmentation.size for j in rle]  # type: ignore[union-attr]
    ok_len = np.fromiter((len(z) == 2 for z in sizes), bool, rle.size)
    hw = np.array([z if len(z) == 2 else [-1, -1] for z in sizes], np.int64).reshape(-1, 2)
    wrong = ~ok_len | (a.known[rle] & ((hw[:, 0] != H[rle]) | (hw[:, 1] != W[rle])))
    bad = np.zeros(n, bool)
    bad[rle] = wrong
    a.each(rep, FindingKind.MALFORMED_RLE, bad, lambda j: f"RLE size {anns[j].segmentation.size} is not the "  # type: ignore[union-attr]
           f"image's [h, w] = [{int(H[j])}, {int(W[j])}]")  # fmt: skip
    fine = rle[~wrong]
    strs = [j for j in fine if isinstance(anns[j].segmentation.counts, str)]  # type: ignore[union-attr]
    lists = [j for j in fine if not isinstance(anns[j].segmentation.counts, str)]  # type: ignore[union-attr]
    bad = np.zeros(n, bool)
    if strs:
        bad[strs] = bad_rle_counts([anns[j].segmentation.counts for j in strs], (H * W)[strs])  # type: ignore[union-attr]
    if lists:
        bad[lists] = bad_rle_lists([anns[j].segmentation.counts for j in lists], (H * W)[lists])  # type: ignore[union-attr]
    a.each(rep, FindingKind.MALFORMED_RLE, bad, "RLE 'counts' is not a valid RLE of the image's h * w pixels")


def _check_box_and_area(rep: _Report, a: _Columns) -> tuple[np.ndarray, np.ndarray]:
    """Missing or malformed ``bbox`` and ``area``; returns the boxes (N, 4) xywh float64 (a stand-in
    where malformed) and which are usable (N,) bool."""
    anns, n = a.anns, a.n
    bbs = list(map(attrgetter("bbox"), anns))
    blen = (np.fromiter(map(len, bbs), np.int64, n) if None not in bbs
            else np.fromiter((-1 if b is None else len(b) for b in bbs), np.int64, n))  # fmt: skip
    has_box = blen >= 0
    a.each(rep, FindingKind.MISSING_FIELD, ~has_box, "no 'bbox'")
    if (blen == 4).all():
        boxes = np.fromiter(chain.from_iterable(bbs), np.float64, 4 * n).reshape(-1, 4)
    else:
        boxes = np.array([x.bbox if x.bbox is not None and len(x.bbox) == 4 else [0.0, 0, 1, 1] for x in anns],
                         np.float64).reshape(-1, 4)  # fmt: skip
    malformed = has_box & ((blen != 4) | ~np.isfinite(boxes).all(1) | (boxes[:, 2] <= 0) | (boxes[:, 3] <= 0))
    a.each(
        rep,
        FindingKind.MALFORMED_BOX,
        malformed,
        lambda j: f"'bbox' {anns[j].bbox} is not [x, y, w, h] with w, h > 0",
    )
    areas_ = list(map(attrgetter("area"), anns))
    area = np.array(areas_, np.float64)  # None -> nan
    has_area = np.fromiter((v is not None for v in areas_), bool, n) if None in areas_ else np.ones(n, bool)
    a.each(rep, FindingKind.MISSING_FIELD, ~has_area, "no 'area'")
    a.each(rep, FindingKind.MALFORMED_AREA, has_area & ~(np.isfinite(area) & (area >= 0)),
           lambda j: f"'area' {anns[j].area} is not a number >= 0")  # fmt: skip
    return boxes, has_box & ~malformed


def _check_extents(rep: _Report, a: _Columns, boxes: np.ndarray, ok_box: np.ndarray, ext: np.ndarray) -> None:
    """The warnings, scored as COCO scores them and reported once per kind with a count: geometry
    past the border, a box far from its polygon's extent (box AP scores the box, mask AP the
    polygon), crowd regions, no ``iscrowd``."""
    W, H = a.W, a.H
    x0 = np.minimum(np.where(ok_box, boxes[:, 0], np.inf), ext[:, 0])
    y0 = np.minimum(np.where(ok_box, boxes[:, 1], np.inf), ext[:, 1])
    x1 = np.maximum(np.where(ok_box, boxes[:, 0] + boxes[:, 2], -np.inf), ext[:, 2])
    y1 = np.maximum(np.where(ok_box, boxes[:, 1] + boxes[:, 3], -np.inf), ext[:, 3])
    eps = 1e-6
    spill = a.known & ((x0 < -eps) | (y0 < -eps) | (x1 > W + eps) | (y1 > H + eps))
    has_ext = ok_box & np.isfinite(ext).all(1)
    ix = np.clip(
        np.minimum(boxes[:, 0] + boxes[:, 2], ext[:, 2]) - np.maximum(boxes[:, 0], ext[:, 0]), 0, None
    )
    iy = np.clip(
        np.minimum(boxes[:, 1] + boxes[:, 3], ext[:, 3]) - np.maximum(boxes[:, 1], ext[:, 1]), 0, None
    )
    with np.errstate(invalid="ignore", divide="ignore"):
        union = boxes[:, 2] * boxes[:, 3] + (ext[:, 2] - ext[:, 0]) * (ext[:, 3] - ext[:, 1]) - ix * iy
        biou = np.where(has_ext & (union > 0), ix * iy / np.where(union > 0, union, 1), 1.0)
    a.first(rep, FindingKind.OUT_OF_BOUNDS, spill, "box or polygon reaches past the image border")
    a.first(rep, FindingKind.BOX_MISMATCH, has_ext & (biou < BOX_MISMATCH_IOU),
            f"'bbox' and the polygon's extent overlap at IoU < {BOX_MISMATCH_IOU}: box AP scores the box, mask AP the polygon")  # fmt: skip
    a.first(
        rep,
        FindingKind.CROWD_REGION,
        a.crowd,
        "crowd region (iscrowd 1): detections on it are ignored, as COCO does",
    )
    a.first(rep, FindingKind.NO_ISCROWD, a.isc == -1, "no 'iscrowd': taken as 0 (not a crowd region)")


def validate_coco_file(
    path: Path, category: Category, split: Split, rel: str | None = None, raw: bytes | None = None
) -> CocoFile:
    """Decode and check one ground-truth file; ``rel`` is the name findings give (default ``path``);
    ``raw`` its bytes when already read."""
    data = _decode(path, raw)
    rep = _Report(split, rel or str(path), category)
    ims, anns = data.images, data.annotations
    k = len(CLASSES[category])
    class_ids = class_ids_of([(c.id, c.name) for c in data.categories], category)
    _check_categories(rep, class_ids)
    img_ids, widths, heights = images = _check_images(rep, ims)
    crowd = np.zeros(0, bool)
    n_gt = [0] * k
    if anns:
        a = _columns(anns, class_ids, images)
        _check_ids(rep, a, class_ids)
        ext = _check_segmentation(rep, a)
        boxes, ok_box = _check_box_and_area(rep, a)
        _check_extents(rep, a, boxes, ok_box, ext)
        crowd = a.crowd
        good = ~crowd & (a.cid >= 1) & (a.cid <= k)
        n_gt = np.bincount(a.cid[good] - 1, minlength=k).tolist()[:k]
    head = GroundTruthHead(
        path=path,
        image_ids=img_ids,
        widths=widths,
        heights=heights,
        file_names=tuple(im.file_name for im in ims),
        n_gt=tuple(n_gt),
        has_crowd=bool(crowd.any()),
        named=all(c.name for c in data.categories),
        class_ids=class_ids,
    )
    sizes = {im.id: (im.width, im.height) for im in ims}
    return CocoFile(head, rep.out, sizes)


def cross_file_findings(root: Path, split: Split, files: dict[Category, CocoFile]) -> list[Finding]:
    """A split's files must list the same images with the same sizes (compared with the first)."""
    out: list[Finding] = []
    cats = [c for c in CATEGORIES if c in files]
    if len(cats) < 2:
        return out
    ref_c = cats[0]
    ref = files[ref_c].sizes
    for c in cats[1:]:
        rel = str(annotation_path(root, split, c).relative_to(root))
        sizes = files[c].sizes
        diff = sorted(set(sizes) ^ set(ref))
        if diff:
            out.append(Finding(FindingKind.IMAGE_LIST_MISMATCH, split, rel,
                               f"image list differs from {ref_c.value}.json (e.g. ids {diff[:5]})", category=c))  # fmt: skip
        for i in sorted(set(sizes) & set(ref)):
            if sizes[i] != ref[i]:
                out.append(Finding(
                    FindingKind.IMAGE_SIZE_DIFFERS, split, rel,
                    f"image {i} is {sizes[i][0]}x{sizes[i][1]} here and {ref[i][0]}x{ref[i][1]} in {ref_c.value}.json",
                    image_id=i, category=c,
                ))  # fmt: skip
                break
    return out


def validate_split(
    root: Path, split: Split, present_only: bool = False, raw: Mapping[Category, bytes] | None = None
) -> tuple[dict[Category, CocoFile], list[Finding]]:
    """Validate a split's three files (``present_only``: those that exist) and their agreement;
    returns the files and every finding (names relative to ``root``). ``raw``: the files' bytes as
    ``dataset.read_split_bytes`` read them (then a file it lacks does not exist)."""
    files: dict[Category, CocoFile] = {}
    for c in CATEGORIES:
        p = annotation_path(root, split, c)
        data = raw.get(c) if raw is not None else None
        if present_only and data is None and (raw is not None or not p.is_file()):
            continue
        files[c] = validate_coco_file(p, c, split, str(p.relative_to(root)), data)
    return files, [f for cf in files.values() for f in cf.findings] + cross_file_findings(root, split, files)


def refusal(findings: list[Finding], root: Path) -> DatasetError | None:
    """The one-line error ``eval`` raises for a file's errors (``None`` when there are none)."""
    errors = [f for f in findings if f.severity is Severity.ERROR]
    if not errors:
        return None
    f = errors[0]
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return DatasetError(
        f"{root / f.file}: {f.message}{more}; run: momaviz check {root} --split {f.split.value}"
    )
