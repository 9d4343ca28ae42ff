"""Typed records of a MOMA split and their COCO reader and writer (YOLO TXT and LabelMe: ``labels``).

On-disk layout of a dataset ROOT::

    ROOT/dataset.json                                  manifest (taxonomy, counts, provenance)
    ROOT/<split>/images/<stem>.jpg
    ROOT/<split>/annotations/{objects,grasp_types,task_regions}.json   COCO instances, polygons
    ROOT/<split>/labels/<category>/<stem>.txt          YOLO TXT: ``class x1 y1 ... xn yn`` normalised
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import DatasetError
from ..io import read_json
from . import taxonomy, upright
from .class_ids import ClassIds, coco_class_ids
from .geometry import polygon_area, polygons_bbox_xywh, rasterize
from .taxonomy import CATEGORIES, CLASSES, Category, Split

MANIFEST = "dataset.json"
FORMAT_VERSION = 1


@dataclass(frozen=True, eq=False)
class Instance:
    """One annotated instance of one category.

    ``class_id`` is 0-based (YOLO order; COCO id = class_id + 1). ``polygons`` are float64 arrays of
    shape (N, 2) in pixel xy; ``rle`` holds a COCO RLE instead for crowd / mask annotations.
    ``bbox_xywh`` and ``area`` default to the tight box and the polygon area. ``source`` is written to
    COCO as the extra key ``foreground``, ``visible`` as ``visible``.
    """

    class_id: int
    polygons: tuple[np.ndarray, ...] = ()
    id: int = 0
    iscrowd: bool = False
    rle: dict | None = None
    bbox_xywh: tuple[float, float, float, float] | None = None
    area: float | None = None
    source: str | None = None  # synthesized data: the foreground (object/pose) it was pasted from
    visible: float | None = (
        None  # synthesized data: the share of its pasted area left visible (COCO key "visible")
    )

    def __post_init__(self) -> None:
        polys = tuple(np.asarray(p, dtype=np.float64).reshape(-1, 2) for p in self.polygons)
        object.__setattr__(self, "polygons", polys)
        if self.bbox_xywh is None:
            object.__setattr__(self, "bbox_xywh", polygons_bbox_xywh(polys))
        else:
            object.__setattr__(self, "bbox_xywh", tuple(float(v) for v in self.bbox_xywh))
        if self.area is None:
            object.__setattr__(self, "area", float(sum(polygon_area(p) for p in polys)))

    @property
    def bbox_xyxy(self) -> tuple[float, float, float, float]:
        x, y, w, h = self.bbox_xywh  # type: ignore[misc]
        return (x, y, x + w, y + h)


@dataclass(frozen=True, eq=False)
class ImageRecord:
    """One image of a split with its instances per category."""

    id: int
    file_name: str
    width: int
    height: int
    instances: Mapping[Category, tuple[Instance, ...]] = field(default_factory=dict)
    background: str | None = None  # synthesized data: "<pool>/<index>" or the background file

    def of(self, category: Category) -> tuple[Instance, ...]:
        return tuple(self.instances.get(category, ()))

    @property
    def stem(self) -> str:
        return Path(self.file_name).stem


@dataclass(frozen=True, eq=False)
class SplitData:
    """All images of one split of a dataset at ``root``; ``raw``: the bytes of the annotation files
    the records were loaded from (``coco`` decodes one for an engine without reading it again)."""

    root: Path
    split: Split
    images: tuple[ImageRecord, ...]
    raw: Mapping[Category, bytes] = field(default_factory=dict, repr=False)

    def coco(self, category: Category) -> dict:
        """``category``'s COCO file as a dict with the taxonomy's ids (``with_taxonomy_ids``),
        decoded from the bytes loaded with the records (read from disk if they were not kept)."""
        path = annotation_path(self.root, self.split, category)
        return with_taxonomy_ids(read_coco_file(path, raw=self.raw.get(category)), category, path)

    @property
    def dir(self) -> Path:
        return split_dir(self.root, self.split)

    def image_path(self, rec: ImageRecord) -> Path:
        return self.dir / "images" / rec.file_name

    def read_rgb(self, rec: ImageRecord) -> np.ndarray:
        """The image as (H, W, 3) uint8 RGB, upright (EXIF orientation applied, ``upright``); a
        ``DatasetError`` naming the file if it cannot be read."""
        return upright.read_rgb(self.image_path(rec))

    def by_id(self) -> dict[int, ImageRecord]:
        return {r.id: r for r in self.images}

    def without_classes(self, drop: Mapping[Category, Sequence[int]]) -> SplitData:
        """The split with the ground truth of ``drop``'s 0-based classes left out (classes a model's
        class list lacks: not evaluated, so neither missed nor drawn); itself when there are none."""
        drop = {c: set(v) for c, v in drop.items() if v}
        if not drop:
            return self
        images = tuple(
            replace(
                rec,
                instances={
                    c: tuple(i for i in v if i.class_id not in drop.get(c, ()))
                    for c, v in rec.instances.items()
                },
            )  # fmt: skip
            for rec in self.images
        )
        return replace(self, images=images)


def renumbered_image_ids(root: Path, split: Split) -> tuple[tuple[int, int], ...]:
    """(source id, dataset id) pairs of an import that renumbered ``split``'s image ids
    (``dataset.json``: ``import.left_out.renumbered_image_ids``); empty when none did."""
    path = Path(root) / MANIFEST
    if not path.is_file():
        return ()
    doc = read_json(path, DatasetError, "dataset manifest")
    left = ((doc.get("import") or {}).get("left_out") or {}) if isinstance(doc, dict) else {}
    per = (left.get("renumbered_image_ids") or {}).get(split.value) if isinstance(left, dict) else None
    if not isinstance(per, dict):
        return ()
    try:
        return tuple(sorted((int(a), int(b)) for a, b in per.items()))
    except (TypeError, ValueError):
        raise DatasetError(
            f"{path}: import.left_out.renumbered_image_ids.{split.value} is not id -> id"
        ) from None


def split_dir(root: Path, split: Split) -> Path:
    return Path(root) / split.value


def annotation_path(root: Path, split: Split, category: Category) -> Path:
    return split_dir(root, split) / "annotations" / f"{category.value}.json"


def available_splits(root: Path) -> list[Split]:
    """Splits of ``root`` that have an annotations folder, in thesis order."""
    return [s for s in taxonomy.SPLITS if (split_dir(root, s) / "annotations").is_dir()]


# --------------------------------------------------------------------------------------------- COCO


def _need(cond: bool, path: Path, msg: str) -> None:
    if not cond:
        raise DatasetError(f"{path}: {msg}")


def _numbers(p: list) -> bool:
    """Whether ``p`` is a flat list of numbers (one numpy conversion, not a Python loop per value)."""
    a = np.array(p) if p else np.zeros(0)
    return a.ndim == 1 and a.dtype.kind in "iuf"


def read_split_bytes(root: Path, split: Split) -> dict[Category, bytes]:
    """The bytes of ``split``'s annotation files that exist, read from disk once: ``validate`` and
    ``load_split`` both decode them (``raw=``), so a command opens each file once."""
    out: dict[Category, bytes] = {}
    for c in CATEGORIES:
        p = annotation_path(root, split, c)
        if p.is_file():
            out[c] = p.read_bytes()
    return out


def read_coco_file(path: Path, strict: bool = True, raw: bytes | None = None) -> dict:
    """Read a COCO instances file and check its structure (not its semantics: see ``validate``).
    Without ``strict`` an annotation's geometry (segmentation, bbox) is not checked here: ``check``
    reads files with defects to show them, and ``validate`` has already named those. ``raw``: the
    file's bytes, already read (``read_split_bytes``)."""
    data = read_json(path, DatasetError, "COCO annotation file", raw)
    _need(isinstance(data, dict), path, "not a COCO instances file (top level is not an object)")
    for key in ("images", "annotations", "categories"):
        _need(isinstance(data.get(key), list), path, f"not a COCO instances file (no '{key}' list)")
    for i, im in enumerate(data["images"]):
        _need(isinstance(im, dict), path, f"images[{i}] is not an object")
        for k, t in (("id", int), ("file_name", str), ("width", int), ("height", int)):
            _need(
                isinstance(im.get(k), t) and not isinstance(im.get(k), bool),
                path,
                f"images[{i}]: '{k}' missing or not {t.__name__}",
            )
    for i, a in enumerate(data["annotations"]):
        _need(isinstance(a, dict), path, f"annotations[{i}] is not an object")
        for k in ("id", "image_id", "category_id"):
            _need(isinstance(a.get(k), int), path, f"annotations[{i}]: '{k}' missing or not an integer")
        if not strict:
            continue
        seg = a.get("segmentation")
        ok = (isinstance(seg, list) and all(isinstance(p, list) for p in seg)) or (
            isinstance(seg, dict) and "counts" in seg and "size" in seg
        )
        _need(
            ok, path, f"annotations[{i}] (id {a['id']}): 'segmentation' must be a list of polygons or an RLE"
        )
        if isinstance(seg, list):
            for p in seg:
                _need(
                    len(p) % 2 == 0 and _numbers(p),
                    path,
                    f"annotations[{i}] (id {a['id']}): a polygon must be an even-length list of numbers",
                )
        bbox = a.get("bbox")
        if bbox is not None:
            _need(
                isinstance(bbox, list) and len(bbox) == 4,
                path,
                f"annotations[{i}] (id {a['id']}): 'bbox' must be [x, y, w, h]",
            )
    return data


