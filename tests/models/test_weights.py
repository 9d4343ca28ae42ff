import pytest
import torch

from momaviz.data.taxonomy import CATEGORIES
from momaviz.errors import CheckpointError
from momaviz.models.build import build_model
from momaviz.models.config import ModelConfig

from ..conftest import TINY


def test_weights_from_a_mask_rcnn_state_dict_map_into_madnet(tmp_path):
    from momaviz.models.weights import load_pretrained

    torch.manual_seed(3)
    donor = build_model(ModelConfig(kind="maskrcnn", category="objects", **TINY))
    p = tmp_path / "coco.pth"
    torch.save(donor.state_dict(), p)  # a plain torchvision-style state dict
    cfg = ModelConfig(**TINY)
    torch.manual_seed(4)
    mad = build_model(cfg)
    n = load_pretrained(mad, cfg, p)
    sd, dsd = mad.state_dict(), donor.state_dict()
    assert n > 0
    k = "backbone.body.conv1.weight"
    assert torch.equal(sd[k], dsd[k])
    for c in CATEGORIES:  # class-agnostic head layers go to every head
        assert torch.equal(sd[f"heads.{c.value}.box_head.fc6.weight"], dsd["roi_heads.box_head.fc6.weight"])
        assert torch.equal(sd[f"heads.{c.value}.mask_head.0.0.weight"], dsd["roi_heads.mask_head.0.0.weight"])
    # class-specific predictors are not copied, even where the shapes would fit (objects: 5 classes both)
    key = "box_predictor.cls_score.weight"
    assert not torch.equal(sd[f"heads.objects.{key}"], dsd[f"roi_heads.{key}"])
    with pytest.raises(CheckpointError, match="not found"):
        load_pretrained(mad, cfg, tmp_path / "none.pth")
    other = ModelConfig(backbone="mobilenet_v3_large", min_size=64, max_size=128)
    with pytest.raises(CheckpointError, match="shape"):
        load_pretrained(build_model(other), other, p)
