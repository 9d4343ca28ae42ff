"""The per-image rows of a recording (``Frames``: sent column-wise) and the loop that paints and logs them."""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import numpy as np
import rerun as rr

from ..data import upright
from ..data.dataset import ImageRecord, SplitData
from . import painters
from .layout import Boxes, Layer
from .style import FILL_ROOT, IMAGE, INFO, TIMELINE, fill_path

FRAME_BATCH = 64  # images per column-wise send: one chunk per entity and batch
IMAGE_DRAW_ORDER = -20.0  # under encoded images' default (-10): one column on /image, not on every fill
DETAIL = "detail"  # a box's text shown when it is selected, not drawn (an AnyValues component)


class Frames:
    """The per-image rows of a recording, buffered and sent column-wise (``send_columns``) every
    ``FRAME_BATCH`` images: a chunk per entity and batch instead of an archetype per row.

    The viewer reads each component at its latest time, so once an entity has had a component
    (colours, labels, details), every later row states it (an empty list where it has none):
    a row without would show the previous image's. A component no row has had yet is not sent at
    all (every one costs a column in each chunk and in the file's schema), but ``show_labels``
    always is: off on a row without labels, else the viewer would label the boxes with their
    class names. A row with no image or no fill is a ``Clear`` (nothing lingers either). Encoded
    images go without a media type: the viewer reads it from the bytes (JPEG, PNG)."""

    def __init__(
        self,
        rec: rr.RecordingStream,
        after_batch: Callable[[int], object] | None = None,
        timeline: str = TIMELINE,
        prefix: str = "",
    ) -> None:
        self.rec = rec
        self.timeline, self.prefix = timeline, prefix  # another timeline; entities under prefix/
        self.after_batch = after_batch  # told the images of each batch once it is sent
        self._blobs: dict[str, list[tuple[int, bytes | None, float | None]]] = {}
        self._texts: dict[str, list[tuple[int, str]]] = {}
        self._boxes: dict[str, list[tuple[int, Boxes]]] = {}
        self._scales: list[tuple[int, float]] = []
        self._had: set[tuple[str, str]] = set()  # (entity, optional component) sent so far
        self._pending = 0

    def blob(self, frame: int, path: str, blob: bytes | None, draw_order: float | None = None) -> None:
        """An encoded image (JPEG, PNG) at ``frame``; None or empty: a ``Clear``."""
        self._blobs.setdefault(path, []).append((frame, blob or None, draw_order))

    def text(self, frame: int, path: str, md: str) -> None:
        """A markdown document at ``frame``."""
        self._texts.setdefault(path, []).append((frame, md))

    def image(self, frame: int, contents: bytes | None, info_md: str) -> None:
        """The image as its file's bytes (no re-encode), drawn under everything (``IMAGE_DRAW_ORDER``:
        the fills, encoded images too, keep the default order above it, the boxes theirs above
        those), and its info panel."""
        self.blob(frame, IMAGE, contents, IMAGE_DRAW_ORDER)
        self.text(frame, INFO, info_md)

    def fill_scale(self, frame: int, scale: float) -> None:
        """The scale of ``frame``'s fill canvases (``fills.scale_for`` of its image): ``/fill``'s
        transform at that frame scales them back to image pixels."""
        self._scales.append((frame, scale))

    def layer(self, frame: int, layer: Layer, png: bytes | None) -> None:
        """A layer's fill (``png``, painted from ``layer.fill``) and boxes at ``frame``."""
        self.blob(frame, fill_path(layer.path), png)
        b = layer.boxes
        self._boxes.setdefault(b.path, []).append((frame, b))

    def next_frame(self) -> None:
        self._pending += 1
        if self._pending >= FRAME_BATCH:
            self.flush()

    def _send(self, path: str, frames: Sequence[int], columns: Iterable[rr.ComponentColumn]) -> None:
        self.rec.send_columns(
            self.prefix + path, indexes=[rr.TimeColumn(self.timeline, sequence=frames)], columns=columns
        )

    def _has(self, path: str, part: str, rows: Sequence[object | None]) -> bool:
        """Whether ``path`` sends its optional ``part`` in this batch: some row has it, or an earlier
        batch sent it."""
        if any(r is not None for r in rows):
            self._had.add((path, part))
        return (path, part) in self._had

    def flush(self) -> None:
        """Send every buffered row."""
        if self._scales:
            cols = rr.Transform3D.columns(scale=[(1 / k, 1 / k, 1.0) for _, k in self._scales])
            self._send(FILL_ROOT, [f for f, _ in self._scales], cols)
        for path, rows in self._blobs.items():
            full = [r for r in rows if r[1] is not None]
            if full:
                orders = [r[2] for r in full]
                cols = rr.EncodedImage.columns(
                    blob=[r[1] for r in full], draw_order=orders if None not in orders else None
                )
                self._send(path, [r[0] for r in full], cols)
            empty = [r[0] for r in rows if r[1] is None]
            if empty:
                self._send(path, empty, rr.Clear.columns(is_recursive=[False] * len(empty)))
        for path, trows in self._texts.items():
            cols = rr.TextDocument.columns(
                text=[t for _, t in trows], media_type=[rr.MediaType.MARKDOWN] * len(trows)
            )
            self._send(path, [f for f, _ in trows], cols)
        for path, brows in self._boxes.items():
            bs = [b for _, b in brows]
            n = [len(b.xyxy) for b in bs]
            xyxy = np.concatenate([b.xyxy for b in bs])
            cols = list(
                rr.Boxes2D.columns(
                    centers=(xyxy[:, :2] + xyxy[:, 2:]) / 2,
                    half_sizes=(xyxy[:, 2:] - xyxy[:, :2]) / 2,
                    class_ids=np.concatenate([b.class_ids for b in bs]),
                    radii=rr.Radius.ui_points(np.concatenate([b.radii for b in bs])),
                ).partition(n)
            )
            if self._has(path, "colors", [b.colors for b in bs]):
                colors = [b.colors for b in bs if b.colors is not None]
                cols += rr.Boxes2D.columns(
                    colors=np.concatenate(colors) if colors else np.zeros((0, 3), np.uint8)
                ).partition(_lengths(n, [b.colors for b in bs]))
            # always said: without it the viewer shows the class names of up to 30 boxes (its fallback)
            cols += rr.Boxes2D.columns(show_labels=np.array([b.labels is not None for b in bs]))
            if self._has(path, "labels", [b.labels for b in bs]):
                cols += rr.Boxes2D.columns(labels=[t for b in bs for t in b.labels or []]).partition(
                    _lengths(n, [b.labels for b in bs])
                )
            if self._has(path, DETAIL, [b.details for b in bs]):
                cols += rr.AnyValues.columns(**{DETAIL: [t for b in bs for t in b.details or []]}).partition(
                    _lengths(n, [b.details for b in bs])
                )
            self._send(path, [f for f, _ in brows], cols)
            self._moved(bs[0].label_path, [f for f, _ in brows], [b.moved for b in bs])
        self._blobs, self._texts, self._boxes, self._scales = {}, {}, {}, []
        sent, self._pending = self._pending, 0
        if self.after_batch is not None:
            self.after_batch(sent)

    def _moved(self, path: str, frames: Sequence[int], rows: Sequence[tuple]) -> None:
        """The labels drawn above (or inside) their boxes (``Boxes.moved``) as text at invisible
        points, once the entity has had any (a row with none then says so: an empty list)."""
        if not self._has(path, "points", [r or None for r in rows]):
            return
        n = [len(r) for r in rows]
        flat = [m for r in rows for m in r]
        cols = list(
            rr.Points2D.columns(
                positions=np.array([xy for _, xy, _ in flat], np.float32).reshape(-1, 2),
                labels=[t for t, _, _ in flat],
                colors=np.array([c for _, _, c in flat], np.uint8).reshape(-1, 3),
                radii=np.full(len(flat), 0.01, np.float32),  # the point itself: not seen
            ).partition(n)
        )
        cols += rr.Points2D.columns(show_labels=np.ones(len(rows), bool))
        self._send(path, frames, cols)


