"""The prediction type that crosses modules, ``Result`` (one COCO results entry), and COCO results
JSON decoding and validation.

A COCO results file is a JSON list of ``{image_id, category_id, score, bbox: [x, y, w, h],
segmentation: RLE}``; ``category_id`` is 1-based, boxes are xywh in pixels.
"""

from __future__ import annotations

import json
import logging
import os
import re
from enum import IntEnum, StrEnum
from itertools import chain
from operator import attrgetter
from pathlib import Path

import msgspec
import numpy as np

from ..data.dataset import GroundTruthHead
from ..data.rle import bad_rle_counts, rows_of
from ..data.taxonomy import CLASSES, Category, Split
from ..errors import PredictionsError
from ..io import gc_paused
from .class_names import ClassTable

log = logging.getLogger(__name__)


class MatchBy(StrEnum):
    """How results entries find their image. ``auto``: by ``file_name`` when every entry has one (as
    Ultralytics 8.4 writes), else by integer ``image_id``, refused where that is ambiguous (the ground
    truth's file names are numbers that differ from its ids: a YOLO tool's ``int(stem)`` would then
    land on the wrong images); string ids are stems. ``stem``: ``image_id`` is the file's stem (an int
    for a numeric stem, as YOLO tools write it). ``file_name``: ``file_name`` (or a string ``image_id``).
    ``source_id``: ``image_id`` is the id the imported file gave the image, before ``import``
    renumbered it (dataset.json records the map); ``auto`` uses that map when the ids fit it and not
    the dataset's, and refuses ids that fit both."""

    AUTO = "auto"
    IMAGE_ID = "image_id"
    STEM = "stem"
    FILE_NAME = "file_name"
    SOURCE_ID = "source_id"


class CategoryIds(IntEnum):
    """The id of a file's first class: 1 (COCO, Ultralytics, YOLACT, Detectron2, MMDetection) or 0
    (YOLOv5's ``segment/val.py``)."""

    ONE_BASED = 1
    ZERO_BASED = 0


class Rle(msgspec.Struct, gc=False):
    """A COCO RLE: ``size`` is [h, w]; ``counts`` compressed (str) or uncompressed (list)."""

    size: list[int]
    counts: str | list[int]


class Result(msgspec.Struct, omit_defaults=True, gc=False):
    """One COCO results entry (bbox is xywh in pixels, category_id 1-based)."""

    image_id: int | str
    category_id: int
    score: float
    bbox: list[float] | None = None
    segmentation: Rle | None = None
    file_name: str | None = None


_DECODER = msgspec.json.Decoder(list[Result])


_AT = re.compile(r"at `\$\[(\d+)\](?:\.(\w+))?")


def _located(path: Path, err: msgspec.ValidationError) -> PredictionsError:
    """Turn msgspec's ``... - at `$[12].score``` into ``PATH: entry 12: ...``."""
    msg = str(err)
    m = _AT.search(msg)
    if m is None:
        return PredictionsError(
            f"{path}: not a COCO results file (expected a JSON list of detections): {msg}"
        )
    text = msg.split(" - at ")[0]
    missing = re.match(r"Object missing required field `(\w+)`", text)
    if missing:
        text = f"'{missing.group(1)}' missing"
    elif m.group(2):
        text = f"'{m.group(2)}': {text[0].lower()}{text[1:]}"
    return PredictionsError(f"{path}: entry {m.group(1)}: {text}")


def decode_results(path: Path, raw: bytes) -> list[Result]:
    """Typed decode of a results file. Non-standard JSON (NaN, Infinity) goes through the standard
    library, so such entries are still reported by index rather than as unreadable."""
    try:
        with gc_paused():
            return _DECODER.decode(raw)
    except msgspec.ValidationError as e:
        raise _located(path, e) from None
    except msgspec.DecodeError:
        pass
    try:
        data = json.loads(raw)
    except json.JSONDecodeError as e:
        raise PredictionsError(
            f"{path}: malformed JSON at line {e.lineno} column {e.colno}: {e.msg}"
        ) from None
    except UnicodeDecodeError:
        raise PredictionsError(f"{path}: not a UTF-8 text file") from None
    if not isinstance(data, list):
        raise PredictionsError(f"{path}: not a COCO results file (expected a JSON list of detections)")
    try:
        return msgspec.convert(data, list[Result])
    except msgspec.ValidationError as e:
        raise _located(path, e) from None


