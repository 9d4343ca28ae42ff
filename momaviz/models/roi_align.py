"""ROI-align with one sample per bin as a gather (the light profiles' pooling, fast to train on a CPU).

torchvision's ``roi_align`` is exact but its CPU backward pass walks every output element in one
thread (about 2.4 us each: 60 ms for 100 mask ROIs of 14 x 14 x 64, the largest single cost of a
light MAD-Net step after the backbone). With ``sampling_ratio=1`` and ``aligned=False`` every output
element is one bilinear sample of four feature-map cells, so the whole multi-level pooling is one
weighted gather of feature rows (``embedding_bag``: a sum of four rows with their weights), whose
backward is a vectorised scatter-add. The sample points, the clamping at the borders and the
weights are torchvision's (``roi_align_kernel.cpp``), so the values are the same (to float32
rounding: tested against ``torchvision.ops.MultiScaleRoIAlign``).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor
from torchvision.ops import MultiScaleRoIAlign
from torchvision.ops.poolers import _filter_input, _setup_scales


class GatherRoIAlign(MultiScaleRoIAlign):
    """``MultiScaleRoIAlign`` with ``sampling_ratio=1`` (torchvision's level mapping and scales)
    computed as one gather over all levels. Input: feature maps (B, C, H_l, W_l) by name, boxes per
    image (N_i, 4) xyxy in input-image pixels; output (sum N_i, C, P, P) float, in channels-last
    memory order (a permuted view: what the following convolutions prefer on a CPU)."""

    def __init__(self, featmap_names: list[str], output_size: int) -> None:
        super().__init__(featmap_names, output_size, sampling_ratio=1)

    def forward(
        self, x: dict[str, Tensor], boxes: list[Tensor], image_shapes: list[tuple[int, int]]
    ) -> Tensor:
        feats = _filter_input(x, self.featmap_names)
        if self.scales is None or self.map_levels is None:  # as torchvision: from the first call
            self.scales, self.map_levels = _setup_scales(
                feats, image_shapes, self.canonical_scale, self.canonical_level
            )
        levels = self.map_levels(boxes) if len(feats) > 1 else None
        return gather_roi_align(feats, boxes, self.output_size, self.scales, levels)


def gather_roi_align(
    feats: list[Tensor], boxes: list[Tensor], output_size: tuple[int, ...], scales: list[float],
    levels: Tensor | None,
) -> Tensor:  # fmt: skip
    """ROI-align (one sample per bin, ``aligned=False``) of each box on its level's map.
    ``feats``: per level (B, C, H, W); ``boxes``: per image (N_i, 4) xyxy; ``levels``: (sum N_i,)
    int64 level of each box (None: one level); returns (sum N_i, C, PH, PW)."""
    ph, pw = int(output_size[0]), int(output_size[1])
    c = feats[0].shape[1]
    rois = torch.cat(boxes)
    dev, dt = rois.device, rois.dtype
    n = len(rois)
    if n == 0:
        return feats[0].new_zeros((0, c, ph, pw))
    image = torch.cat([torch.full((len(b),), i, dtype=torch.int64, device=dev) for i, b in enumerate(boxes)])
    lv = levels if levels is not None else torch.zeros(n, dtype=torch.int64, device=dev)
    # every level's cells as rows of C values (batch, y, x order), one table for all levels
    table = torch.cat([f.permute(0, 2, 3, 1).reshape(-1, c) for f in feats])
    starts = torch.tensor(
        [0] + [f.shape[0] * f.shape[2] * f.shape[3] for f in feats[:-1]], device=dev
    ).cumsum(0)
    hs = torch.tensor([f.shape[2] for f in feats], device=dev)[lv]
    ws = torch.tensor([f.shape[3] for f in feats], device=dev)[lv]
    scale = torch.tensor(scales, dtype=dt, device=dev)[lv]
    base = starts[lv] + image * hs * ws  # (N,) the first row of each box's image on its level
    ys, ylo, yhi, yvalid = _axis(rois[:, 1] * scale, rois[:, 3] * scale, hs, ph)
    xs, xlo, xhi, xvalid = _axis(rois[:, 0] * scale, rois[:, 2] * scale, ws, pw)
    ly, lx = ys[:, :, None], xs[:, None, :]  # (N, PH, 1), (N, 1, PW)
    hy, hx = 1 - ly, 1 - lx
    valid = (yvalid[:, :, None] & xvalid[:, None, :]).to(dt)
    weights = torch.stack([hy * hx, hy * lx, ly * hx, ly * lx], -1) * valid[..., None]  # (N, PH, PW, 4)
    row = base[:, None, None] + (ylo * ws[:, None])[:, :, None]
    row_hi = base[:, None, None] + (yhi * ws[:, None])[:, :, None]
    cells = torch.stack(
        [row + xlo[:, None, :], row + xhi[:, None, :], row_hi + xlo[:, None, :], row_hi + xhi[:, None, :]], -1
    )  # (N, PH, PW, 4) rows of ``table``
    out = F.embedding_bag(cells.reshape(-1, 4), table, per_sample_weights=weights.reshape(-1, 4), mode="sum")
    return out.view(n, ph, pw, c).permute(0, 3, 1, 2)


def _axis(lo: Tensor, hi: Tensor, size: Tensor, bins: int) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """One axis of the sample points, as torchvision's CPU kernel computes them: per box (N,) its
    start and end on the map and the map's ``size``; returns the fractional offsets (N, bins), the
    low and high cells (N, bins) int64, and whether each point is on the map at all (N, bins)."""
    length = (hi - lo).clamp(min=1.0)
    step = length / bins
    k = torch.arange(bins, device=lo.device, dtype=lo.dtype)
    p = lo[:, None] + k[None, :] * step[:, None] + (0.5 * step)[:, None]
    s = size[:, None].to(lo.dtype)
    valid = (p >= -1.0) & (p <= s)
    p = p.clamp(min=0.0)
    low = p.to(torch.int64)
    top = low >= size[:, None] - 1
    low = torch.where(top, size[:, None] - 1, low)
    high = torch.where(top, low, low + 1)
    p = torch.where(top, low.to(lo.dtype), p)
    return p - low.to(lo.dtype), low, high, valid
