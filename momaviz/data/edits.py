"""Copies of a dataset whose annotations are changed, never the dataset itself: the errors
``plant`` puts in and the fixes ``audit apply`` makes. Images are hard-linked (else copied), each
annotation file is read, changed by the caller and written, the manifest records what was done,
and the copy is built beside ``out`` and renamed into place only when whole."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from ..errors import UsageError
from ..importers.export import LinkMode, place
from ..io import atomic_dir, read_json, write_json_atomic
from .dataset import MANIFEST, annotation_path, available_splits, split_dir
from .taxonomy import CATEGORIES, Category, Split

Edit = Callable[[Split, Category, dict], None]  # change one annotation file (a COCO dict) in place


def edited_copy(
    root: Path,
    out: Path,
    edit: Edit,
    record: Callable[[], dict[str, object]],
    overwrite: bool = False,
    progress: Callable[[int], object] | None = None,
    finish: Callable[[Path], None] | None = None,
) -> None:
    """Copy ``root`` to ``out`` with every annotation file passed through ``edit``; ``record()``
    (called after the edits) gives the keys added to the copy's ``dataset.json``; ``finish(tmp)``
    writes more files into the copy or refuses it (before it is renamed into place)."""
    present = available_splits(root)
    if not present:
        raise UsageError(f"{root}: no MOMA split found")
    with atomic_dir(out, overwrite) as tmp:
        for s in present:
            (tmp / s.value / "annotations").mkdir(parents=True)
            (tmp / s.value / "images").mkdir()
            for img in sorted((split_dir(root, s) / "images").iterdir()):
                place(img, tmp / s.value / "images" / img.name, LinkMode.AUTO)
                if progress:
                    progress(1)
            for c in CATEGORIES:
                doc = read_json(annotation_path(root, s, c), UsageError, "annotation file")
                edit(s, c, doc)
                write_json_atomic(annotation_path(tmp, s, c), doc)
        manifest = (
            read_json(root / MANIFEST, UsageError, "dataset manifest") if (root / MANIFEST).is_file() else {}
        )
        write_json_atomic(tmp / MANIFEST, {**manifest, **record()}, indent=1)
        if finish is not None:
            finish(tmp)
