"""YOLO segment datasets into the MOMA layout (``momaviz import yolo``, Ultralytics / YOLOv5): a ``data.yaml`` (``path``, split folders, ``names``) and TXT segment labels found as the YOLO tools find them (the last ``/images/`` of an image path replaced by ``/labels/``); one category per dataset; polygons go back to COCO with their areas and boxes."""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..data import taxonomy, upright
from ..data.geometry import polygon_area
from ..data.taxonomy import CATEGORIES, Category, Split
from ..errors import DatasetError, UsageError
from ..io import sha256_file
from ..predictions.class_names import yolo_names
from .common import (
    IMAGE_SUFFIXES,
    ClassMapper,
    ImportOptions,
    ImportReport,
    Prepared,
    box_and_area,
    count_in,
    write_import,
)


def _yaml_split_dirs(data: dict, base: Path, where: Path) -> dict[str, Path]:
    out = {}
    for key in ("train", "val", "test"):
        v = data.get(key)
        if v is None:
            continue
        if not isinstance(v, str):
            raise DatasetError(
                f"{where}: '{key}' must be a folder (lists of folders or .txt lists are not read)"
            )
        p = (base / v).resolve()  # as Ultralytics' check_det_dataset (an absolute folder stays itself)
        if not p.exists() and v.startswith("../"):
            p = (base / v[3:]).resolve()
        out[key] = p
    return out


def _yaml_root(data: dict, data_yaml: Path) -> Path:
    """The dataset root as Ultralytics' ``check_det_dataset`` finds it: ``path`` (a relative one
    from the current folder, else from its ``datasets_dir`` setting), or the yaml's folder. A
    relative ``path`` that names another folder from the yaml's folder than from the current one
    reads two ways, and one found only beside the yaml is not where Ultralytics looks: refused."""
    raw = data.get("path")
    if not raw:
        return data_yaml.parent.resolve()
    p = Path(str(raw))
    if p.is_absolute():
        return p
    here, beside = p.resolve(), (data_yaml.parent / p).resolve()
    if here.exists() and (here == beside or not beside.exists()):
        return here
    if here.exists():
        raise DatasetError(
            f"{data_yaml}: 'path' {raw!r} is relative and reads two ways: {here} from the current folder (as "
            f"Ultralytics reads it) or {beside} beside the yaml; give it as an absolute path"
        )
    where = f"; beside the yaml it would be {beside}" if beside.exists() else ""
    raise DatasetError(
        f"{data_yaml}: 'path' {raw!r} is relative and not found from the current folder, where Ultralytics "
        f"looks first (then in its datasets_dir setting){where}; give it as an absolute path"
    )


def _img2label(path: Path) -> Path:
    s, sa, sb = str(path), f"{os.sep}images{os.sep}", f"{os.sep}labels{os.sep}"
    return Path(sb.join(s.rsplit(sa, 1)).rsplit(".", 1)[0] + ".txt")


def _label_lines(label: Path) -> list[str]:
    """A label file's lines (UTF-8, a byte-order mark allowed, as Ultralytics reads them)."""
    try:
        return label.read_text(encoding="utf-8-sig").splitlines()
    except UnicodeDecodeError:
        raise DatasetError(f"{label}: not a UTF-8 text file") from None


def _yolo_polygon_annotation(line: str, w: int, h: int, where: str, n_classes: int) -> dict:
    """One segment line, read as Ultralytics' ``verify_image_label`` reads it: the class a number
    of integer value (``2`` or ``2.0``); the polygon's box (centre, size: what Ultralytics checks)
    normalised within its 1% margin, points outside the image kept as they are."""
    parts = line.split()
    try:
        cls_value = float(parts[0])
        vals = np.array([float(v) for v in parts[1:]], np.float64)
    except (ValueError, IndexError):
        raise DatasetError(f"{where}: not a YOLO segment line (class x1 y1 ... xn yn)") from None
    if not np.isfinite(cls_value) or cls_value % 1 or not 0 <= cls_value < n_classes:
        raise DatasetError(f"{where}: class {parts[0]} is not in 'names' (0..{n_classes - 1})")
    cls = int(cls_value)
    if len(vals) < 6 or len(vals) % 2:
        raise DatasetError(f"{where}: a polygon needs at least 3 x y pairs")
    xy = vals.astype(np.float32).reshape(-1, 2)  # float32, as Ultralytics computes the box
    lo, hi = xy.min(0), xy.max(0)
    box = np.r_[(lo + hi) / 2, hi - lo]  # cx, cy, w, h
    if not np.isfinite(vals).all() or box.max() > 1.01 or min(box.min(), np.float32(cls_value)) < -0.01:
        raise DatasetError(
            f"{where}: coordinates outside 0..1 (not normalised: Ultralytics drops this image as corrupt)"
        )
    poly = np.round(vals.reshape(-1, 2) * (w, h), 2).reshape(-1).tolist()
    box, area = box_and_area([poly])
    if polygon_area(np.reshape(poly, (-1, 2))) <= 0:
        raise DatasetError(f"{where}: a polygon of zero area (no instance can match it)")
    return {
        "image_id": 0,
        "category_id": cls,
        "segmentation": [poly],
        "area": area,
        "bbox": box,
        "iscrowd": 0,
    }


def _read_data_yaml(data_yaml: Path) -> dict:
    """A YOLO ``data.yaml`` as the YOLO tools read it (PyYAML's ``safe_load``), with its ``names``."""
    import yaml

    if not data_yaml.is_file():
        raise DatasetError(f"{data_yaml}: data.yaml not found")
    try:
        data = yaml.safe_load(data_yaml.read_text())
    except yaml.YAMLError as e:
        raise DatasetError(f"{data_yaml}: not a YAML file ({str(e).splitlines()[0]})") from None
    if not isinstance(data, dict) or "names" not in data:
        raise DatasetError(f"{data_yaml}: not a YOLO data.yaml (no 'names')")
    return data


