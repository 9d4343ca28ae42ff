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
from dataclasses import asdict, dataclass, field
from enum import StrEnum
from itertools import chain, repeat
from operator import attrgetter
from pathlib import Path

import msgspec
import numpy as np

from .class_ids import class_ids_of
from .dataset import GroundTruthHead, annotation_path, read_coco_file
from .errors import DatasetError
from .io import gc_paused
from .rle import bad_rle_counts, bad_rle_lists, rows_of
from .taxonomy import CATEGORIES, CLASSES, Category, Split


class Severity(StrEnum):
    ERROR = "error"  # eval refuses the file; check exits 1
    WARNING = "warning"  # scored as COCO scores it; reported once per kind and file with a count


class FindingKind(StrEnum):
    MISSING_IMAGE = "missing_image"
    UNREADABLE_IMAGE = "unreadable_image"
    SIZE_MISMATCH = "size_mismatch"
    BAD_IMAGE_SIZE = "bad_image_size"
    DUPLICATE_IMAGE_ID = "duplicate_image_id"
    DUPLICATE_ANNOTATION_ID = "duplicate_annotation_id"
    BAD_ANNOTATION_ID = "bad_annotation_id"
    IMAGE_LIST_MISMATCH = "image_list_mismatch"
    IMAGE_SIZE_DIFFERS = "image_size_differs"
    UNKNOWN_IMAGE_ID = "unknown_image_id"
    MISSING_FIELD = "missing_field"
    MALFORMED_FIELD = "malformed_field"
    MALFORMED_BOX = "malformed_box"
    MALFORMED_AREA = "malformed_area"
    MALFORMED_RLE = "malformed_rle"
    DEGENERATE_POLYGON = "degenerate_polygon"
    UNKNOWN_CATEGORY = "unknown_category"
    UNKNOWN_CLASS_NAME = "unknown_class_name"
    AMBIGUOUS_CATEGORIES = "ambiguous_categories"
    DUPLICATE_FILE_NAME = "duplicate_file_name"
    CLASSES_REMAPPED = "classes_remapped"
    OUT_OF_BOUNDS = "out_of_bounds"
    BOX_MISMATCH = "box_mismatch"
    CROWD_REGION = "crowd_region"
    NO_ISCROWD = "no_iscrowd"
    REGION_OUTSIDE_OBJECTS = "region_outside_objects"
    OBJECT_WITHOUT_GRASP_TYPES = "object_without_grasp_types"
    UNANNOTATED_IMAGE = "unannotated_image"


BOX_MISMATCH_IOU = 0.9  # a box farther than this from its polygon's extent is reported


WARNING_KINDS = frozenset(
    {
        FindingKind.OUT_OF_BOUNDS,
        FindingKind.BOX_MISMATCH,
        FindingKind.CROWD_REGION,
        FindingKind.NO_ISCROWD,
        FindingKind.REGION_OUTSIDE_OBJECTS,
        FindingKind.OBJECT_WITHOUT_GRASP_TYPES,
        FindingKind.UNANNOTATED_IMAGE,
        FindingKind.CLASSES_REMAPPED,
    }
)


@dataclass(frozen=True)
class Finding:
    """One problem: what, where (split, file, image, annotation) and a human sentence. ``count``:
    how many entries a grouped warning stands for (the message names the first)."""

    kind: FindingKind
    split: Split
    file: str
    message: str
    image_id: int | None = None
    annotation_id: int | None = None
    category: Category | None = None
    count: int = 1

    @property
    def severity(self) -> Severity:
        return Severity.WARNING if self.kind in WARNING_KINDS else Severity.ERROR

    def to_json(self) -> dict:
        d = asdict(self)
        d["kind"] = self.kind.value
        d["severity"] = self.severity.value
        d["split"] = self.split.value
        d["category"] = self.category.value if self.category else None
        return d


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


