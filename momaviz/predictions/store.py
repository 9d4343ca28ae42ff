"""Predictions on disk: the one loader (and its writer) for ``PRED_DIR/<split>/<category>.json``.

Every stage that scores, records or analyses predictions takes a loaded ``Predictions``; none reads
prediction files itself. Entries are checked against the split's images and the taxonomy when they
are read (``detections.read_results``), so a stage never sees an entry that does not fit.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import msgspec

from ..data.dataset import (
    MANIFEST,
    GroundTruthHead,
    SplitData,
    annotation_path,
    load_split,
    read_split_bytes,
    renumbered_image_ids,
)
from ..data.findings import Finding, Severity
from ..data.taxonomy import Category, Split
from ..data.validate import CocoFile, refusal, validate_split
from ..errors import DatasetError, PredictionsError
from ..io import dumps_json, sha256_file, write_files_atomic
from .class_names import ClassTable, ModelClasses
from .detections import CategoryIds, MatchBy, Result, gc_paused, read_results

Key = tuple[Split, Category]


class GroundTruthHeads:
    """The ground truth of one dataset for one run: each split's files validated once (``validate``:
    the rules ``check`` uses) and, where a stage needs the records, loaded once (``split_data``). A
    split with an error is refused with one line naming the file, the entry and ``momaviz check``;
    its warnings are kept in ``warnings``. Each file is read from disk once: the bytes validation
    decoded are kept until the records are loaded from them."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self._files: dict[Key, CocoFile] = {}
        self._done: set[Split] = set()
        self._data: dict[Split, SplitData] = {}
        self._raw: dict[Split, dict[Category, bytes]] = {}
        self.warnings: list[Finding] = []

    def split_data(self, split: Split) -> SplitData:
        """``split``'s records (``dataset.load_split``), validated first, loaded once per run: every
        stage of a command (predict, score, record) gets the same ``SplitData``."""
        if split not in self._data:
            self.validate(split)
            self._data[split] = load_split(self.root, split, raw=self._raw.pop(split, None))
        return self._data[split]

    def splits_data(self, splits: Iterable[Split]) -> list[SplitData]:
        return [self.split_data(s) for s in splits]

    def validate(self, split: Split) -> None:
        """Validate every annotation file of ``split`` that exists (and their agreement)."""
        if split in self._done:
            return
        raw = read_split_bytes(self.root, split)
        files, findings = validate_split(self.root, split, present_only=True, raw=raw)
        err = refusal(findings, self.root)
        if err is not None:
            raise err
        self.warnings.extend(f for f in findings if f.severity is Severity.WARNING)
        renumbered = renumbered_image_ids(self.root, split)  # an import's map of the ids, kept with the heads
        where = f"{self.root / MANIFEST}: import.left_out.renumbered_image_ids.{split.value}"
        for c, cf in files.items():
            if renumbered:
                cf = dataclasses.replace(
                    cf, head=dataclasses.replace(cf.head, source_ids=renumbered, source_map=where)
                )
            self._files[(split, c)] = cf
        self._raw[split] = raw
        self._done.add(split)

    def get(self, split: Split, category: Category) -> GroundTruthHead:
        """The file's head, with the import's renumbering of the split's image ids where there was one."""
        self.validate(split)
        key = (split, category)
        if key not in self._files:
            raise DatasetError(
                f"{annotation_path(self.root, split, category)}: COCO annotation file not found"
            )
        return self._files[key].head


