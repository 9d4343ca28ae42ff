"""Known errors, planted (``momaviz plant``): a copy of a dataset whose ground truth carries
annotation errors of four kinds, each at ``rate`` of a category's instances per split, and
``planted.json`` beside it saying exactly which. What ``audit`` is measured against
(``scripts/bench_audit.py``): it can only be right about errors it is told of.

- ``missing``: an instance removed (its class and geometry kept in ``planted.json``);
- ``wrong_class``: an instance relabelled with another class of its category (none that an
  instance on the same place has: a carry region on a handle that is also use is not relabelled use);
- ``bad_location``: an instance's polygons moved in one of eight directions so that its box
  overlaps where it was at IoU 0.25 (60% of its width or height sideways, 37% of both
  diagonally), inside the image and off the other instances;
- ``spurious``: a new instance on empty ground: the polygons of another instance of the split, of
  a random class, placed where no instance of the category lies or lay before (box IoU < 0.05 with
  each, moved and removed ones included).

No two planted errors share a place (their boxes overlap at IoU < 0.1). The images are hard-linked (else copied); every other annotation and the image lists stay as
they are; the copy is written beside ``out`` and renamed into place, and passes ``check``.
Deterministic: the same dataset, rate and seed plant the same errors.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Sequence
from pathlib import Path

import msgspec
import numpy as np
from pycocotools import mask as mask_utils

from ..errors import UsageError
from ..importers.common import box_and_area
from ..io import read_json
from .dataset import available_splits
from .edits import edited_copy
from .taxonomy import CLASSES, EVAL_SPLITS, Category, Split

PLANTED = "planted.json"
KINDS = ("missing", "wrong_class", "bad_location", "spurious")
SHIFT = 0.6  # bad_location: the move, as a share of the box's width or height (box IoU 0.25)
SHIFT_DIAGONAL = 0.368  # the same box IoU, moved along both axes: (1 - f)^2 / (2 - (1 - f)^2) = 0.25


class Planted(msgspec.Struct, omit_defaults=True):
    """One planted error. ``annotation_id``: in the copy (for ``missing``: the removed one's id
    in the original); ``class_name`` the class in the copy, ``original_class`` the true one (None
    for ``spurious``); ``bbox`` xywh pixels in the copy, ``original_bbox`` the true one."""

    kind: str
    split: str
    category: str
    image_id: int
    annotation_id: int
    class_name: str
    bbox: list[float]
    original_class: str | None = None
    original_bbox: list[float] | None = None
    original_segmentation: list[list[float]] | None = None


class PlantDoc(msgspec.Struct):
    source: str
    rate: float
    seed: int
    errors: list[Planted]


def _box(seg: list[list[float]]) -> list[float]:
    return box_and_area(seg)[0]


def _moved(seg: list[list[float]], dx: float, dy: float, w: int, h: int) -> list[list[float]]:
    out = []
    for p in seg:
        xy = np.asarray(p, np.float64).reshape(-1, 2) + (dx, dy)
        xy[:, 0] = np.clip(xy[:, 0], 0, w)
        xy[:, 1] = np.clip(xy[:, 1], 0, h)
        out.append([round(float(v), 2) for v in xy.reshape(-1)])
    return out


def _shift(
    a: dict, im: dict, others: list[list[float]], rng: np.random.Generator
) -> list[list[float]] | None:
    """``a``'s polygons moved by ``SHIFT`` of its box in a direction that keeps it inside the image
    and off the other instances (``others``: boxes, box IoU < 0.1)."""
    x, y, bw, bh = _box(a["segmentation"])
    dirs = [(sx, sy) for sx in (-1, 0, 1) for sy in (-1, 0, 1) if (sx, sy) != (0, 0)]
    for k in rng.permutation(len(dirs)):
        sx, sy = dirs[k]
        f = SHIFT_DIAGONAL if sx and sy else SHIFT
        dx, dy = sx * f * bw, sy * f * bh
        inside = x + dx >= 0 and x + bw + dx <= im["width"] and y + dy >= 0 and y + bh + dy <= im["height"]
        if inside and all(_iou([x + dx, y + dy, bw, bh], b) < 0.1 for b in others):
            return _moved(a["segmentation"], dx, dy, im["width"], im["height"])
    return None


def _empty_place(
    seg: list[list[float]], im: dict, boxes: list[list[float]], rng: np.random.Generator
) -> list[list[float]] | None:
    """``seg`` moved to a random place in ``im`` where its box overlaps none of ``boxes``."""
    x, y, bw, bh = _box(seg)
    if bw >= im["width"] or bh >= im["height"]:
        return None
    for _ in range(30):
        nx, ny = rng.uniform(0, im["width"] - bw), rng.uniform(0, im["height"] - bh)
        if not boxes or float(np.max(mask_utils.iou([[nx, ny, bw, bh]], boxes, [0] * len(boxes)))) < 0.05:
            return _moved(seg, nx - x, ny - y, im["width"], im["height"])
    return None


def _iou(a: list[float], b: list[float]) -> float:
    return float(mask_utils.iou([a], [b], [0])[0][0])


def _pick(anns: list[dict], n: int, rng: np.random.Generator) -> tuple[list[dict], list[dict], list[dict]]:
    """``n`` instances for each of missing, wrong_class and bad_location, in a random order, none
    overlapping another chosen one on its image (box IoU < 0.1): one error per place, so each
    planted error is one error (regions of two classes that coincide, carry and use, make a pair of
    errors on one place read as a third kind)."""
    out: list[list[dict]] = [[], [], []]
    taken: dict[int, list[list[float]]] = {}
    for i in rng.permutation(len(anns)):
        a = anns[int(i)]
        k = next((k for k in range(3) if len(out[k]) < n), None)
        if k is None:
            break
        if any(_iou(a["bbox"], b) >= 0.1 for b in taken.get(a["image_id"], [])):
            continue
        taken.setdefault(a["image_id"], []).append(a["bbox"])
        out[k].append(a)
    return out[0], out[1], out[2]


def _plant_file(doc: dict, split: Split, c: Category, rate: float, rng: np.random.Generator) -> list[Planted]:
    """Plant errors into one category file (a COCO dict, changed in place)."""
    names = CLASSES[c]
    ims = {im["id"]: im for im in doc["images"]}
    anns = [a for a in doc["annotations"] if not a.get("iscrowd") and isinstance(a.get("segmentation"), list)]
    n = int(round(rate * len(anns)))
    if n == 0 or len(anns) < 4 * n:
        return []
    missing, wrong, moved = _pick(anns, n, rng)
    out: list[Planted] = []
    by_img: dict[int, list[list[float]]] = {}  # where instances are, before and after: no spurious one there
    for a in doc["annotations"]:
        by_img.setdefault(a["image_id"], []).append(list(a["bbox"]))
    gone = {a["id"] for a in missing}
    for a in missing:
        out.append(Planted("missing", split.value, c.value, a["image_id"], a["id"], names[a["category_id"] - 1],
                           _box(a["segmentation"]), names[a["category_id"] - 1], _box(a["segmentation"]),
                           a["segmentation"]))  # fmt: skip
    doc["annotations"] = [a for a in doc["annotations"] if a["id"] not in gone]
    for a in wrong:
        if len(names) < 2:
            break
        old = a["category_id"]
        twins = {b["category_id"] for b in doc["annotations"] if b["image_id"] == a["image_id"]
                 and _iou(b["bbox"], a["bbox"]) >= 0.5}  # fmt: skip
        choices = [k for k in range(1, len(names) + 1) if k not in twins | {old}]
        if not choices:
            continue
        a["category_id"] = int(rng.choice(choices))
        out.append(Planted("wrong_class", split.value, c.value, a["image_id"], a["id"], names[a["category_id"] - 1],
                           a["bbox"], names[old - 1], a["bbox"]))  # fmt: skip
    for a in moved:
        others = [b["bbox"] for b in doc["annotations"] if b["image_id"] == a["image_id"] and b is not a]
        seg = _shift(a, ims[a["image_id"]], others, rng)
        if seg is None:
            continue
        before = a["bbox"]
        a["segmentation"] = seg
        a["bbox"], a["area"] = box_and_area(seg)
        by_img[a["image_id"]].append(a["bbox"])
        out.append(Planted("bad_location", split.value, c.value, a["image_id"], a["id"], names[a["category_id"] - 1],
                           a["bbox"], names[a["category_id"] - 1], before))  # fmt: skip
    next_id = max((a["id"] for a in doc["annotations"]), default=0) + 1
    img_ids = sorted(ims)
    for _ in range(n):
        src = anns[int(rng.integers(len(anns)))]
        iid = img_ids[int(rng.integers(len(img_ids)))]
        im = ims[iid]
        seg = _empty_place(src["segmentation"], im, by_img.get(iid, []), rng)
        if seg is None:
            continue
        cls = int(rng.integers(1, len(names) + 1))
        box, area = box_and_area(seg)
        a = {"id": next_id, "image_id": iid, "category_id": cls, "segmentation": seg, "bbox": box, "area": area,
             "iscrowd": 0}  # fmt: skip
        next_id += 1
        doc["annotations"].append(a)
        by_img.setdefault(iid, []).append(a["bbox"])
        out.append(Planted("spurious", split.value, c.value, iid, a["id"], names[cls - 1], a["bbox"]))
    return out


def plant_errors(
    root: str | Path,
    out: str | Path,
    rate: float,
    seed: int = 0,
    splits: Sequence[Split] | None = None,
    overwrite: bool = False,
    progress: Callable[[int], object] | None = None,
) -> PlantDoc:
    """Copy the dataset at ``root`` to ``out`` with errors planted in ``splits`` (default: the
    evaluation splits present); returns what was planted (also ``out/planted.json``)."""
    root, out = Path(root), Path(out)
    if not 0 < rate <= 0.2:
        raise UsageError(
            f"--rate must be in (0, 0.2] (a share of each category's instances per kind), got {rate}"
        )
    present = available_splits(root)
    chosen = [s for s in (splits or EVAL_SPLITS) if s in present]
    rng = np.random.default_rng(seed)
    errors: list[Planted] = []

    def edit(s: Split, c: Category, doc: dict) -> None:
        if s in chosen:
            errors.extend(_plant_file(doc, s, c, rate, rng))

    def record() -> dict[str, object]:
        return {
            "planted": {
                "source": str(root),
                "rate": rate,
                "seed": seed,
                "errors": len(errors),
                "file": PLANTED,
            }
        }

    def finish(tmp: Path) -> None:
        (tmp / PLANTED).write_text(
            json.dumps(msgspec.to_builtins(PlantDoc(str(root), rate, seed, errors)), indent=1)
        )

    edited_copy(root, out, edit, record, overwrite, progress, finish)
    result = PlantDoc(str(root), rate, seed, errors)
    return result


def read_planted(path: Path) -> PlantDoc:
    return msgspec.convert(read_json(path, UsageError, "planted errors file"), PlantDoc)
