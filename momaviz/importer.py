"""Datasets from elsewhere into the MOMA layout (``momaviz import coco`` / ``momaviz import yolo``).

- **COCO**: per split, one or more instances files (one with all three categories' classes, or one
  per category, under any file names) and a folder of images. Each COCO category is mapped by name
  to a class of the taxonomy (the class names are unique across the three categories), so one file
  may hold classes of several categories.
- **YOLO** (Ultralytics / YOLOv5): a ``data.yaml`` (``path``, split folders, ``names``) and TXT
  segment labels found as the YOLO tools find them (the last ``/images/`` of an image path replaced
  by ``/labels/``); one category per dataset (``--category``); polygons go back to COCO with their
  areas and boxes. The other two categories' files list the images with no annotations.

- **LabelMe** scenes: a folder of LabelMe JSON files (one per photo) and their images. Polygon
  shapes are instances, pieces sharing a ``group_id`` and a label are one instance, rectangles are
  4-point polygons; points, lines and circles are skipped and counted. The class decides the
  category (class names are unique across the three).

Class names are matched after the obvious normalisation (case, spaces, hyphens: ``Adducted Thumb``
and ``prismatic-4-finger`` are ``adducted_thumb`` and ``prismatic_4_finger``), which is reported, or
through a class map (``{"their name": "our name"}``, or ``null`` to leave a class out). An unknown
class is refused, or with ``OtherClasses.DROP`` left out and counted per class (a real dataset's
classes that are not MOMA's); images left without annotations stay unless ``drop_empty_images``.
An image without a file or an annotation on no image is one line naming the file and entry; image
ids under 1 are renumbered 1.. (recorded). The result is validated by ``validate``'s rules before
it is renamed into place, so nothing half-written or invalid is left. ``dataset.json`` records
where every file came from (path and sha256), the renamings and what was left out.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path

import msgspec
import numpy as np

from . import __version__, taxonomy, upright
from .dataset import FORMAT_VERSION, MANIFEST, annotation_path, load_split
from .errors import DatasetError, UsageError
from .export import LinkMode, place
from .geometry import polygon_area, polygons_bbox_xywh
from .io import atomic_dir, read_json, sha256_file, write_json_atomic
from .split_stats import split_statistics
from .taxonomy import CATEGORIES, CLASSES, Category, Split
from .validate import Severity, validate_split

log = logging.getLogger(__name__)


IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp")


class OtherClasses(StrEnum):
    """What an import does with a class that is not MOMA's: refuse the file, or drop its annotations."""

    REFUSE = "refuse"
    DROP = "drop"


@dataclass(frozen=True)
class ImportOptions:
    """How an import treats its source: ``class_map`` (their name -> ours, ``None``: leave it out),
    ``other_classes`` (a class that is not MOMA's: refuse or drop), ``drop_empty_images`` (images
    left without annotations), and how images are placed (``link``) and an existing OUT (``overwrite``)."""

    class_map: dict[str, str | None] = field(default_factory=dict)
    other_classes: OtherClasses = OtherClasses.REFUSE
    drop_empty_images: bool = False
    link: LinkMode = LinkMode.AUTO
    overwrite: bool = False


@dataclass
class ClassMapper:
    """Their class names -> (category, 0-based class), or ``None`` for a class left out;
    ``normalised`` records what was renamed, ``left_out`` the names left out."""

    explicit: dict[str, str | None] = field(default_factory=dict)
    other_classes: OtherClasses = OtherClasses.REFUSE
    normalised: dict[str, str] = field(default_factory=dict)
    left_out: set[str] = field(default_factory=set)

    def __call__(
        self, name: str, where: str, category: Category | None = None
    ) -> tuple[Category, int] | None:
        if name in self.explicit and self.explicit[name] is None:
            self.left_out.add(name)
            return None
        ours = self.explicit.get(name) or name
        found = taxonomy.find_class(ours, category)
        if found is not None:
            if CLASSES[found[0]][found[1]] != name:
                self.normalised[name] = CLASSES[found[0]][found[1]]
            return found
        if self.other_classes is OtherClasses.DROP:
            self.left_out.add(name)
            return None
        cats = (category,) if category is not None else CATEGORIES
        known = ", ".join(n for c in cats for n in CLASSES[c])
        raise DatasetError(
            f"{where}: class {name!r} is not in the taxonomy ({known}); map it with --class-map, "
            "or keep MOMA's classes only with --other-classes drop"
        )


def read_class_map(path: Path | None) -> dict[str, str | None]:
    if path is None:
        return {}
    data = read_json(path, DatasetError, "class map")
    if not isinstance(data, dict) or not all(
        isinstance(k, str) and (v is None or isinstance(v, str)) for k, v in data.items()
    ):
        raise DatasetError(
            f'{path}: a class map is a JSON object of names, {{"their name": "our name"}} (null: leave it out)'
        )
    return data


