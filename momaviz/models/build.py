"""Model construction (nothing is downloaded: weights come from files only)."""

from __future__ import annotations

from torch import nn
from torchvision.models.detection.mask_rcnn import MaskRCNN

from ..data.taxonomy import CLASSES
from .config import ModelConfig, ModelKind
from .madnet import MADNet
from .parts import make_backbone, make_roi_heads, make_rpn_kwargs


def build_model(cfg: ModelConfig) -> nn.Module:
    """MAD-Net (``MADNet``) or a torchvision ``MaskRCNN`` for one category, randomly initialised;
    with ``cfg.builder``, the model that torchvision builder makes (BatchNorm, nothing downloaded)."""
    if cfg.builder is not None:  # a torchvision checkpoint: torchvision's own architecture
        from torchvision.models.detection import mask_rcnn

        return getattr(mask_rcnn, cfg.builder)(
            weights=None,
            weights_backbone=None,
            num_classes=len(CLASSES[cfg.category]) + 1,  # type: ignore[index]
            min_size=cfg.min_size,
            max_size=cfg.max_size,
            box_score_thresh=cfg.box_score_thresh,
        )
    backbone = make_backbone(cfg.backbone, cfg.norm, cfg.arch["fpn_channels"])
    if cfg.kind is ModelKind.MASKRCNN:
        n = len(CLASSES[cfg.category]) + 1  # type: ignore[index]
        model = MaskRCNN(backbone, num_classes=n, **make_rpn_kwargs(cfg))
        model.roi_heads = make_roi_heads(cfg, n)
        return model
    return MADNet(backbone, cfg)
