"""Where foregrounds come from: the built-in library, or a folder of RGBA PNGs with LabelMe files.

Folder layout (the thesis's own foreground format)::

    FG/manifest.json
        {"resolution": 1.0, "objects": [{"id": "mug-07", "class": "cup", "set": "standard", "role": "train",
                      "images": [{"file": "mug-07_a.png", "pose": "train"}, {"file": "mug-07_b.png", "pose": "val"}]}]}
    FG/mug-07_a.png                  RGBA, the object's box aligned to (0, 0)
    FG/mug-07_a.objects.json         LabelMe: the object polygon(s), label = object class
    FG/mug-07_a.grasp_types.json     LabelMe: one polygon per part, label = grasp type
    FG/mug-07_a.task_regions.json    LabelMe: task-region polygons, label = task

``set`` is standard or irregular; ``role`` (standard objects only) is train (Train-S, Val-S1, Val-S2)
or test (Test-S); ``pose`` is train (Train-S, Val-S1) or val (Val-S2). ``resolution`` (default 1.0) says what share of thesis size the images are, so the
mini preset (resolution 0.25) shrinks full-size foregrounds by 4 and leaves 0.25 ones as they are.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np

from ..data import upright
from ..data.geometry import mask_to_polygons, rasterize
from ..data.labels import labelme_dict, read_labelme
from ..data.taxonomy import CATEGORIES, CLASSES, Category, Split
from ..errors import DatasetError
from ..io import atomic_dir, read_json, write_bytes_atomic, write_json_atomic
from .foreground import Foreground
from .library import build_library, render

FgKey = tuple[str, int]  # (object id, pose index) or (file, 0)


class ForegroundSource(Protocol):
    """Foreground candidates per split and object class, and the foreground of a key."""

    def candidates(self, split: Split) -> dict[int, list[FgKey]]: ...

    def get(self, key: FgKey) -> Foreground: ...

    def describe(self) -> str: ...


def _role_for(split: Split) -> tuple[str, str]:
    """(object role, pose set) a split draws its foregrounds from (Table 3.4)."""
    return {
        Split.TRAIN_S: ("train", "train"),
        Split.VAL_S1: ("train", "train"),
        Split.VAL_S2: ("train", "val"),
        Split.TEST_S: ("test", "train"),
        Split.TEST_I: ("irregular", "train"),
    }[split]


class BuiltinSource:
    def __init__(self, seed: int, resolution: float) -> None:
        self.seed, self.resolution = seed, resolution
        self.entries = {e.spec.object_id: e for e in build_library(seed)}

    def describe(self) -> str:
        return "builtin"

    def candidates(self, split: Split) -> dict[int, list[FgKey]]:
        role, poses = _role_for(split)
        out: dict[int, list[FgKey]] = {i: [] for i in range(len(CLASSES[Category.OBJECTS]))}
        for e in self.entries.values():
            if e.role != role:
                continue
            n_train = len(e.train_poses)
            idx = range(n_train) if poses == "train" else range(n_train, n_train + len(e.val_poses))
            out[CLASSES[Category.OBJECTS].index(e.spec.class_name)].extend((e.spec.object_id, i) for i in idx)
        return out

    @functools.lru_cache(maxsize=512)  # noqa: B019 - one source per worker process, lives as long
    def get(self, key: FgKey) -> Foreground:
        e = self.entries[key[0]]
        poses = e.train_poses + e.val_poses
        return render(e.spec, poses[key[1]], f"{key[0]}/pose-{key[1]:02d}", self.resolution)


class FolderSource:
    def __init__(self, directory: Path, resolution: float = 1.0) -> None:
        self.dir = Path(directory)
        self.resolution = resolution
        mpath = self.dir / "manifest.json"
        data = read_json(mpath, DatasetError, "foreground manifest")
        if not isinstance(data, dict) or not isinstance(data.get("objects"), list):
            raise DatasetError(f"{mpath}: not a foreground manifest (no 'objects' list)")
        native = data.get("resolution", 1.0)
        if not isinstance(native, int | float) or native <= 0:
            raise DatasetError(f"{mpath}: 'resolution' must be a positive number")
        self.resolution = resolution / float(native)
        self.items: list[tuple[str, str, str, str, str]] = []  # file, object id, class, role, pose
        for i, o in enumerate(data["objects"]):
            try:
                oid, cls, oset = o["id"], o["class"], o.get("set", "standard")
                role = "irregular" if oset == "irregular" else o.get("role", "train")
                imgs = o["images"]
            except (KeyError, TypeError):
                raise DatasetError(f"{mpath}: objects[{i}] needs 'id', 'class' and 'images'") from None
            if cls not in CLASSES[Category.OBJECTS]:
                raise DatasetError(f"{mpath}: objects[{i}] class {cls!r} is not an object class")
            if role not in ("train", "test", "irregular"):
                raise DatasetError(f"{mpath}: objects[{i}] role {role!r} must be train or test")
            for j, im in enumerate(imgs):
                if not isinstance(im, dict) or "file" not in im:
                    raise DatasetError(f"{mpath}: objects[{i}].images[{j}] needs a 'file'")
                pose = im.get("pose", "train")
                if pose not in ("train", "val"):
                    raise DatasetError(
                        f"{mpath}: objects[{i}].images[{j}] pose {pose!r} must be train or val"
                    )
                if not (self.dir / im["file"]).is_file():
                    raise DatasetError(
                        f"{self.dir / im['file']}: foreground image not found (objects[{i}].images[{j}])"
                    )
                self.items.append((im["file"], oid, cls, role, pose))

    def describe(self) -> str:
        return str(self.dir)

    def candidates(self, split: Split) -> dict[int, list[FgKey]]:
        role, poses = _role_for(split)
        out: dict[int, list[FgKey]] = {i: [] for i in range(len(CLASSES[Category.OBJECTS]))}
        for f, _oid, cls, r, p in self.items:
            if r == role and p == poses:
                out[CLASSES[Category.OBJECTS].index(cls)].append((f, 0))
        return out

    @functools.lru_cache(maxsize=512)  # noqa: B019
    def get(self, key: FgKey) -> Foreground:
        return load_labelme_foreground(
            self.dir / key[0], self.resolution, next(i[1] for i in self.items if i[0] == key[0])
        )


def load_labelme_foreground(png: Path, resolution: float = 1.0, object_id: str | None = None) -> Foreground:
    """Read one RGBA PNG and its three LabelMe files into a ``Foreground`` (masks rasterised)."""
    try:
        rgba = upright.read_rgba(png)  # upright, as LabelMe shows it to the annotator
    except DatasetError:
        rgba = None
    if rgba is None:
        raise DatasetError(f"{png}: not an RGBA PNG")
    h, w = rgba.shape[:2]
    layers: dict[Category, list[tuple[int, np.ndarray]]] = {}
    for c in CATEGORIES:
        path = png.with_suffix(f".{c.value}.json")
        lw, lh, shapes = read_labelme(path, c)
        if (lw, lh) != (w, h):
            raise DatasetError(f"{path}: imageWidth/imageHeight {lw}x{lh} differ from the PNG's {w}x{h}")
        items = [(CLASSES[c].index(label), rasterize([pts], h, w).astype(bool)) for label, pts in shapes]
        if c is Category.OBJECTS:
            if not items or len({k for k, _ in items}) != 1:
                raise DatasetError(f"{path}: needs the polygon(s) of exactly one object class")
            items = [(items[0][0], np.logical_or.reduce([m for _, m in items]))]
        layers[c] = items
    if resolution != 1.0:
        nw, nh = max(int(round(w * resolution)), 1), max(int(round(h * resolution)), 1)
        rgba = cv2.resize(rgba, (nw, nh), interpolation=cv2.INTER_AREA)
        layers = {
            c: [
                (k, cv2.resize(m.astype(np.uint8), (nw, nh), interpolation=cv2.INTER_NEAREST) > 0)
                for k, m in v
            ]
            for c, v in layers.items()
        }
    oid = object_id or png.stem
    return Foreground(oid, f"{oid}/{png.stem}", "standard", rgba, layers)


def export_builtin(out: Path, seed: int = 0, resolution: float = 1.0, overwrite: bool = False) -> int:
    """Write the built-in library in the folder layout above; returns the number of foreground
    images. Written in a temporary folder renamed onto ``out`` at the end (all or nothing)."""
    with atomic_dir(Path(out), overwrite) as tmp:
        return _export_builtin(tmp, seed, resolution)


def _export_builtin(out: Path, seed: int, resolution: float) -> int:
    src = BuiltinSource(seed, resolution)
    objects = []
    n = 0
    for oid, e in src.entries.items():
        images = []
        for i in range(len(e.train_poses) + len(e.val_poses)):
            fg = src.get((oid, i))
            stem = f"{oid}_pose{i:02d}"
            ok, png = cv2.imencode(".png", cv2.cvtColor(fg.rgba, cv2.COLOR_RGBA2BGRA))
            write_bytes_atomic(out / f"{stem}.png", png.tobytes())
            h, w = fg.rgba.shape[:2]
            for c in CATEGORIES:
                shapes = [
                    (CLASSES[c][k], p) for k, m in fg.layers[c] for p in mask_to_polygons(m.astype(np.uint8))
                ]
                write_json_atomic(
                    out / f"{stem}.{c.value}.json", labelme_dict(f"{stem}.png", w, h, shapes), indent=1
                )
            images.append({"file": f"{stem}.png", "pose": "train" if i < len(e.train_poses) else "val"})
            n += 1
        entry = {"id": oid, "class": e.spec.class_name, "set": e.spec.object_set, "images": images}
        if e.role != "irregular":
            entry["role"] = e.role
        objects.append(entry)
    write_json_atomic(out / "manifest.json", {"resolution": resolution, "objects": objects}, indent=1)
    return n