def with_taxonomy_ids(data: dict, category: Category, path: Path, strict: bool = True) -> dict:
    """A COCO dict whose annotations carry the taxonomy's ids, remapped by name (``class_ids_of``),
    and the taxonomy's ``categories``. With ``strict`` a name that is not a class, or an annotation
    of an id the names do not cover, raises ``DatasetError``; without it such ids become 0."""
    ids = coco_class_ids(data, category)
    if ids.refusals and strict:
        raise DatasetError(f"{path}: {ids.refusals[0]}")
    if ids.remap is None:
        return data
    table = dict(ids.remap)
    anns = []
    for i, a in enumerate(data["annotations"]):
        new = table.get(a["category_id"], 0)
        if not new and strict:
            raise DatasetError(
                f"{path}: annotations[{i}] (id {a['id']}): category id {a['category_id']} is not in the "
                "file's 'categories'"
            )
        anns.append({**a, "category_id": new})
    return {**data, "annotations": anns, "categories": taxonomy.coco_categories(category)}


def _instance_from_coco(a: dict) -> Instance:
    """One annotation as an ``Instance``; geometry that cannot be read (a file loaded without
    ``strict``) gives an instance without polygons or RLE."""
    seg = a.get("segmentation")
    polys: tuple[np.ndarray, ...] = ()
    rle = None
    if isinstance(seg, list):
        try:
            polys = tuple(
                np.asarray(p, dtype=np.float64).reshape(-1, 2)
                for p in seg
                if isinstance(p, list) and len(p) % 2 == 0
            )
        except (TypeError, ValueError):
            polys = ()
    elif isinstance(seg, dict) and "counts" in seg and "size" in seg:
        rle = seg
    bbox = a.get("bbox")
    ok_box = isinstance(bbox, list) and len(bbox) == 4 and all(isinstance(v, int | float) for v in bbox)
    return Instance(
        class_id=int(a["category_id"]) - 1,
        polygons=polys,
        id=int(a["id"]),
        iscrowd=bool(a.get("iscrowd", 0)),
        rle=rle,
        bbox_xywh=tuple(bbox) if ok_box else None,  # type: ignore[arg-type]
        area=float(a["area"]) if isinstance(a.get("area"), int | float) else None,
        source=a.get("foreground") if isinstance(a.get("foreground"), str) else None,
        visible=float(a["visible"]) if isinstance(a.get("visible"), int | float) else None,
    )


