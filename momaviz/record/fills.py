"""Translucent mask fills as one small PNG per image, category and side (ground truth or predictions).

Rerun 0.41 draws no filled polygons, and a ``SegmentationImage`` holds one class per pixel (task
regions overlap on purpose; predictions overlap), so each instance is painted into an RGBA canvas at
``FILL_SCALE`` of the image's resolution: its fill translucent (where instances overlap the pixel is darker and
mixes their class colours) and its outline opaque on top (two instances of one class stay apart). The canvas has few distinct colours, so it is stored as a palette PNG with
per-entry alpha (about 0.9 KiB at 240x135) and scaled back up in the viewer by a static
``Transform3D`` on its entity.
"""

from __future__ import annotations

import io
import math
import struct
import zlib
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from PIL import Image

from ..validate import rle_runs, rle_runs_many

FILL_SCALE = 0.5  # fills are painted at half the image's resolution (measured: 2 KiB for 3 per image)
FILL_ALPHA = 0.45  # opacity of one instance's fill
RGB = tuple[int, int, int]


@dataclass(frozen=True, eq=False)
class Stamp:
    """One instance at the fill scale: ``mask`` (h, w) bool is the crop whose top-left pixel is
    (``x0``, ``y0``) on the canvas; ``edge`` is its outline colour and ``width`` (pixels at the fill
    scale) its thickness."""

    mask: np.ndarray
    x0: int
    y0: int
    color: RGB
    edge: RGB
    width: int = 1


def canvas_size(width: int, height: int) -> tuple[int, int]:
    """(w, h) of the fill canvas of a ``width`` x ``height`` image."""
    return max(1, round(width * FILL_SCALE)), max(1, round(height * FILL_SCALE))


def polygon_crop(polys: Sequence[np.ndarray], width: int, height: int) -> tuple[np.ndarray, int, int] | None:
    """The fill-scale crop (mask, x0, y0) of polygons given in image pixels (N, 2) xy; None if empty."""
    pts = [np.asarray(p, np.float64) * FILL_SCALE for p in polys if len(p) >= 3]
    if not pts:
        return None
    cw, ch = canvas_size(width, height)
    allp = np.concatenate(pts)
    (lx, ly), (hx, hy) = allp.min(0).tolist(), allp.max(0).tolist()
    x0, y0 = max(0, math.floor(lx)), max(0, math.floor(ly))
    x1, y1 = min(cw, math.ceil(hx) + 1), min(ch, math.ceil(hy) + 1)
    if x1 <= x0 or y1 <= y0:
        return None
    m = np.zeros((y1 - y0, x1 - x0), np.uint8)
    cv2.fillPoly(m, [np.round(p - (x0, y0)).astype(np.int32) for p in pts], 1)
    return m.astype(bool), x0, y0


def rle_counts(rle: dict) -> np.ndarray:
    """Run lengths (int64) of an RLE: the list as given, or the compressed string decoded by the
    validator's numpy decoder (``validate.rle_runs``)."""
    counts = rle["counts"]
    if isinstance(counts, list):
        return np.asarray(counts, np.int64)
    return rle_runs(counts)


def rle_crops(rles: Sequence[dict], width: int, height: int) -> list[tuple[np.ndarray, int, int] | None]:
    """``rle_crop`` of each RLE, the compressed strings decoded together (``validate.rle_runs_many``:
    one numpy pass instead of one per mask)."""
    packed = [isinstance(r["counts"], (str, bytes)) for r in rles]
    runs = iter(rle_runs_many([r["counts"] for r, z in zip(rles, packed, strict=True) if z]))
    return [rle_crop(r, width, height, next(runs) if z else None) for r, z in zip(rles, packed, strict=True)]


