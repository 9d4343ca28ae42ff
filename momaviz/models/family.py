"""The model families and what each produces: MAD-Net and the per-category Mask R-CNN are one
family (instances: COCO results per category, scored by AP and drawn as boxes and masks), the
ResNet-34 FCN another (per-pixel maps of one category, scored by mIoU, Eq. 3.5). The jobs ask a
model's family what it produces and go through the family's trainer (``pipelines.train``); none
branches on a model's name. No torch at import."""

from __future__ import annotations

from collections.abc import Sequence
from enum import StrEnum
from pathlib import Path

from .config import FCNConfig, ModelConfig


class Produces(StrEnum):
    INSTANCES = "instances"  # COCO results per category: eval writes AP, recordings draw matches
    MAPS = "maps"  # per-pixel maps of one category: eval writes the per-image mIoU


class Family(StrEnum):
    INSTANCE = "instance"  # MAD-Net (three heads) and the per-category Mask R-CNN
    FCN = "fcn"  # the thesis's Sec. 3.1 ResNet-34 FCN semantic baseline

    @property
    def produces(self) -> Produces:
        return Produces.MAPS if self is Family.FCN else Produces.INSTANCES


def family_of(model: ModelConfig | FCNConfig) -> Family:
    """The family a model's configuration builds."""
    return Family.FCN if isinstance(model, FCNConfig) else Family.INSTANCE


def checkpoint_family(paths: Sequence[Path]) -> tuple[Family, dict | None]:
    """The family of the checkpoints ``paths`` and, for an FCN (one ``momaviz-fcn`` file), the
    loaded file; instance checkpoints are loaded by ``ModelSource``."""
    from .fcn import fcn_checkpoint

    data = fcn_checkpoint(tuple(Path(p) for p in paths))
    return (Family.FCN, data) if data is not None else (Family.INSTANCE, None)