def share_inside(region: Instance, objects: Sequence[Instance]) -> list[float]:
    """For each object, the share of ``region``'s polygon pixels that lie inside its polygons
    (rasterised on the region's box); zeros for a region without pixels."""
    return shares_inside([region], objects)[0]


def shares_inside(regions: Sequence[Instance], objects: Sequence[Instance]) -> list[list[float]]:
    """``share_inside`` of each region (one list per region, one share per object), the objects'
    extents found once: an object drawn wholly off a region's box holds none of it and is not drawn."""
    extents = [_drawn_extent(o.polygons) for o in objects]
    out = []
    for region in regions:
        x, y, w, h = region.bbox_xywh  # type: ignore[misc]
        x0, y0 = int(np.floor(x)), int(np.floor(y))
        W, H = int(np.ceil(x + w)) - x0 + 1, int(np.ceil(y + h)) - y0 + 1
        rm = rasterize(region.polygons, H, W, offset=(x0, y0))
        total = int(np.count_nonzero(rm))
        row = [0.0] * len(objects)
        for k, (o, (lx, ly, hx, hy)) in enumerate(zip(objects, extents, strict=True)):
            if total and hx >= x0 and hy >= y0 and lx < x0 + W and ly < y0 + H:
                row[k] = int(np.count_nonzero(rm & rasterize(o.polygons, H, W, offset=(x0, y0)))) / total
        out.append(row)
    return out