def _first(bad: np.ndarray) -> int | None:
    idx = np.flatnonzero(bad)
    return int(idx[0]) if idx.size else None


def _stem(name: str) -> str:
    """``Path(name).stem`` at a tenth of the cost (called once per image)."""
    return os.path.splitext(os.path.basename(name.rstrip("/")))[0]


def _numeric_stem_trap(gt: GroundTruthHead) -> str | None:
    """An example when the ground truth's file names are all numbers and some differs from its id."""
    stems = list(map(_stem, gt.file_names))
    if not all(s.isdigit() for s in stems):
        return None
    for iid, name, stem in zip(gt.image_ids, gt.file_names, stems, strict=True):
        if int(stem) != int(iid):
            return f"{name} has id {int(iid)}"
    return None


def _auto_rule(path: Path, items: list[Result], gt: GroundTruthHead) -> MatchBy:
    """``--match-by auto``: file names where every entry has one, stems where some id is a string,
    else the ground truth's ids (refused where its file names are numbers other than its ids)."""
    if all(it.file_name is not None for it in items):
        return MatchBy.FILE_NAME
    if any(type(it.image_id) is str for it in items):
        return MatchBy.STEM
    example = _numeric_stem_trap(gt)
    if example is not None:
        raise PredictionsError(
            f"{path}: integer image ids are ambiguous: the ground truth's file names are numbers "
            f"that differ from its ids ({example}); say --match-by image_id or --match-by stem"
        )
    return MatchBy.IMAGE_ID


def _resolve_rows(
    path: Path, items: list[Result], gt: GroundTruthHead, split: Split, match_by: MatchBy
) -> tuple[np.ndarray, list[tuple[int, str]], MatchBy]:
    """Each entry's row in the ground truth's image table (-1: unknown), problems, the rule used."""
    auto = match_by is MatchBy.AUTO
    if auto:
        match_by = _auto_rule(path, items, gt)
    if match_by is MatchBy.SOURCE_ID or (auto and match_by is MatchBy.IMAGE_ID and gt.source_ids):
        return _source_rows(path, items, gt, split, auto)
    if match_by is MatchBy.IMAGE_ID:
        return (*_id_rows(items, gt, split), match_by)
    return (*_name_rows(items, gt, split, match_by), match_by)


def _id_rows(
    items: list[Result], gt: GroundTruthHead, split: Split
) -> tuple[np.ndarray, list[tuple[int, str]]]:
    """Rows by the ground truth's image ids (-2: not an integer)."""
    problems: list[tuple[int, str]] = []
    ids = list(map(attrgetter("image_id"), items))
    try:
        if set(map(type, ids)) != {int}:
            raise TypeError("not all integers")  # np.fromiter would read "5" as 5
        rows = rows_of(np.fromiter(ids, np.int64, len(ids)), np.asarray(gt.image_ids, np.int64))
    except (TypeError, OverflowError):  # a name, or an id past int64: entry by entry
        pos = {int(i): j for j, i in enumerate(gt.image_ids)}
        rows = np.array([pos.get(i, -1) if type(i) is int else -2 for i in ids], dtype=np.int64)
    b = _first(rows == -2)
    if b is not None:
        problems.append((b, "'image_id' is not an integer (use --match-by stem or file_name for names)"))
    b = _first(rows == -1)
    if b is not None:
        problems.append((b, f"unknown image id {ids[b]} (not in {split.display})"))
    return rows, problems


def _name_rows(
    items: list[Result], gt: GroundTruthHead, split: Split, match_by: MatchBy
) -> tuple[np.ndarray, list[tuple[int, str]]]:
    """Rows by file name or stem; a stem two images share is refused, not guessed."""
    problems: list[tuple[int, str]] = []
    by_name: dict[str | int, int] = {}
    owners: dict[str | int, list[int]] = {}  # stem -> the images that have it
    for j, name in enumerate(gt.file_names):
        stem = _stem(name)
        if match_by is MatchBy.FILE_NAME:
            by_name[name] = j
        for key in (stem, int(stem)) if stem.isdigit() else (stem,):
            by_name.setdefault(key, j)
            owners.setdefault(key, []).append(j)
    if match_by is MatchBy.FILE_NAME:
        keys: list = [it.file_name if it.file_name is not None else it.image_id for it in items]
        what, exact = "file name", set(gt.file_names)
    else:
        keys = [it.image_id for it in items]
        what, exact = "image stem", set()
    shared = {k for k, js in owners.items() if len(js) > 1}
    if shared:  # 0001.jpg and 0001.png: an entry keyed "0001" would be a guess
        b = next((i for i, k in enumerate(keys) if k in shared and k not in exact), None)
        if b is not None:
            names = " and ".join(gt.file_names[j] for j in owners[keys[b]][:2])
            problems.append((b, f"{what} {keys[b]!r} is ambiguous: {names} share it; key the entries by file name "
                             "('file_name', --match-by file_name) or by the ground truth's ids (--match-by image_id)"))  # fmt: skip
    rows = np.array([by_name.get(k, -1) for k in keys], dtype=np.int64)
    b = _first(rows < 0)
    if b is not None:
        problems.append((b, f"{what} {keys[b]!r} is not an image of {split.display}"))
    return rows, problems