def _lengths(n: Sequence[int], parts: Sequence[object | None]) -> list[int]:
    """Each row's count of an optional per-instance component: its boxes where it has it, else 0."""
    return [k if p is not None else 0 for k, p in zip(n, parts, strict=True)]


@dataclass(frozen=True, eq=False)
class Frame:
    """One image as a recording logs it: the file's bytes (JPEG or PNG), the info panel's markdown
    and the layers."""

    contents: bytes | None
    info_md: str
    layers: Sequence[Layer]


def log_frames(
    frames: Frames,
    items: Iterable[Frame],
    workers: int = 0,
    progress: Callable[[int], object] | None = None,
    opens_on_first: int | None = None,
) -> int:
    """Log ``items`` at frames 0, 1, ... with their layers' fills painted (``painters.render_stream``:
    in ``workers`` processes, or in line for 0); returns the images logged.

    The viewer opens a recording on the last frame of its timeline. With ``opens_on_first`` (the
    number of items) they are logged the other way round, the first item at the last frame: the
    image an order puts first (the most errors) is the one the viewer opens on, and stepping back
    through the timeline reads the order on from there."""
    n = 0
    for fr, pngs in painters.render_stream(((f, [la.fill for la in f.layers]) for f in items), workers):
        at = n if opens_on_first is None else opens_on_first - 1 - n
        frames.image(at, fr.contents, fr.info_md)
        scale = next((la.fill.scale for la in fr.layers if la.fill is not None), None)
        if scale is not None:  # (a frame without fills has nothing to scale)
            frames.fill_scale(at, scale)
        for layer, png in zip(fr.layers, pngs, strict=True):
            frames.layer(at, layer, png)
        frames.next_frame()
        n += 1
        if progress:
            progress(1)
    return n


def read_image(data: SplitData, img: ImageRecord) -> bytes:
    """The image file's bytes as the viewer is to show them, upright (``upright.display_bytes``);
    empty when it is missing (a dataset with defects)."""
    path = data.image_path(img)
    return upright.display_bytes(path.read_bytes(), path) if path.is_file() else b""
