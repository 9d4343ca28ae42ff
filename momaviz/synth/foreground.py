"""The foreground type shared by the procedural library and user-supplied LabelMe foregrounds."""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

from ..data.taxonomy import CATEGORIES, Category


@dataclass(frozen=True, eq=False)
class Foreground:
    """One single-object RGBA image with its three annotation layers as masks.

    ``rgba``: (H, W, 4) uint8, the object's box aligned to (0, 0). ``layers[c]``: list of
    (0-based class id, (H, W) bool mask); ``layers[OBJECTS]`` holds exactly one entry.
    ``object_id`` names the physical object, ``pose_id`` this view of it (unique in a library).
    """

    object_id: str
    pose_id: str
    object_set: str  # "standard" | "irregular"
    rgba: np.ndarray
    layers: dict[Category, list[tuple[int, np.ndarray]]]

    def __post_init__(self) -> None:
        if self.rgba.ndim != 3 or self.rgba.shape[2] != 4 or self.rgba.dtype != np.uint8:
            raise ValueError(f"rgba must be (H, W, 4) uint8, got {self.rgba.shape} {self.rgba.dtype}")
        h, w = self.rgba.shape[:2]
        if len(self.layers.get(Category.OBJECTS, [])) != 1:
            raise ValueError(f"{self.pose_id}: expected exactly one object mask")
        for c, items in self.layers.items():
            for k, m in items:
                if m.shape != (h, w):
                    raise ValueError(f"{self.pose_id}: {c.value} mask {k} is {m.shape}, expected {(h, w)}")

    @functools.cached_property
    def packed_masks(self) -> tuple[np.ndarray, tuple[tuple[Category, int], ...]]:
        """All layer masks packed as bit planes of one (H, W) uint8 (uint16 past 8 layers) image:
        bit j is layer j; and (category, class id) per bit. One nearest-neighbour resize moves them all."""
        keys = tuple((c, cid) for c in CATEGORIES for cid, _ in self.layers.get(c, []))
        if len(keys) > 16:
            raise ValueError(f"{self.pose_id}: at most 16 annotation layers, got {len(keys)}")
        dtype = np.uint8 if len(keys) <= 8 else np.uint16
        packed = np.zeros(self.rgba.shape[:2], dtype)
        masks = [m for c in CATEGORIES for _, m in self.layers.get(c, [])]
        for j, m in enumerate(masks):
            packed |= m.astype(dtype) << j
        return packed, keys

    @functools.cached_property
    def half(self) -> np.ndarray:
        """``rgba`` at half size (area-averaged), the source for pastes below scale 0.5."""
        h, w = self.rgba.shape[:2]
        return cv2.resize(self.rgba, (max(w // 2, 1), max(h // 2, 1)), interpolation=cv2.INTER_AREA)

    @property
    def class_id(self) -> int:
        return self.layers[Category.OBJECTS][0][0]
