"""Translucent mask fills as one small PNG per image, category and side (ground truth or predictions).

Rerun (0.41 to 0.46) draws no filled polygons, and a ``SegmentationImage`` holds one class per pixel (task
regions overlap on purpose; predictions overlap), so each instance is painted into an RGBA canvas
at ``FILL_SCALE`` of the image's resolution: its fill translucent (where instances overlap the
pixel is darker and mixes their class colours) and its outline opaque on top (two instances of one
class stay apart). The canvas has few distinct colours, so it is stored as a palette PNG with
per-entry alpha (about 0.6 KiB at 240x135) and scaled back up in the viewer by a static
``Transform3D`` on its entity.

Computation only (no Rerun): the recordings describe what to paint (``Fill``), this module paints
it (``painters.render_stream``: in line, or in worker processes for long recordings) and they log the bytes.
"""

from __future__ import annotations

import functools
import io
import struct
import zlib
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from ..data.rle import rle_runs, rle_runs_flat

FILL_SCALE = 0.5  # a large image's fills are painted at half its resolution (measured: 2 KiB for 3 per image)


SMALL_IMAGE = 640 * 480  # pixels up to which an image's fills are painted at its own resolution: at


# half of it a 480x270 image's outlines are 2-pixel steps that poke outside their own boxes (seen)
FILL_ALPHA = 0.25  # opacity of one instance's fill: the picture stays the same photo under it. The


# mean colour change of a filled pixel (``colour_change``) on the mini Test-I set's ground truth is
# 23 of 255 a channel at 0.25 (39 at the former 0.45, where a yellow hammer looked brown); the tests
# bound it (``FILL_CHANGE_BOUND``)
FILL_CHANGE_BOUND = 30.0  # most mean change (0-255, a channel) of a filled pixel an image's fills may make


RGB = tuple[int, int, int]


Shape = tuple[np.ndarray, ...] | dict


"""An instance's mask as drawn: its polygons ((N, 2) float xy in image pixels), or a COCO RLE in
pycocotools' form (``detections.rle_for_pycocotools``)."""


Crop = tuple[np.ndarray, int, int]


"""A mask at the fill scale: (mask (h, w) bool, x0, y0), its top-left pixel on the canvas."""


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


def scale_for(width: int, height: int) -> float:
    """The fill scale of a ``width`` x ``height`` image: 1 up to ``SMALL_IMAGE`` pixels (outlines at
    the image's resolution), else ``FILL_SCALE``."""
    return 1.0 if width * height <= SMALL_IMAGE else FILL_SCALE


def canvas_size(width: int, height: int, scale: float = FILL_SCALE) -> tuple[int, int]:
    """(w, h) of the fill canvas of a ``width`` x ``height`` image at ``scale`` (1 or 1/k)."""
    return max(1, round(width * scale)), max(1, round(height * scale))


def polygon_crops(
    shapes: Sequence[Sequence[np.ndarray]], width: int, height: int, scale: float = FILL_SCALE
) -> list[Crop | None]:
    """The fill-scale crop (mask, x0, y0) of each shape's polygons, given in image pixels as (N, 2)
    xy (polygons of fewer than 3 points are ignored); None for a shape with nothing on the canvas.
    The points of all shapes are scaled, bounded and rounded together (per-shape numpy calls were
    most of the cost, measured); OpenCV fills each crop."""
    out: list[Crop | None] = [None] * len(shapes)
    polys, owner = [], []
    for i, shape in enumerate(shapes):
        for p in shape:
            if len(p) >= 3:
                polys.append(p)
                owner.append(i)
    if not polys:
        return out
    lens = np.array([len(p) for p in polys], np.int64)
    pts = np.concatenate(polys).astype(np.float64, copy=False) * scale
    starts = np.cumsum(lens) - lens
    own = np.array(owner, np.int64)
    first = np.flatnonzero(np.r_[True, own[1:] != own[:-1]])  # each shape's first polygon
    at = starts[first]  # its first point
    lo, hi = np.minimum.reduceat(pts, at), np.maximum.reduceat(pts, at)
    cw, ch = canvas_size(width, height, scale)
    x0 = np.maximum(0, np.floor(lo[:, 0])).astype(np.int64)
    y0 = np.maximum(0, np.floor(lo[:, 1])).astype(np.int64)
    x1 = np.minimum(cw, np.ceil(hi[:, 0]) + 1).astype(np.int64)
    y1 = np.minimum(ch, np.ceil(hi[:, 1]) + 1).astype(np.int64)
    shape_of_point = np.repeat(np.arange(len(first)), np.diff(np.r_[at, len(pts)]))
    local = np.rint(pts - np.stack([x0, y0], 1)[shape_of_point]).astype(np.int32)
    ends = np.r_[first[1:], len(polys)]
    for j, i in enumerate(own[first].tolist()):
        if x1[j] <= x0[j] or y1[j] <= y0[j]:
            continue
        m = np.zeros((int(y1[j] - y0[j]), int(x1[j] - x0[j])), np.uint8)
        cv2.fillPoly(m, [local[starts[k] : starts[k] + lens[k]] for k in range(first[j], ends[j])], 1)
        out[i] = (m.view(bool), int(x0[j]), int(y0[j]))
    return out


