"""What every importer shares (``import coco``, ``import yolo``, ``import labelme``): class names
mapped to the taxonomy (``ClassMapper``), what an import reports and the manifest records
(``ImportReport``), a split read and mapped (``Prepared``) and its validated, atomic write
(``write_import``).

Class names are matched after the obvious normalisation (case, spaces, hyphens: ``Adducted Thumb``
and ``prismatic-4-finger`` are ``adducted_thumb`` and ``prismatic_4_finger``), which is reported, or
through a class map (``{"their name": "our name"}``, or ``null`` to leave a class out). An unknown
class is refused, or with ``OtherClasses.DROP`` left out and counted per class (a real dataset's
classes that are not MOMA's); images left without annotations stay unless ``drop_empty_images``.
Image ids under 1 are renumbered 1.. (recorded). The result is validated by ``validate``'s rules
before it is renamed into place, so nothing half-written or invalid is left. ``dataset.json``
records where every file came from (path and sha256), the renamings and what was left out.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path

import msgspec
import numpy as np

from .. import __version__
from ..data import taxonomy, upright
from ..data.dataset import FORMAT_VERSION, MANIFEST, annotation_path, load_split
from ..data.findings import Severity
from ..data.geometry import polygon_area, polygons_bbox_xywh
from ..data.split_stats import split_statistics
from ..data.taxonomy import CATEGORIES, CLASSES, Category, Split
from ..data.validate import validate_split
from ..errors import DatasetError
from ..io import atomic_dir, read_json, write_json_atomic
from .export import LinkMode, place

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
