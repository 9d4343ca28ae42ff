"""Datasets from elsewhere into the MOMA layout (``momaviz import coco`` / ``momaviz import yolo``).

- **COCO**: per split, one or more instances files (one with all three categories' classes, or one
  per category, under any file names) and a folder of images. Each COCO category is mapped by name
  to a class of the taxonomy (the class names are unique across the three categories), so one file
  may hold classes of several categories.
- **YOLO** (Ultralytics / YOLOv5): a ``data.yaml`` (``path``, split folders, ``names``) and TXT
  segment labels found as the YOLO tools find them (the last ``/images/`` of an image path replaced
  by ``/labels/``); one category per dataset (``--category``); polygons go back to COCO with their
  areas and boxes. The other two categories' files list the images with no annotations.

Class names are matched after the obvious normalisation (case, spaces, hyphens: ``Adducted Thumb``
and ``prismatic-4-finger`` are ``adducted_thumb`` and ``prismatic_4_finger``), which is reported, or
through a class map (``{"their name": "our name"}``). An unknown class, an image without a file or
an annotation on no image is one line naming the file and entry; the result is validated by
``validate``'s rules before it is renamed into place, so nothing half-written or invalid is left.
``dataset.json`` records where every file came from (path and sha256).
"""

from __future__ import annotations

import logging
import os
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import __version__, taxonomy
from .dataset import FORMAT_VERSION, MANIFEST, annotation_path, load_split
from .errors import DatasetError, UsageError
from .export import LinkMode, place
from .geometry import polygon_area, polygons_bbox_xywh
from .io import atomic_dir, read_json, sha256_file, write_json_atomic
from .taxonomy import CATEGORIES, CLASSES, Category, Split
from .twins import split_statistics
from .validate import Severity, validate_split

log = logging.getLogger(__name__)
IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp")


def normalise(name: str) -> str:
    return re.sub(r"[\s\-]+", "_", name.strip().lower())


@dataclass
class ClassMapper:
    """Their class names -> (category, 0-based class); ``normalised`` records what was renamed."""

    explicit: dict[str, str] = field(default_factory=dict)
    normalised: dict[str, str] = field(default_factory=dict)

    def __call__(self, name: str, where: str, category: Category | None = None) -> tuple[Category, int]:
        ours = self.explicit.get(name)
        if ours is None:
            ours = normalise(name)
            if ours != name:
                self.normalised[name] = ours
        cats = (category,) if category is not None else CATEGORIES
        for c in cats:
            if ours in CLASSES[c]:
                return c, CLASSES[c].index(ours)
        known = ", ".join(n for c in cats for n in CLASSES[c])
        raise DatasetError(
            f"{where}: class {name!r} is not in the taxonomy ({known}); map it with --class-map"
        )


def read_class_map(path: Path | None) -> dict[str, str]:
    if path is None:
        return {}
    data = read_json(path, DatasetError, "class map")
    if not isinstance(data, dict) or not all(
        isinstance(k, str) and isinstance(v, str) for k, v in data.items()
    ):
        raise DatasetError(f'{path}: a class map is a JSON object of names, {{"their name": "our name"}}')
    return data


@dataclass
class SplitSource:
    """One split of the source: its annotation files (COCO) and images folder."""

    split: Split
    files: list[Path]
    images: Path


@dataclass
class ImportReport:
    out: Path
    images: dict[Split, int] = field(default_factory=dict)
    instances: dict[Split, dict[str, int]] = field(default_factory=dict)
    normalised: dict[str, str] = field(default_factory=dict)
    warnings: int = 0


def _image_file(folder: Path, name: str, where: str) -> Path:
    p = folder / name
    if not p.is_file():
        raise DatasetError(f"{where}: image file {p} not found")
    return p


def _size(path: Path) -> tuple[int, int]:
    from PIL import Image

    try:
        with Image.open(path) as im:
            return im.size
    except Exception:
        raise DatasetError(f"{path}: image cannot be read") from None


