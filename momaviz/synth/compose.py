"""Compositing (Eq. 3.7: x' = s*x + tx, y' = s*y + ty) with visible-area annotations."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..data.geometry import mask_to_polygons
from ..data.taxonomy import CATEGORIES, Category
from .foreground import Foreground


@dataclass(frozen=True)
class Placement:
    """Paste ``fg`` scaled by ``scale`` with its top-left corner at (tx, ty) (integer pixels)."""

    fg: Foreground
    scale: float
    tx: int
    ty: int


VisibleInstance = tuple[int, list[np.ndarray], str, float]
"""(0-based class id, polygons (N, 2) in pixels, foreground id, the share of its pasted area left
visible, 4 places)."""


def scaled_size(fg: Foreground, scale: float) -> tuple[int, int]:
    h, w = fg.rgba.shape[:2]
    return max(int(round(w * scale)), 1), max(int(round(h * scale)), 1)


_Found = dict[
    Category, list[tuple[int, list[np.ndarray], float, int]]
]  # (class, polygons, visible share, px)


def _visible_parts(masks: np.ndarray, keys: tuple[tuple[Category, int], ...], vis: np.ndarray,
                   offset: tuple[int, int]) -> _Found:  # fmt: skip
    """Each annotation of one pasted object (bit ``j`` of ``masks`` is ``keys[j]``) clipped to its
    visible pixels ``vis``: polygons in image coordinates, the share of its pasted area kept and
    its visible pixel count; those with no visible pixel left out."""
    found: _Found = {c: [] for c in CATEGORIES}
    for j, (c, cid) in enumerate(keys):
        full = ((masks >> j) & 1).astype(np.uint8)
        n_full = cv2.countNonZero(full)
        if n_full == 0:
            continue
        v = cv2.bitwise_and(full, vis)
        n_vis = cv2.countNonZero(v)
        if n_vis == 0:
            continue
        polys = mask_to_polygons(v, offset=offset)
        if polys:
            found[c].append((cid, polys, n_vis / n_full, n_vis))
    return found


def _kept(found: _Found, min_visible: float, min_pixels: int) -> _Found:
    """What stays of one object: nothing if the object (or every grasp-type part) is hidden, else
    the parts and regions visible enough, and at least its largest visible grasp-type part."""

    def enough(fs: list) -> list:
        return [f for f in fs if f[2] >= min_visible and f[3] >= min_pixels]

    objs = enough(found[Category.OBJECTS])
    if not objs or not found[Category.GRASP_TYPES]:
        return {}
    parts = enough(found[Category.GRASP_TYPES]) or [max(found[Category.GRASP_TYPES], key=lambda f: f[3])]
    return {
        Category.OBJECTS: objs,
        Category.GRASP_TYPES: parts,
        Category.TASK_REGIONS: enough(found[Category.TASK_REGIONS]),
    }


def composite(
    background: np.ndarray, placements: list[Placement], min_visible: float = 0.25, min_pixels: int = 12
) -> tuple[np.ndarray, dict[Category, list[VisibleInstance]]]:
    """Paste ``placements`` in order onto ``background`` ((H, W, 3) uint8 RGB, not modified).

    Later pastes occlude earlier ones. Each annotation (object, grasp-type part, task region) is
    clipped to the pixels of its object that stay visible; an annotation keeping less than
    ``min_visible`` of its pasted area (or fewer than ``min_pixels`` pixels) is dropped, and so is
    every annotation of an object that is dropped. A kept object always keeps its largest visible
    grasp-type part, so no object is left without one. Blending is integer arithmetic inside each
    object's box only.
    """
    canvas = background.copy()
    H, W = canvas.shape[:2]
    owner = np.zeros((H, W), np.uint8)
    # (placement, x0, y0, its annotations' masks as bit planes, the planes' (category, class))
    pasted: list[tuple[Placement, int, int, np.ndarray, tuple[tuple[Category, int], ...]]] = []
    for k, p in enumerate(placements, start=1):
        fw, fh = scaled_size(p.fg, p.scale)
        x0, y0 = p.tx, p.ty
        w, h = min(fw, W - x0), min(fh, H - y0)
        # bilinear from the full or the half-size image keeps the reduction at most 2:1 (no aliasing)
        src = p.fg.half if p.scale < 0.5 else p.fg.rgba
        rgba = cv2.resize(src, (fw, fh), interpolation=cv2.INTER_LINEAR)[:h, :w]
        packed, keys = p.fg.packed_masks
        masks = cv2.resize(packed, (fw, fh), interpolation=cv2.INTER_NEAREST)[:h, :w]
        roi = canvas[y0 : y0 + h, x0 : x0 + w]
        a3 = cv2.cvtColor(np.ascontiguousarray(rgba[..., 3]), cv2.COLOR_GRAY2RGB)
        fg_part = cv2.multiply(np.ascontiguousarray(rgba[..., :3]), a3, dtype=cv2.CV_16U)
        bg_part = cv2.multiply(roi, cv2.bitwise_not(a3), dtype=cv2.CV_16U)
        roi[:] = cv2.convertScaleAbs(cv2.add(fg_part, bg_part), alpha=1 / 255)
        owner[y0 : y0 + h, x0 : x0 + w][(masks & 1) > 0] = k
        pasted.append((p, x0, y0, masks, keys))
    out: dict[Category, list[VisibleInstance]] = {c: [] for c in CATEGORIES}
    for k, (p, x0, y0, masks, keys) in enumerate(pasted, start=1):
        h, w = masks.shape[:2]
        vis = (owner[y0 : y0 + h, x0 : x0 + w] == k).view(np.uint8)
        for c, items in _kept(_visible_parts(masks, keys, vis, (x0, y0)), min_visible, min_pixels).items():
            out[c].extend((cid, polys, p.fg.pose_id, round(share, 4)) for cid, polys, share, _ in items)
    return canvas, out