def _drawn_extent(polys: Sequence[np.ndarray]) -> tuple[float, float, float, float]:
    """The pixels ``rasterize`` can fill for ``polys``: lowest x, y and highest x, y of their rounded
    points (an empty extent where there is nothing to fill)."""
    pts = [p for p in polys if len(p) >= 3]
    if not pts:
        return (np.inf, np.inf, -np.inf, -np.inf)
    r = np.round(np.concatenate(pts))
    (lx, ly), (hx, hy) = r.min(axis=0), r.max(axis=0)
    return float(lx), float(ly), float(hx), float(hy)


def parent_objects(data: SplitData, category: Category) -> dict[int, int | None]:
    """Each annotation of ``category`` (by id) and the 0-based class of the object it lies on: the
    one holding the most of its pixels, at least half (the grasp menu's rule); None for none."""
    out: dict[int, int | None] = {}
    for rec in data.images:
        objs = [o for o in rec.of(Category.OBJECTS) if o.polygons and not o.iscrowd]
        insts = rec.of(category)
        rows = iter(shares_inside([g for g in insts if g.polygons], objs))
        for inst in insts:
            shares = next(rows) if inst.polygons else []
            best = max(range(len(shares)), key=shares.__getitem__, default=None)
            out[inst.id] = objs[best].class_id if best is not None and shares[best] >= 0.5 else None
    return out


