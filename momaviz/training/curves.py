"""Loss histories (train and Val-S1 loss per epoch) from checkpoints and results files: the data
behind the thesis's Figs. 4.1-4.3. Display code takes ``LossCurve``s; nothing here draws."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from msgspec import UNSET

from ..errors import CheckpointError, MomavizError
from ..scoring.results import ResultsDoc, load_results_file
from .meta import EpochRecord, meta_from


class CurvesError(MomavizError):
    """A file that holds no loss history."""


@dataclass(frozen=True)
class LossCurve:
    """One training run's history: ``epochs`` (E,) 1-based, ``train`` (E,) mean training loss,
    ``val`` (E,) Val-S1 loss or None where it was not computed."""

    name: str
    epochs: tuple[int, ...]
    train: tuple[float, ...]
    val: tuple[float | None, ...]

    def __post_init__(self) -> None:
        if not (len(self.epochs) == len(self.train) == len(self.val)):
            raise ValueError(
                f"{self.name}: {len(self.epochs)} epochs, {len(self.train)} train and {len(self.val)} val losses"
            )


def curve_from_history(name: str, history: Sequence[EpochRecord]) -> LossCurve:
    """A ``LossCurve`` from a checkpoint's ``loss_history``."""
    return LossCurve(
        name,
        tuple(h.epoch for h in history),
        tuple(h.train_loss for h in history),
        tuple(h.val_s1_loss for h in history),
    )


def curves_from_doc(doc: ResultsDoc) -> list[LossCurve]:
    """The loss histories a results file holds: the model's, or each part's (one per checkpoint)."""
    m = doc.model
    parts = [] if not isinstance(m.parts, list) else m.parts
    if parts:
        found = [(f"{m.name} ({'+'.join(p.categories)})", p.training) for p in parts]
    else:
        found = [(m.name, m.training)]
    out = []
    for name, training in found:
        if training is not UNSET and training.loss_history:
            out.append(curve_from_history(name, training.loss_history))
    return out


def curves_from_file(path: str | Path) -> list[LossCurve]:
    """Loss histories of a momaviz checkpoint (``.pt``/``.pth``) or a results file (``.json``)."""
    path = Path(path)
    if not path.is_file():
        raise CurvesError(f"{path}: file not found")
    if path.suffix == ".json":
        curves = curves_from_doc(load_results_file(path))
    else:
        from ..models.checkpoint import read_raw

        data = read_raw(path)
        meta = data.get("meta") if isinstance(data, dict) else None
        if not isinstance(meta, dict):
            raise CheckpointError(
                f"{path}: not a momaviz checkpoint (a torchvision one keeps no loss history)"
            )
        history = meta_from(meta, str(path)).loss_history
        curves = [curve_from_history(path.stem, history)]
        curves = [c for c in curves if c.epochs]
    if not curves:
        raise CurvesError(f"{path}: no loss history in this file (trained for less than one epoch?)")
    return curves
