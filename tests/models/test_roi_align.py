"""The gather ROI-align equals torchvision's multi-level ROI-align (one sample per bin), values and
gradients, on random maps and boxes: partly or wholly off the map, thinner than a cell, an image
with none."""

from collections import OrderedDict

import pytest
import torch
from torchvision.ops import MultiScaleRoIAlign

from momaviz.models.roi_align import GatherRoIAlign

NAMES = ["0", "1", "2", "3"]


def _maps(batch: int, gen: torch.Generator) -> OrderedDict:
    shapes = [(24, 40), (12, 20), (6, 10), (6, 10), (3, 5)]
    keys = [*NAMES, "pool"]
    return OrderedDict(
        (k, torch.rand(batch, 16, h, w, generator=gen)) for k, (h, w) in zip(keys, shapes, strict=True)
    )


def _boxes(counts: list[int], gen: torch.Generator) -> list[torch.Tensor]:
    out = []
    for n in counts:
        xy = torch.rand(n, 2, generator=gen) * torch.tensor([360.0, 220.0]) - 20  # some start off the image
        wh = torch.rand(n, 2, generator=gen) ** 3 * 250 + 0.05  # many tiny, a few larger than the image
        out.append(torch.cat([xy, xy + wh], 1))
    return out


@pytest.mark.parametrize("size", [7, 14])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_equals_torchvision_values_and_gradients(size, seed):
    gen = torch.Generator().manual_seed(seed)
    maps, boxes = _maps(3, gen), _boxes([30, 0, 45], gen)
    shapes = [(192, 320)] * 3
    ref_in = OrderedDict((k, v.clone().requires_grad_()) for k, v in maps.items())
    new_in = OrderedDict((k, v.clone().requires_grad_()) for k, v in maps.items())
    ref = MultiScaleRoIAlign(NAMES, size, sampling_ratio=1)(ref_in, boxes, shapes)
    new = GatherRoIAlign(NAMES, size)(new_in, boxes, shapes)
    assert new.shape == ref.shape == (75, 16, size, size)
    torch.testing.assert_close(new, ref, rtol=0, atol=1e-6)
    grad = torch.rand(ref.shape, generator=gen)
    (ref * grad).sum().backward()
    (new * grad).sum().backward()
    for k in NAMES:
        torch.testing.assert_close(new_in[k].grad, ref_in[k].grad, rtol=0, atol=2e-5)
    assert new_in["pool"].grad is None  # not a pooled level, as in torchvision


def test_one_level_and_no_boxes():
    gen = torch.Generator().manual_seed(3)
    maps = OrderedDict(only=torch.rand(2, 8, 10, 12, generator=gen))
    boxes = _boxes([5, 7], gen)
    ref = MultiScaleRoIAlign(["only"], 5, sampling_ratio=1)(maps, boxes, [(80, 96)] * 2)
    new = GatherRoIAlign(["only"], 5)(maps, boxes, [(80, 96)] * 2)
    torch.testing.assert_close(new, ref, rtol=0, atol=1e-6)
    empty = [torch.zeros((0, 4)), torch.zeros((0, 4))]
    assert GatherRoIAlign(["only"], 5)(maps, empty, [(80, 96)] * 2).shape == (0, 8, 5, 5)