def _source_rows(
    path: Path, items: list[Result], gt: GroundTruthHead, split: Split, auto: bool
) -> tuple[np.ndarray, list[tuple[int, str]], MatchBy]:
    """``_resolve_rows`` for a split an import renumbered: by the source ids (``--match-by
    source_id``, or ``auto`` where the ids fit them and not the dataset's), else by the dataset's."""
    if not gt.source_ids:
        raise PredictionsError(
            f"{path}: --match-by source_id needs an import's renumbering of {split.display}'s image ids, "
            f"and {gt.path.parents[2] / 'dataset.json'} records none"
        )
    src = dict(gt.source_ids)
    ids = list(map(attrgetter("image_id"), items))
    pos = {int(i): j for j, i in enumerate(gt.image_ids)}
    if auto:
        if any(type(i) is not int for i in ids):
            return _resolve_rows(path, items, gt, split, MatchBy.IMAGE_ID)  # names its problem
        fits_dataset, fits_source = all(i in pos for i in ids), all(i in src for i in ids)
        if fits_dataset and fits_source:
            example = ", ".join(f"{a} -> {b}" for a, b in gt.source_ids[:3])
            raise PredictionsError(
                f"{path}: its image ids fit both the dataset's ids and the ids before the import renumbered "
                f"them ({gt.source_map}: {example}, ...); say --match-by image_id (the dataset's) or "
                "--match-by source_id (the imported file's)"
            )
        if not fits_source:
            return _resolve_rows(path, items, gt, split, MatchBy.IMAGE_ID)
        log.info("%s: image ids read as the imported file's (%s)", path, gt.source_map)
    rows = np.array([pos.get(src[i], -1) if type(i) is int and i in src else -1 for i in ids], np.int64)
    problems: list[tuple[int, str]] = []
    b = _first(rows == -1)
    if b is not None:
        problems.append((b, f"image id {ids[b]} is no image id of the imported file ({gt.source_map})"))
    return rows, problems, MatchBy.SOURCE_ID


MIXED_MASKS = "no 'segmentation' where other entries have one (mask AP needs a mask on every entry)"
MIXED_BOXES = (
    "no 'bbox' where other entries have one (pycocotools reads a file by its first entry: a box from "
    "the mask, or no entry without a box; give every entry a 'bbox' or none)"
)
BAD_RLE = "RLE 'counts' is not a valid RLE of the image's h * w pixels"


def _first_bad_rle(items: list[Result], idx: np.ndarray, hw: np.ndarray) -> int | None:
    """The first of ``idx`` whose RLE counts do not decode to its size's h * w pixels."""
    if not idx.size:
        return None
    counts = [items[i].segmentation.counts for i in idx]  # type: ignore[union-attr]
    is_str = np.fromiter((type(c) is str for c in counts), bool, idx.size)
    area = hw[:, 0] * hw[:, 1]
    bad = np.zeros(idx.size, bool)
    s = np.flatnonzero(is_str)
    if s.size:
        bad[s] = bad_rle_counts([counts[i] for i in s], area[s])
    for i in np.flatnonzero(~is_str):
        c = counts[i]
        bad[i] = min(c, default=0) < 0 or sum(c) != area[i]  # type: ignore[arg-type]
    j = _first(bad)
    return None if j is None else int(idx[j])


