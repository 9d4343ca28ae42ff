"""torchvision parts that MAD-Net and Mask R-CNN are built from: backbone + FPN, ROI heads, RPN."""

from __future__ import annotations

from typing import Any

from torch import nn
from torchvision.models import mobilenet, resnet
from torchvision.models.detection.anchor_utils import AnchorGenerator
from torchvision.models.detection.backbone_utils import BackboneWithFPN
from torchvision.models.detection.faster_rcnn import FastRCNNPredictor, TwoMLPHead
from torchvision.models.detection.mask_rcnn import MaskRCNNHeads, MaskRCNNPredictor
from torchvision.models.detection.roi_heads import RoIHeads
from torchvision.ops import MultiScaleRoIAlign
from torchvision.ops import misc as misc_nn_ops
from torchvision.ops.feature_pyramid_network import LastLevelMaxPool

from .config import ModelConfig
from .multilabel import MultiLabelRoIHeads
from .roi_align import GatherRoIAlign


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


def make_roi_heads(cfg: ModelConfig, num_classes: int, multilabel: bool = False) -> RoIHeads:
    """A full Mask R-CNN ROI head for ``num_classes`` (background included), sized by ``cfg.arch``;
    with ``multilabel``, its sigmoid-classifier subclass (``MultiLabelRoIHeads``)."""
    a = cfg.arch
    ch, rep, layers = a["fpn_channels"], a["box_rep"], tuple(a["mask_layers"])
    names = ["0", "1", "2", "3"]
    cls = MultiLabelRoIHeads if multilabel else RoIHeads
    return cls(
        _roi_pool(names, 7, a),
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
        mask_roi_pool=_roi_pool(names, 14, a),
        mask_head=MaskRCNNHeads(ch, layers, 1),
        mask_predictor=MaskRCNNPredictor(layers[-1], layers[-1], num_classes),
    )


def _roi_pool(names: list[str], size: int, arch: dict[str, Any]) -> MultiScaleRoIAlign:
    """torchvision's multi-level ROI-align, or (``roi_align: "gather"``, one sample per bin) the same
    pooling as one gather (``roi_align.GatherRoIAlign``: equal values, a faster backward on a CPU)."""
    if arch.get("roi_align") == "gather" and arch["sampling_ratio"] == 1:
        return GatherRoIAlign(names, size)
    return MultiScaleRoIAlign(featmap_names=names, output_size=size, sampling_ratio=arch["sampling_ratio"])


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
