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
    group_orientation: bool = False  # batches of one orientation (no padding of mixed ones to a square)
    channels_last: bool = False  # the model's tensors in NHWC memory order (faster convolutions on a CPU)
    fused: bool = False  # the optimizer's fused step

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
    ``thesis``: the thesis's Sec. 3.4 settings; ``cpu``: the demo's, a light MAD-Net trained for
    minutes on a CPU (docs/models.md, "Training recipes")."""

    DEFAULT = "default"
    THESIS = "thesis"
    CPU = "cpu"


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
# What --recipe cpu sets: the demo's light MAD-Net and the settings that make its steps fast on a CPU
# (docs/models.md, "--recipe cpu"); each is said in the checkpoint as a departure (CPU_DEPARTURES).
CPU_RECIPE: dict[str, dict[str, Any]] = {
    "model": {"backbone": "mobilenet_v3_large", "min_size": 180, "max_size": 320, "profile": "cpu",
              "roi_sampling": "shared"},
    "options": {
        "optimizer": "adamw", "lr": 2e-3, "weight_decay": 0.05, "schedule": "cosine", "batch_size": 4,
        "epochs": 1000, "minutes": 10.0, "workers": 0, "group_orientation": True, "channels_last": True,
        "fused": True, "rotate": True, "flip": False, "zoom": 0.0, "color": 0.0,
    },
}  # fmt: skip
CPU_DEPARTURES = (
    "recipe cpu: MobileNetV3-Large backbone with a 64-channel FPN and light heads, 180-320 px input "
    "(the thesis: ResNet-50, 800-1344 px)",
    "recipe cpu: 32 sampled ROIs per image (up to 50% positive, 8 per head and image train the mask) "
    "and 300/150 training proposals (the thesis: 512 ROIs, 25% positive, 2000/2000)",
    "recipe cpu: AdamW lr 2e-3, weight decay 0.05, cosine decay over the time budget, batch 4 "
    "(the thesis: SGD lr 1e-3, momentum 0.9, constant, batch 2)",
    "recipe cpu: batches of one orientation, channels-last tensors, fused optimizer step, data "
    "loaded on the training thread (speed only)",
)
RECIPES: dict[Recipe, dict[str, dict[str, Any]]] = {Recipe.THESIS: THESIS_RECIPE, Recipe.CPU: CPU_RECIPE}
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
    r = RECIPES[Recipe(recipe)]
    m = {**model, **{k: v for k, v in r["model"].items() if k not in given}}
    o = {**options, **{k: v for k, v in r["options"].items() if k not in given}}
    return m, o


def departures(recipe: Recipe, pretrained: bool) -> list[str]:
    """What a run of ``recipe`` departs from the thesis's setting in (its checkpoint's and results
    files' ``departures``): random initial weights (for the thesis's and the cpu recipe), and the
    cpu recipe's own changes. The default recipe's are in docs/models.md, as before."""
    r = Recipe(recipe)
    out = [] if pretrained or r is Recipe.DEFAULT else [RANDOM_INIT_NOTE]
    return out + (list(CPU_DEPARTURES) if r is Recipe.CPU else [])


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
