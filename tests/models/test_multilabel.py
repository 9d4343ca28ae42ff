import torch

from momaviz.models.build import build_model
from momaviz.models.config import ModelConfig

from ..conftest import TINY
from ..conftest import targets as _targets


def test_multilabel_task_head_trains_and_gives_two_classes_for_one_proposal():
    from torchvision.models.detection.roi_heads import RoIHeads

    from momaviz.models.multilabel import MultiLabelRoIHeads

    torch.manual_seed(0)
    model = build_model(ModelConfig(task_head="multilabel", **TINY))
    assert isinstance(model.heads["task_regions"], MultiLabelRoIHeads)
    assert not isinstance(model.heads["objects"], MultiLabelRoIHeads)
    t = _targets(64, 96)
    box, mask = t["task_regions"]["boxes"], t["task_regions"]["masks"]
    t["task_regions"] = {
        "boxes": box.repeat(2, 1),
        "labels": torch.tensor([1, 3]),
        "masks": mask.repeat(2, 1, 1),
    }  # carry + use twins
    model.train()
    losses = model([torch.rand(3, 64, 96)], [t])
    assert torch.isfinite(sum(losses.values()))
    sum(losses.values()).backward()
    head = model.heads["task_regions"]
    head.score_thresh = 0.5
    proposal = [torch.tensor([[10.0, 10.0, 50.0, 40.0]])]
    logits = torch.tensor([[-4.0, 3.0, -4.0, 3.0]])  # background, carry, handover, use
    boxes, scores, labels = head.postprocess_detections(logits, torch.zeros(1, 16), proposal, [(64, 96)])
    assert sorted(labels[0].tolist()) == [1, 3] and bool((scores[0] >= 0.5).all())
    b2, s2, l2 = RoIHeads.postprocess_detections(head, logits, torch.zeros(1, 16), proposal, [(64, 96)])
    assert len(l2[0]) < 2  # softmax: the two classes share one proposal's probability mass
