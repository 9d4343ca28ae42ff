"""Predict with checkpoints (``ModelSource``): the stage ``eval``, ``predict``, ``analyze`` and the demo share."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from ..dataset import SplitData, load_split
from ..predictions import Predictions, write_predictions
from ..progress import Stage, silent
from ..taxonomy import Category, Split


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
        from ..models.config import resolve_device

        object.__setattr__(self, "device", resolve_device(self.device))


def predict(
    datas: Sequence[SplitData] | Callable[[], Sequence[SplitData]],
    source: ModelSource,
    score_threshold: float,
    workers: int = 0,
    stage: Stage = silent,
) -> tuple[Predictions, dict]:
    """The checkpoints' predictions on the loaded splits (or a callable loading them once the
    checkpoints are read) and the model block (see ``predict.predict_splits``)."""
    from ..predict import predict_splits

    bar = stage("predict", 0)
    return predict_splits(
        datas,
        source.checkpoints,
        device=source.device,
        batch_size=source.batch_size,
        score_threshold=score_threshold,
        workers=workers,
        progress=bar.update,
        total=lambda n: setattr(bar, "total", n),
        categories=source.categories,
        min_size=source.min_size,
        max_size=source.max_size,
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
    preds, _ = predict(lambda: [load_split(root, s) for s in splits], source, score_threshold, workers, stage)
    return preds, write_predictions(output, preds)


# ------------------------------------------------------------------------------------------ eval
