"""What every recording shares: entity paths, the fixed recording id, annotation contexts, the
image and instance loggers, and the atomic save."""

from __future__ import annotations

import hashlib
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from ..dataset import ImageRecord, Instance, SplitData
from ..io import atomic_path
from ..taxonomy import CATEGORIES, CLASSES, COLORS, Category, Split

APP_ID = "momaviz"
TIMELINE = "image"
IMAGE = "image"
INFO = "info"
TABLES = "tables"
FINDINGS = "findings"
PR_ROOT = "pr"
FN_COLOR = (255, 40, 40)
FP_COLOR = (255, 160, 0)
PROBLEM_COLOR = (255, 0, 255)  # an annotation with a ``check`` finding (no class colour is magenta)


def class_name(category: Category, class_id: int) -> str:
    """The class's name, or what it is when the id is not in the taxonomy (a dataset with defects)."""
    names = CLASSES[category]
    return names[class_id] if 0 <= class_id < len(names) else f"unknown class id {class_id + 1}"


def gt_path(c: Category) -> str:
    return f"{c.value}/gt"


def pred_path(c: Category) -> str:
    return f"{c.value}/pred"


def pr_path(iou_type: str, c: Category, split: Split) -> str:
    return f"{PR_ROOT}/{iou_type}/{c.value}/{split.value}"


def new_recording(kind: str, key: str) -> rr.RecordingStream:
    """A recording with a fixed id derived from ``key`` and no wall-clock or tick timelines."""
    rid = hashlib.sha256(f"{kind}:{key}".encode()).hexdigest()[:32]
    rec = rr.RecordingStream(APP_ID, recording_id=rid, send_properties=False)
    rec.set_log_time_enabled(False)
    rec.set_log_tick_enabled(False)
    return rec


def annotation_context(c: Category) -> rr.AnnotationContext:
    return rr.AnnotationContext(
        [
            rr.ClassDescription(info=rr.AnnotationInfo(id=i + 1, label=name, color=COLORS[c][i]))
            for i, name in enumerate(CLASSES[c])
        ]
    )


def log_contexts(rec: rr.RecordingStream, roots: Iterable[str] = ()) -> None:
    """One static annotation context per category root (and per extra root + category)."""
    for c in CATEGORIES:
        rec.log(c.value, annotation_context(c), static=True)
        for r in roots:
            rec.log(f"{r}/{c.value}", annotation_context(c), static=True)


def _strips(polys: Iterable[np.ndarray]) -> list[np.ndarray]:
    return [np.vstack([p, p[:1]]).astype(np.float32) for p in polys if len(p) >= 2]


def log_instances(
    rec: rr.RecordingStream,
    path: str,
    category: Category,
    instances: Sequence[Instance],
    labels: Sequence[str] | None = None,
    colors: Sequence[tuple[int, int, int]] | None = None,
) -> None:
    """Outlines and boxes of ``category`` instances at ``path`` (logs empty batches when there are none);
    boxes are labelled with ``labels``, or with the class names (shown on hover)."""
    strips, sids, scol = [], [], []
    for j, inst in enumerate(instances):
        for s in _strips(inst.polygons):
            strips.append(s)
            sids.append(inst.class_id + 1)
            if colors is not None:
                scol.append(colors[j])
    rec.log(
        f"{path}/outlines",
        rr.LineStrips2D(strips, class_ids=sids, colors=scol or None, radii=rr.Radius.ui_points(1.5)),
    )
    boxes = np.array([i.bbox_xyxy for i in instances], np.float32).reshape(-1, 4)
    rec.log(
        f"{path}/boxes",
        rr.Boxes2D(
            array=boxes,
            array_format=rr.Box2DFormat.XYXY,
            class_ids=[i.class_id + 1 for i in instances],
            labels=list(labels)
            if labels is not None
            else [class_name(category, i.class_id) for i in instances],
            colors=list(colors) if colors is not None else None,
            show_labels=labels is not None,
        ),
    )


def log_image(
    rec: rr.RecordingStream, frame: int, split: Split, data: SplitData, img: ImageRecord, extra_md: str = ""
) -> None:
    """The image (JPEG bytes as they are, no re-encode) and its info document at ``frame``."""
    rec.set_time(TIMELINE, sequence=frame)
    path = data.image_path(img)
    contents = path.read_bytes() if path.is_file() else b""
    if contents:
        rec.log(IMAGE, rr.EncodedImage(contents=contents, media_type="image/jpeg"))
    counts = " | ".join(f"{c.value}: {len(img.of(c))}" for c in CATEGORIES)
    md = f"**{split.display}** `{img.file_name}` (id {img.id}, {img.width}x{img.height})\n\n{counts}\n{extra_md}"
    rec.log(INFO, rr.TextDocument(md, media_type=rr.MediaType.MARKDOWN))


_PANELS = (
    rrb.BlueprintPanel(state="collapsed"),
    rrb.SelectionPanel(state="collapsed"),
    rrb.TimePanel(state="collapsed"),
)


def _save(
    path: Path, rec: rr.RecordingStream, bp: rrb.Blueprint, fill: Callable[[rr.RecordingStream], None]
) -> None:
    """Write the recording to a temporary file and rename it into place when complete."""
    with atomic_path(path) as tmp:
        rec.save(str(tmp), default_blueprint=bp)
        fill(rec)
        rec.flush()
        rec.disconnect()