def _box_area(seg: list[list[float]]) -> tuple[list[float], float]:
    """The tight box (xywh) of the polygons and their area, as momaviz's own datasets give them."""
    polys = [np.asarray(p, np.float64).reshape(-1, 2) for p in seg]
    box = [round(float(v), 2) for v in polygons_bbox_xywh(polys)]
    return box, round(float(sum(polygon_area(p) for p in polys)), 2)


def _completed(a: dict, h: int, w: int) -> dict:
    """An annotation with its ``bbox`` and ``area`` (from its polygons) and ``iscrowd`` where missing;
    its ``id`` is given when the split is written."""
    a = {k: v for k, v in a.items() if k != "id"}
    seg = a.get("segmentation")
    if (
        ("bbox" not in a or "area" not in a)
        and isinstance(seg, list)
        and seg
        and all(isinstance(p, list) and len(p) >= 6 and len(p) % 2 == 0 for p in seg)
    ):
        box, area = _box_area(seg)
        a.setdefault("bbox", box)
        a.setdefault("area", area)
    a.setdefault("iscrowd", 0)
    return a


def _write_split(
    tmp: Path,
    split: Split,
    images: list[dict],
    anns: dict[Category, list[dict]],
    sources: dict[int, Path],
    link: LinkMode,
    progress: Callable[[int], None] | None,
) -> None:
    (tmp / split.value / "images").mkdir(parents=True)
    for im in images:
        place(sources[im["id"]], tmp / split.value / "images" / im["file_name"], link)
        if progress:
            progress(1)
    for c in CATEGORIES:
        for i, a in enumerate(anns[c]):
            a["id"] = i + 1
        write_json_atomic(
            annotation_path(tmp, split, c),
            {"images": images, "annotations": anns[c], "categories": taxonomy.coco_categories(c)},
        )


def _finish(tmp: Path, splits: list[Split], report: ImportReport, provenance: dict) -> None:
    """Validate what was written (``validate``'s rules), then write the manifest."""
    stats = {}
    for s in splits:
        findings = validate_split(tmp, s)[1]
        errors = [f for f in findings if f.severity is Severity.ERROR]
        if errors:
            raise DatasetError(
                f"imported {s.display} does not pass check: {errors[0].file}: {errors[0].message}"
            )
        report.warnings += sum(f.count for f in findings if f.severity is Severity.WARNING)
        data = load_split(tmp, s)
        report.images[s] = len(data.images)
        report.instances[s] = {c.value: sum(len(r.of(c)) for r in data.images) for c in CATEGORIES}
        stats[s.value] = split_statistics(data.images)
    manifest = {
        "format": "momaviz-moma",
        "format_version": FORMAT_VERSION,
        "taxonomy": taxonomy.as_dict(),
        "splits": stats,
        "import": {"momaviz_version": __version__, **provenance, "renamed_classes": report.normalised},
    }
    write_json_atomic(tmp / MANIFEST, manifest, indent=1)