@dataclass
class _Classes:
    """A dataset's class list: its ``names`` and each one's (category, 0-based class) or ``None``."""

    names: list[str]
    ours: list[tuple[Category, int] | None]
    category: Category


def _read_labels(label: Path, image_id: int, size: tuple[int, int], classes: _Classes, split: Split,
                 report: ImportReport) -> list[dict]:  # fmt: skip
    """One image's label file as Ultralytics reads it: its annotations (repeated rows dropped and
    counted, rows of classes left out counted per class name)."""
    out: list[dict] = []
    seen: set[bytes] = set()  # Ultralytics drops a row that repeats one (as float32)
    left = report.left_out.setdefault(split, {})
    for ln, line in enumerate(_label_lines(label), 1):
        if not line.strip():
            continue
        a = _yolo_polygon_annotation(line, *size, f"{label}:{ln}", len(classes.names))  # (refuses first)
        row = np.array(line.split(), np.float32).tobytes()
        if row in seen:
            count_in(report.duplicates_dropped.setdefault(split, {}), str(label.name))
            continue
        seen.add(row)
        mapped = classes.ours[a["category_id"]]
        if mapped is None:
            count_in(left, str(classes.names[a["category_id"]]))
            continue
        a["image_id"], a["category_id"] = image_id, mapped[1] + 1
        out.append(a)
    return out


def _read_folder(folder: Path, split: Split, classes: _Classes, report: ImportReport) -> Prepared:
    """A split's image folder (searched as the YOLO tools search it) and the labels beside it."""
    files = sorted(p for p in folder.rglob("*") if p.suffix.lower() in IMAGE_SUFFIXES)
    images: list[dict] = []
    anns: dict[Category, list[dict]] = {c: [] for c in CATEGORIES}
    sources: dict[int, Path] = {}
    turned: set[Path] = set()
    for i, p in enumerate(files, 1):
        (w, h), _, o = upright.sizes(p)  # Ultralytics' exif_size: labels are in the upright frame
        if o is not upright.Orientation.NORMAL:
            turned.add(p)
        if min(w, h) < 10:
            raise DatasetError(f"{p}: image is {w}x{h}: Ultralytics skips images under 10 px as corrupt")
        images.append({"id": i, "file_name": p.name, "width": int(w), "height": int(h)})
        sources[i] = p
        label = _img2label(p)
        if label.is_file():
            anns[classes.category] += _read_labels(label, i, (w, h), classes, split, report)
    if len({im["file_name"] for im in images}) != len(images):
        raise DatasetError(f"{folder}: two images share a file name in different subfolders")
    return Prepared(split, images, anns, sources, turned=frozenset(turned))


def import_yolo(
    out: str | Path,
    data_yaml: str | Path,
    category: Category,
    split_map: dict[str, Split] | None = None,
    opts: ImportOptions | None = None,
    progress: Callable[[int], object] | None = None,
) -> ImportReport:
    """A YOLO segment dataset of ``category`` -> a MOMA dataset (``split_map``: yaml key -> split)."""
    out, data_yaml, opts = Path(out), Path(data_yaml), opts or ImportOptions()
    data = _read_data_yaml(data_yaml)
    try:
        names = yolo_names(data, data_yaml)
    except UsageError as e:
        raise DatasetError(str(e)) from None
    mapper = ClassMapper(opts.class_map, opts.other_classes)
    classes = _Classes(names, [mapper(str(n), f"{data_yaml}: names[{i}]", category) for i, n in enumerate(names)],
                       category)  # fmt: skip
    dirs = _yaml_split_dirs(data, _yaml_root(data, data_yaml), data_yaml)
    if split_map is None:
        split_map = {k: v for k, v in DEFAULT_YOLO_SPLITS.items() if k in dirs}
    if len(set(split_map.values())) != len(split_map):
        raise UsageError("--split-map sends two yaml folders to one split")
    for key in split_map:
        if key not in dirs:
            raise UsageError(f"{data_yaml}: no '{key}' folder for --split-map {key}={split_map[key].value}")
    report = ImportReport(out)
    prov: dict = {"tool": "momaviz import yolo", "data_yaml": str(data_yaml), "sha256": sha256_file(data_yaml),
                  "category": category.value, "splits": {}}  # fmt: skip
    prepared = []
    for key, split in split_map.items():
        folder = dirs[key]
        if not folder.is_dir():
            raise DatasetError(f"{data_yaml}: '{key}' folder {folder} not found")
        prepared.append(_read_folder(folder, split, classes, report))
        prov["splits"][split.value] = {"images": str(folder), "yaml_key": key,
                                       "labels": str(_img2label(folder / "x.jpg").parent)}  # fmt: skip
    return write_import(out, prepared, report, mapper, opts, prov, progress)


def parse_split_map(values: tuple[str, ...]) -> dict[str, Split] | None:
    """``train=train-s`` pairs (yaml key = split); ``None`` for none given (the default map)."""
    if not values:
        return None
    out = {}
    for v in values:
        key, _, split = v.partition("=")
        if not split:
            raise UsageError(f"--split-map takes KEY=SPLIT (e.g. val=val-s1), got {v!r}")
        out[key.strip()] = taxonomy.parse_split(split)
    return out


DEFAULT_YOLO_SPLITS = {"train": Split.TRAIN_S, "val": Split.VAL_S1, "test": Split.TEST_S}  # where present
