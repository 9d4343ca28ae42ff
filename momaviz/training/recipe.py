"""How a model is trained: the options (``TrainOptions``), the recipes that set them (``Recipe``:
momaviz's default, the thesis's Sec. 3.4) and the learning-rate schedule. No torch at import: the
jobs are made from these before any model is."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import Any, Literal

from ..errors import UsageError
from ..models.config import resolve_device


@dataclass(frozen=True)
class TrainOptions:
    epochs: int = 10
    batch_size: int = 2
    lr: float = 1e-3
    momentum: float = 0.9
    weight_decay: float = 1e-4
    warmup_iters: int = 100
    device: str = "auto"  # resolve_device: cuda where there is one
    seed: int = 0
    max_iters: int | None = None
    minutes: float | None = None
    workers: int = 1
    clip_grad: float | None = (
        10.0  # max gradient norm (None: no clipping); keeps from-scratch training stable
    )
    rotate: bool = True  # 90-degree rotation augmentation, p=0.25 each way (Sec. 3.5)
    flip: bool = False  # horizontal flip, p=0.5 (not in the thesis)
    zoom: float = 0.0  # random crop of side (1 - zoom .. 1) x the image's (0: off; not in the thesis)
    color: float = 0.0  # brightness, contrast, saturation each x (1 +- color) (0: off; not in the thesis)
    val_loss: bool = True
    optimizer: Literal["sgd", "adamw"] = "sgd"  # the thesis's SGD; AdamW trains faster from scratch
    schedule: Literal["constant", "cosine"] = "constant"  # cosine: decay to 0 over the budget

    def __post_init__(self) -> None:
        object.__setattr__(self, "device", resolve_device(self.device))
        for name in ("epochs", "batch_size"):
            if getattr(self, name) < 1:
                raise UsageError(f"--{name.replace('_', '-')} must be at least 1")
        if self.lr <= 0:
            raise UsageError("--lr must be positive")
        if self.weight_decay < 0:
            raise UsageError("--weight-decay must be >= 0")
        if self.optimizer not in ("sgd", "adamw"):
            raise UsageError(f"--optimizer must be sgd or adamw, got {self.optimizer!r}")
        if not 0 <= self.zoom < 1:
            raise UsageError(f"--zoom must be in [0, 1), got {self.zoom}")
        if not 0 <= self.color < 1:
            raise UsageError(f"--color must be in [0, 1), got {self.color}")
        if self.schedule not in ("constant", "cosine"):
            raise UsageError(f"--schedule must be constant or cosine, got {self.schedule!r}")
        import torch  # torch-heavy: this module is read when a training job is made

        if self.device.startswith("cuda") and not torch.cuda.is_available():
            raise UsageError("--device cuda asked for, but no CUDA device is available here")


class Recipe(StrEnum):
    """``default``: momaviz's (warm-up, clipping, weight decay: stable from random weights on a CPU);
    ``thesis``: the thesis's Sec. 3.4 settings (docs/models.md, "Training recipes")."""

    DEFAULT = "default"
    THESIS = "thesis"


# What --recipe thesis sets (options given on the command line still win). Model keys, then
# TrainOptions keys. Per-head ROI sampling: each head gets its own copy of the proposals (Fig. 3.27).
THESIS_RECIPE: dict[str, dict[str, Any]] = {
    "model": {"backbone": "resnet50", "min_size": 800, "max_size": 1344, "roi_sampling": "per_head"},
    "options": {
        "optimizer": "sgd", "lr": 1e-3, "momentum": 0.9, "weight_decay": 0.0, "warmup_iters": 0,
        "clip_grad": None, "schedule": "constant", "epochs": 10, "batch_size": 2, "rotate": True,
        "flip": False, "zoom": 0.0, "color": 0.0,
    },
}  # fmt: skip
RANDOM_INIT_NOTE = (
    "trained from random weights: the thesis fine-tunes COCO-pretrained Mask R-CNNs (Sec. 3.4); "
    "give --weights for a local COCO checkpoint"
)


def apply_recipe(
    recipe: Recipe, model: dict[str, Any], options: dict[str, Any], given: set[str]
) -> tuple[dict[str, Any], dict[str, Any]]:
    """``model`` and ``options`` (keyword dicts for ``ModelConfig`` / ``TrainOptions``) with the
    recipe's values, except for the keys in ``given`` (what the user set explicitly)."""
    if Recipe(recipe) is Recipe.DEFAULT:
        return model, options
    m = {**model, **{k: v for k, v in THESIS_RECIPE["model"].items() if k not in given}}
    o = {**options, **{k: v for k, v in THESIS_RECIPE["options"].items() if k not in given}}
    return m, o


def learning_rate(opts: TrainOptions, iteration: int, total: int, elapsed: float) -> float:
    """Linear warm-up over ``warmup_iters``, then constant or cosine decay. The cosine runs over the
    iteration budget or, with ``minutes``, over whichever budget is nearer its end."""
    warm = min(1.0, (iteration + 1) / max(opts.warmup_iters, 1))
    if opts.schedule == "constant":
        return opts.lr * warm
    done = iteration / max(total, 1)
    if opts.minutes:
        done = max(done, elapsed / (opts.minutes * 60))
    return opts.lr * warm * 0.5 * (1 + math.cos(math.pi * min(done, 1.0)))
