"""A MOMA dataset as a YOLO-seg dataset that Ultralytics and YOLOv5 train and validate on as it is.

Layout (one category; what ``../shared/INTEROP.md`` says the YOLO tools read)::

    OUT/images/<split>/<file>     links to (or copies of) the dataset's images
    OUT/labels/<split>/<stem>.txt ``class x1 y1 ... xn yn``, 0-based class, normalised to [0, 1]
    OUT/data.yaml                 path (absolute), train: Train-S, val: Val-S1, test: Test-S, names
    OUT/<split>.yaml              the same with ``val:`` that split, for ``yolo val data=...``
    OUT/export.json               where it came from: source root, category, counts, link mode

The YOLO tools find a label by replacing the last ``/images/`` of the image's path with
``/labels/``, after resolving the folder named in the yaml: a linked *folder* sends them to the
real folder's side, so every image is linked one by one (a hard link where the file system allows,
else an absolute symbolic link, else a copy) inside a real folder.
"""

from __future__ import annotations

import logging
import os
import shutil
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path

import yaml

from .. import __version__
from ..data.dataset import MANIFEST, SplitData, available_splits, load_split
from ..data.labels import yolo_lines
from ..data.taxonomy import CLASSES, Category, Split
from ..errors import DatasetError
from ..io import atomic_dir, sha256_file, write_bytes_atomic, write_json_atomic

log = logging.getLogger(__name__)
EXPORT_FORMAT = "momaviz-yolo-export"


class LinkMode(StrEnum):
    AUTO = "auto"  # hard link, else symbolic link, else copy
    HARDLINK = "hardlink"
    SYMLINK = "symlink"
    COPY = "copy"


@dataclass
class ExportReport:
    out: Path
    category: Category
    images: dict[Split, int] = field(default_factory=dict)
    instances: dict[Split, int] = field(default_factory=dict)
    links: dict[str, int] = field(default_factory=dict)  # how many images were placed each way
    yamls: list[Path] = field(default_factory=list)


def place(src: Path, dst: Path, mode: LinkMode) -> LinkMode:
    """Put ``src`` at ``dst`` the way ``mode`` says; returns the way used."""
    tries = [LinkMode.HARDLINK, LinkMode.SYMLINK, LinkMode.COPY] if mode is LinkMode.AUTO else [mode]
    for i, how in enumerate(tries):
        try:
            if how is LinkMode.HARDLINK:
                os.link(src, dst)
            elif how is LinkMode.SYMLINK:
                os.symlink(src.resolve(), dst)
            else:
                shutil.copy2(src, dst)
            return how
        except OSError as e:
            if i == len(tries) - 1:
                raise DatasetError(f"{src}: cannot {how.value} it to {dst} ({e.strerror or e})") from None
    raise AssertionError("unreachable")


def yaml_text(out: Path, train: Split, val: Split, test: Split | None, category: Category, note: str) -> str:
    """A YOLO ``data.yaml`` (``path`` absolute: Ultralytics resolves a relative one elsewhere)."""
    doc: dict = {"path": str(out.resolve()), "train": f"images/{train.value}", "val": f"images/{val.value}"}
    if test is not None:
        doc["test"] = f"images/{test.value}"
    doc["names"] = dict(enumerate(CLASSES[category]))
    return f"# {note}\n" + yaml.safe_dump(doc, sort_keys=False, allow_unicode=True)


def _write_split(tmp: Path, d: SplitData, category: Category, link: LinkMode, report: ExportReport,
                 progress: Callable[[int], object] | None) -> None:  # fmt: skip
    """One split's images (placed by ``link``) and label files (empty where an image has none)."""
    s = d.split
    (tmp / "images" / s.value).mkdir(parents=True)
    (tmp / "labels" / s.value).mkdir(parents=True)
    n_inst = 0
    for rec in d.images:
        how = place(d.image_path(rec), tmp / "images" / s.value / rec.file_name, link)
        report.links[how.value] = report.links.get(how.value, 0) + 1
        lines = yolo_lines(rec, category)
        n_inst += len(lines)
        (tmp / "labels" / s.value / f"{rec.stem}.txt").write_text("".join(f"{ln}\n" for ln in lines))
        if progress:
            progress(1)
    report.images[s], report.instances[s] = len(d.images), n_inst


def _write_yamls(tmp: Path, root: Path, out: Path, splits: tuple[Split, ...], category: Category,
                 report: ExportReport) -> None:  # fmt: skip
    """``data.yaml`` (train, val, test as the YOLO tools expect them) and one ``<split>.yaml`` per
    split (that split as ``val``, for ``yolo val``)."""
    train = Split.TRAIN_S if Split.TRAIN_S in splits else splits[0]
    val = Split.VAL_S1 if Split.VAL_S1 in splits else next((s for s in splits if s is not train), train)
    test = Split.TEST_S if Split.TEST_S in splits else None
    note = f"momaviz export yolo: {category.value} of {root}"
    write_bytes_atomic(tmp / "data.yaml", yaml_text(out, train, val, test, category, note).encode())
    report.yamls.append(out / "data.yaml")
    for s in splits:
        write_bytes_atomic(tmp / f"{s.value}.yaml", yaml_text(out, train, s, None, category, note).encode())
        report.yamls.append(out / f"{s.value}.yaml")


def export_yolo(
    root: str | Path,
    out: str | Path,
    category: Category,
    splits: tuple[Split, ...] | None = None,
    link: LinkMode = LinkMode.AUTO,
    overwrite: bool = False,
    progress: Callable[[int], object] | None = None,
) -> ExportReport:
    """Write the YOLO dataset of ``category`` for ``splits`` (default: every split present).

    The dataset's files are read (and checked) before anything is written; the export is built in a
    temporary folder and renamed onto ``out``. Images without instances get an empty label file."""
    root, out, link = Path(root), Path(out), LinkMode(link)
    splits = tuple(splits or available_splits(root))
    if not splits:
        raise DatasetError(f"{root}: no MOMA split found")
    datas = {s: load_split(root, s) for s in splits}
    for d in datas.values():
        for rec in d.images:
            if not d.image_path(rec).is_file():
                raise DatasetError(f"{d.image_path(rec)}: image {rec.id} of {d.split.display} not found")
    report = ExportReport(out, category)
    with atomic_dir(out, overwrite) as tmp:
        for d in datas.values():
            _write_split(tmp, d, category, link, report, progress)
        _write_yamls(tmp, root, out, splits, category, report)
        src_manifest = root / MANIFEST
        write_json_atomic(
            tmp / "export.json",
            {
                "format": EXPORT_FORMAT,
                "momaviz_version": __version__,
                "source": {"root": str(root),
                           "manifest_sha256": sha256_file(src_manifest) if src_manifest.is_file() else None},
                "category": category.value,
                "names": list(CLASSES[category]),
                "splits": {s.value: {"images": report.images[s], "instances": report.instances[s]} for s in splits},
                "links": report.links,
            },
            indent=1,
        )  # fmt: skip
    log.info("%s: %s", out, ", ".join(f"{s.value} {n} images" for s, n in report.images.items()))
    return report
