import torch

from momaviz.data.taxonomy import CATEGORIES, CLASSES
from momaviz.models.config import ModelConfig

from ..conftest import TINY


def _roi_inputs(seed: int, n_gt: int = 3):
    """FPN-shaped features for two 64x64 images, random proposals and targets (tiny light profile)."""
    g = torch.Generator().manual_seed(seed)
    feats = {str(i): torch.rand(2, 64, 64 >> (i + 2), 64 >> (i + 2), generator=g) for i in range(4)}
    props, targets = [], []
    for _ in range(2):
        xy = torch.rand(80, 2, generator=g) * 40
        props.append(torch.cat([xy, xy + 4 + torch.rand(80, 2, generator=g) * 20], 1))
        gxy = torch.rand(n_gt, 2, generator=g) * 30
        boxes = torch.cat([gxy, gxy + 10 + torch.rand(n_gt, 2, generator=g) * 20], 1)
        masks = torch.zeros(n_gt, 64, 64, dtype=torch.uint8)
        for j, (x0, y0, x1, y1) in enumerate(boxes.round().int().tolist()):
            masks[j, y0:y1, x0:x1] = 1
        labels = torch.randint(1, 4, (n_gt,), generator=g)
        targets.append({"boxes": boxes, "labels": labels, "masks": masks})
    return feats, props, [(64, 64), (64, 64)], targets


def test_shared_roi_sample_with_one_head_gives_torchvision_losses():
    from momaviz.models.parts import make_roi_heads
    from momaviz.models.shared_rois import shared_losses

    torch.manual_seed(0)
    head = make_roi_heads(ModelConfig(**TINY), 4).train()
    feats, props, shapes, targets = _roi_inputs(1)
    torch.manual_seed(5)
    _, ref = head(feats, [p.clone() for p in props], shapes, targets)  # torchvision's own sampling
    torch.manual_seed(5)
    got = shared_losses({"h": head}, feats, props, shapes, {"h": targets})
    assert set(got) == {f"h_{k}" for k in ref}
    for k, v in ref.items():
        torch.testing.assert_close(got[f"h_{k}"], v, rtol=1e-5, atol=1e-6)


def test_shared_roi_sample_respects_each_heads_quota_and_background():
    from torchvision.ops import box_iou

    from momaviz.models.parts import make_roi_heads
    from momaviz.models.shared_rois import sample_shared

    cfg = ModelConfig(**TINY)
    heads = {c.value: make_roi_heads(cfg, len(CLASSES[c]) + 1) for c in CATEGORIES}
    per = {}
    for j, c in enumerate(CATEGORIES):
        _, props, _, per[c.value] = _roi_inputs(10 + j, n_gt=2 + j)
    _, props, _, _ = _roi_inputs(1)
    torch.manual_seed(0)
    s = sample_shared(heads, props, per)
    quota = int(cfg.arch["roi_batch"] * cfg.arch["positive_fraction"])
    for i, p in enumerate(s.proposals):
        k = s.n_pos[i]
        assert len(p) >= cfg.arch["roi_batch"] - quota
        for n in heads:
            own = s.own[n][i]
            assert len(own) <= quota and bool((own < k).all())
            assert bool((s.labels[n][i][own] > 0).all())
            iou = box_iou(p, per[n][i]["boxes"]).max(1).values
            assert bool(((iou >= 0.5) == (s.labels[n][i] > 0)).all())
        # everything after the union of positives is background for all three heads
        assert all(bool((s.labels[n][i][k:] == 0).all()) for n in heads)


def test_mask_rois_caps_the_rows_that_train_each_mask(monkeypatch):
    from torchvision.ops import MultiScaleRoIAlign

    from momaviz.models.parts import make_roi_heads
    from momaviz.models.shared_rois import sample_shared, shared_losses

    cfg = ModelConfig(**TINY)
    heads = {c.value: make_roi_heads(cfg, len(CLASSES[c]) + 1).train() for c in CATEGORIES}
    feats, props, shapes, _ = _roi_inputs(1)
    per = {c.value: _roi_inputs(10 + j, n_gt=3 + j)[3] for j, c in enumerate(CATEGORIES)}
    torch.manual_seed(0)
    full = sample_shared(heads, props, per)
    torch.manual_seed(0)
    capped = sample_shared(heads, props, per, mask_rois=2)
    assert any(len(full.own[n][i]) > 2 for n in heads for i in range(2))
    for n in heads:
        for i in range(2):  # the same draw, cut to the first two positives
            assert torch.equal(capped.own[n][i], full.own[n][i][:2])
            assert torch.equal(capped.labels[n][i], full.labels[n][i])
    pooled = []
    forward = MultiScaleRoIAlign.forward
    monkeypatch.setattr(
        MultiScaleRoIAlign,
        "forward",
        lambda self, x, boxes, *a: pooled.append(sum(len(b) for b in boxes)) or forward(self, x, boxes, *a),
    )
    torch.manual_seed(0)
    losses = shared_losses(heads, feats, props, shapes, per, mask_rois=2)
    # box features for the whole sample, mask features for at most 2 rows per head and image
    assert pooled[0] == sum(len(p) for p in capped.proposals) and pooled[1] <= 2 * 3 * 2
    assert all(torch.isfinite(v) for v in losses.values())
