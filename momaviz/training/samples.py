"""Training data: a split's images with per-category targets, and the augmentations (rotation, flip,
zoom crop, colour), all seeded per (seed, epoch, item) so that a run is reproducible."""

from __future__ import annotations

import math

import numpy as np
import torch
from torch.utils.data import Dataset, Sampler

from ..data.dataset import SplitData
from ..data.geometry import rasterize
from ..data.taxonomy import Category


def rotate_target(boxes: np.ndarray, w: int, h: int, k: int) -> np.ndarray:
    """Boxes (N, 4) xyxy after ``np.rot90(image, k)`` of a (h, w) image (k=1 counter-clockwise, k=-1 clockwise)."""
    x0, y0, x1, y1 = boxes.T
    if k == 1:
        return np.stack([y0, w - x1, y1, w - x0], 1)
    if k == -1:
        return np.stack([h - y1, x0, h - y0, x1], 1)
    return boxes


class DetectionDataset(Dataset):
    """Images of a split with per-category targets (torchvision tensors; see ``models.madnet``)."""

    def __init__(
        self,
        data: SplitData,
        categories: tuple[Category, ...],
        augment: bool = False,
        seed: int = 0,
        flip: bool = False,
        zoom: float = 0.0,
        color: float = 0.0,
    ) -> None:
        self.data, self.categories, self.augment, self.seed = data, categories, augment, seed
        self.flip, self.zoom, self.color = flip, zoom, color
        self.epoch = 0
        self.records = [r for r in data.images if any(r.of(c) for c in categories)]

    def __len__(self) -> int:
        return len(self.records)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def turn(self, i: int) -> tuple[int, bool]:
        """Item ``i``'s rotation this epoch (``np.rot90``'s k: -1, 0 or 1) and whether it is flipped."""
        if not (self.augment or self.flip):
            return 0, False
        u, v = np.random.default_rng([self.seed, self.epoch, i]).random(2)
        k = (-1 if u < 0.25 else (1 if u < 0.5 else 0)) if self.augment else 0
        return k, bool(self.flip and v < 0.5)

    def portrait(self, i: int) -> bool:
        """Whether item ``i`` is taller than wide as this epoch draws it (after its rotation; a zoom
        crop keeps the aspect ratio)."""
        rec = self.records[i]
        tall = rec.height > rec.width
        return tall != (self.turn(i)[0] != 0)

    def __getitem__(self, i: int) -> tuple[torch.Tensor, dict]:
        rec = self.records[i]
        img = self.data.read_rgb(rec)
        k, flip = self.turn(i)
        # zoom and colour draw from their own stream so that rotation and flip stay as they were
        extra = np.random.default_rng([self.seed, self.epoch, i, 1]) if self.zoom or self.color else None
        crop = (
            zoom_window(extra, rec.width, rec.height, self.zoom) if extra is not None and self.zoom else None
        )
        targets = {}
        for c in self.categories:
            inst = [x for x in rec.of(c) if x.polygons and x.bbox_xywh[2] >= 1 and x.bbox_xywh[3] >= 1]  # type: ignore[index]
            boxes = np.array([x.bbox_xyxy for x in inst], np.float32).reshape(-1, 4)
            masks = (
                np.stack([rasterize(x.polygons, rec.height, rec.width) for x in inst])
                if inst
                else np.zeros((0, rec.height, rec.width), np.uint8)
            )
            labels = np.array([x.class_id + 1 for x in inst], np.int64)
            if crop is not None:
                boxes, masks, labels = crop_targets(boxes, masks, labels, crop)
            w, h = masks.shape[2], masks.shape[1]
            if flip:
                boxes = np.stack([w - boxes[:, 2], boxes[:, 1], w - boxes[:, 0], boxes[:, 3]], 1)
                masks = masks[:, :, ::-1]
            if k:
                boxes = rotate_target(boxes, w, h, k).astype(np.float32)
                masks = np.rot90(masks, k, axes=(1, 2))
            masks = np.ascontiguousarray(masks)
            targets[c.value] = {
                "boxes": torch.from_numpy(np.ascontiguousarray(boxes, np.float32)),
                "masks": torch.from_numpy(masks),
                "labels": torch.from_numpy(labels),
            }
        if crop is not None:
            x0, y0, x1, y1 = crop
            img = img[y0:y1, x0:x1]
        if flip:
            img = img[:, ::-1]
        if k:
            img = np.rot90(img, k)
        img = np.ascontiguousarray(img)
        out = torch.from_numpy(img).permute(2, 0, 1).float().div_(255)
        if extra is not None and self.color:
            out = jitter_colors(out, extra.uniform(1 - self.color, 1 + self.color, 3))
        return out, targets