def load_split(
    root: str | Path, split: Split, strict: bool = True, raw: Mapping[Category, bytes] | None = None
) -> SplitData:
    """Load the three COCO files of ``split`` into records.

    With ``strict`` an unknown category id, an annotation of an unknown image or files that disagree
    on the image list raise ``DatasetError``; ``check`` loads with ``strict=False`` and reports them.
    ``raw``: files' bytes already read (``read_split_bytes``, else read here); kept in the result.
    """
    root = Path(root)
    d = split_dir(root, split)
    if not d.is_dir():
        raise DatasetError(f"{d}: split folder not found (dataset root {root})")
    raw = dict(raw) if raw is not None else read_split_bytes(root, split)
    files = {
        c: with_taxonomy_ids(read_coco_file(annotation_path(root, split, c), strict, raw.get(c)), c,
                             annotation_path(root, split, c), strict)
        for c in CATEGORIES
    }  # fmt: skip
    first = files[CATEGORIES[0]]
    images: dict[int, dict] = {}
    for im in first["images"]:
        images.setdefault(im["id"], im)
    per: dict[int, dict[Category, list[Instance]]] = {i: {c: [] for c in CATEGORIES} for i in images}
    for c, data in files.items():
        path = annotation_path(root, split, c)
        ids = {im["id"] for im in data["images"]}
        if strict and ids != set(images):
            raise DatasetError(
                f"{path}: image list differs from {annotation_path(root, split, CATEGORIES[0]).name}"
            )
        n = len(CLASSES[c])
        for i, a in enumerate(data["annotations"]):
            if a["image_id"] not in per:
                if strict:
                    raise DatasetError(
                        f"{path}: annotations[{i}] (id {a['id']}) refers to unknown image id {a['image_id']}"
                    )
                continue
            if strict and not 1 <= a["category_id"] <= n:
                raise DatasetError(
                    f"{path}: annotations[{i}] (id {a['id']}): category id {a['category_id']} "
                    f"is not in the taxonomy (expected 1..{n} for {c.value})"
                )
            per[a["image_id"]][c].append(_instance_from_coco(a))
    recs = tuple(
        ImageRecord(
            id=i,
            file_name=im["file_name"],
            width=im["width"],
            height=im["height"],
            instances={c: tuple(v) for c, v in per[i].items()},
            background=im.get("background") if isinstance(im.get("background"), str) else None,
        )
        for i, im in images.items()
    )
    return SplitData(root=root, split=split, images=recs, raw=raw)


def round_coord(v: float) -> float:
    return round(float(v), 2)


def _round_list(a: np.ndarray) -> list[float]:
    """Coordinates rounded to 0.01 px as a flat list (vectorised; the files' precision)."""
    return np.round(np.asarray(a, dtype=np.float64), 2).reshape(-1).tolist()


def to_coco(images: Iterable[ImageRecord], category: Category) -> dict:
    """COCO instances dict of one category; annotation ids are renumbered 1.. in image order."""
    out_images, anns = [], []
    next_id = 1
    for rec in images:
        im: dict[str, Any] = {
            "id": rec.id,
            "file_name": rec.file_name,
            "width": rec.width,
            "height": rec.height,
        }
        if rec.background is not None:
            im["background"] = rec.background
        out_images.append(im)
        for inst in rec.of(category):
            seg: Any = inst.rle if inst.rle is not None else [_round_list(p) for p in inst.polygons]
            anns.append(
                {
                    "id": next_id,
                    "image_id": rec.id,
                    "category_id": inst.class_id + 1,
                    "segmentation": seg,
                    "area": round_coord(inst.area or 0.0),
                    "bbox": _round_list(inst.bbox_xywh),  # type: ignore[arg-type]
                    "iscrowd": int(inst.iscrowd),
                }
            )
            if inst.source is not None:
                anns[-1]["foreground"] = inst.source
            if inst.visible is not None:
                anns[-1]["visible"] = inst.visible
            next_id += 1
    return {
        "info": {"description": f"MOMA {category.value}", "version": "1.0"},
        "images": out_images,
        "annotations": anns,
        "categories": taxonomy.coco_categories(category),
    }


# ------------------------------------------------------------------ fast partial reads (evaluation)


@dataclass(frozen=True, eq=False)
class GroundTruthHead:
    """What evaluation needs of one COCO file without building polygons: the image table and, per
    0-based class, the number of non-crowd instances; ``has_crowd`` and ``named`` (all categories named)."""

    path: Path
    image_ids: np.ndarray  # (N,) int64
    widths: np.ndarray  # (N,) int64
    heights: np.ndarray  # (N,) int64
    file_names: tuple[str, ...]
    n_gt: tuple[int, ...]
    has_crowd: bool
    named: bool
    class_ids: ClassIds = field(default_factory=ClassIds)  # the file's ids -> the taxonomy's, by name
    # an import's renumbering of the split's image ids (source id, dataset id), from dataset.json
    source_ids: tuple[tuple[int, int], ...] = ()
    source_map: str = ""  # where that renumbering is recorded (for a message)
