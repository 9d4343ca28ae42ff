"""``momaviz import coco``: per split, one or more COCO instances files (one with all three
categories' classes, or one per category, under any file names) and a folder of images. Each COCO
category is mapped by name to a class of the taxonomy (the class names are unique across the three
categories), so one file may hold classes of several categories. An image without a file or an
annotation on no image is one line naming the file and entry. What every importer shares (class
mapping, the report, the validated write) is in ``importers.common``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from ..data import upright
from ..data.taxonomy import CATEGORIES, Category, Split
from ..errors import DatasetError, UsageError
from ..io import read_json, sha256_file
from .common import ClassMapper, ImportOptions, ImportReport, Prepared, box_and_area, count_in, write_import


@dataclass
class SplitSource:
    """One split of the source: its annotation files (COCO) and images folder."""

    split: Split
    files: list[Path]
    images: Path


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


@dataclass
class _SplitRead:
    """What a split's files hold so far: image entries and source files by id, the sources an
    EXIF orientation turns, annotations per category, and the annotations left out per class."""

    images: dict[int, dict] = field(default_factory=dict)
    files_of: dict[int, Path] = field(default_factory=dict)
    turned: set[Path] = field(default_factory=set)
    anns: dict[Category, list[dict]] = field(default_factory=lambda: {c: [] for c in CATEGORIES})


def _read_categories(
    f: Path, data: dict, mapper: ClassMapper
) -> tuple[dict[int, tuple[Category, int] | None], dict[int, str]]:
    """A file's ``categories``: each id's (category, 0-based class) or ``None`` (left out), and names."""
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
    return cmap, names


def _read_images(f: Path, data: dict, folder: Path, got: _SplitRead) -> None:
    """A file's ``images``, each found in ``folder`` and sized upright (EXIF orientation applied)."""
    for j, im in enumerate(data["images"]):
        if (
            not isinstance(im, dict)
            or not isinstance(im.get("id"), int)
            or not isinstance(im.get("file_name"), str)
        ):
            raise DatasetError(f"{f}: images[{j}] needs an integer 'id' and a 'file_name'")
        src_file = _find_image(folder, im["file_name"], f"{f}: images[{j}]")
        w, h = im.get("width"), im.get("height")
        seen, stored, o = upright.sizes(src_file)
        if not (isinstance(w, int) and isinstance(h, int)):
            w, h = seen
        elif (w, h) != seen:
            raise DatasetError(
                f"{f}: images[{j}] ({im['file_name']}): {upright.size_mismatch(seen, stored, o, (w, h))}"
            )
        if o is not upright.Orientation.NORMAL:
            got.turned.add(src_file)
        entry = {"id": im["id"], "file_name": Path(im["file_name"]).name, "width": w, "height": h}
        if im["id"] in got.images and got.images[im["id"]] != entry:
            raise DatasetError(
                f"{f}: images[{j}] (id {im['id']}) differs from the image of that id in another file"
            )
        got.images[im["id"]] = entry
        got.files_of[im["id"]] = src_file


def _read_file(f: Path, folder: Path, mapper: ClassMapper, got: _SplitRead, left: dict[str, int]) -> None:
    """One COCO instances file into ``got``; annotations of classes left out counted in ``left``."""
    data = read_json(f, DatasetError, "COCO annotation file")
    if not isinstance(data, dict) or not all(
        isinstance(data.get(k), list) for k in ("images", "annotations", "categories")
    ):
        raise DatasetError(
            f"{f}: not a COCO instances file (needs 'images', 'annotations', 'categories' lists)"
        )
    cmap, names = _read_categories(f, data, mapper)
    _read_images(f, data, folder, got)
    for j, a in enumerate(data["annotations"]):
        if not isinstance(a, dict) or a.get("image_id") not in got.images:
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
        im = got.images[a["image_id"]]
        got.anns[c].append(_completed({**a, "category_id": k + 1}, im["height"], im["width"]))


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
        got = _SplitRead()
        left = report.left_out.setdefault(src.split, {})
        for f in src.files:
            _read_file(f, src.images, mapper, got, left)
        if len({im["file_name"] for im in got.images.values()}) != len(got.images):
            raise DatasetError(f"{src.files[0]}: two images share a file name in different folders")
        prepared.append(
            Prepared(
                src.split, list(got.images.values()), got.anns, got.files_of, turned=frozenset(got.turned)
            )
        )
        prov["splits"][src.split.value] = {
            "annotations": [{"path": str(f), "sha256": sha256_file(f)} for f in src.files],
            "images": str(src.images),
        }
    return write_import(out, prepared, report, mapper, opts, prov, progress)
