"""Polygon and mask helpers. Polygons are float64 arrays of shape (N, 2), xy in pixels."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np
from pycocotools import mask as mask_utils


def polygon_area(poly: np.ndarray) -> float:
    """Shoelace area of one polygon (N, 2)."""
    x, y = poly[:, 0], poly[:, 1]
    s = x[:-1] @ y[1:] - x[1:] @ y[:-1] + x[-1] * y[0] - x[0] * y[-1]
    return float(abs(s) / 2.0)


def polygons_bbox_xywh(polys: Sequence[np.ndarray]) -> tuple[float, float, float, float]:
    """Tight box (x, y, w, h) around all points of ``polys``; zeros when there are none."""
    if not polys:
        return (0.0, 0.0, 0.0, 0.0)
    pts = np.concatenate(polys, axis=0)
    x0, y0 = pts.min(axis=0)
    x1, y1 = pts.max(axis=0)
    return (float(x0), float(y0), float(x1 - x0), float(y1 - y0))


def polygons_to_rle(polys: Sequence[np.ndarray], height: int, width: int) -> dict:
    """COCO RLE (counts as bytes) of the union of ``polys``, rasterised the way pycocotools does."""
    flat = [p.reshape(-1).astype(np.float64).tolist() for p in polys if len(p) >= 3]
    if not flat:
        return mask_utils.encode(np.zeros((height, width), dtype=np.uint8, order="F"))
    return mask_utils.merge(mask_utils.frPyObjects(flat, height, width))


def rasterize(
    polys: Sequence[np.ndarray], height: int, width: int, offset: tuple[int, int] = (0, 0)
) -> np.ndarray:
    """(H, W) uint8 mask (0/1) of ``polys`` drawn with OpenCV; ``offset`` (x, y) is subtracted first."""
    out = np.zeros((height, width), dtype=np.uint8)
    pts = [np.round(p - np.asarray(offset, dtype=np.float64)).astype(np.int32) for p in polys if len(p) >= 3]
    if pts:
        cv2.fillPoly(out, pts, 1)
    return out


def mask_to_polygons(
    mask: np.ndarray, offset: tuple[float, float] = (0.0, 0.0), epsilon: float = 0.7, min_area: float = 4.0
) -> list[np.ndarray]:
    """Outer contours of a (H, W) mask as simplified polygons (Douglas-Peucker with ``epsilon`` px).

    Holes are not represented (LabelMe and YOLO cannot hold them either). Pieces whose polygon area
    is below ``min_area`` px are dropped. ``offset`` (x, y) is added to every point.
    """
    contours, _ = cv2.findContours(mask.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    polys: list[np.ndarray] = []
    for c in contours:
        if epsilon > 0:
            c = cv2.approxPolyDP(c, epsilon, True)
        p = c.reshape(-1, 2).astype(np.float64)
        if len(p) < 3 or polygon_area(p) < min_area:
            continue
        polys.append(p + np.asarray(offset, dtype=np.float64))
    polys.sort(key=lambda p: (p[:, 1].min(), p[:, 0].min()))
    return polys


def merge_polygons(polys: Sequence[np.ndarray]) -> np.ndarray:
    """Join several polygons into one ring with zero-width bridges (the YOLO-seg convention).

    Each further polygon is spliced in at the pair of vertices closest to the ring built so far, and
    the path returns along the same segment, so the filled area is the union of the pieces.
    """
    ring = np.asarray(polys[0], dtype=np.float64)
    for p in polys[1:]:
        p = np.asarray(p, dtype=np.float64)
        d = ((ring[:, None, :] - p[None, :, :]) ** 2).sum(-1)
        a, b = np.unravel_index(int(np.argmin(d)), d.shape)
        loop = np.concatenate([p[b:], p[: b + 1]], axis=0)
        ring = np.concatenate([ring[: a + 1], loop, ring[a:]], axis=0)
    return ring