def polygon_crop(
    polys: Sequence[np.ndarray], width: int, height: int, scale: float = FILL_SCALE
) -> Crop | None:
    """``polygon_crops`` of one shape."""
    return polygon_crops([polys], width, height, scale)[0]


def rle_counts(rle: dict) -> np.ndarray:
    """Run lengths (int64) of an RLE: the list as given, or the compressed string decoded by the
    numpy decoder the validator uses too (``rle.rle_runs``)."""
    counts = rle["counts"]
    if isinstance(counts, list):
        return np.asarray(counts, np.int64)
    return rle_runs(counts)


def _flat_runs(rles: Sequence[dict]) -> tuple[np.ndarray, np.ndarray]:
    """Every mask's run lengths laid end to end (int64) and each mask's number of runs."""
    packed = [isinstance(r["counts"], (str, bytes)) for r in rles]
    cat, lens = rle_runs_flat([r["counts"] for r, z in zip(rles, packed, strict=True) if z])
    if not all(packed):  # run lists given as such: spliced in among the decoded strings
        decoded = iter(np.split(cat, np.cumsum(lens)[:-1]))
        runs = [
            next(decoded) if z else np.asarray(r["counts"], np.int64)
            for r, z in zip(rles, packed, strict=True)
        ]
        cat, lens = np.concatenate(runs), np.array([len(c) for c in runs], np.int64)
    return cat, lens


def _one_runs(cat: np.ndarray, lens: np.ndarray, hs: np.ndarray) -> tuple[np.ndarray, ...]:
    """The non-empty 1-runs of the flat runs: their mask, first and last column, first row (in
    the first column) and last row (in the last), each (R,) int64, column-major as COCO's."""
    gend = np.cumsum(cat)  # run ends, every mask's positions after the previous mask's
    first = np.cumsum(lens) - lens
    offset = np.where(first > 0, gend[np.maximum(first - 1, 0)], 0)
    local = np.arange(len(cat)) - np.repeat(first, lens)
    on = (local & 1 == 1) & (cat > 0)
    ends, owner = gend[on], np.repeat(np.arange(len(lens)), lens)[on]
    starts = ends - cat[on]
    h = hs[owner]
    ls, le = starts - offset[owner], ends - 1 - offset[owner]  # first and last pixel, in the mask
    cs, ce = ls // h, le // h
    return owner, cs, ce, ls - cs * h, le - ce * h


