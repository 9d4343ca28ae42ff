"""Model configuration: kinds, backbones, architecture profiles (stored in checkpoints).

Knows nothing of torch: a config can be read, checked and printed without building a model.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from enum import StrEnum
from typing import Any

from ..data.taxonomy import CATEGORIES, CLASSES, Category
from ..errors import UsageError

WATCH_IMAGES = 4  # train --rrd: the Val-S1 images its recording watches (--watch-images)
WATCH_EVERY = 50  # train --rrd: iterations between two looks at them (--watch-every)

BACKBONES = ("resnet50", "resnet18", "mobilenet_v3_large")


class ModelKind(StrEnum):
    MADNET = "madnet"  # one backbone + RPN, three heads
    MASKRCNN = "maskrcnn"  # one category


class RoiSampling(StrEnum):
    SHARED = "shared"  # MAD-Net: one ROI sample per image serves all three heads (pooled once)
    PER_HEAD = "per_head"  # torchvision's: every head samples (and pools) its own ROIs


class TaskHead(StrEnum):
    SOFTMAX = "softmax"  # torchvision's: one class per proposal
    MULTILABEL = "multilabel"  # sigmoid per class: one proposal may carry several task classes


# Architecture profiles. "standard" is torchvision's Mask R-CNN (the thesis's); "light" shrinks the
# FPN, heads and proposal counts so that a model trains in minutes on a CPU.
PROFILES: dict[str, dict[str, Any]] = {
    "standard": dict(
        fpn_channels=256,
        box_rep=1024,
        mask_layers=(256, 256, 256, 256),
        roi_batch=512,
        positive_fraction=0.25,
        rpn_train=(2000, 2000),
        rpn_test=(1000, 1000),
        anchor_sizes=(32, 64, 128, 256, 512),
        sampling_ratio=2,
        mask_rois=None,  # MAD-Net, shared ROI sample: all of a head's positives train its mask
    ),
    # On a CPU, ROI-align's backward pass dominates a step: one sample per bin, 64 ROIs per image.
    "light": dict(
        fpn_channels=64,
        box_rep=256,
        mask_layers=(64, 64),
        roi_batch=64,
        positive_fraction=0.5,  # short runs from random weights: more positives, more confident
        rpn_train=(600, 300),
        rpn_test=(600, 300),
        anchor_sizes=(16, 32, 64, 128, 256),
        sampling_ratio=1,
        mask_rois=16,  # per head and image (the quota at 25 % positives): keeps the mask cost down
    ),
}
# "cpu" (``--recipe cpu``, the demo's): the light profile with half its training ROIs (32 per image, of
# which up to 50% positive; 8 per head and image train the mask), half its training proposals (300
# before NMS, 150 after; inference keeps 600 / 300) and ROI-align as a gather (the same values, a
# faster backward pass on a CPU: models.roi_align). docs/models.md, "--recipe cpu".
PROFILES["cpu"] = {
    **PROFILES["light"], "roi_batch": 32, "mask_rois": 8, "rpn_train": (300, 150), "roi_align": "gather",
}  # fmt: skip
# torchvision's own Mask R-CNN builders, for checkpoints momaviz did not train (see ``foreign``)
TORCHVISION_BUILDERS = ("maskrcnn_resnet50_fpn", "maskrcnn_resnet50_fpn_v2")
DEFAULT_PROFILE = {"resnet50": "standard", "resnet18": "light", "mobilenet_v3_large": "light"}


@dataclass(frozen=True)
class ModelConfig:
    """Everything needed to rebuild a model's architecture (stored in checkpoints)."""

    kind: ModelKind = ModelKind.MADNET
    backbone: str = "resnet50"
    category: Category | None = None  # Mask R-CNN only
    min_size: int = 800
    max_size: int = 1344
    norm: str = (
        "group"  # "group" (from scratch: GroupNorm, no running statistics), "batch", or "frozen" (pretrained)
    )
    task_head: TaskHead = TaskHead.SOFTMAX
    roi_sampling: RoiSampling = RoiSampling.SHARED  # MAD-Net training only
    box_score_thresh: float = 0.05
    profile: str | None = None  # None: the backbone's default profile
    arch: dict = field(default_factory=dict)  # resolved profile values (filled in)
    # a torchvision builder (``maskrcnn_resnet50_fpn``, ``_v2``): a checkpoint momaviz did not train
    builder: str | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "kind", ModelKind(self.kind))
        object.__setattr__(self, "task_head", TaskHead(self.task_head))
        object.__setattr__(self, "roi_sampling", RoiSampling(self.roi_sampling))
        if self.category is not None:
            object.__setattr__(self, "category", Category(self.category))
        if self.backbone not in BACKBONES:
            raise UsageError(f"unknown backbone {self.backbone!r}: expected one of {', '.join(BACKBONES)}")
        if self.kind is ModelKind.MASKRCNN and self.category is None:
            raise UsageError("a Mask R-CNN model needs --category (objects, grasp_types or task_regions)")
        if self.kind is ModelKind.MADNET and self.category is not None:
            raise UsageError("MAD-Net covers all three categories: drop --category")
        if self.norm not in ("group", "batch", "frozen"):
            raise UsageError(f"norm must be group, batch or frozen, got {self.norm!r}")
        if self.builder is not None:
            if self.builder not in TORCHVISION_BUILDERS:
                raise UsageError(f"unknown torchvision builder {self.builder!r}: expected one of "
                                 f"{', '.join(TORCHVISION_BUILDERS)}")  # fmt: skip
            if self.kind is not ModelKind.MASKRCNN or self.backbone != "resnet50":
                raise UsageError("a torchvision builder makes a resnet50 Mask R-CNN for one category")
        profile = self.profile or DEFAULT_PROFILE[self.backbone]
        if profile not in PROFILES:
            raise UsageError(f"unknown profile {profile!r}: expected one of {', '.join(PROFILES)}")
        object.__setattr__(self, "profile", profile)
        arch = {**PROFILES[profile], **self.arch}
        object.__setattr__(self, "arch", {k: tuple(v) if isinstance(v, list) else v for k, v in arch.items()})

    @property
    def categories(self) -> tuple[Category, ...]:
        return CATEGORIES if self.kind is ModelKind.MADNET else (self.category,)  # type: ignore[return-value]

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["kind"] = self.kind.value
        d["category"] = self.category.value if self.category else None
        d["task_head"] = self.task_head.value
        d["roi_sampling"] = self.roi_sampling.value
        d["arch"] = {k: list(v) if isinstance(v, tuple) else v for k, v in self.arch.items()}
        if self.builder is None:  # momaviz's own models: the config as before builders existed
            del d["builder"]
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> ModelConfig:
        return cls(**{k: v for k, v in d.items() if k in cls.__dataclass_fields__})


@dataclass(frozen=True)
class FCNConfig:
    """What rebuilds the model: its category and the square input side (Sec. 3.1.2: 200)."""

    category: Category
    size: int = 200

    def __post_init__(self) -> None:
        object.__setattr__(self, "category", Category(self.category))
        if self.size < 32:
            raise UsageError(f"--fcn-size must be at least 32, got {self.size}")

    @property
    def classes(self) -> int:
        return len(CLASSES[self.category])


def default_norm(pretrained: bool) -> str:
    """FrozenBatchNorm for pretrained weights (their statistics are kept), GroupNorm from scratch."""
    return "frozen" if pretrained else "group"


def resolve_device(name: str) -> str:
    """``--device``: ``auto`` is ``cuda`` where a CUDA device is there, else ``cpu``; any other name
    is checked (``cpu``, ``cuda``, ``cuda:1``, ``mps``). A bad one is a ``UsageError``."""
    import torch

    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    try:
        dev = torch.device(name)
    except (RuntimeError, TypeError):
        raise UsageError(f"--device {name!r}: not a device (auto, cpu, cuda, cuda:N)") from None
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise UsageError(f"--device {name}: this machine has no CUDA device (use --device cpu or auto)")
    return name