@dataclass
class SplitSource:
    """One split of the source: its annotation files (COCO) and images folder."""

    split: Split
    files: list[Path]
    images: Path


@dataclass
class ImportReport:
    """What an import wrote: per split its images and instances per category, and what it left out
    (annotations per their class name, images without annotations, shapes per kind)."""

    out: Path
    images: dict[Split, int] = field(default_factory=dict)
    instances: dict[Split, dict[str, int]] = field(default_factory=dict)
    normalised: dict[str, str] = field(default_factory=dict)
    warnings: int = 0
    left_out: dict[Split, dict[str, int]] = field(default_factory=dict)  # their class -> annotations
    empty_images_dropped: dict[Split, int] = field(default_factory=dict)
    shapes_skipped: dict[Split, dict[str, int]] = field(default_factory=dict)  # LabelMe: kind -> count
    renumbered_images: dict[Split, dict[str, int]] = field(default_factory=dict)  # old id -> new id
    duplicates_dropped: dict[Split, dict[str, int]] = field(default_factory=dict)  # YOLO: file -> rows
    turned_upright: dict[Split, int] = field(default_factory=dict)  # photos stored turned by their EXIF tag

    def left_out_json(self) -> dict:
        """The manifest's record of what was left out (only what is not empty)."""
        out: dict = {}
        for key, per in (("annotations_of_other_classes", self.left_out), ("empty_images", self.empty_images_dropped),
                         ("shapes", self.shapes_skipped), ("renumbered_image_ids", self.renumbered_images),
                         ("duplicate_label_rows", self.duplicates_dropped),
                         ("turned_upright", self.turned_upright)):  # fmt: skip
            kept = {s.value: v for s, v in per.items() if v}
            if kept:
                out[key] = kept
        return out


@dataclass
class Prepared:
    """One split, read and mapped, ready to write: COCO image entries, annotations per category
    (taxonomy ids, no ``id`` yet), and each image id's source file."""

    split: Split
    images: list[dict]
    anns: dict[Category, list[dict]]
    sources: dict[int, Path]
    owned: frozenset[Path] = frozenset()  # sources this import made (embedded imageData): copied
    turned: frozenset[Path] = frozenset()  # sources an EXIF orientation turns: stored upright

    def settle(self, report: ImportReport, drop_empty: bool) -> Prepared:
        """Image ids under 1 renumbered 1.. in id order (COCO engines read id 0 as "none"), and,
        with ``drop_empty``, the images without annotations left out; both counted in ``report``."""
        if drop_empty:
            used = {a["image_id"] for v in self.anns.values() for a in v}
            kept = [im for im in self.images if im["id"] in used]
            report.empty_images_dropped[self.split] = len(self.images) - len(kept)
            self.images = kept
        self.images.sort(key=lambda im: im["id"])
        if any(im["id"] < 1 for im in self.images):
            new = {im["id"]: i for i, im in enumerate(self.images, 1)}
            self.images = [{**im, "id": new[im["id"]]} for im in self.images]
            self.anns = {c: [{**a, "image_id": new[a["image_id"]]} for a in v] for c, v in self.anns.items()}
            self.sources = {new[i]: p for i, p in self.sources.items() if i in new}
            report.renumbered_images[self.split] = {str(k): v for k, v in new.items()}
        return self


def box_and_area(seg: list[list[float]]) -> tuple[list[float], float]:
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
        box, area = box_and_area(seg)
        a.setdefault("bbox", box)
        a.setdefault("area", area)
    a.setdefault("iscrowd", 0)
    return a


def _write_split(
    tmp: Path, p: Prepared, link: LinkMode, progress: Callable[[int], object] | None, report: ImportReport
) -> None:
    (tmp / p.split.value / "images").mkdir(parents=True)
    for im in p.images:
        src, dst = p.sources[im["id"]], tmp / p.split.value / "images" / im["file_name"]
        if (
            src in p.turned
        ):  # a turned photo is stored upright, with no tag: every later reader sees one frame
            dst.write_bytes(upright.encode_upright(upright.read_rgb(src), dst.suffix))
            report.turned_upright[p.split] = report.turned_upright.get(p.split, 0) + 1
        else:
            place(src, dst, LinkMode.COPY if src in p.owned else link)
        if progress:
            progress(1)
    for c in CATEGORIES:
        for i, a in enumerate(p.anns[c]):
            a["id"] = i + 1
        write_json_atomic(
            annotation_path(tmp, p.split, c),
            {"images": p.images, "annotations": p.anns[c], "categories": taxonomy.coco_categories(c)},
        )


