"""The label formats beside COCO: YOLO-seg TXT (a split's ``labels/<category>/<stem>.txt``) and
LabelMe JSON (the thesis's foreground format), read and written; and a split's annotations written
in every format at once."""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

import numpy as np

from ..errors import DatasetError
from ..io import read_json, write_json_atomic
from .dataset import ImageRecord, Instance, annotation_path, round_coord, split_dir, to_coco
from .geometry import merge_polygons
from .taxonomy import CATEGORIES, CLASSES, Category, Split


def yolo_lines(rec: ImageRecord, category: Category) -> list[str]:
    """YOLO-seg lines of one image: ``class x1 y1 ... xn yn`` normalised to [0, 1], one per instance.

    An instance made of several polygons (split by occlusion) is written as one ring joined by
    zero-width bridges, so each line is still one instance. Crowd/RLE instances are skipped.
    """
    lines = []
    for inst in rec.of(category):
        if not inst.polygons:
            continue
        ring = merge_polygons(inst.polygons) if len(inst.polygons) > 1 else inst.polygons[0]
        norm = ring / np.array([rec.width, rec.height], dtype=np.float64)
        vals = norm.reshape(-1).tolist()
        lines.append(("%d" + " %.6f" * len(vals)) % (inst.class_id, *vals))
    return lines


def read_yolo_file(path: Path, width: int, height: int, category: Category) -> list[Instance]:
    """Parse one YOLO-seg TXT file into instances (pixel coordinates)."""
    out: list[Instance] = []
    n = len(CLASSES[category])
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise DatasetError(f"{path}: YOLO label file not found") from None
    for ln, line in enumerate(text.splitlines(), 1):
        if not line.strip():
            continue
        parts = line.split()
        try:
            cls = int(parts[0])
            vals = np.array([float(v) for v in parts[1:]], dtype=np.float64)
        except ValueError:
            raise DatasetError(f"{path}:{ln}: not a YOLO line (class x1 y1 ... xn yn)") from None
        if not 0 <= cls < n:
            raise DatasetError(
                f"{path}:{ln}: class {cls} is not in the taxonomy (expected 0..{n - 1} for {category.value})"
            )
        if len(vals) < 6 or len(vals) % 2:
            raise DatasetError(f"{path}:{ln}: a polygon needs at least 3 x y pairs")
        poly = vals.reshape(-1, 2) * np.array([width, height], dtype=np.float64)
        out.append(Instance(class_id=cls, polygons=(poly,), id=len(out) + 1))
    return out


def read_yolo_split(root: str | Path, split: Split, images: Iterable[ImageRecord]) -> tuple[ImageRecord, ...]:
    """Records of ``images`` (ids, names, sizes) with instances read from the split's YOLO labels."""
    d = split_dir(Path(root), split) / "labels"
    out = []
    for rec in images:
        inst = {
            c: tuple(read_yolo_file(d / c.value / f"{rec.stem}.txt", rec.width, rec.height, c))
            for c in CATEGORIES
        }
        out.append(ImageRecord(rec.id, rec.file_name, rec.width, rec.height, inst, rec.background))
    return tuple(out)


# ---------------------------------------------------------------------------------------- writing


def write_yolo_labels(root: str | Path, split: Split, rec: ImageRecord) -> None:
    """Write the three YOLO label files of one image."""
    d = split_dir(Path(root), split) / "labels"
    for c in CATEGORIES:
        (d / c.value).mkdir(parents=True, exist_ok=True)
        (d / c.value / f"{rec.stem}.txt").write_text("".join(f"{ln}\n" for ln in yolo_lines(rec, c)))


def write_split_annotations(
    root: str | Path, split: Split, images: Iterable[ImageRecord], yolo: bool = True
) -> None:
    """Write the COCO files (and, with ``yolo``, the YOLO labels) of ``split``; images are written elsewhere."""
    images = list(images)
    for c in CATEGORIES:
        write_json_atomic(annotation_path(Path(root), split, c), to_coco(images, c))
    if yolo:
        for rec in images:
            write_yolo_labels(root, split, rec)


def labelme_dict(image_path: str, width: int, height: int, shapes: Iterable[tuple[str, np.ndarray]]) -> dict:
    """A LabelMe JSON document with one polygon shape per (label, (N, 2) points)."""
    return {
        "version": "5.2.1",
        "flags": {},
        "shapes": [
            {
                "label": label,
                "points": [[round_coord(x), round_coord(y)] for x, y in pts],
                "group_id": None,
                "shape_type": "polygon",
                "flags": {},
            }
            for label, pts in shapes
        ],
        "imagePath": image_path,
        "imageData": None,
        "imageHeight": int(height),
        "imageWidth": int(width),
    }


def read_labelme(
    path: Path, category: Category | None = None
) -> tuple[int, int, list[tuple[str, np.ndarray]]]:
    """Read a LabelMe JSON file: (width, height, [(label, points (N, 2))]).

    With ``category`` every label must be a class of that category.
    """
    data = read_json(path, DatasetError, "LabelMe file")
    if not isinstance(data, dict) or not isinstance(data.get("shapes"), list):
        raise DatasetError(f"{path}: not a LabelMe file (no 'shapes' list)")
    w, h = data.get("imageWidth"), data.get("imageHeight")
    if not isinstance(w, int) or not isinstance(h, int):
        raise DatasetError(f"{path}: 'imageWidth'/'imageHeight' missing")
    shapes = []
    for i, s in enumerate(data["shapes"]):
        if (
            not isinstance(s, dict)
            or not isinstance(s.get("label"), str)
            or not isinstance(s.get("points"), list)
        ):
            raise DatasetError(f"{path}: shapes[{i}] needs a 'label' and 'points'")
        if s.get("shape_type", "polygon") != "polygon":
            raise DatasetError(
                f"{path}: shapes[{i}] is a {s.get('shape_type')!r}, only polygons are supported"
            )
        label = s["label"]
        if category is not None and label not in CLASSES[category]:
            raise DatasetError(
                f"{path}: shapes[{i}] label {label!r} is not a {category.value} class "
                f"({', '.join(CLASSES[category])})"
            )
        try:
            pts = np.asarray(s["points"], dtype=np.float64).reshape(-1, 2)
        except (ValueError, TypeError):
            raise DatasetError(f"{path}: shapes[{i}] points are not [[x, y], ...]") from None
        if len(pts) < 3:
            raise DatasetError(f"{path}: shapes[{i}] has fewer than 3 points")
        shapes.append((label, pts))
    return w, h, shapes
