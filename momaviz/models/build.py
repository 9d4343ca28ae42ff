"""Model construction from torchvision parts (nothing is downloaded: weights come from files only)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from enum import StrEnum
from typing import Any

from torch import nn
from torchvision.models import mobilenet, resnet
from torchvision.models.detection.anchor_utils import AnchorGenerator
from torchvision.models.detection.backbone_utils import BackboneWithFPN
from torchvision.models.detection.faster_rcnn import FastRCNNPredictor, TwoMLPHead
from torchvision.models.detection.mask_rcnn import MaskRCNN, MaskRCNNHeads, MaskRCNNPredictor
from torchvision.models.detection.roi_heads import RoIHeads
from torchvision.ops import MultiScaleRoIAlign
from torchvision.ops import misc as misc_nn_ops
from torchvision.ops.feature_pyramid_network import LastLevelMaxPool

from ..errors import UsageError
from ..taxonomy import CATEGORIES, CLASSES, Category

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
        return d

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> ModelConfig:
        return cls(**{k: v for k, v in d.items() if k in cls.__dataclass_fields__})


def group_norm(channels: int) -> nn.GroupNorm:
    """GroupNorm with the largest group count <= 16 that divides ``channels``."""
    groups = next(g for g in (16, 8, 4, 2, 1) if channels % g == 0)
    return nn.GroupNorm(groups, channels)


def make_backbone(name: str, norm: str, out_channels: int = 256) -> BackboneWithFPN:
    """ResNet / MobileNetV3 with an FPN of ``out_channels``; all layers trainable from scratch.

    ``norm``: "group" (GroupNorm: trains from random weights with small batches and behaves the same
    in evaluation), "batch" (BatchNorm), "frozen" (FrozenBatchNorm2d, for pretrained weights)."""
    norm_layer = {"group": group_norm, "batch": nn.BatchNorm2d, "frozen": misc_nn_ops.FrozenBatchNorm2d}[norm]
    if name.startswith("resnet"):
        body = getattr(resnet, name)(weights=None, norm_layer=norm_layer)
        if norm == "frozen":  # pretrained weights: train layer2..4 only, as torchvision does
            for n, p in body.named_parameters():
                if not n.startswith(("layer2", "layer3", "layer4")):
                    p.requires_grad_(False)
        c = 512 if name == "resnet18" else 2048
        return BackboneWithFPN(
            body,
            {"layer1": "0", "layer2": "1", "layer3": "2", "layer4": "3"},
            [c // 8, c // 4, c // 2, c],
            out_channels,
            extra_blocks=LastLevelMaxPool(),
        )
    feats = mobilenet.mobilenet_v3_large(weights=None, norm_layer=norm_layer).features
    stages = [i for i, b in enumerate(feats) if getattr(b, "_is_cn", False)] + [len(feats) - 1]
    ret = stages[-4:]
    return BackboneWithFPN(
        feats,
        {str(i): str(k) for k, i in enumerate(ret)},
        [feats[i].out_channels for i in ret],
        out_channels,
        extra_blocks=LastLevelMaxPool(),
    )


def make_roi_heads(cfg: ModelConfig, num_classes: int) -> RoIHeads:
    """A full Mask R-CNN ROI head for ``num_classes`` (background included), sized by ``cfg.arch``."""
    a = cfg.arch
    ch, rep, layers = a["fpn_channels"], a["box_rep"], tuple(a["mask_layers"])
    names = ["0", "1", "2", "3"]
    return RoIHeads(
        MultiScaleRoIAlign(featmap_names=names, output_size=7, sampling_ratio=a["sampling_ratio"]),
        TwoMLPHead(ch * 7 * 7, rep),
        FastRCNNPredictor(rep, num_classes),
        fg_iou_thresh=0.5,
        bg_iou_thresh=0.5,
        batch_size_per_image=a["roi_batch"],
        positive_fraction=a["positive_fraction"],
        bbox_reg_weights=None,
        score_thresh=cfg.box_score_thresh,
        nms_thresh=0.5,
        detections_per_img=100,
        mask_roi_pool=MultiScaleRoIAlign(
            featmap_names=names, output_size=14, sampling_ratio=a["sampling_ratio"]
        ),
        mask_head=MaskRCNNHeads(ch, layers, 1),
        mask_predictor=MaskRCNNPredictor(layers[-1], layers[-1], num_classes),
    )


def make_rpn_kwargs(cfg: ModelConfig) -> dict[str, Any]:
    """Keyword arguments of torchvision's ``MaskRCNN`` for the RPN and the image transform."""
    a = cfg.arch
    anchors = AnchorGenerator(
        tuple((s,) for s in a["anchor_sizes"]), ((0.5, 1.0, 2.0),) * len(a["anchor_sizes"])
    )
    return dict(
        min_size=cfg.min_size,
        max_size=cfg.max_size,
        rpn_anchor_generator=anchors,
        rpn_pre_nms_top_n_train=a["rpn_train"][0],
        rpn_post_nms_top_n_train=a["rpn_train"][1],
        rpn_pre_nms_top_n_test=a["rpn_test"][0],
        rpn_post_nms_top_n_test=a["rpn_test"][1],
    )


def build_model(cfg: ModelConfig) -> nn.Module:
    """MAD-Net (``MADNet``) or a torchvision ``MaskRCNN`` for one category, randomly initialised."""
    backbone = make_backbone(cfg.backbone, cfg.norm, cfg.arch["fpn_channels"])
    if cfg.kind is ModelKind.MASKRCNN:
        n = len(CLASSES[cfg.category]) + 1  # type: ignore[index]
        model = MaskRCNN(backbone, num_classes=n, **make_rpn_kwargs(cfg))
        model.roi_heads = make_roi_heads(cfg, n)
        return model
    from .madnet import MADNet

    return MADNet(backbone, cfg)