@dataclass
class Predictions:
    """Checked COCO results per (split, category); ``files`` the file each came from (provenance),
    empty for predictions made in this run. A missing key means "no predictions", never "none found"."""

    entries: dict[Key, list[Result]] = field(default_factory=dict)
    files: dict[Key, Path] = field(default_factory=dict)
    # a box file and a mask file (YOLACT, MMDetection): box AP from the boxes, mask AP from the masks
    masks: dict[Key, list[Result]] = field(default_factory=dict)
    mask_files: dict[Key, Path] = field(default_factory=dict)
    from_files: bool = False
    match_by: MatchBy = MatchBy.AUTO  # how the files' entries were matched to images
    category_ids: CategoryIds = CategoryIds.ONE_BASED  # the files' first class id
    class_names: ModelClasses | None = None  # the model's own class list (--class-names)
    tables: dict[Category, ClassTable] = field(default_factory=dict)  # its view per category
    dropped: dict[Key, dict[str, int]] = field(default_factory=dict)  # entries of other classes, per name

    def not_evaluated_classes(self, category: Category) -> tuple[int, ...]:
        """0-based classes of ``category`` the model's class list lacks (never scored)."""
        table = self.tables.get(category)
        return table.missing if table is not None else ()

    def not_evaluated(self) -> dict[Category, tuple[int, ...]]:
        """``not_evaluated_classes`` of every category (what ``SplitData.without_classes`` leaves out)."""
        return {c: self.not_evaluated_classes(c) for c in Category}

    def get(self, split: Split, category: Category) -> list[Result] | None:
        """The entries (for a box + mask pair: box entries, with their masks where the two files
        pair one to one, as YOLACT and MMDetection write them)."""
        return self.entries.get((split, category))

    def for_iou(self, split: Split, category: Category, iou_type: str) -> list[Result] | None:
        """The entries that score ``iou_type``: a pair's mask file for masks, else ``get``."""
        if iou_type == "segm" and (split, category) in self.masks:
            return self.masks[(split, category)]
        return self.get(split, category)

    def __contains__(self, key: Key) -> bool:
        return key in self.entries

    def __iter__(self) -> Iterator[Key]:
        return iter(self.entries)

    def categories(self) -> tuple[Category, ...]:
        """The categories present, in taxonomy order."""
        return tuple(c for c in Category if any(k[1] is c for k in self.entries))


def _file(p: Path) -> bool:
    """Whether ``p`` is a file; something else there (a folder) is a one-line error, not "none"."""
    if p.is_file():
        return True
    if p.exists():
        raise PredictionsError(f"{p}: is a folder (or not a regular file), not a COCO results file")
    return False


def predictions_file(pred_dir: Path, split: Split, category: Category) -> Path | None:
    """``PRED_DIR/<split>/<category>.json``; the split folder may use either spelling."""
    for name in (split.value, split.display):
        p = Path(pred_dir) / name / f"{category.value}.json"
        if _file(p):
            return p
    return None


PAIR_SUFFIXES = (".bbox.json", ".segm.json")  # PRED_DIR/<split>/<category>.bbox.json + .segm.json


def paired_files(pred_dir: Path, split: Split, category: Category) -> tuple[Path, Path] | None:
    """``<category>.bbox.json`` and ``<category>.segm.json`` (both, or ``None``)."""
    for name in (split.value, split.display):
        b, m = (Path(pred_dir) / name / f"{category.value}{sfx}" for sfx in PAIR_SUFFIXES)
        if _file(b) and _file(m):
            return b, m
    return None


def _pair(boxes: list[Result], masks: list[Result]) -> list[Result]:
    """Box entries with the masks of a mask file written one per detection in the same order; the
    box entries alone where the two files do not pair so."""
    same = len(boxes) == len(masks) and all(
        (b.image_id, b.category_id) == (m.image_id, m.category_id) and abs(b.score - m.score) < 1e-6
        for b, m in zip(boxes, masks, strict=True)
    )
    if not same:
        return boxes
    for b, m in zip(boxes, masks, strict=True):
        b.segmentation = m.segmentation
    return boxes


@dataclass(frozen=True)
class ReadRules:
    """How another tool's results files are read: ``match_by`` (how entries find their image),
    ``category_ids`` (the files' first class id: 0 for 0-based files) and ``class_names`` (the
    model's own class list, its ids mapped to classes by name)."""

    match_by: MatchBy = MatchBy.AUTO
    category_ids: CategoryIds = CategoryIds.ONE_BASED
    class_names: ModelClasses | None = None


