"""Checks every job shares: one source of predictions, checkpoints, names, limits, and a model's class list."""

from __future__ import annotations

from pathlib import Path

from ..errors import UsageError
from ..models.config import resolve_device
from ..predictions.class_names import ModelClasses, read_class_names
from ..predictions.detections import CategoryIds, MatchBy
from ..predictions.store import ReadRules


def one_source(predictions: Path | None, checkpoints: tuple[Path, ...]) -> None:
    if (predictions is None) == (not checkpoints):
        raise UsageError("give exactly one of --predictions PRED_DIR or --checkpoint CKPT (repeatable)")


def model_source(
    predictions: Path | None, checkpoint: Path | tuple[Path, ...] | list[Path] | None, device: str
) -> tuple[tuple[Path, ...], str]:
    """A job's source of detections checked: exactly one of a predictions folder and checkpoints;
    the checkpoints as paths and the device (resolved where there are checkpoints to run)."""
    checkpoints = checkpoint_paths(checkpoint)
    one_source(predictions, checkpoints)
    return checkpoints, resolve_device(device) if checkpoints else device


def checkpoint_paths(value: Path | tuple[Path, ...] | list[Path] | None) -> tuple[Path, ...]:
    if value is None:
        return ()
    return (Path(value),) if isinstance(value, str | Path) else tuple(Path(v) for v in value)


def predictions_folder(predictions: Path | None) -> Path:
    """The predictions folder of a job without checkpoints (``one_source`` made sure there is one)."""
    if predictions is None:
        raise UsageError("give exactly one of --predictions PRED_DIR or --checkpoint CKPT (repeatable)")
    return predictions


def default_name(predictions: Path | None, checkpoints: tuple[Path, ...]) -> str:
    if predictions is not None:
        return predictions.name
    return "+".join(c.stem for c in checkpoints)


def check_limit(value: int, option: str) -> None:
    if value < 0:
        raise UsageError(f"{option} must be >= 0, got {value}")


def model_classes(path: Path | None, base: CategoryIds) -> ModelClasses | None:
    """A model's own class list (``--class-names``), read once; ``None`` without one."""
    return None if path is None else read_class_names(path, int(base))


def read_rules(match_by: MatchBy, category_ids: CategoryIds, class_names: Path | None) -> ReadRules:
    """The ``ReadRules`` of a job's --match-by, --category-ids and --class-names (read here)."""
    return ReadRules(match_by, category_ids, model_classes(class_names, category_ids))
