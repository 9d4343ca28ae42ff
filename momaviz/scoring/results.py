"""The results document (``momaviz eval``'s output, ``schema_version`` 1) as typed structs.

``evaluate`` builds a ``ResultsDoc``; ``report``, ``record`` and the CLI read it. On disk it is the
JSON docs/evaluation.md's "Results file" section describes; fields that are ``UNSET`` are left out of the
file, so optional blocks (the COCO protocol's AP@[.5:.95], warnings, timing) appear only when filled.
Wall times and memory sit in ``model.training`` and ``timing``, apart from the scores: the same
command writes the same scores, and a comparison of two runs masks those two blocks only.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import msgspec
import numpy as np
from msgspec import UNSET, UnsetType

from ..data.taxonomy import CATEGORIES, CLASSES, EVAL_SPLITS, TEST_SPLITS, VALIDATION_SPLITS, Category, Split
from ..data.taxonomy import parse_split as _parse_split
from ..errors import ResultsError, UsageError
from ..io import write_json_atomic
from ..training.meta import TrainingMeta

SCHEMA_VERSION = 1
PerClass = dict[str, float | None]


class IouResult(msgspec.Struct):
    """One split x category x IoU type. Per-class dicts are keyed by class name in taxonomy order;
    AP values are at IoU 0.5 (``None``: the class has no ground truth). ``precision``/``scores`` are
    the 101-point PR curve at IoU 0.5 and the score at each recall point. tp/fp/fn are counted at the
    operating point (the protocol's score threshold, IoU 0.5)."""

    ap: PerClass
    all: float | None
    n_gt: dict[str, int]
    n_det: dict[str, int]
    tp: dict[str, int]
    fp: dict[str, int]
    fn: dict[str, int]
    precision: dict[str, list[float] | None]
    scores: dict[str, list[float] | None]
    ap_50_95: PerClass | UnsetType = UNSET  # protocol coco only
    ap_50_95_all: float | None | UnsetType = UNSET
    ap75: PerClass | UnsetType = UNSET
    ap75_all: float | None | UnsetType = UNSET
    # with eval --bootstrap N: 95% percentile intervals [lo, hi] over resampled images
    ap_ci95: dict[str, list[float] | None] | UnsetType = UNSET
    all_ci95: list[float] | None | UnsetType = UNSET


class CategoryResult(msgspec.Struct):
    bbox: IouResult | UnsetType = UNSET
    segm: IouResult | UnsetType = UNSET

    def get(self, iou_type: str) -> IouResult | None:
        v = getattr(self, iou_type)
        return None if v is UNSET else v


class SplitResult(msgspec.Struct):
    images: int
    objects: CategoryResult | UnsetType = UNSET
    grasp_types: CategoryResult | UnsetType = UNSET
    task_regions: CategoryResult | UnsetType = UNSET

    def of(self, category: Category) -> CategoryResult | None:
        v = getattr(self, category.value)
        return None if v is UNSET else v


class SummaryEntry(msgspec.Struct):
    """Means over sets of splits: ``average`` (the four), ``validation`` (Val-S1, Val-S2), ``test``
    (Test-S, Test-I); ``None`` unless every split of the set was evaluated."""

    average: PerClass | None
    validation: PerClass | None
    test: PerClass | None


class ModelConfigInfo(msgspec.Struct):
    """The architecture a checkpoint was built with, as ``models.config.ModelConfig.to_json()``
    writes it (an FCN's: ``category`` and ``size``); the fields a file lacks stay unset."""

    kind: str | UnsetType = UNSET
    backbone: str | UnsetType = UNSET
    category: str | None | UnsetType = UNSET  # Mask R-CNN and FCN; MAD-Net: null
    min_size: int | UnsetType = UNSET  # input resize bounds, pixels
    max_size: int | UnsetType = UNSET
    norm: str | UnsetType = UNSET
    task_head: str | UnsetType = UNSET
    roi_sampling: str | UnsetType = UNSET
    box_score_thresh: float | UnsetType = UNSET
    profile: str | None | UnsetType = UNSET
    arch: dict[str, Any] | UnsetType = UNSET  # the resolved profile (widths, RoI counts, anchors)
    builder: str | None | UnsetType = UNSET  # a torchvision checkpoint's builder
    size: int | UnsetType = UNSET  # FCN: the square input side

    def sizes(self) -> tuple[int | None, int | None]:
        """(min_size, max_size), ``None`` where the file has none."""
        return (
            None if self.min_size is UNSET else self.min_size,
            None if self.max_size is UNSET else self.max_size,
        )


class ModelPart(msgspec.Struct):
    """One checkpoint of a model made of several (one Mask R-CNN per category, as the thesis's)."""

    kind: str
    backbone: str
    categories: list[str]
    checkpoint: str
    config: ModelConfigInfo | UnsetType = UNSET
    training: TrainingMeta | UnsetType = UNSET


class ModelInfo(msgspec.Struct):
    name: str
    kind: str | UnsetType = UNSET  # madnet | maskrcnn | mixed (parts of both kinds)
    backbone: str | UnsetType = UNSET
    categories: list[str] | UnsetType = UNSET
    checkpoint: str | UnsetType = UNSET
    config: ModelConfigInfo | UnsetType = UNSET
    training: TrainingMeta | UnsetType = UNSET  # the checkpoint's metadata (epochs, batch size, ...)
    parts: list[ModelPart] | UnsetType = UNSET  # several checkpoints: each one's block

    def _part(self, category: Category) -> ModelPart | None:
        if self.parts is UNSET:
            return None
        return next((p for p in self.parts if category.value in p.categories), None)

    def training_info(self, category: Category | None = None) -> TrainingMeta:
        """The training metadata (of the checkpoint that predicted ``category``, for several); an
        empty one where the results file has none (predictions from another tool)."""
        part = self._part(category) if category is not None else None
        training = part.training if part is not None else self.training
        return TrainingMeta() if training is UNSET else training

    def first_config(self) -> ModelConfigInfo:
        """The config of the (first) checkpoint; an empty one where the file has none."""
        parts = [] if self.parts is UNSET else self.parts
        config = parts[0].config if parts else self.config
        return ModelConfigInfo() if config is UNSET else config

    @classmethod
    def of_parts(
        cls, name: str, parts: Sequence[ModelPart], predicted: Sequence[Category] | None = None
    ) -> ModelInfo:
        """The model block of a run: one checkpoint's fields, or for several their union (kind and
        backbone, "mixed" where they differ; the categories they ``predicted`` in this run, default
        all they cover, in taxonomy order) with each part kept under ``parts``; a bare name without
        checkpoints (predictions from files)."""
        if not parts:
            return cls(name=name)
        if len(parts) == 1:
            p = parts[0]
            return cls(name, p.kind, p.backbone, p.categories, p.checkpoint, p.config, p.training)
        kinds, backbones = {p.kind for p in parts}, {p.backbone for p in parts}
        covered = (
            {c.value for c in predicted}
            if predicted is not None
            else {c for p in parts for c in p.categories}
        )
        return cls(
            name,
            kinds.pop() if len(kinds) == 1 else "mixed",
            backbones.pop() if len(backbones) == 1 else "mixed",
            [c.value for c in Category if c.value in covered],
            parts=list(parts),
        )

    def kind_of(self, category: Category) -> str | None:
        part = self._part(category)
        kind = part.kind if part is not None else self.kind
        return None if kind is UNSET else kind


class ProtocolInfo(msgspec.Struct):
    name: str
    score_threshold: float
    iou_thresholds: list[float]
    max_detections: int
    recall_thresholds: list[float]


class FileRef(msgspec.Struct):
    path: str
    sha256: str
    match_by: str | UnsetType = UNSET  # how entries were matched to images, where not "auto"
    category_ids: int | UnsetType = UNSET  # 0 for a 0-based file
    masks_path: str | UnsetType = UNSET  # a box + mask pair: the mask file (``path`` is the box file)
    masks_sha256: str | UnsetType = UNSET


class DatasetRef(msgspec.Struct):
    root: str
    manifest_sha256: str | None


class ClassNamesRef(msgspec.Struct):
    """The model's own class list (``--class-names``): its ids mapped to classes by name."""

    path: str
    sha256: str
    mapping: dict[str, dict[str, str]]  # category -> {"id 'name'": class} (ids not listed: dropped)
    dropped: dict[str, dict[str, dict[str, int]]]  # split -> category -> {their name: entries left out}
    not_evaluated: dict[str, list[str]]  # category -> the classes the list lacks


class Provenance(msgspec.Struct):
    momaviz_version: str
    engine: str
    dataset: DatasetRef
    predictions: dict[str, dict[str, FileRef]]  # split -> category -> file
    class_names: ClassNamesRef | UnsetType = UNSET
    # split -> category -> {the file's id: the class its name gives}, where the ground truth's
    # 'categories' give the taxonomy's classes other ids (scored by name)
    ground_truth_class_ids: dict[str, dict[str, dict[str, str]]] | UnsetType = UNSET


class NotEvaluated(msgspec.Struct, omit_defaults=True):
    split: str
    category: str
    iou_type: str | None
    reason: str
    class_name: str | UnsetType = UNSET  # one class of the category (the others were scored)


class InputWarning(msgspec.Struct):
    """Something about the input that was scored anyway (e.g. crowd regions): once per kind and file."""

    file: str
    kind: str
    count: int
    message: str


class BootstrapInfo(msgspec.Struct):
    """How the intervals of ``IouResult.ap_ci95`` / ``all_ci95`` were drawn."""

    resamples: int
    seed: int
    level: float
    over: str


class PredictTiming(msgspec.Struct):
    """``eval --checkpoint``'s prediction: images, checkpoints, wall seconds, images per second,
    the device it ran on (``--device auto`` resolved), batch size and input sizes."""

    images: int
    checkpoints: int
    seconds: float
    images_per_second: float | None
    device: str
    batch_size: int
    min_size: int | None = None
    max_size: int | None = None


class Timing(msgspec.Struct):
    """Wall times of this run, apart from the scores (the same command writes the same scores)."""

    predict: PredictTiming | UnsetType = UNSET


class SemanticEntry(msgspec.Struct):
    """One split x category of per-pixel maps (``eval --semantic``, or an FCN), averaged over its
    ``images``: Eq. 3.5 (``eq35``), with the background as a class (``eq35_bg``), over the classes an
    image holds (``present``, ``present_bg``), and pixel accuracy (``semantic.image_scores``)."""

    images: int
    eq35: float
    eq35_bg: float
    present: float
    present_bg: float
    pixel_accuracy: float

    def values(self) -> list[float]:
        """[eq35, eq35_bg, present, present_bg, pixel_accuracy] (the tables' columns, in order)."""
        return [self.eq35, self.eq35_bg, self.present, self.present_bg, self.pixel_accuracy]


SemanticSection = dict[str, dict[str, SemanticEntry]]
"""split -> category -> its ``SemanticEntry``."""


def semantic_section(raw: dict[str, dict[str, dict[str, float]]]) -> SemanticSection:
    """``semantic.SemanticScores.to_json()`` rows per split and category, typed."""
    return msgspec.convert(raw, SemanticSection)


class ResultsDoc(msgspec.Struct):
    schema_version: int
    model: ModelInfo
    protocol: ProtocolInfo
    provenance: Provenance
    splits: dict[str, SplitResult]
    not_evaluated: list[NotEvaluated]
    summary: dict[str, dict[str, SummaryEntry]] = msgspec.field(default_factory=dict)
    warnings: list[InputWarning] | UnsetType = UNSET
    timing: Timing | UnsetType = UNSET  # wall times of this run (not scores)
    bootstrap: BootstrapInfo | UnsetType = UNSET
    # with eval --semantic: split -> category -> per-image mIoU variants and pixel accuracy (semantic.py)
    semantic: SemanticSection | UnsetType = UNSET

    def block(self, split: Split, category: Category, iou_type: str) -> IouResult | None:
        """The result of one split x category x IoU type, or ``None`` when not evaluated."""
        sr = self.splits.get(split.value)
        cr = sr.of(category) if sr is not None else None
        return cr.get(iou_type) if cr is not None else None

    def evaluated(self) -> list[tuple[Split, Category]]:
        """(split, category) pairs with results, in document order."""
        return [(Split(s), c) for s, sr in self.splits.items() for c in CATEGORIES if sr.of(c) is not None]

    def summary_of(self, category: Category, iou_type: str) -> SummaryEntry:
        return self.summary[category.value][iou_type]


# ------------------------------------------------------------------------------------ summaries


def _r(v: float | None) -> float | None:
    return None if v is None else round(float(v), 12)


def _mean(vals: list[float]) -> float:

    return float(np.mean(vals))


def _average(blocks: list[IouResult | None], names: tuple[str, ...]) -> PerClass | None:
    if not blocks or any(b is None for b in blocks):
        return None
    out: PerClass = {}
    for n in names:
        vals = [b.ap[n] for b in blocks]  # type: ignore[union-attr]
        out[n] = None if any(v is None for v in vals) else _r(_mean(vals))  # type: ignore[arg-type]
    alls = [b.all for b in blocks]  # type: ignore[union-attr]
    out["all"] = None if any(v is None for v in alls) else _r(_mean(alls))  # type: ignore[arg-type]
    return out


def summarize(doc: ResultsDoc) -> dict[str, dict[str, SummaryEntry]]:
    """Average (four sets), validation and test means per category x IoU type."""
    out: dict[str, dict[str, SummaryEntry]] = {}
    for c in CATEGORIES:
        out[c.value] = {}
        for t in ("bbox", "segm"):

            def get(s: Split, c: Category = c, t: str = t) -> IouResult | None:
                return doc.block(s, c, t)

            out[c.value][t] = SummaryEntry(
                average=_average([get(s) for s in EVAL_SPLITS], CLASSES[c]),
                validation=_average([get(s) for s in VALIDATION_SPLITS], CLASSES[c]),
                test=_average([get(s) for s in TEST_SPLITS], CLASSES[c]),
            )
    return out


# ------------------------------------------------------------------------------------ files

_DECODER = msgspec.json.Decoder(ResultsDoc)


def write_results_file(path: str | Path, doc: ResultsDoc) -> None:
    write_json_atomic(path, doc, indent=1)


def load_results_file(path: str | Path) -> ResultsDoc:
    """Read a results file, checking its schema version and shape; errors name the file."""
    path = Path(path)
    if not path.is_file():
        raise ResultsError(f"{path}: results file not found")
    raw = path.read_bytes()
    try:
        head = msgspec.json.decode(raw)
    except msgspec.DecodeError as e:
        raise ResultsError(f"{path}: malformed JSON ({e})") from None
    if not isinstance(head, dict) or "splits" not in head or "model" not in head:
        raise ResultsError(f"{path}: not a momaviz results file (no 'model'/'splits')")
    if head.get("schema_version") != SCHEMA_VERSION:
        raise ResultsError(
            f"{path}: schema_version {head.get('schema_version')!r}, this momaviz reads {SCHEMA_VERSION}"
        )
    for s in head["splits"]:
        try:
            _parse_split(s)
        except UsageError:
            raise ResultsError(f"{path}: unknown split {s!r} in 'splits'") from None
    try:
        doc = _DECODER.decode(raw)
    except msgspec.ValidationError as e:
        raise ResultsError(f"{path}: not a valid results file: {e}") from None
    doc.splits = {_parse_split(k).value: v for k, v in doc.splits.items()}
    if not doc.summary:
        doc.summary = summarize(doc)
    return doc