def _category_problem(cids: np.ndarray, category: Category, base: int) -> tuple[int, str] | None:
    k = len(CLASSES[category])
    b = _first((cids < base) | (cids > k - 1 + base))
    if b is None:
        return None
    hint = (
        "; a 0-based file (YOLOv5) needs --category-ids 0"
        if base == 1 and cids.min() == 0 and cids.max() <= k - 1
        else "; this file is 1-based: drop --category-ids 0"
        if base == 0 and cids.min() >= 1 and cids.max() == k
        else ""
    )
    return (b, f"category id {int(cids[b])} is not in the taxonomy (expected {base}..{k - 1 + base} "
            f"for {category.value} with --category-ids {base}){hint}")  # fmt: skip


def _box_problems(items: list[Result], bbs: list, has_box: np.ndarray) -> list[tuple[int, str]]:
    """Boxes that are not 4 finite numbers [x, y, w, h] with w, h >= 0."""
    bi = np.flatnonzero(has_box)
    if not bi.size:
        return []
    chosen = bbs if bi.size == len(items) else [bbs[i] for i in bi]
    lens = np.fromiter(map(len, chosen), np.int64, bi.size)
    b = _first(lens != 4)
    if b is not None:
        return [(int(bi[b]), f"'bbox' must be 4 numbers [x, y, w, h], got {items[bi[b]].bbox}")]
    problems: list[tuple[int, str]] = []
    boxes = np.fromiter(chain.from_iterable(chosen), np.float64, 4 * bi.size).reshape(-1, 4)
    b = _first(~np.isfinite(boxes).all(1))
    if b is not None:
        problems.append(
            (int(bi[b]), f"'bbox' must be 4 finite numbers [x, y, w, h], got {items[bi[b]].bbox}")
        )
    b = _first((boxes[:, 2] < 0) | (boxes[:, 3] < 0))
    if b is not None:
        problems.append((int(bi[b]), f"'bbox' has a negative width or height ({boxes[b, 2]}, {boxes[b, 3]})"))
    return problems


def _mask_problem(
    items: list[Result], segs: list, si: np.ndarray, rows: np.ndarray, gt: GroundTruthHead, keep: np.ndarray
) -> tuple[int, str] | None:
    """The first mask (rows ``si``, on known images) whose RLE size is not its image's [h, w], or
    whose counts do not decode (only the entries where ``keep``: those scored)."""
    sizes = [segs[i].size for i in si]
    ok = np.fromiter(map(len, sizes), np.int64, si.size) == 2
    b = _first(~ok)
    if b is not None:
        return (int(si[b]), "RLE 'size' must be [h, w]")
    hw = np.array(sizes, dtype=np.int64)
    r = rows[si]
    b = _first((hw[:, 0] != gt.heights[r]) | (hw[:, 1] != gt.widths[r]))
    if b is not None:
        j = int(r[b])
        return (int(si[b]), f"RLE size {sizes[b]} differs from image {gt.file_names[j]} "
                f"([h, w] = [{gt.heights[j]}, {gt.widths[j]}])")  # fmt: skip
    b = _first_bad_rle(items, si[keep], hw[keep])
    return None if b is None else (b, BAD_RLE)


def check_results(
    path: Path,
    items: list[Result],
    gt: GroundTruthHead,
    split: Split,
    category: Category,
    match_by: MatchBy = MatchBy.AUTO,
    category_ids: CategoryIds = CategoryIds.ONE_BASED,
    decode_from: float = 0.0,
) -> list[Result]:
    """Check decoded entries against the split's images and the taxonomy (vectorised); the entry
    reported is the first offending one. Ids are resolved in place: ``image_id`` becomes the ground
    truth's id and ``category_id`` 1-based.

    Every entry's structure is checked (types, ids, bbox, RLE size); the RLE ``counts`` are decoded
    (``validate.bad_rle_counts``) on the entries with score >= ``decode_from``, the ones scored."""
    n = len(items)
    if n == 0:
        return items
    rows, problems, rule = _resolve_rows(path, items, gt, split, MatchBy(match_by))
    base = int(category_ids)
    cids = np.fromiter(map(attrgetter("category_id"), items), np.int64, n)
    problems += [p for p in [_category_problem(cids, category, base)] if p]
    scores = np.fromiter(map(attrgetter("score"), items), np.float64, n)
    b = _first(~np.isfinite(scores))
    if b is not None:
        problems.append((b, f"'score' is not a finite number ({scores[b]})"))
    bbs = list(map(attrgetter("bbox"), items))
    segs = list(map(attrgetter("segmentation"), items))
    has_box = np.ones(n, bool) if None not in bbs else np.fromiter((b is not None for b in bbs), bool, n)
    has_seg = np.ones(n, bool) if None not in segs else np.fromiter((g is not None for g in segs), bool, n)
    b = _first(~has_box & ~has_seg)
    if b is not None:
        problems.append((b, "needs a 'bbox' or a 'segmentation'"))
    problems += _box_problems(items, bbs, has_box)
    si = np.flatnonzero(has_seg & (rows >= 0))
    if si.size:
        problems += [p for p in [_mask_problem(items, segs, si, rows, gt, scores[si] >= decode_from)] if p]
    if not problems and has_seg.any() and not has_seg.all():  # the least telling problem: last
        problems.append((int(np.flatnonzero(~has_seg)[0]), MIXED_MASKS))
    if not problems and has_box.any() and not has_box.all():
        problems.append((int(np.flatnonzero(~has_box)[0]), MIXED_BOXES))
    if problems:
        i, msg = min(problems)
        raise PredictionsError(f"{path}: entry {i}: {msg}")
    if rule is not MatchBy.IMAGE_ID:
        for it, r in zip(items, rows, strict=True):
            it.image_id = int(gt.image_ids[r])
            it.file_name = None
    if base != 1:
        for it in items:
            it.category_id += 1 - base
    return items


