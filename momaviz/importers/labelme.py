"""LabelMe scenes into the MOMA layout (``momaviz import labelme``): a folder of LabelMe JSON files, one per photo, and their images. Polygons are instances, pieces sharing a ``group_id`` and a label one instance, rectangles 4-point polygons; points, lines and circles are skipped and counted."""

from __future__ import annotations

import base64
import binascii
import tempfile
from collections.abc import Callable
from io import BytesIO
from pathlib import Path, PureWindowsPath

import numpy as np

from ..data import upright
from ..data.geometry import polygon_area
from ..data.taxonomy import CATEGORIES, Category, Split
from ..errors import DatasetError, OutputError
from ..io import cannot_write, read_json, sha256_file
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

LABELME_SKIPPED = ("point", "points", "line", "linestrip", "circle", "mask")  # no polygon to score


def _labelme_image(path: Path, data: dict, tmp_images: Path) -> Path:
    """The image a LabelMe file annotates, chosen as labelme's ``LabelFile`` chooses it: the
    embedded ``imageData`` when there is one (written to ``tmp_images``, in the frame labelme shows
    it: as stored, its orientation tag dropped), else ``imagePath`` beside the JSON (a Windows path
    read as labelme reads it); a file without ``imagePath`` (older LabelMe) takes the JSON's stem
    with an image suffix."""
    ip = data.get("imagePath")
    raw = data.get("imageData")
    if not (isinstance(raw, str) and raw):
        if isinstance(ip, str) and ip:
            cand = (path.parent / PureWindowsPath(ip).as_posix()).resolve()
            if cand.is_file():
                return cand
        else:
            for sfx in IMAGE_SUFFIXES:
                cand = path.with_suffix(sfx)
                if cand.is_file():
                    return cand
    if isinstance(raw, str) and raw:
        try:
            blob = base64.b64decode(raw, validate=False)
        except (binascii.Error, ValueError):
            raise DatasetError(f"{path}: 'imageData' is not base64") from None

        from PIL import Image

        try:
            with Image.open(BytesIO(blob)) as im:
                fmt = (im.format or "PNG").lower()
        except Exception:
            raise DatasetError(f"{path}: 'imageData' is not an image") from None
        sfx = ".jpg" if fmt == "jpeg" else f".{fmt}"
        name = PureWindowsPath(ip).stem if isinstance(ip, str) and ip else path.stem
        out = tmp_images / f"{name}{sfx}"
        if upright.orientation_of_bytes(blob) is not upright.Orientation.NORMAL:
            blob = upright.encode_upright(upright.decode_stored_rgb(blob, path), sfx)  # as labelme shows it
        try:
            out.write_bytes(blob)
        except OSError as e:
            raise cannot_write(out, e, "the embedded image") from None
        return out
    raise DatasetError(f"{path}: image {ip!r} not found beside it and no 'imageData'")


def _labelme_instances(path: Path, data: dict, mapper: ClassMapper, category: Category | None,
                       left: dict[str, int], skipped: dict[str, int]) -> dict[Category, list[dict]]:  # fmt: skip
    """One LabelMe file's shapes as COCO annotations per category (taxonomy ids, no image id yet):
    polygons and rectangles; pieces with one label and one ``group_id`` are one instance."""
    shapes = data.get("shapes")
    if not isinstance(shapes, list):
        raise DatasetError(f"{path}: not a LabelMe file (no 'shapes' list)")
    groups: dict[tuple, list[list[float]]] = {}
    for i, sh in enumerate(shapes):
        if (
            not isinstance(sh, dict)
            or not isinstance(sh.get("label"), str)
            or not isinstance(sh.get("points"), list)
        ):
            raise DatasetError(f"{path}: shapes[{i}] needs a 'label' and 'points'")
        kind = sh.get("shape_type") or "polygon"
        if kind in LABELME_SKIPPED:
            count_in(skipped, kind)
            continue
        try:
            pts = np.asarray(sh["points"], np.float64).reshape(-1, 2)
        except (TypeError, ValueError):
            raise DatasetError(f"{path}: shapes[{i}] points are not [[x, y], ...]") from None
        if kind == "rectangle":
            if len(pts) != 2:
                raise DatasetError(f"{path}: shapes[{i}] is a rectangle with {len(pts)} points, not 2")
            (x1, x2), (y1, y2) = sorted(pts[:, 0]), sorted(pts[:, 1])
            pts = np.array([[x1, y1], [x2, y1], [x2, y2], [x1, y2]])
        elif kind != "polygon":
            raise DatasetError(f"{path}: shapes[{i}] has shape_type {kind!r}, which LabelMe does not write")
        if len(pts) < 3:
            raise DatasetError(
                f"{path}: shapes[{i}] ({sh['label']!r}) has {len(pts)} points, a polygon needs 3"
            )
        if polygon_area(pts) <= 0:
            raise DatasetError(
                f"{path}: shapes[{i}] ({sh['label']!r}) encloses no area (no instance can match it)"
            )
        gid = sh.get("group_id")
        if gid is not None and (not isinstance(gid, int) or isinstance(gid, bool)):
            raise DatasetError(
                f"{path}: shapes[{i}] has group_id {gid!r}, not an integer (labelme refuses it)"
            )
        key = (sh["label"], gid) if gid is not None else (sh["label"], None, i)
        groups.setdefault(key, []).append(pts.reshape(-1).tolist())
    out: dict[Category, list[dict]] = {c: [] for c in CATEGORIES}
    for key, seg in groups.items():
        mapped = mapper(key[0], f"{path}: label {key[0]!r}", category)
        if mapped is None:
            count_in(left, key[0])
            continue
        c, k = mapped
        box, area = box_and_area(seg)
        out[c].append({"image_id": 0, "category_id": k + 1, "segmentation": seg, "area": area, "bbox": box,
                       "iscrowd": 0})  # fmt: skip
    return out