def validate_coco_file(
    path: Path, category: Category, split: Split, rel: str | None = None, raw: bytes | None = None
) -> CocoFile:
    """Decode and check one ground-truth file; ``rel`` is the name findings give (default ``path``);
    ``raw`` its bytes when already read."""
    data = _decode(path, raw)
    rel = rel or str(path)
    out: list[Finding] = []

    def add(
        kind: FindingKind, msg: str, image_id: int | None = None, ann_id: int | None = None, count: int = 1
    ) -> None:
        out.append(Finding(kind, split, rel, msg, image_id, ann_id, category, count))

    ims, anns = data.images, data.annotations
    k = len(CLASSES[category])
    class_ids = class_ids_of([(c.id, c.name) for c in data.categories], category)
    for problem in class_ids.ambiguous:
        add(FindingKind.AMBIGUOUS_CATEGORIES, problem)
    for problem in class_ids.problems:
        add(FindingKind.UNKNOWN_CLASS_NAME, problem)
    if class_ids.remap is not None:
        add(FindingKind.CLASSES_REMAPPED, "'categories' give the taxonomy's classes other ids "
            f"({class_ids.describe(category)}): annotations are scored by their class names")  # fmt: skip
    img_ids = np.fromiter((im.id for im in ims), np.int64, len(ims))
    widths = np.fromiter((im.width for im in ims), np.int64, len(ims))
    heights = np.fromiter((im.height for im in ims), np.int64, len(ims))
    uniq, cnt = np.unique(img_ids, return_counts=True)
    for i, c in zip(uniq[cnt > 1].tolist(), cnt[cnt > 1].tolist(), strict=True):
        add(FindingKind.DUPLICATE_IMAGE_ID, f"image id {i} appears {c} times in 'images'", image_id=i)
    first_of: dict[str, int] = {}
    for j, im in enumerate(ims):
        if im.file_name in first_of and ims[first_of[im.file_name]].id != im.id:
            add(FindingKind.DUPLICATE_FILE_NAME, f"images[{j}] (id {im.id}) and images[{first_of[im.file_name]}] "
                f"(id {ims[first_of[im.file_name]].id}) are both {im.file_name!r}: one file, two images", image_id=im.id)  # fmt: skip
        first_of.setdefault(im.file_name, j)
    for j in np.flatnonzero((widths < 1) | (heights < 1)):
        add(FindingKind.BAD_IMAGE_SIZE, f"images[{j}] (id {ims[j].id}) is {ims[j].width}x{ims[j].height}",
            image_id=ims[j].id)  # fmt: skip
    n = len(anns)
    crowd = np.zeros(n, bool)
    n_gt = [0] * k
    if n:
        ids, iid, raw_cid, isc = (np.fromiter(map(attrgetter(f), anns), np.int64, n)
                                  for f in ("id", "image_id", "category_id", "iscrowd"))  # fmt: skip
        cid = class_ids.lookup(raw_cid)  # the taxonomy's ids (0: not in the file's names)
        no_crowd_key = isc == -1
        crowd = isc == 1
        uniq, cnt = np.unique(ids, return_counts=True)
        for i, c in zip(uniq[cnt > 1].tolist(), cnt[cnt > 1].tolist(), strict=True):
            add(FindingKind.DUPLICATE_ANNOTATION_ID, f"annotation id {i} appears {c} times", ann_id=i)

        def each(kind: FindingKind, bad: np.ndarray, text: object) -> None:
            for j in np.flatnonzero(bad):
                msg = text(int(j)) if callable(text) else text
                add(kind, f"annotations[{j}] (id {anns[j].id}, image {anns[j].image_id}): {msg}",
                    int(anns[j].image_id), int(anns[j].id))  # fmt: skip

        row = rows_of(iid, img_ids)
        known = row >= 0
        each(FindingKind.MALFORMED_FIELD, ~no_crowd_key & (isc != 0) & ~crowd,
             lambda j: f"'iscrowd' is {anns[j].iscrowd}, expected 0 or 1")  # fmt: skip
        # COCO engines mark "no match" with id 0 (pycocotools' gtm/dtm): an id < 1 corrupts matching
        each(FindingKind.BAD_ANNOTATION_ID, ids < 1, lambda j: f"annotation id {anns[j].id} is not >= 1 "
             "(COCO engines read id 0 as 'unmatched')")  # fmt: skip
        each(
            FindingKind.UNKNOWN_IMAGE_ID, ~known, lambda j: f"image id {anns[j].image_id} is not in 'images'"
        )
        if class_ids.remap is None:
            each(FindingKind.UNKNOWN_CATEGORY, (cid < 1) | (cid > k),
                 lambda j: f"category id {anns[j].category_id} is not a {category.value} class (expected 1..{k})")  # fmt: skip
        else:
            each(FindingKind.UNKNOWN_CATEGORY, cid == 0,
                 lambda j: f"category id {anns[j].category_id} is not in the file's 'categories'")  # fmt: skip
        W = np.where(known, widths[row], 0)
        H = np.where(known, heights[row], 0)
        # segmentation
        segs = list(map(attrgetter("segmentation"), anns))
        is_poly = np.fromiter(map(isinstance, segs, repeat(list)), bool, n)
        is_rle = np.fromiter(map(isinstance, segs, repeat(_Rle)), bool, n) if not is_poly.all() else ~is_poly
        seg_kind = np.where(is_poly, 1, np.where(is_rle, 2, 0))
        each(FindingKind.MISSING_FIELD, seg_kind == 0, "no 'segmentation'")
        poly = np.flatnonzero(seg_kind == 1)
        ext = np.tile([np.inf, np.inf, -np.inf, -np.inf], (n, 1))
        if poly.size:
            fewest, smallest, pext = _polygon_stats(segs if poly.size == n else [segs[j] for j in poly])  # type: ignore[misc]
            ext[poly] = pext
            odd = np.zeros(n, bool)
            odd[poly] = fewest < 0
            each(FindingKind.DEGENERATE_POLYGON, odd, "a polygon with an odd number of coordinates")
            deg = np.zeros(n, bool)
            deg[poly] = (fewest >= 0) & ((fewest < 3) | (smallest <= 0))
            each(FindingKind.DEGENERATE_POLYGON, deg, lambda j: (
                "a polygon with fewer than 3 points" if not anns[j].segmentation or
                min(len(p) for p in anns[j].segmentation) < 6 else "a polygon of zero area"))  # type: ignore[union-attr]  # fmt: skip
        rle = np.flatnonzero(seg_kind == 2)
        if rle.size:
            sizes = [anns[j].segmentation.size for j in rle]  # type: ignore[union-attr]
            ok_len = np.fromiter((len(z) == 2 for z in sizes), bool, rle.size)
            hw = np.array([z if len(z) == 2 else [-1, -1] for z in sizes], np.int64).reshape(-1, 2)
            wrong = ~ok_len | (known[rle] & ((hw[:, 0] != H[rle]) | (hw[:, 1] != W[rle])))
            bad = np.zeros(n, bool)
            bad[rle] = wrong
            each(FindingKind.MALFORMED_RLE, bad, lambda j: f"RLE size {anns[j].segmentation.size} is not the "  # type: ignore[union-attr]
                 f"image's [h, w] = [{int(H[j])}, {int(W[j])}]")  # fmt: skip
            fine = rle[~wrong]
            strs = [j for j in fine if isinstance(anns[j].segmentation.counts, str)]  # type: ignore[union-attr]
            lists = [j for j in fine if not isinstance(anns[j].segmentation.counts, str)]  # type: ignore[union-attr]
            bad = np.zeros(n, bool)
            if strs:
                bad[strs] = bad_rle_counts([anns[j].segmentation.counts for j in strs], (H * W)[strs])  # type: ignore[union-attr]
            if lists:
                bad[lists] = bad_rle_lists([anns[j].segmentation.counts for j in lists], (H * W)[lists])  # type: ignore[union-attr]
            each(
                FindingKind.MALFORMED_RLE, bad, "RLE 'counts' is not a valid RLE of the image's h * w pixels"
            )
        # bbox and area
        bbs = list(map(attrgetter("bbox"), anns))
        blen = (np.fromiter(map(len, bbs), np.int64, n) if None not in bbs
                else np.fromiter((-1 if b is None else len(b) for b in bbs), np.int64, n))  # fmt: skip
        has_box = blen >= 0
        each(FindingKind.MISSING_FIELD, ~has_box, "no 'bbox'")
        if (blen == 4).all():
            boxes = np.fromiter(chain.from_iterable(bbs), np.float64, 4 * n).reshape(-1, 4)
        else:
            boxes = np.array([a.bbox if a.bbox is not None and len(a.bbox) == 4 else [0.0, 0, 1, 1] for a in anns],
                             np.float64).reshape(-1, 4)  # fmt: skip
        malformed = has_box & (
            (blen != 4) | ~np.isfinite(boxes).all(1) | (boxes[:, 2] <= 0) | (boxes[:, 3] <= 0)
        )
        each(
            FindingKind.MALFORMED_BOX,
            malformed,
            lambda j: f"'bbox' {anns[j].bbox} is not [x, y, w, h] with w, h > 0",
        )
        areas_ = list(map(attrgetter("area"), anns))
        area = np.array(areas_, np.float64)  # None -> nan
        has_area = (
            np.fromiter((a is not None for a in areas_), bool, n) if None in areas_ else np.ones(n, bool)
        )
        each(FindingKind.MISSING_FIELD, ~has_area, "no 'area'")
        each(FindingKind.MALFORMED_AREA, has_area & ~(np.isfinite(area) & (area >= 0)),
             lambda j: f"'area' {anns[j].area} is not a number >= 0")  # fmt: skip
        # warnings: scored as COCO scores them, reported once per kind with a count
        ok_box = has_box & ~malformed
        x0 = np.minimum(np.where(ok_box, boxes[:, 0], np.inf), ext[:, 0])
        y0 = np.minimum(np.where(ok_box, boxes[:, 1], np.inf), ext[:, 1])
        x1 = np.maximum(np.where(ok_box, boxes[:, 0] + boxes[:, 2], -np.inf), ext[:, 2])
        y1 = np.maximum(np.where(ok_box, boxes[:, 1] + boxes[:, 3], -np.inf), ext[:, 3])
        eps = 1e-6
        spill = known & ((x0 < -eps) | (y0 < -eps) | (x1 > W + eps) | (y1 > H + eps))
        # the box against its polygon's extent: box AP scores the box, mask AP the polygon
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
        mismatch = has_ext & (biou < BOX_MISMATCH_IOU)
        for kind, mask, what in (
            (FindingKind.OUT_OF_BOUNDS, spill, "box or polygon reaches past the image border"),
            (
                FindingKind.BOX_MISMATCH,
                mismatch,
                f"'bbox' and the polygon's extent overlap at IoU < {BOX_MISMATCH_IOU}: box AP scores the box, mask AP the polygon",
            ),
            (
                FindingKind.CROWD_REGION,
                crowd,
                "crowd region (iscrowd 1): detections on it are ignored, as COCO does",
            ),
            (FindingKind.NO_ISCROWD, no_crowd_key, "no 'iscrowd': taken as 0 (not a crowd region)"),
        ):
            idx = np.flatnonzero(mask)
            if idx.size:
                j = int(idx[0])
                more = f" ({idx.size} annotations; the first)" if idx.size > 1 else ""
                add(kind, f"annotations[{j}] (id {anns[j].id}, image {anns[j].image_id}): {what}{more}",
                    int(anns[j].image_id), int(anns[j].id), count=int(idx.size))  # fmt: skip
        good = ~crowd & (cid >= 1) & (cid <= k)
        n_gt = np.bincount(cid[good] - 1, minlength=k).tolist()[:k]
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
    return CocoFile(head, out, sizes)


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