def apply_class_table(
    path: Path, items: list[Result], table: ClassTable
) -> tuple[list[Result], dict[str, int]]:
    """Entries with the taxonomy's 1-based ``category_id`` of their class *name* (a model's own class
    order, ``--class-names``), those of classes the category does not have left out; returns them
    and the count left out per name. An id the class list does not hold is one line naming the entry."""
    n = len(items)
    if not n:
        return items, {}
    cids = np.fromiter(map(attrgetter("category_id"), items), np.int64, n)
    uniq, inverse = np.unique(cids, return_inverse=True)
    unknown = [int(u) for u in uniq if int(u) not in table.ids]
    if unknown:
        b = int(np.flatnonzero(cids == unknown[0])[0])
        raise PredictionsError(
            f"{path}: entry {b}: category id {unknown[0]} is not in the class list {table.source} "
            f"(ids {min(table.ids)}..{max(table.ids)}; a 0-based file needs --category-ids 0)"
        )
    new = np.array([table.ids[int(u)] for u in uniq], np.int64)[inverse]
    dropped = {
        table.names[int(u)]: int(c)
        for u, c in zip(*np.unique(cids[new == 0], return_counts=True), strict=True)
    }
    kept = []
    for it, c in zip(items, new.tolist(), strict=True):
        if c:
            it.category_id = c
            kept.append(it)
    return kept, dropped


def read_results(
    path: str | Path,
    gt: GroundTruthHead,
    split: Split,
    category: Category,
    match_by: MatchBy = MatchBy.AUTO,
    category_ids: CategoryIds = CategoryIds.ONE_BASED,
    decode_from: float = 0.0,
    classes: ClassTable | None = None,
    dropped: dict[str, int] | None = None,
) -> list[Result]:
    """Read and check one COCO results file; raises ``PredictionsError`` naming file and entry
    (``decode_from``: see ``check_results``). With ``classes`` (a model's own class order) ids map
    by name first (``apply_class_table``); the entries left out are counted into ``dropped``."""
    path = Path(path)
    if path.is_dir():
        raise PredictionsError(f"{path}: is a folder, not a COCO results file")
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise PredictionsError(f"{path}: COCO results file not found") from None
    items = decode_results(path, raw)
    if classes is not None:
        items, out = apply_class_table(path, items, classes)
        category_ids = CategoryIds.ONE_BASED
        if dropped is not None:
            for k, v in out.items():
                dropped[k] = dropped.get(k, 0) + v
    return check_results(path, items, gt, split, category, match_by, category_ids, decode_from)


def rle_for_pycocotools(seg: Rle | dict) -> dict:
    """An RLE in the form pycocotools' C functions take (compressed ``counts`` as bytes)."""
    from pycocotools import mask as mask_utils

    size = list(seg.size if isinstance(seg, Rle) else seg["size"])
    counts = seg.counts if isinstance(seg, Rle) else seg["counts"]
    if isinstance(counts, list):
        return mask_utils.frPyObjects({"size": size, "counts": counts}, size[0], size[1])
    return {"size": size, "counts": counts.encode("ascii")}
