"""Training with one ROI sample shared by MAD-Net's three heads.

torchvision's ``RoIHeads`` samples its own ``batch_size_per_image`` proposals per head, so three
heads pool (and back-propagate through ROI-align) three sets. Here one set per image serves all
heads: each head's positives are sampled as torchvision does (at most ``positive_fraction`` of the
batch), their union is kept, and proposals that are background for every head fill the batch (at least
``batch - positive_fraction * batch`` of them, as many as a head gets from torchvision's sampler). Each head then labels the shared set against its own ground truth, so a head also sees
the other heads' positives (as background, or as positives where they match its own instances).
Box features are pooled once; mask features are pooled once over the union of the heads' mask ROIs
and each head trains its mask on the rows its own sampler drew (all of them, or a random
``mask_rois`` of them per image). Every head's positive fraction stays at most what torchvision's sampler allows.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor
from torchvision.models.detection.roi_heads import RoIHeads, fastrcnn_loss, maskrcnn_loss

from .multilabel import MultiLabelRoIHeads


@dataclass
class SharedSample:
    """Per image: sampled proposals (S_i, 4) xyxy, of which the first ``n_pos[i]`` are a positive of
    some head; per head name: labels (S_i,) int64 (0 = background), matched ground-truth index (S_i,),
    box-regression targets (S_i, 4), and the positions (< n_pos[i]) of the positives that head's own
    sampler drew (its mask-loss ROIs, as many as torchvision's head would train its mask on)."""

    proposals: list[Tensor]
    n_pos: list[int]
    labels: dict[str, list[Tensor]]
    matched: dict[str, list[Tensor]]
    regression: dict[str, list[Tensor]]
    own: dict[str, list[Tensor]]


def sample_shared(
    heads: dict[str, RoIHeads],
    proposals: list[Tensor],
    targets: dict[str, list[dict[str, Tensor]]],
    mask_rois: int | None = None,
) -> SharedSample:
    """One ROI sample per image for all ``heads``; ``targets[head][image]`` holds "boxes" (N, 4) xyxy
    and "labels" (N,). Every head's ground-truth boxes are added to the proposals (as torchvision
    adds its own). ``mask_rois``: at most this many of a head's (randomly drawn) positives per image
    train its mask (None: all of them, as torchvision)."""
    first = next(iter(heads.values()))
    batch, frac = first.fg_bg_sampler.batch_size_per_image, first.fg_bg_sampler.positive_fraction
    out = SharedSample([], [], *({n: [] for n in heads} for _ in range(4)))
    for i, props in enumerate(proposals):
        gts = [targets[n][i]["boxes"].to(props.dtype) for n in heads]
        props = torch.cat([props, *gts])
        labels, matched = {}, {}
        for (n, head), gt in zip(heads.items(), gts, strict=True):
            (m,), (lab,) = head.assign_targets_to_proposals([props], [gt], [targets[n][i]["labels"]])
            matched[n], labels[n] = m, lab
        # each head draws its positives as torchvision's sampler would (from the RPN's proposals and
        # its own ground truth, at most positive_fraction * batch)
        starts = [len(proposals[i])]
        for g in gts:
            starts.append(starts[-1] + len(g))
        pos = []
        for j, n in enumerate(heads):
            p = torch.where(labels[n] >= 1)[0]
            p = p[(p < len(proposals[i])) | ((p >= starts[j]) & (p < starts[j + 1]))]
            k = min(len(p), int(batch * frac))
            pos.append(p[torch.randperm(len(p), device=p.device)[:k]])
        pos_idx = torch.unique(torch.cat(pos))  # sorted
        background = torch.stack([labels[n] == 0 for n in heads]).all(0)
        neg = torch.where(background)[0]
        # at least as many background ROIs as torchvision's sampler gives a head with a full positive quota
        k = min(len(neg), max(batch - len(pos_idx), batch - int(batch * frac)))
        neg_idx = neg[torch.randperm(len(neg), device=neg.device)[:k]]
        keep = torch.cat([pos_idx, neg_idx])
        out.proposals.append(props[keep])
        out.n_pos.append(len(pos_idx))
        for j, (n, head) in enumerate(heads.items()):
            out.own[n].append(torch.searchsorted(pos_idx, pos[j][:mask_rois]))
            lab = labels[n][keep].clamp(min=0)  # (fg == bg threshold: no "ignore" proposals)
            mt = matched[n][keep]
            gt = gts[j] if len(gts[j]) else torch.zeros((1, 4), dtype=props.dtype, device=props.device)
            out.labels[n].append(lab)
            out.matched[n].append(mt)
            out.regression[n].append(head.box_coder.encode_single(gt[mt], props[keep]))
    return out


def shared_losses(
    heads: dict[str, RoIHeads],
    features: dict[str, Tensor],
    proposals: list[Tensor],
    image_shapes: list[tuple[int, int]],
    targets: dict[str, list[dict[str, Tensor]]],
    mask_rois: int | None = None,
) -> dict[str, Tensor]:
    """The three heads' Mask R-CNN losses on one shared sample (keys ``<head>_loss_*``).
    ``targets[head][image]``: "boxes" (N, 4) xyxy, "labels" (N,) 1-based, "masks" (N, H, W) uint8."""
    s = sample_shared(heads, proposals, targets, mask_rois)
    first = next(iter(heads.values()))
    box_feats = first.box_roi_pool(features, s.proposals, image_shapes)
    # mask features: pooled once over the positives that train some head's mask
    rows_of = [torch.unique(torch.cat([s.own[n][i] for n in heads])) for i in range(len(s.n_pos))]
    union = [p[r] for p, r in zip(s.proposals, rows_of, strict=True)]
    mask_feats = first.mask_roi_pool(features, union, image_shapes)
    offsets = torch.tensor([0, *(len(r) for r in rows_of)], device=mask_feats.device).cumsum(0)
    losses: dict[str, Tensor] = {}
    for n, head in heads.items():
        logits, reg = head.box_predictor(head.box_head(box_feats))
        if isinstance(head, MultiLabelRoIHeads):
            loss_cls = head.classification_loss(logits, s.proposals, targets[n])
            _, loss_box = fastrcnn_loss(logits, reg, s.labels[n], s.regression[n])
        else:
            loss_cls, loss_box = fastrcnn_loss(logits, reg, s.labels[n], s.regression[n])
        rows, props, matched = [], [], []
        for i in range(len(s.n_pos)):
            p = s.own[n][i]
            rows.append(torch.searchsorted(rows_of[i], p) + offsets[i])
            props.append(s.proposals[i][p])
            matched.append(s.matched[n][i][p])
        mask_logits = head.mask_predictor(head.mask_head(mask_feats[torch.cat(rows)]))
        loss_mask = maskrcnn_loss(
            mask_logits,
            props,
            [t["masks"] for t in targets[n]],
            [t["labels"] for t in targets[n]],
            matched,
        )
        losses.update(
            {f"{n}_loss_classifier": loss_cls, f"{n}_loss_box_reg": loss_box, f"{n}_loss_mask": loss_mask}
        )
    return losses