def import_coco(
    out: str | Path,
    sources: list[SplitSource],
    class_map: dict[str, str] | None = None,
    link: LinkMode = LinkMode.AUTO,
    overwrite: bool = False,
    progress: Callable[[int], None] | None = None,
) -> ImportReport:
    """COCO instances files (any mix of categories) + image folders -> a MOMA dataset at ``out``."""
    out = Path(out)
    mapper = ClassMapper(class_map or {})
    report = ImportReport(out)
    if not sources:
        raise UsageError("give at least one --split SPLIT ANNOTATIONS.json IMAGES_DIR")
    if len({s.split for s in sources}) != len(sources):
        raise UsageError("each split once (repeat --split with the same split? give one file list)")
    prov: dict = {"tool": "momaviz import coco", "splits": {}}
    prepared = []
    for src in sources:
        images: dict[int, dict] = {}
        files_of: dict[int, Path] = {}
        anns: dict[Category, list[dict]] = {c: [] for c in CATEGORIES}
        for f in src.files:
            data = read_json(f, DatasetError, "COCO annotation file")
            if not isinstance(data, dict) or not all(
                isinstance(data.get(k), list) for k in ("images", "annotations", "categories")
            ):
                raise DatasetError(
                    f"{f}: not a COCO instances file (needs 'images', 'annotations', 'categories' lists)"
                )
            cmap = {}
            for j, cat in enumerate(data["categories"]):
                if (
                    not isinstance(cat, dict)
                    or not isinstance(cat.get("name"), str)
                    or not isinstance(cat.get("id"), int)
                ):
                    raise DatasetError(f"{f}: categories[{j}] needs an integer 'id' and a 'name'")
                cmap[cat["id"]] = mapper(cat["name"], f"{f}: categories[{j}]")
            for j, im in enumerate(data["images"]):
                if (
                    not isinstance(im, dict)
                    or not isinstance(im.get("id"), int)
                    or not isinstance(im.get("file_name"), str)
                ):
                    raise DatasetError(f"{f}: images[{j}] needs an integer 'id' and a 'file_name'")
                src_file = _image_file(src.images, im["file_name"], f"{f}: images[{j}]")
                w, h = im.get("width"), im.get("height")
                if not (isinstance(w, int) and isinstance(h, int)):
                    w, h = _size(src_file)
                entry = {"id": im["id"], "file_name": Path(im["file_name"]).name, "width": w, "height": h}
                if im["id"] in images and images[im["id"]] != entry:
                    raise DatasetError(
                        f"{f}: images[{j}] (id {im['id']}) differs from the image of that id in another file"
                    )
                images[im["id"]] = entry
                files_of[im["id"]] = src_file
            for j, a in enumerate(data["annotations"]):
                if not isinstance(a, dict) or a.get("image_id") not in images:
                    raise DatasetError(f"{f}: annotations[{j}] is on image id {a.get('image_id') if isinstance(a, dict) else '?'}, "
                                       "which no file lists")  # fmt: skip
                if a.get("category_id") not in cmap:
                    raise DatasetError(
                        f"{f}: annotations[{j}] has category id {a.get('category_id')}, not in its 'categories'"
                    )
                c, k = cmap[a["category_id"]]
                im = images[a["image_id"]]
                anns[c].append(_completed({**a, "category_id": k + 1}, im["height"], im["width"]))
        prepared.append((src, sorted(images.values(), key=lambda im: im["id"]), anns, files_of))
        prov["splits"][src.split.value] = {
            "annotations": [{"path": str(f), "sha256": sha256_file(f)} for f in src.files],
            "images": str(src.images),
        }
    with atomic_dir(out, overwrite) as tmp:
        for src, images_, anns, files_of in prepared:
            _write_split(tmp, src.split, images_, anns, files_of, link, progress)
        report.normalised = dict(mapper.normalised)
        _finish(tmp, [p[0].split for p in prepared], report, prov)
    return report


# -------------------------------------------------------------------------------------------- YOLO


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
        p = Path(v) if Path(v).is_absolute() else base / v
        out[key] = p.resolve()  # as the YOLO tools do
    return out


def _img2label(path: Path) -> Path:
    s, sa, sb = str(path), f"{os.sep}images{os.sep}", f"{os.sep}labels{os.sep}"
    return Path(sb.join(s.rsplit(sa, 1)).rsplit(".", 1)[0] + ".txt")


def _yolo_polygon_annotation(line: str, w: int, h: int, where: str, n_classes: int) -> dict:
    parts = line.split()
    try:
        cls = int(parts[0])
        vals = np.array([float(v) for v in parts[1:]], np.float64)
    except (ValueError, IndexError):
        raise DatasetError(f"{where}: not a YOLO segment line (class x1 y1 ... xn yn)") from None
    if not 0 <= cls < n_classes:
        raise DatasetError(f"{where}: class {cls} is not in 'names' (0..{n_classes - 1})")
    if len(vals) < 6 or len(vals) % 2:
        raise DatasetError(f"{where}: a polygon needs at least 3 x y pairs")
    poly = np.round(vals.reshape(-1, 2) * (w, h), 2).reshape(-1).tolist()
    box, area = _box_area([poly])
    return {
        "image_id": 0,
        "category_id": cls,
        "segmentation": [poly],
        "area": area,
        "bbox": box,
        "iscrowd": 0,
    }