def zoom_window(rng: np.random.Generator, w: int, h: int, zoom: float) -> tuple[int, int, int, int]:
    """A random crop (x0, y0, x1, y1) of a (h, w) image, each side ``1 - zoom .. 1`` times the image's
    (same aspect ratio); the model's resize then enlarges it, as a zoom in."""
    f = rng.uniform(1 - zoom, 1)
    cw, ch = max(int(round(w * f)), 1), max(int(round(h * f)), 1)
    x0, y0 = int(rng.integers(0, w - cw + 1)), int(rng.integers(0, h - ch + 1))
    return x0, y0, x0 + cw, y0 + ch


def crop_targets(
    boxes: np.ndarray, masks: np.ndarray, labels: np.ndarray, crop: tuple[int, int, int, int]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Targets inside ``crop``: boxes (N, 4) xyxy shifted (an instance the crop cuts gets the box of
    its remaining mask), masks (N, H, W) cut; instances with no mask pixel left are dropped."""
    x0, y0, x1, y1 = crop
    masks = masks[:, y0:y1, x0:x1]
    shifted = boxes - np.array([x0, y0, x0, y0], np.float32)
    boxes = np.clip(shifted, 0, [x1 - x0, y1 - y0] * 2).astype(np.float32)
    for j in np.nonzero((boxes != shifted).any(1))[0]:  # cut by the crop: the box of what is left
        ys, xs = np.nonzero(masks[j])
        if len(xs):
            boxes[j] = [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1]
    keep = (
        (boxes[:, 2] - boxes[:, 0] >= 1)
        & (boxes[:, 3] - boxes[:, 1] >= 1)
        & masks.reshape(len(masks), -1).any(1)
    )
    return boxes[keep], masks[keep], labels[keep]


def jitter_colors(img: torch.Tensor, factors: np.ndarray) -> torch.Tensor:
    """(3, H, W) float RGB in [0, 1] with brightness, contrast and saturation scaled by ``factors``."""
    b, c, s = (float(v) for v in factors)
    img = img * b
    mean = img.mean()
    img = (img - mean) * c + mean
    gray = (0.299 * img[0] + 0.587 * img[1] + 0.114 * img[2]).unsqueeze(0)
    return ((img - gray) * s + gray).clamp_(0, 1)


def collate(batch: list) -> tuple[list, list]:
    return [b[0] for b in batch], [b[1] for b in batch]


class EpochSampler(Sampler[int]):
    """A seeded permutation per epoch (the same on every rank); each rank takes its share."""

    def __init__(self, n: int, seed: int, rank: int = 0, world: int = 1) -> None:
        self.n, self.seed, self.rank, self.world, self.epoch = n, seed, rank, world, 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __iter__(self):  # noqa: ANN204
        g = torch.Generator().manual_seed(self.seed * 1000 + self.epoch)
        perm = torch.randperm(self.n, generator=g).tolist()
        per = math.ceil(self.n / self.world)
        perm = (perm * self.world)[: per * self.world]
        return iter(perm[self.rank :: self.world])

    def __len__(self) -> int:
        return math.ceil(self.n / self.world)


class OrientationBatches(Sampler[list[int]]):
    """Batches of ``sampler``'s items in its order, each of one orientation (landscape or portrait as
    ``dataset.portrait`` says this epoch): a batch of mixed orientations is padded to a square, which
    on 16:9 images costs the backbone about 1.8x the pixels. An item waits in its orientation's
    bucket until the bucket holds ``batch_size``; at the epoch's end what is left goes out in at most
    two batches, so an epoch has as many batches as ``ceil(len(sampler) / batch_size)``."""

    def __init__(self, sampler: EpochSampler, dataset: DetectionDataset, batch_size: int) -> None:
        self.sampler, self.dataset, self.batch_size = sampler, dataset, batch_size

    def __iter__(self):  # noqa: ANN204
        buckets: dict[bool, list[int]] = {False: [], True: []}
        for i in self.sampler:
            b = buckets[self.dataset.portrait(i)]
            b.append(i)
            if len(b) == self.batch_size:
                yield list(b)
                b.clear()
        rest = buckets[False] + buckets[True]
        if len(rest) > self.batch_size:  # two partial buckets that do not fit one batch
            yield buckets[False]
            yield buckets[True]
        elif rest:
            yield rest

    def __len__(self) -> int:
        return math.ceil(len(self.sampler) / self.batch_size)