def _read_labelme_file(f: Path, i: int, embedded: Path, p: Prepared, mapper: ClassMapper,
                       category: Category | None, report: ImportReport) -> None:  # fmt: skip
    """One LabelMe file as image ``i`` of ``p``: its image (beside it, or its ``imageData`` written
    into ``embedded``), sized upright as labelme shows it, and its instances."""
    data = read_json(f, DatasetError, "LabelMe file")
    if not isinstance(data, dict) or "shapes" not in data:
        raise DatasetError(f"{f}: not a LabelMe file (no 'shapes')")
    img = _labelme_image(f, data, embedded)
    (w, h), _, o = upright.sizes(img)  # as labelme shows it: upright
    if o is not upright.Orientation.NORMAL:
        p.turned |= {img}
    jw, jh = data.get("imageWidth"), data.get("imageHeight")
    if isinstance(jw, int) and isinstance(jh, int) and (jw, jh) != (w, h):
        raise DatasetError(f"{f}: 'imageWidth' x 'imageHeight' is {jw}x{jh}, the image {img.name} is {w}x{h}")
    p.images.append({"id": i, "file_name": img.name, "width": w, "height": h})
    p.sources[i] = img
    left = report.left_out.setdefault(p.split, {})
    skipped = report.shapes_skipped.setdefault(p.split, {})
    for c, v in _labelme_instances(f, data, mapper, category, left, skipped).items():
        p.anns[c] += [{**a, "image_id": i} for a in v]


def import_labelme(
    out: str | Path,
    folder: str | Path,
    split: Split,
    category: Category | None = None,
    opts: ImportOptions | None = None,
    progress: Callable[[int], object] | None = None,
) -> ImportReport:
    """A folder of LabelMe JSON files (one per image, the image beside it or embedded) -> a MOMA
    dataset at ``out`` with one split; ``category`` restricts the classes to one category's."""
    out, folder, opts = Path(out), Path(folder), opts or ImportOptions()
    if not folder.is_dir():
        raise DatasetError(f"{folder}: {'is not a folder' if folder.exists() else 'folder not found'}")
    files = sorted(folder.glob("*.json"))
    if not files:
        raise DatasetError(f"{folder}: no LabelMe JSON files (*.json) in it")
    mapper = ClassMapper(opts.class_map, opts.other_classes)
    report = ImportReport(out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        embedded_dir = tempfile.TemporaryDirectory(prefix=f".{out.name}.embedded-", dir=out.parent)
    except OSError as e:
        raise cannot_write(out, e) from None
    with embedded_dir as embedded:
        p = Prepared(split, [], {c: [] for c in CATEGORIES}, {})
        for i, f in enumerate(files, 1):
            try:
                _read_labelme_file(f, i, Path(embedded), p, mapper, category, report)
            except OutputError as e:  # the copy of an embedded image, beside OUT: name OUT
                raise cannot_write(out, e) from None
        if len({im["file_name"] for im in p.images}) != len(p.images):
            raise DatasetError(f"{folder}: two LabelMe files name images with the same file name")
        prov = {"tool": "momaviz import labelme", "category": category.value if category else None,
                "splits": {split.value: {"folder": str(folder),
                                         "files": [{"path": str(f), "sha256": sha256_file(f)} for f in files]}}}  # fmt: skip
        p.owned = frozenset(s for s in p.sources.values() if s.parent == Path(embedded))
        return write_import(out, [p], report, mapper, opts, prov, progress)
