import pytest
import torch

from momaviz.data.taxonomy import CATEGORIES, CLASSES
from momaviz.models.build import build_model
from momaviz.models.config import ModelConfig

from ..conftest import TINY
from ..conftest import targets as _targets


def test_madnet_forward_returns_all_three_categories():
    torch.manual_seed(0)
    model = build_model(ModelConfig(**TINY))
    model.train()
    losses = model([torch.rand(3, 64, 96), torch.rand(3, 70, 90)], [_targets(64, 96), _targets(70, 90)])
    for c in CATEGORIES:
        assert {f"{c.value}_loss_classifier", f"{c.value}_loss_box_reg", f"{c.value}_loss_mask"} <= set(
            losses
        )
    assert {"loss_objectness", "loss_rpn_box_reg"} <= set(losses)
    sum(losses.values()).backward()
    model.eval()
    with torch.no_grad():
        out = model([torch.rand(3, 64, 96)])
    assert set(out[0]) == {c.value for c in CATEGORIES}
    for c in CATEGORIES:
        d = out[0][c.value]
        k = len(d["boxes"])
        assert d["boxes"].shape == (k, 4) and d["scores"].shape == (k,) and d["masks"].shape == (k, 1, 64, 96)
        if k:
            assert int(d["labels"].min()) >= 1 and int(d["labels"].max()) <= len(CLASSES[c])


@pytest.mark.parametrize(("sampling", "pools"), [("shared", 2), ("per_head", 6)])
def test_madnet_training_pools_rois_once_with_a_shared_sample(monkeypatch, sampling, pools):
    from torchvision.ops import MultiScaleRoIAlign

    calls = []
    forward = MultiScaleRoIAlign.forward
    monkeypatch.setattr(
        MultiScaleRoIAlign, "forward", lambda self, *a, **k: calls.append(1) or forward(self, *a, **k)
    )
    torch.manual_seed(0)
    model = build_model(ModelConfig(**TINY, roi_sampling=sampling)).train()
    losses = model([torch.rand(3, 64, 96)], [_targets(64, 96)])
    assert len(calls) == pools and len(losses) == 2 + 9
    sum(losses.values()).backward()
