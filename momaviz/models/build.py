"""Model construction (nothing is downloaded: weights come from files only)."""

from __future__ import annotations

from torch import nn
from torchvision.models.detection.mask_rcnn import MaskRCNN

from ..taxonomy import CLASSES
from .config import ModelConfig, ModelKind
from .madnet import MADNet
from .parts import make_backbone, make_roi_heads, make_rpn_kwargs


def build_model(cfg: ModelConfig) -> nn.Module:
    """MAD-Net (``MADNet``) or a torchvision ``MaskRCNN`` for one category, randomly initialised."""
    backbone = make_backbone(cfg.backbone, cfg.norm, cfg.arch["fpn_channels"])
    if cfg.kind is ModelKind.MASKRCNN:
        n = len(CLASSES[cfg.category]) + 1  # type: ignore[index]
        model = MaskRCNN(backbone, num_classes=n, **make_rpn_kwargs(cfg))
        model.roi_heads = make_roi_heads(cfg, n)
        return model
    return MADNet(backbone, cfg)
