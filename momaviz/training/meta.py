"""The training metadata of a momaviz checkpoint, which a results file repeats (``model.training``).

Typed here, read and written in one place: ``train`` and ``train_fcn`` make a ``TrainingMeta``,
``models.checkpoint`` / ``models.fcn`` store it (``meta_to_builtins``) and read it back
(``meta_from``), ``results`` decodes it inside a results file. Every field is optional (a
torchvision checkpoint has none, an older file fewer); fields another version added are ignored.
Fields at their default are not written.
"""

from __future__ import annotations

from typing import Any

import msgspec

from ..errors import CheckpointError


class EpochRecord(msgspec.Struct, omit_defaults=True, kw_only=True):
    """One epoch's end (``epoch`` 1-based): the iterations done so far, the mean train loss of the
    epoch's steps, and the Val-S1 loss (``None``: no Val-S1 split, or ``--no-val-loss``)."""

    epoch: int
    iterations: int | None = None
    train_loss: float
    val_s1_loss: float | None = None

    def describe(self) -> str:
        """``iterations 30, train_loss 1.234, val_s1_loss 1.5`` (the log's line)."""
        val = "" if self.val_s1_loss is None else f", val_s1_loss {self.val_s1_loss:.4g}"
        return f"iterations {self.iterations}, train_loss {self.train_loss:.4g}{val}"


class ResumeState(msgspec.Struct):
    """Where a run stopped, for ``train --resume`` (in the checkpoint only; a results file drops it)."""

    epoch: int = 0
    iteration: int = 0
    seconds: float = 0.0
    history: list[EpochRecord] = msgspec.field(default_factory=list)


class TrainingMeta(msgspec.Struct, omit_defaults=True):
    """What a training run says about itself. Times in seconds, memory in bytes (``None``: not on a
    GPU). MAD-Net / Mask R-CNN fill the first block; the FCN (``model == "resnet34_fcn"``) the
    fields marked FCN; a torchvision checkpoint momaviz did not train only the last block."""

    momaviz_version: str | None = None
    taxonomy: dict[str, list[str]] | None = None  # taxonomy.as_dict() of the classes it learnt
    model: str | None = None  # FCN: "resnet34_fcn"
    category: str | None = None  # FCN: the category it maps
    size: int | None = None  # FCN: the square input side
    epochs: int | float | None = None  # done (MAD-Net / Mask R-CNN: iterations / iterations per epoch)
    epochs_planned: int | None = None
    batch_size: int | None = None  # over all processes
    lr: float | None = None  # FCN (the others': options["lr"])
    optimizer: str | None = None  # FCN
    seed: int | None = None  # FCN
    iterations: int | None = None
    train_seconds: float | None = None
    peak_gpu_memory_bytes: int | None = None  # allocated by tensors (the tables' column)
    peak_gpu_memory_reserved_bytes: int | None = None  # held by the caching allocator
    device: str | None = None
    world_size: int | None = None
    options: dict[str, Any] | None = None  # train.TrainOptions' fields, as given
    recipe: str | None = None
    pretrained: str | None = None  # the --weights file, if any
    departures: list[str] = msgspec.field(default_factory=list)  # from the thesis's setting
    loss_history: list[EpochRecord] = msgspec.field(default_factory=list)
    weights_sha256: str | None = None
    stopped_by: str | None = None  # "epochs", "max_iters", "minutes"
    train_state: ResumeState | None = None
    # a torchvision checkpoint's: where it came from, and plain numbers saved beside its weights
    source: str | None = None  # "torchvision"
    builder: str | None = None  # maskrcnn_resnet50_fpn or _v2
    state_dict_key: str | None = None  # the key its weights were under ("model", ...), if any
    saved_beside: dict[str, int | float | str] = msgspec.field(default_factory=dict)  # epoch, iteration, ...

    def option(self, name: str, default: Any = None) -> Any:
        """One of the run's ``train.TrainOptions`` (``default`` where the file has none)."""
        return (self.options or {}).get(name, default)


def meta_from(raw: Any, where: str) -> TrainingMeta:
    """A checkpoint's stored ``meta`` (a dict, or nothing) as a ``TrainingMeta``; one that does not
    fit is a ``CheckpointError`` naming ``where`` (the file) and the field."""
    if raw is None:
        return TrainingMeta()
    try:
        return msgspec.convert(raw, TrainingMeta)
    except msgspec.ValidationError as e:
        raise CheckpointError(f"{where}: its training metadata does not read ({e})") from None


def meta_to_builtins(meta: TrainingMeta) -> dict[str, Any]:
    """``meta`` as the plain dict a checkpoint stores (``torch.load(weights_only=True)`` reads it)."""
    return msgspec.to_builtins(meta)