def load_predictions(
    root: str | Path,
    pred_dir: str | Path,
    splits: Iterable[Split],
    categories: Iterable[Category],
    rules: ReadRules = ReadRules(),
    heads: GroundTruthHeads | None = None,
    decode_from: float = 0.0,
) -> Predictions:
    """Read and check the predictions files of ``pred_dir`` that exist for ``splits`` x ``categories``
    as ``rules`` say (``heads``: the ground truth already validated; ``decode_from``: the lowest
    score whose RLE counts are decoded, i.e. the lowest scored)."""
    match_by, category_ids, class_names = rules.match_by, rules.category_ids, rules.class_names
    pred_dir = Path(pred_dir)
    if not pred_dir.is_dir():
        what = "is not a folder" if pred_dir.exists() else "predictions folder not found"
        raise PredictionsError(f"{pred_dir}: {what}")
    heads = heads or GroundTruthHeads(root)
    out = Predictions(from_files=True, match_by=MatchBy(match_by), category_ids=CategoryIds(category_ids))
    cats = tuple(categories)
    if class_names is not None:
        out.class_names = class_names
        out.tables = {c: class_names.table(c) for c in cats}
    for s in splits:
        for c in cats:
            f = predictions_file(pred_dir, s, c)
            pair = None if f is not None else paired_files(pred_dir, s, c)
            if f is None and pair is None:
                continue
            read = [f] if f is not None else list(pair)  # type: ignore[arg-type]
            dropped: dict[str, int] = {}
            with gc_paused():
                loaded = [
                    read_results(p, heads.get(s, c), s, c, out.match_by, out.category_ids, decode_from,
                                 out.tables.get(c), dropped if j == 0 else None)
                    for j, p in enumerate(read)
                ]  # fmt: skip
            if dropped:
                out.dropped[(s, c)] = dropped
            out.files[(s, c)] = read[0]
            if pair is None:
                out.entries[(s, c)] = loaded[0]
                continue
            if any(e.segmentation is None for e in loaded[1]):
                raise PredictionsError(f"{pair[1]}: a mask file's entries need a 'segmentation'")
            out.masks[(s, c)], out.mask_files[(s, c)] = list(loaded[1]), pair[1]
            out.entries[(s, c)] = _pair([msgspec.structs.replace(e) for e in loaded[0]], loaded[1])
    return out


def file_refs(preds: Predictions) -> dict[str, dict[str, dict[str, object]]]:
    """split -> category -> {path, sha256 (and match_by / category_ids where not the default)} of the
    files the predictions came from."""
    out: dict[str, dict[str, dict[str, object]]] = {}
    extra: dict[str, object] = {}
    if preds.match_by is not MatchBy.AUTO:
        extra["match_by"] = preds.match_by.value
    if preds.category_ids is not CategoryIds.ONE_BASED:
        extra["category_ids"] = int(preds.category_ids)
    for (s, c), f in preds.files.items():
        ref: dict[str, object] = {"path": str(f), "sha256": sha256_file(f), **extra}
        if (s, c) in preds.mask_files:
            m = preds.mask_files[(s, c)]
            ref |= {"masks_path": str(m), "masks_sha256": sha256_file(m)}
        out.setdefault(s.value, {})[c.value] = ref
    return out


def write_predictions(pred_dir: str | Path, preds: Predictions) -> list[Path]:
    """``PRED_DIR/<split>/<category>.json`` (COCO results), one file per (split, category)."""
    files = {
        Path(pred_dir) / s.value / f"{c.value}.json": (dumps_json(msgspec.to_builtins(res)) + "\n").encode()
        for (s, c), res in preds.entries.items()
    }
    write_files_atomic(files)  # all or none: a full disk leaves no partial predictions folder
    return list(files)