def rle_crops(rles: Sequence[dict], width: int, height: int, scale: float = FILL_SCALE) -> list[Crop | None]:
    """The fill-scale crop of each COCO RLE (compressed or not; column-major runs starting with 0s)
    of a ``width`` x ``height`` image, decoded only at the fill pixels inside the mask's box; None
    for an empty mask. All masks are decoded together (the per-mask numpy calls were the cost,
    measured): their runs laid end to end, each run marking the fill rows it covers in its column."""
    if not rles:
        return []
    cat, lens = _flat_runs(rles)
    hs = np.array([int(r["size"][0]) for r in rles], np.int64)
    step = round(1 / scale)
    cw, ch = canvas_size(width, height, scale)
    owner, cs, ce, rs, re = _one_runs(cat, lens, hs)
    n = len(rles)
    lo = np.searchsorted(owner, np.arange(n))
    hi = np.searchsorted(owner, np.arange(n), side="right")
    has = hi > lo
    out: list[Crop | None] = [None] * n
    if not has.any():
        return out
    seg = lo[has]
    # each mask's box at full resolution: columns [c0, c1), rows [r0, r1) (all rows if a run wraps)
    c0, c1, r0, r1 = (np.zeros(n, np.int64) for _ in range(4))
    c0[has], c1[has] = cs[seg], ce[hi[has] - 1] + 1
    wraps = np.logical_or.reduceat(ce > cs, seg)
    r0[has] = np.where(wraps, 0, np.minimum.reduceat(rs, seg))
    r1[has] = np.where(wraps, hs[has], np.maximum.reduceat(re, seg) + 1)
    c0, r0 = c0 - c0 % step, r0 - r0 % step  # on the fill grid
    x0, y0 = c0 // step, r0 // step
    nx = np.clip(np.minimum(-((c0 - c1) // step), cw - x0), 0, None) * has
    ny = np.clip(np.minimum(-((r0 - r1) // step), ch - y0), 0, None) * has
    # every run as pieces of one column each (a run that wraps: one piece per column it touches)
    npiece = ce - cs + 1
    if (npiece == 1).all():
        o, col, a, b = owner, cs, rs, re
    else:
        rid = np.repeat(np.arange(len(cs)), npiece)
        col = cs[rid] + np.arange(len(rid)) - np.repeat(np.cumsum(npiece) - npiece, npiece)
        o = owner[rid]
        a = np.where(col == cs[rid], rs[rid], 0)
        b = np.where(col == ce[rid], re[rid], hs[o] - 1)
    # a piece marks fill rows [t0, t1] of fill column x; the crops are laid out column by column,
    # each column with one spare row, and the marks summed down the columns
    x = (col - c0[o]) // step
    t0 = np.maximum(-((r0[o] - a) // step), 0)
    t1 = np.minimum((b - r0[o]) // step, ny[o] - 1)
    keep = ((col - c0[o]) % step == 0) & (x < nx[o]) & (t0 <= t1)
    size = nx * (ny + 1)
    base = np.cumsum(size) - size
    at = (base[o] + x * (ny[o] + 1))[keep]
    total = int(size.sum())
    marks = np.bincount(at + t0[keep], minlength=total + 1)[: total + 1].astype(np.int32)
    marks -= np.bincount(at + t1[keep] + 1, minlength=total + 1)[: total + 1].astype(np.int32)
    inside = np.cumsum(marks[:total], dtype=np.int32) > 0
    for i in np.flatnonzero(has).tolist():
        m = inside[base[i] : base[i] + size[i]].reshape(int(nx[i]), int(ny[i]) + 1)[:, :-1].T
        if m.any():
            out[i] = (m, int(x0[i]), int(y0[i]))
    return out


def rle_crop(rle: dict, width: int, height: int, scale: float = FILL_SCALE) -> Crop | None:
    """``rle_crops`` of one RLE."""
    return rle_crops([rle], width, height, scale)[0]


def _edge(mask: np.ndarray, width: int) -> np.ndarray:
    """Inner outline of ``mask`` (bool), ``width`` pixels thick, as a bool array."""
    m = mask.view(np.uint8)
    inner = cv2.erode(m, _kernel(width), borderType=cv2.BORDER_CONSTANT, borderValue=0)
    return cv2.subtract(m, inner).view(bool)


@functools.cache
def _kernel(width: int) -> np.ndarray:
    return np.ones((2 * width + 1, 2 * width + 1), np.uint8)


MAX_COLORS = 13  # fill colours one canvas can mix (a category has at most 8 classes, + grey)


_BYTE_COLORS = 6  # up to this many fill colours, a pixel's key (class bits << 2 | coverage) is a byte


def paint(width: int, height: int, stamps: Sequence[Stamp], scale: float = FILL_SCALE) -> bytes:
    """The PNG of ``stamps`` on a transparent canvas of the image's fill size. A pixel covered by
    instances of classes K, n times, is the mean colour of K at opacity 1 - (1 - FILL_ALPHA)^n (n
    capped at 3); outlines are opaque on top, a later stamp's over an earlier one's.

    Each pixel gets a key (its classes as bits, then its coverage); the palette is the keys present
    (index 0: the empty key, transparent), then the outline colours. With at most ``_BYTE_COLORS``
    classes the key is a byte and OpenCV's histogram and table lookup do the indexing."""
    cw, ch = canvas_size(width, height, scale)
    colors: list[RGB] = list(dict.fromkeys(s.color for s in stamps))
    if len(colors) > MAX_COLORS:
        raise ValueError(f"fills.paint mixes at most {MAX_COLORS} fill colours")
    edges: list[RGB] = list(dict.fromkeys(s.edge for s in stamps))
    small = len(colors) <= _BYTE_COLORS
    dt = np.uint8 if small else np.uint16
    bit = {c: dt(1 << i) for i, c in enumerate(colors)}
    key = np.zeros((ch, cw), dt)
    count = np.zeros((ch, cw), np.uint8)
    placed = []
    ux0, uy0, ux1, uy1 = cw, ch, 0, 0
    for s in stamps:
        m = np.ascontiguousarray(s.mask[: ch - s.y0, : cw - s.x0], bool)
        h, w = m.shape
        sl = np.s_[s.y0 : s.y0 + h, s.x0 : s.x0 + w]
        ux0, uy0, ux1, uy1 = min(ux0, s.x0), min(uy0, s.y0), max(ux1, s.x0 + w), max(uy1, s.y0 + h)
        m8 = m.view(np.uint8)
        k = key[sl]
        k |= m8 * bit[s.color]  # (faster than ``where=m``: measured)
        c = count[sl]
        c += m8
        placed.append((sl, m, edges.index(s.edge), s.width))
    index = np.zeros((ch, cw), np.uint8)
    keys = np.zeros(1, np.int64)  # the fill keys present, 0 first
    if ux1 > ux0 and uy1 > uy0:  # within the stamps' bounding box
        u = np.s_[uy0:uy1, ux0:ux1]
        keys, index = _indexed((key[u] << 2) | cv2.min(count[u], 3), small, len(edges), index, u)
        for sl, m, e, w in placed:  # outlines on top of every fill, in stamp order
            np.copyto(index[sl], len(keys) + e, where=_edge(m, w))
    return _png(index, _palette(keys, colors, edges))


def _indexed(
    ku: np.ndarray, small: bool, n_edges: int, index: np.ndarray, u: tuple
) -> tuple[np.ndarray, np.ndarray]:
    """The fill keys present in ``ku`` (0 first) and ``index`` with ``ku``'s palette index at ``u``
    (uint16 where the palette outgrows a byte)."""
    if small:
        hist = cv2.calcHist([ku], [0], None, [256], [0, 256]).ravel()
        hist[0] = 1  # index 0 is the transparent background
        keys = np.flatnonzero(hist)
        lut8 = np.zeros(256, np.uint8)
        lut8[keys] = np.arange(len(keys))
        index[u] = cv2.LUT(ku, lut8)
        return keys, index
    present = np.zeros(1 << 16, bool)
    present[ku] = True
    present[0] = True
    keys = np.flatnonzero(present)
    lut = np.zeros(1 << 16, np.uint16)
    lut[keys] = np.arange(len(keys))
    index = index.astype(np.uint16) if len(keys) + n_edges > 256 else index
    index[u] = lut.take(ku)  # np.take: half the time of lut[key] here
    return keys, index


def _palette(keys: np.ndarray, colors: list[RGB], edges: list[RGB]) -> np.ndarray:
    """RGBA (P, 4) uint8: each fill key's colour (the mean of its classes' colours, at the opacity
    of its coverage), then the outline colours, opaque."""
    pal = np.zeros((len(keys) + len(edges), 4), np.float64)
    if len(keys) > 1:
        fk = keys[1:]
        member = ((fk[:, None] >> 2) >> np.arange(len(colors))) & 1
        pal[1 : len(keys), :3] = member @ np.array(colors, np.float64) / member.sum(1, keepdims=True)
        pal[1 : len(keys), 3] = 255 * (1 - (1 - FILL_ALPHA) ** (fk & 3))
    if edges:
        pal[len(keys) :, :3] = edges
        pal[len(keys) :, 3] = 255
    return np.round(pal).astype(np.uint8)


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


SMALL_CANVAS = 1 << 16  # fill pixels up to which a canvas is deflated in full rather than by runs


_SMALL_DEFLATE = (7, zlib.DEFLATED, 11, 6)  # level, method, window bits (2 KiB), memory level


def _png(index: np.ndarray, pal: np.ndarray) -> bytes:
    """A palette PNG (per-entry alpha in tRNS) of ``index`` (h, w) into ``pal`` (K, 4) RGBA.

    A large canvas: 4-bit indices up to 16 entries (two pixels a byte, half the bytes to deflate),
    deflated with zlib's run-length strategy (long runs of one index: twice as fast as the default
    for 15% more bytes, measured on 960x540 fills). A small one (``SMALL_CANVAS``, e.g. the mini
    preset's 240x135), where the bytes weigh more against small JPEGs: 8-bit indices at zlib's
    level 7 with a 2 KiB window (``_SMALL_DEFLATE``; nearer matches take fewer bits), measured on
    the mini set's 120 ``view`` fills: 6% under 4-bit at level 6 with the full window, for 0.22 ms
    a canvas instead of 0.16 (level 9 with the full window: 8% under, for 1.4 ms; PNG's row
    filters only added bytes). Beyond 256 colours: an RGBA PNG through PIL."""
    if len(pal) > 256:
        from PIL import Image  # only here: the painting processes start without it

        buf = io.BytesIO()
        Image.fromarray(pal[index], "RGBA").save(buf, "PNG", compress_level=6)
        return buf.getvalue()
    h, w = index.shape
    small = h * w <= SMALL_CANVAS
    depth = 4 if len(pal) <= 16 and not small else 8
    if depth == 4:
        pairs = np.zeros((h, w + w % 2), np.uint8)
        pairs[:, :w] = index
        v = pairs.view("<u2")  # (even pixel, odd pixel) -> even | odd << 8
        index = ((v << 4) | (v >> 8)).astype(np.uint8)  # even in the high nibble
    raw = np.zeros((h, index.shape[1] + 1), np.uint8)  # each scanline: filter byte 0 (none), then the indices
    raw[:, 1:] = index
    z = zlib.compressobj(*_SMALL_DEFLATE) if small else zlib.compressobj(6, zlib.DEFLATED, 15, 9, zlib.Z_RLE)
    idat = z.compress(raw.tobytes()) + z.flush()
    return b"".join(
        [
            b"\x89PNG\r\n\x1a\n",
            _chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, depth, 3, 0, 0, 0)),
            _chunk(b"PLTE", pal[:, :3].tobytes()),
            _chunk(b"tRNS", pal[:, 3].tobytes()),
            _chunk(b"IDAT", idat),
            _chunk(b"IEND", b""),
        ]
    )


@dataclass(frozen=True, eq=False)
class Fill:
    """What one layer's fill PNG shows: ``items`` are (shape, fill colour, outline colour, outline
    width in fill pixels) of each instance, painted in order on a ``width`` x ``height`` image's canvas
    at ``scale`` of its resolution (``scale_for``). Plain data: it crosses to the painting processes
    (``painters.render_stream``) by pickle."""

    width: int
    height: int
    items: tuple[tuple[Shape, RGB, RGB, int], ...]
    scale: float = FILL_SCALE


def crops(shapes: Sequence[Shape], width: int, height: int, scale: float = FILL_SCALE) -> list[Crop | None]:
    """The fill-scale crop of each shape (``polygon_crops`` / ``rle_crops``: each kind in one pass)."""
    rles = iter(rle_crops([s for s in shapes if isinstance(s, dict)], width, height, scale))
    polys = iter(polygon_crops([s for s in shapes if not isinstance(s, dict)], width, height, scale))
    return [next(rles) if isinstance(s, dict) else next(polys) for s in shapes]


def render(fill: Fill | None, cropped: Sequence[Crop | None] | None = None) -> bytes | None:
    """The PNG of ``fill`` (``paint``), or None when nothing in it has pixels (or no fill).
    ``cropped``: its shapes' crops, if already made."""
    if fill is None:
        return None
    cs = (
        crops([it[0] for it in fill.items], fill.width, fill.height, fill.scale)
        if cropped is None
        else cropped
    )
    stamps = [
        Stamp(*c, color=col, edge=e, width=w) for c, (_, col, e, w) in zip(cs, fill.items, strict=True) if c
    ]
    return paint(fill.width, fill.height, stamps, fill.scale) if stamps else None


def render_all(fills: Sequence[Fill | None]) -> list[bytes | None]:
    """``render`` of each (one image's layers: the unit of work of a painting process); the shapes
    of fills of one size are cropped together (one RLE decode for all the image's masks)."""
    given = [f for f in fills if f is not None]
    if len({(f.width, f.height, f.scale) for f in given}) != 1:
        return [render(f) for f in fills]
    g = given[0]
    cs = iter(crops([it[0] for f in given for it in f.items], g.width, g.height, g.scale))
    return [None if f is None else render(f, [next(cs) for _ in f.items]) for f in fills]


def colour_change(image: np.ndarray, png: bytes) -> float:
    """How much a fill changes the picture: the mean absolute change (0-255, averaged over the
    channels) of the pixels of ``image`` ((H, W, 3) uint8 RGB) its fill ``png`` covers translucently
    (outlines, opaque, left out), the PNG scaled up to the image as the viewer does (nearest); 0.0
    when it covers none."""
    from PIL import Image  # only here: the painting processes start without it

    h, w = image.shape[:2]
    f = np.asarray(Image.open(io.BytesIO(png)).convert("RGBA").resize((w, h), Image.NEAREST), np.float64)
    a = f[..., 3:] / 255
    sel = (f[..., 3] > 0) & (f[..., 3] < 255)
    if not sel.any():
        return 0.0
    im = image.astype(np.float64)
    return float(np.abs((f[..., :3] - im) * a)[sel].mean())