def write_import(out: Path, prepared: list[Prepared], report: ImportReport, mapper: ClassMapper,
           opts: ImportOptions, provenance: dict, progress: Callable[[int], object] | None) -> ImportReport:  # fmt: skip
    """Settle and write every split into a temporary folder, validate it (``validate``'s rules),
    write the manifest, and rename it onto ``out``."""
    prepared = [p.settle(report, opts.drop_empty_images) for p in prepared]
    with atomic_dir(out, opts.overwrite) as tmp:
        for p in prepared:
            _write_split(tmp, p, opts.link, progress, report)
        report.normalised = dict(mapper.normalised)
        _finish(tmp, [p.split for p in prepared], report, provenance)
    return report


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
        stats[s.value] = msgspec.to_builtins(split_statistics(data.images))
    manifest = {
        "format": "momaviz-moma",
        "format_version": FORMAT_VERSION,
        "taxonomy": taxonomy.as_dict(),
        "splits": stats,
        "import": {
            "momaviz_version": __version__,
            **provenance,
            "renamed_classes": report.normalised,
            "left_out": report.left_out_json(),
        },  # fmt: skip
    }
    write_json_atomic(tmp / MANIFEST, manifest, indent=1)


def count_in(per: dict[str, int], name: str) -> None:
    per[name] = per.get(name, 0) + 1


def _find_image(folder: Path, name: str, where: str) -> Path:
    """``folder/name``, else ``folder/<its file name>`` (labelme2coco writes ``JPEGImages/x.jpg``:
    the folder given may be the dataset's or its images')."""
    p = folder / name
    if p.is_file():
        return p
    q = folder / Path(name).name
    if q.is_file():
        return q
    raise DatasetError(f"{where}: image file {p} not found")


def import_coco(
    out: str | Path,
    sources: list[SplitSource],
    opts: ImportOptions | None = None,
    progress: Callable[[int], object] | None = None,
) -> ImportReport:
    """COCO instances files (any mix of categories) + image folders -> a MOMA dataset at ``out``."""
    out, opts = Path(out), opts or ImportOptions()
    mapper = ClassMapper(opts.class_map, opts.other_classes)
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
        turned: set[Path] = set()
        anns: dict[Category, list[dict]] = {c: [] for c in CATEGORIES}
        left = report.left_out.setdefault(src.split, {})
        for f in src.files:
            data = read_json(f, DatasetError, "COCO annotation file")
            if not isinstance(data, dict) or not all(
                isinstance(data.get(k), list) for k in ("images", "annotations", "categories")
            ):
                raise DatasetError(
                    f"{f}: not a COCO instances file (needs 'images', 'annotations', 'categories' lists)"
                )
            cmap: dict[int, tuple[Category, int] | None] = {}
            names: dict[int, str] = {}
            for j, cat in enumerate(data["categories"]):
                if (
                    not isinstance(cat, dict)
                    or not isinstance(cat.get("name"), str)
                    or not isinstance(cat.get("id"), int)
                ):
                    raise DatasetError(f"{f}: categories[{j}] needs an integer 'id' and a 'name'")
                if cat["id"] in names and names[cat["id"]] != cat["name"]:
                    raise DatasetError(
                        f"{f}: categories[{j}]: id {cat['id']} is listed twice, as {names[cat['id']]!r} and as "
                        f"{cat['name']!r}: which class its annotations are is not said"
                    )
                cmap[cat["id"]] = mapper(cat["name"], f"{f}: categories[{j}]")
                names[cat["id"]] = cat["name"]
            for j, im in enumerate(data["images"]):
                if (
                    not isinstance(im, dict)
                    or not isinstance(im.get("id"), int)
                    or not isinstance(im.get("file_name"), str)
                ):
                    raise DatasetError(f"{f}: images[{j}] needs an integer 'id' and a 'file_name'")
                src_file = _find_image(src.images, im["file_name"], f"{f}: images[{j}]")
                w, h = im.get("width"), im.get("height")
                seen, stored, o = upright.sizes(src_file)
                if not (isinstance(w, int) and isinstance(h, int)):
                    w, h = seen
                elif (w, h) != seen:
                    raise DatasetError(
                        f"{f}: images[{j}] ({im['file_name']}): {upright.size_mismatch(seen, stored, o, (w, h))}"
                    )
                if o is not upright.Orientation.NORMAL:
                    turned.add(src_file)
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
                mapped = cmap[a["category_id"]]
                if mapped is None:
                    count_in(left, names[a["category_id"]])
                    continue
                c, k = mapped
                im = images[a["image_id"]]
                anns[c].append(_completed({**a, "category_id": k + 1}, im["height"], im["width"]))
        if len({im["file_name"] for im in images.values()}) != len(images):
            raise DatasetError(f"{src.files[0]}: two images share a file name in different folders")
        prepared.append(Prepared(src.split, list(images.values()), anns, files_of, turned=frozenset(turned)))
        prov["splits"][src.split.value] = {
            "annotations": [{"path": str(f), "sha256": sha256_file(f)} for f in src.files],
            "images": str(src.images),
        }
    return write_import(out, prepared, report, mapper, opts, prov, progress)
