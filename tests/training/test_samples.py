import numpy as np
import pytest
import torch

from momaviz.data.taxonomy import CATEGORIES
from momaviz.training.samples import DetectionDataset, rotate_target


@pytest.mark.parametrize("k", [1, -1])
def test_rotation_moves_boxes_with_the_pixels(k):
    h, w = 30, 50
    m = np.zeros((h, w), np.uint8)
    m[5:12, 20:41] = 1  # box x 20..41, y 5..12
    r = np.rot90(m, k)
    ys, xs = np.nonzero(r)
    box = rotate_target(np.array([[20.0, 5, 41, 12]]), w, h, k)[0]
    np.testing.assert_allclose(box, [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1])


def test_dataset_targets_match_records(tiny_root):
    from momaviz.data.dataset import load_split
    from momaviz.data.taxonomy import Split

    ds = DetectionDataset(load_split(tiny_root, Split.VAL_S1), CATEGORIES)
    img, t = ds[0]
    assert (
        img.dtype == torch.float32 and img.shape[0] == 3 and float(img.min()) >= 0 and float(img.max()) <= 1
    )
    for c in CATEGORIES:
        n = len(t[c.value]["boxes"])
        assert t[c.value]["masks"].shape == (n, *img.shape[1:]) and t[c.value]["labels"].min() >= 1


def test_flip_moves_boxes_and_masks_with_the_pixels(tiny_root):
    from momaviz.data.dataset import load_split
    from momaviz.data.taxonomy import Split

    data = load_split(tiny_root, Split.VAL_S1)
    plain = DetectionDataset(data, CATEGORIES)
    flipped = DetectionDataset(data, CATEGORIES, flip=True)
    seen = 0
    for i in range(len(plain)):
        img, _ = plain[i]
        img_f, t = flipped[i]
        if torch.equal(img_f, img):
            continue
        assert torch.equal(img_f, img.flip(-1))
        seen += 1
        for c in CATEGORIES:
            for box, m in zip(t[c.value]["boxes"], t[c.value]["masks"], strict=True):
                ys, xs = torch.nonzero(m, as_tuple=True)
                if len(xs):
                    got = [float(xs.min()), float(ys.min()), float(xs.max()) + 1, float(ys.max()) + 1]
                    np.testing.assert_allclose(box.numpy(), got, atol=1.01)
    assert seen > 0


def test_zoom_crops_pixels_and_targets_together(tiny_root):
    from momaviz.data.dataset import load_split
    from momaviz.data.taxonomy import Split
    from momaviz.training.samples import crop_targets, zoom_window

    data = load_split(tiny_root, Split.VAL_S1)
    plain = DetectionDataset(data, CATEGORIES)
    zoomed = DetectionDataset(data, CATEGORIES, zoom=0.5, seed=3)
    smaller = 0
    for i in range(len(plain)):
        img, t0 = plain[i]
        img_z, t = zoomed[i]
        h, w = img_z.shape[1:]
        smaller += (h, w) != tuple(img.shape[1:])
        # the crop is a window of the plain image with the same aspect ratio (within rounding)
        assert abs(w / h - img.shape[2] / img.shape[1]) < 0.1
        found = [
            (y, x)
            for y in range(img.shape[1] - h + 1)
            for x in range(img.shape[2] - w + 1)
            if torch.equal(img[:, y : y + h, x : x + w], img_z)
        ]
        assert found
        for c in CATEGORIES:
            boxes, masks, n0 = t[c.value]["boxes"], t[c.value]["masks"], len(t0[c.value]["boxes"])
            assert masks.shape[1:] == (h, w) and len(boxes) == len(t[c.value]["labels"]) <= n0
            for box, m in zip(boxes, masks, strict=True):
                ys, xs = torch.nonzero(m, as_tuple=True)
                got = [float(xs.min()), float(ys.min()), float(xs.max()) + 1, float(ys.max()) + 1]
                np.testing.assert_allclose(box.numpy(), got, atol=1.01)
    assert smaller > 0
    # an instance outside the window is dropped, one the window cuts keeps the box of what is left
    m = np.zeros((2, 20, 30), np.uint8)
    m[0, 2:6, 2:6] = 1
    m[1, 10:18, 12:28] = 1
    boxes = np.array([[2, 2, 6, 6], [12, 10, 28, 18]], np.float32)
    b, mk, lab = crop_targets(boxes, m, np.array([1, 2]), (10, 8, 25, 18))
    assert lab.tolist() == [2] and b.tolist() == [[2, 2, 15, 10]] and mk.shape == (1, 10, 15)
    x0, y0, x1, y1 = zoom_window(np.random.default_rng(0), 30, 20, 0.5)
    assert 0 <= x0 < x1 <= 30 and 0 <= y0 < y1 <= 20 and x1 - x0 >= 15