def import_yolo(
    out: str | Path,
    data_yaml: str | Path,
    category: Category,
    split_map: dict[str, Split] | None = None,
    class_map: dict[str, str] | None = None,
    link: LinkMode = LinkMode.AUTO,
    overwrite: bool = False,
    progress: Callable[[int], None] | None = None,
) -> ImportReport:
    """A YOLO segment dataset of ``category`` -> a MOMA dataset (``split_map``: yaml key -> split)."""
    import cv2
    import yaml

    out, data_yaml = Path(out), Path(data_yaml)
    if not data_yaml.is_file():
        raise DatasetError(f"{data_yaml}: data.yaml not found")
    try:
        data = yaml.safe_load(data_yaml.read_text())
    except yaml.YAMLError as e:
        raise DatasetError(f"{data_yaml}: not a YAML file ({str(e).splitlines()[0]})") from None
    if not isinstance(data, dict) or "names" not in data:
        raise DatasetError(f"{data_yaml}: not a YOLO data.yaml (no 'names')")
    names = data["names"]
    names = [names[i] for i in sorted(names)] if isinstance(names, dict) else list(names)
    mapper = ClassMapper(class_map or {})
    ours = [mapper(str(n), f"{data_yaml}: names[{i}]", category)[1] for i, n in enumerate(names)]
    base = Path(data.get("path") or data_yaml.parent)
    if not base.is_absolute():
        base = data_yaml.parent / base
    dirs = _yaml_split_dirs(data, base, data_yaml)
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
        files = sorted(p for p in folder.rglob("*") if p.suffix.lower() in IMAGE_SUFFIXES)
        images, anns, sources = [], {c: [] for c in CATEGORIES}, {}
        for i, p in enumerate(files, 1):
            img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
            if img is None:
                raise DatasetError(f"{p}: image cannot be read")
            h, w = img.shape[:2]
            images.append({"id": i, "file_name": p.name, "width": int(w), "height": int(h)})
            sources[i] = p
            label = _img2label(p)
            if label.is_file():
                for ln, line in enumerate(label.read_text().splitlines(), 1):
                    if line.strip():
                        a = _yolo_polygon_annotation(line, w, h, f"{label}:{ln}", len(names))
                        a["image_id"], a["category_id"] = i, ours[a["category_id"]] + 1
                        anns[category].append(a)
        if len({im["file_name"] for im in images}) != len(images):
            raise DatasetError(f"{folder}: two images share a file name in different subfolders")
        prepared.append((split, images, anns, sources))
        prov["splits"][split.value] = {
            "images": str(folder),
            "yaml_key": key,
            "labels": str(_img2label(folder / "x.jpg").parent),
        }
    with atomic_dir(out, overwrite) as tmp:
        for split, images, anns, sources in prepared:
            _write_split(tmp, split, images, anns, sources, link, progress)
        report.normalised = dict(mapper.normalised)
        _finish(tmp, [p[0] for p in prepared], report, prov)
    return report


def parse_split_map(values: tuple[str, ...], default: dict[str, Split]) -> dict[str, Split]:
    """``train=train-s`` pairs (yaml key = split)."""
    if not values:
        return default
    out = {}
    for v in values:
        key, _, split = v.partition("=")
        if not split:
            raise UsageError(f"--split-map takes KEY=SPLIT (e.g. val=val-s1), got {v!r}")
        out[key.strip()] = taxonomy.parse_split(split)
    return out


DEFAULT_YOLO_SPLITS = {"train": Split.TRAIN_S, "val": Split.VAL_S1, "test": Split.TEST_S}  # where present
