"""MAD-Net: one backbone + FPN + RPN shared by three full Mask R-CNN ROI heads (objects, grasp
types, task regions). Training loss = RPN loss + the three heads' losses (Eq. 3.15).

Tensors in / out (torchvision conventions):
- ``images``: list of (3, H, W) float tensors in [0, 1].
- ``targets`` (training): per image a dict category name -> {"boxes": (N, 4) float xyxy pixels,
  "labels": (N,) int64 1-based, "masks": (N, H, W) uint8}.
- returns in training a dict of losses (``rpn_*`` and ``<category>_loss_*``); in evaluation a list
  (per image) of dicts category name -> {"boxes": (K, 4) xyxy, "labels": (K,) 1-based,
  "scores": (K,), "masks": (K, 1, H, W) float probabilities}.
"""

from __future__ import annotations

import torch
from torch import Tensor, nn
from torchvision.models.detection.mask_rcnn import MaskRCNN
from torchvision.models.detection.roi_heads import maskrcnn_inference

from ..data.taxonomy import CATEGORIES, CLASSES, Category
from .config import ModelConfig, RoiSampling, TaskHead
from .parts import make_roi_heads, make_rpn_kwargs
from .shared_rois import shared_losses


class MADNet(nn.Module):
    def __init__(self, backbone: nn.Module, cfg: ModelConfig) -> None:
        super().__init__()
        # torchvision's Mask R-CNN supplies the image transform and the RPN; its ROI head is not used
        base = MaskRCNN(backbone, num_classes=2, **make_rpn_kwargs(cfg))
        self.transform = base.transform
        self.backbone = base.backbone
        self.rpn = base.rpn
        multilabel = TaskHead(cfg.task_head) is TaskHead.MULTILABEL
        self.heads = nn.ModuleDict(
            {
                c.value: make_roi_heads(
                    cfg, len(CLASSES[c]) + 1, multilabel=multilabel and c is Category.TASK_REGIONS
                )
                for c in CATEGORIES
            }
        )
        self.roi_sampling = RoiSampling(cfg.roi_sampling)
        self.mask_rois: int | None = cfg.arch.get("mask_rois")  # shared sampling: mask ROIs per head

    def forward(self, images: list[Tensor], targets: list[dict[str, dict[str, Tensor]]] | None = None):  # noqa: ANN201
        if self.training and targets is None:
            raise ValueError("MADNet needs targets in training mode")
        original_sizes = [tuple(img.shape[-2:]) for img in images]
        merged = None
        if targets is not None:  # resize all categories' targets in one pass, split after
            merged = []
            for t in targets:
                parts = [t[c.value] for c in CATEGORIES]
                merged.append(
                    {
                        "boxes": torch.cat([p["boxes"] for p in parts]),
                        "labels": torch.cat([p["labels"] for p in parts]),
                        "masks": torch.cat([p["masks"] for p in parts]),
                        "cat": torch.cat(
                            [
                                torch.full((len(p["boxes"]),), i, dtype=torch.int64)
                                for i, p in enumerate(parts)
                            ]
                        ),
                    }
                )
        image_list, merged = self.transform(images, merged)
        features = self.backbone(image_list.tensors)
        proposals, rpn_losses = self.rpn(image_list, features, merged)
        sizes = image_list.image_sizes
        if self.training:
            losses = dict(rpn_losses)
            per_cat = {
                c.value: [{k: m[k][m["cat"] == i] for k in ("boxes", "labels", "masks")} for m in merged]  # type: ignore[union-attr]
                for i, c in enumerate(CATEGORIES)
            }
            if self.roi_sampling is RoiSampling.SHARED:
                losses.update(
                    shared_losses(
                        dict(self.heads.items()), features, proposals, sizes, per_cat, self.mask_rois
                    )
                )
                return losses
            for name, tc in per_cat.items():
                _, head_losses = self.heads[name](features, proposals, sizes, tc)
                losses.update({f"{name}_{k}": v for k, v in head_losses.items()})
            return losses
        return self._infer(features, proposals, sizes, original_sizes)

    def _infer(
        self,
        features: dict[str, Tensor],
        proposals: list[Tensor],
        sizes: list[tuple[int, int]],
        original_sizes: list[tuple[int, int]],
    ) -> list[dict[str, dict[str, Tensor]]]:
        """All heads see the same proposals: their box-ROI features are pooled once."""
        first = self.heads[CATEGORIES[0].value]
        pooled = first.box_roi_pool(features, proposals, sizes)
        out: list[dict[str, dict[str, Tensor]]] = [{} for _ in proposals]
        for c in CATEGORIES:
            head = self.heads[c.value]
            x = head.box_head(pooled)
            logits, reg = head.box_predictor(x)
            boxes, scores, labels = head.postprocess_detections(logits, reg, proposals, sizes)
            mf = head.mask_head(head.mask_roi_pool(features, boxes, sizes))
            masks = maskrcnn_inference(head.mask_predictor(mf), labels)
            dets = [
                {"boxes": b, "labels": lab, "scores": s, "masks": m}
                for b, lab, s, m in zip(boxes, labels, scores, masks, strict=True)
            ]
            dets = self.transform.postprocess(dets, sizes, original_sizes)
            for i, d in enumerate(dets):
                out[i][c.value] = d
        return out