def test_color_jitter_changes_pixels_only(tiny_root):
    from momaviz.data.dataset import load_split
    from momaviz.data.taxonomy import Split
    from momaviz.training.samples import jitter_colors

    data = load_split(tiny_root, Split.VAL_S1)
    img, t0 = DetectionDataset(data, CATEGORIES)[0]
    a, t = DetectionDataset(data, CATEGORIES, color=0.4, seed=1)[0]
    b, _ = DetectionDataset(data, CATEGORIES, color=0.4, seed=1)[0]
    assert torch.equal(a, b) and not torch.equal(a, img)  # seeded, and it does change the image
    assert float(a.min()) >= 0 and float(a.max()) <= 1
    for c in CATEGORIES:
        assert torch.equal(t[c.value]["boxes"], t0[c.value]["boxes"])
    assert torch.allclose(jitter_colors(img, np.ones(3)), img)
    x = torch.full((3, 2, 2), 0.25)
    assert torch.allclose(jitter_colors(x, np.array([2.0, 1.0, 1.0])), torch.full((3, 2, 2), 0.5))


def test_orientation_batches_keep_one_orientation_and_every_item(tiny_root):
    import math

    from momaviz.data.dataset import load_split
    from momaviz.data.taxonomy import Split
    from momaviz.training.samples import EpochSampler, OrientationBatches

    ds = DetectionDataset(load_split(tiny_root, Split.TRAIN_S), CATEGORIES, augment=True, seed=3)
    sampler = EpochSampler(len(ds), 3)
    for batch_size in (2, 3, 4):
        batches = OrientationBatches(sampler, ds, batch_size)
        for epoch in range(3):
            sampler.set_epoch(epoch)
            ds.set_epoch(epoch)
            got = list(batches)
            assert sorted(i for b in got for i in b) == sorted(sampler)  # each item once
            assert len(got) == len(batches) == math.ceil(len(ds) / batch_size)
            mixed = [b for b in got if len({ds.portrait(i) for i in b}) > 1]
            assert len(mixed) <= 1 and all(len(b) <= batch_size for b in got)
            for b in got:  # what the dataset draws is what the batch was grouped by
                for i in b[:2]:
                    img, _ = ds[i]
                    assert (img.shape[1] > img.shape[2]) == ds.portrait(i)
    sampler.set_epoch(0)
    ds.set_epoch(0)
    assert list(OrientationBatches(sampler, ds, 4)) == list(OrientationBatches(sampler, ds, 4))


@pytest.mark.timeout(120)
def test_a_worker_process_draws_each_epoch_anew(tiny_root):
    """A data-loading worker sees the epoch the loop is in (a persistent worker kept its first one,
    and with it the first epoch's rotations, for the whole run)."""
    from momaviz.models.config import ModelConfig
    from momaviz.training.loop import make_loaders, setup_placement
    from momaviz.training.recipe import TrainOptions

    opts = TrainOptions(batch_size=2, workers=1, val_loss=False, device="cpu")
    loaders = make_loaders(tiny_root, ModelConfig(backbone="resnet18"), opts, setup_placement(opts))
    assert any(r.width != r.height for r in loaders.dataset.records)  # (square images would prove nothing)
    for epoch in range(4):
        loaders.sampler.set_epoch(epoch)
        loaders.dataset.set_epoch(epoch)
        drawn = [img.shape[1] > img.shape[2] for images, _ in loaders.train for img in images]
        assert drawn == [loaders.dataset.portrait(i) for i in loaders.sampler]
