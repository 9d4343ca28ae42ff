"""A multi-label (sigmoid) Mask R-CNN ROI head: one proposal may carry several classes (e.g. the
carry and use regions of one hammer handle, which softmax cannot both score >= 0.5).

Training: each sampled proposal's target is multi-hot over every ground-truth class whose box has
IoU >= the head's foreground threshold with it; loss = binary cross-entropy on the class logits
(background column excluded). Box regression and masks train as in torchvision (matched class).
Inference: per-class sigmoid scores, then torchvision's per-class NMS and top-k.

``MultiLabelRoIHeads`` has the same submodules (and so the same state dict keys) as torchvision's
``RoIHeads``; only the classification loss and the score function differ.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor
from torchvision.models.detection.roi_heads import RoIHeads, fastrcnn_loss, maskrcnn_loss
from torchvision.ops import boxes as box_ops


class MultiLabelRoIHeads(RoIHeads):
    """torchvision's ``RoIHeads`` with a sigmoid classifier (tensors in/out as ``RoIHeads``)."""

    def forward(  # type: ignore[override]
        self,
        features: dict[str, Tensor],
        proposals: list[Tensor],
        image_shapes: list[tuple[int, int]],
        targets: list[dict[str, Tensor]] | None = None,
    ) -> tuple[list[dict[str, Tensor]], dict[str, Tensor]]:
        if not self.training:
            return super().forward(features, proposals, image_shapes, targets)
        assert targets is not None
        return [], self.losses(features, proposals, image_shapes, targets)

    def losses(
        self,
        features: dict[str, Tensor],
        proposals: list[Tensor],
        image_shapes: list[tuple[int, int]],
        targets: list[dict[str, Tensor]],
    ) -> dict[str, Tensor]:
        """This head's own ROI sample: multi-label classification, torchvision's box and mask losses."""
        proposals, matched_idxs, labels, regression_targets = self.select_training_samples(proposals, targets)
        x = self.box_head(self.box_roi_pool(features, proposals, image_shapes))
        class_logits, box_regression = self.box_predictor(x)
        loss_cls = self.classification_loss(class_logits, proposals, targets)
        _, loss_box = fastrcnn_loss(class_logits, box_regression, labels, regression_targets)
        pos = [torch.where(lab > 0)[0] for lab in labels]
        mask_props = [p[i] for p, i in zip(proposals, pos, strict=True)]
        pos_matched = [m[i] for m, i in zip(matched_idxs, pos, strict=True)]
        mask_logits = self.mask_predictor(
            self.mask_head(self.mask_roi_pool(features, mask_props, image_shapes))
        )
        loss_mask = maskrcnn_loss(
            mask_logits,
            mask_props,
            [t["masks"] for t in targets],
            [t["labels"] for t in targets],
            pos_matched,
        )
        return {"loss_classifier": loss_cls, "loss_box_reg": loss_box, "loss_mask": loss_mask}

    def classification_loss(
        self, class_logits: Tensor, proposals: list[Tensor], targets: list[dict[str, Tensor]]
    ) -> Tensor:
        """Binary cross-entropy of ``class_logits`` (sum(S_i), K) against multi-hot targets: a proposal
        is positive for every ground-truth class with a box of IoU >= the foreground threshold."""
        k = class_logits.shape[1]
        hots = []
        for p, t in zip(proposals, targets, strict=True):
            hot = torch.zeros((len(p), k), device=p.device)
            if len(t["boxes"]):
                iou = box_ops.box_iou(p, t["boxes"])
                i, g = torch.nonzero(iou >= self.proposal_matcher.high_threshold, as_tuple=True)
                hot[i, t["labels"][g]] = 1.0
            hots.append(hot)
        target = torch.cat(hots)[:, 1:]
        return F.binary_cross_entropy_with_logits(class_logits[:, 1:], target, reduction="sum") / max(
            len(target), 1
        )

    def postprocess_detections(  # type: ignore[override]
        self,
        class_logits: Tensor,
        box_regression: Tensor,
        proposals: list[Tensor],
        image_shapes: list[tuple[int, int]],
    ) -> tuple[list[Tensor], list[Tensor], list[Tensor]]:
        """torchvision's ``postprocess_detections`` with sigmoid instead of softmax scores."""
        device = class_logits.device
        num_classes = class_logits.shape[-1]
        boxes_per_image = [len(p) for p in proposals]
        pred_boxes = self.box_coder.decode(box_regression, proposals).split(boxes_per_image, 0)
        pred_scores = torch.sigmoid(class_logits).split(boxes_per_image, 0)
        all_boxes, all_scores, all_labels = [], [], []
        for boxes, scores, shape in zip(pred_boxes, pred_scores, image_shapes, strict=True):
            boxes = box_ops.clip_boxes_to_image(boxes, shape)
            labels = torch.arange(num_classes, device=device).view(1, -1).expand_as(scores)
            boxes, scores, labels = (
                boxes[:, 1:].reshape(-1, 4),
                scores[:, 1:].reshape(-1),
                labels[:, 1:].reshape(-1),
            )
            keep = torch.where(scores > self.score_thresh)[0]
            boxes, scores, labels = boxes[keep], scores[keep], labels[keep]
            keep = box_ops.remove_small_boxes(boxes, min_size=1e-2)
            boxes, scores, labels = boxes[keep], scores[keep], labels[keep]
            keep = box_ops.batched_nms(boxes, scores, labels, self.nms_thresh)[: self.detections_per_img]
            all_boxes.append(boxes[keep])
            all_scores.append(scores[keep])
            all_labels.append(labels[keep])
        return all_boxes, all_scores, all_labels
