"""Predict with checkpoints (``ModelSource``): the stage ``eval``, ``predict``, ``analyze`` and the demo share."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

from ..data.dataset import SplitData, load_split
from ..data.taxonomy import Category, Split
from ..models.config import resolve_device
from ..predictions.detections import CategoryIds, MatchBy
from ..predictions.store import GroundTruthHeads, Predictions, load_predictions, write_predictions
from ..progress import Stage, silent
from ..scoring.results import ModelPart
from .common import predictions_folder, read_rules

if TYPE_CHECKING:  # predict imports torch: not at import time
    from ..inference.predict import LoadedCheckpoint


@dataclass(frozen=True)
class ModelSource:
    """Checkpoints to predict with: momaviz's or torchvision's, one per category or a MAD-Net.
    ``min_size``/``max_size`` replace the checkpoints' input sizes (torchvision's: 800/1344)."""

    checkpoints: tuple[Path, ...]
    categories: tuple[Category, ...] | None = None  # predict only these (and a torchvision one's)
    min_size: int | None = None
    max_size: int | None = None
    device: str = "auto"  # cuda where there is one (``resolve_device``)
    batch_size: int = 4

    def __post_init__(self) -> None:

        object.__setattr__(self, "device", resolve_device(self.device))

    def load(self) -> LoadedModels:
        """The checkpoints read and checked. A job loads them before it reads the dataset, so a
        checkpoint that does not load is named before any split is read."""
        from ..inference.predict import load_checkpoints

        return LoadedModels(
            self, load_checkpoints(self.checkpoints, self.categories, self.min_size, self.max_size)
        )


@dataclass(frozen=True, eq=False)
class LoadedModels:
    """``source``'s checkpoints, loaded (``predict.LoadedCheckpoint`` each)."""

    source: ModelSource
    checkpoints: list[LoadedCheckpoint]


def predict(
    datas: Sequence[SplitData],
    models: LoadedModels,
    score_threshold: float,
    workers: int = 0,
    stage: Stage = silent,
) -> tuple[Predictions, tuple[ModelPart, ...]]:
    """The loaded checkpoints' predictions on the loaded splits and each checkpoint's block (see
    ``predict.predict_splits``)."""
    from ..inference.predict import predict_splits

    bar = stage("predict", 0)
    src = models.source
    return predict_splits(
        datas,
        models.checkpoints,
        device=src.device,
        batch_size=src.batch_size,
        score_threshold=score_threshold,
        workers=workers,
        progress=bar.update,
        total=lambda n: setattr(bar, "total", n),
    )


def run_predict(
    root: Path,
    source: ModelSource,
    splits: tuple[Split, ...],
    output: Path,
    score_threshold: float,
    workers: int = 1,
    stage: Stage = silent,
) -> tuple[Predictions, list[Path]]:
    """Predict and write ``output/<split>/<category>.json``; returns the predictions and the files."""
    models = source.load()
    preds, _ = predict([load_split(root, s) for s in splits], models, score_threshold, workers, stage)
    return preds, write_predictions(output, preds)


class SourceJob(Protocol):
    """A job that predicts with checkpoints or reads a predictions folder (analyze, audit)."""

    root: Path
    predictions: Path | None
    checkpoint: tuple[Path, ...]
    splits: tuple[Split, ...]
    match_by: MatchBy
    category_ids: CategoryIds
    class_names: Path | None
    device: str
    min_size: int | None
    max_size: int | None


def job_predictions(
    job: SourceJob, heads: GroundTruthHeads, categories: tuple[Category, ...], threshold: float,
    decode_from: float = 0.0, stage: Stage = silent,
) -> Predictions:  # fmt: skip
    """``job``'s predictions on its (validated) splits: its checkpoints' down to ``threshold``, or
    its folder's read as eval reads them (RLE counts decoded from ``decode_from``)."""
    if job.checkpoint:
        models = ModelSource(job.checkpoint, None, job.min_size, job.max_size, job.device).load()
        return predict(heads.splits_data(job.splits), models, threshold, stage=stage)[0]
    rules = read_rules(job.match_by, job.category_ids, job.class_names)
    return load_predictions(Path(job.root), predictions_folder(job.predictions), job.splits, categories, rules,
                            heads, decode_from)  # fmt: skip