def rle_crop(
    rle: dict, width: int, height: int, counts: np.ndarray | None = None
) -> tuple[np.ndarray, int, int] | None:
    """The fill-scale crop of a COCO RLE (compressed or not; column-major runs starting with 0s),
    decoded only inside the mask's box; None if the mask is empty. ``counts``: its run lengths, if
    already decoded."""
    h, w = (int(v) for v in rle["size"])
    counts = rle_counts(rle) if counts is None else counts
    ends = np.cumsum(counts)
    starts = ends - counts
    on = np.arange(len(counts)) % 2 == 1
    starts, ends = starts[on & (counts > 0)], ends[on & (counts > 0)]
    if len(starts) == 0:
        return None
    step = round(1 / FILL_SCALE)
    c0, c1 = int(starts[0] // h), int((ends[-1] - 1) // h) + 1  # the columns the mask touches
    if np.any((ends - 1) // h > starts // h):  # a run wraps into the next column: all rows
        r0, r1 = 0, h
    else:
        r0, r1 = int((starts % h).min()), int(((ends - 1) % h).max()) + 1
    c0, r0 = c0 - c0 % step, r0 - r0 % step
    cw, ch = canvas_size(width, height)
    x0, y0 = c0 // step, r0 // step
    ys = np.arange(r0, r1, step)[: ch - y0]
    xs = np.arange(c0, c1, step)[: cw - x0]
    pos = xs[None, :] * h + ys[:, None]  # the fill pixels' positions in the column-major mask
    k = np.searchsorted(ends, pos, side="right")  # the first 1-run ending after each position
    m = (k < len(ends)) & (starts[np.minimum(k, len(ends) - 1)] <= pos)
    return (m, x0, y0) if m.any() else None


def _edge(mask: np.ndarray, width: int) -> np.ndarray:
    """Inner outline of ``mask`` (uint8 0/1), ``width`` pixels thick."""
    k = np.ones((2 * width + 1, 2 * width + 1), np.uint8)
    inner = cv2.erode(mask, k, borderType=cv2.BORDER_CONSTANT, borderValue=0)
    return mask > inner


MAX_COLORS = 13  # fill colours one canvas can mix (a category has at most 8 classes, + grey)
_EDGE = 1 << 15  # keys at and above this are outlines; below: class bits << 2 | coverage count


def paint(width: int, height: int, stamps: Sequence[Stamp]) -> bytes:
    """The PNG of ``stamps`` on a transparent canvas of the image's fill size. A pixel covered by
    instances of classes K, n times, is the mean colour of K at opacity 1 - (1 - FILL_ALPHA)^n (n
    capped at 3); outlines are opaque on top, a later stamp's over an earlier one's."""
    cw, ch = canvas_size(width, height)
    colors: list[RGB] = []
    edges: list[RGB] = []
    bits = np.zeros((ch, cw), np.uint16)
    count = np.zeros((ch, cw), np.uint8)
    edge = np.zeros((ch, cw), np.uint8)
    ux0, uy0, ux1, uy1 = cw, ch, 0, 0
    for s in stamps:
        if s.color not in colors:
            if len(colors) == MAX_COLORS:
                raise ValueError(f"fills.paint mixes at most {MAX_COLORS} fill colours")
            colors.append(s.color)
        if s.edge not in edges:
            edges.append(s.edge)
        m = s.mask[: ch - s.y0, : cw - s.x0].astype(np.uint8)
        h, w = m.shape
        sl = np.s_[s.y0 : s.y0 + h, s.x0 : s.x0 + w]
        ux0, uy0, ux1, uy1 = min(ux0, s.x0), min(uy0, s.y0), max(ux1, s.x0 + w), max(uy1, s.y0 + h)
        b = bits[sl]
        np.bitwise_or(b, m.astype(np.uint16) << colors.index(s.color), out=b)
        c = count[sl]
        np.add(c, m, out=c)
        edge[sl][_edge(m, s.width)] = edges.index(s.edge) + 1
    index = np.zeros((ch, cw), np.uint8)
    keys = np.zeros(1, np.int64)
    if ux1 > ux0 and uy1 > uy0:
        u = np.s_[uy0:uy1, ux0:ux1]
        key = (bits[u] << 2) | np.minimum(count[u], 3)
        e = edge[u]
        key = np.where(e > 0, _EDGE + e.astype(np.uint16), key)
        present = np.zeros(1 << 16, bool)
        present[key] = True
        present[0] = True  # index 0 is the transparent background
        keys = np.flatnonzero(present)
        lut = np.zeros(1 << 16, np.uint16)
        lut[keys] = np.arange(len(keys))
        index = index.astype(np.uint16) if len(keys) > 256 else index
        index[u] = lut.take(key)  # np.take: half the time of lut[key] here
    pal = np.zeros((len(keys), 4), np.float64)
    cols = np.array(colors or [(0, 0, 0)], np.float64)
    for j, k in enumerate(keys.tolist()):
        if k >= _EDGE:
            pal[j] = (*edges[k - _EDGE - 1], 255)
        elif k & 3:
            members = [i for i in range(len(colors)) if (k >> 2) >> i & 1]
            pal[j, :3] = cols[members].mean(0)
            pal[j, 3] = 255 * (1 - (1 - FILL_ALPHA) ** (k & 3))
    return _png(index, np.round(pal).astype(np.uint8))


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def _png(index: np.ndarray, pal: np.ndarray) -> bytes:
    """A palette PNG (8-bit indices, per-entry alpha in tRNS) of ``index`` (h, w) into ``pal`` (K, 4)
    RGBA, deflated with zlib's run-length strategy: the canvas is long runs of one index, and RLE
    is about twice as fast as PIL's default level here for 15% more bytes (measured on 960x540
    fills). Beyond 256 colours: an RGBA PNG through PIL."""
    if len(pal) > 256:
        buf = io.BytesIO()
        Image.fromarray(pal[index], "RGBA").save(buf, "PNG", compress_level=6)
        return buf.getvalue()
    h, w = index.shape
    raw = np.zeros((h, w + 1), np.uint8)  # each scanline: filter byte 0 (none), then the indices
    raw[:, 1:] = index
    z = zlib.compressobj(6, zlib.DEFLATED, 15, 9, zlib.Z_RLE)
    idat = z.compress(raw.tobytes()) + z.flush()
    return b"".join(
        [
            b"\x89PNG\r\n\x1a\n",
            _chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 3, 0, 0, 0)),
            _chunk(b"PLTE", pal[:, :3].tobytes()),
            _chunk(b"tRNS", pal[:, 3].tobytes()),
            _chunk(b"IDAT", idat),
            _chunk(b"IEND", b""),
        ]
    )
