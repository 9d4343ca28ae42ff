"""`momaviz export yolo`: the layout Ultralytics and YOLOv5 read, checked by their rules without them.

The rules (``shared/INTEROP.md``): the yaml's folders are resolved, images are listed in the resolved
folder, and each label is the image path with its last ``/images/`` replaced by ``/labels/`` and the
extension by ``.txt``; classes 0-based, coordinates normalised; ``names`` in class order.
"""

from __future__ import annotations

import glob
import json
import os
from pathlib import Path

import numpy as np
import pytest
import yaml

from momaviz.data.dataset import load_split
from momaviz.data.taxonomy import CLASSES, SPLITS, Category, Split
from tests.conftest import assert_one_line_error, run_cli


def _img2label(path: str) -> str:
    """Ultralytics' ``img2label_paths`` for one image."""
    sa, sb = f"{os.sep}images{os.sep}", f"{os.sep}labels{os.sep}"
    return sb.join(path.rsplit(sa, 1)).rsplit(".", 1)[0] + ".txt"


def _images(data: dict, key: str) -> list[str]:
    root = Path(data["path"])
    folder = (root / data[key]).resolve()  # what Ultralytics does with each yaml folder
    return sorted(
        f for f in glob.glob(str(folder / "**" / "*.*"), recursive=True) if f.endswith((".jpg", ".png"))
    )


@pytest.fixture(scope="module")
def exported(tiny_root, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("yolo") / "y"
    code, stdout, err = run_cli("export", "yolo", tiny_root, out, "--category", "grasp_types")
    assert code == 0, err
    assert "hardlink" in stdout
    return out


def test_the_yaml_names_the_splits_and_classes_in_order(exported):
    data = yaml.safe_load((exported / "data.yaml").read_text())
    assert data["path"] == str(exported.resolve())
    assert (data["train"], data["val"], data["test"]) == ("images/train-s", "images/val-s1", "images/test-s")
    assert data["names"] == dict(enumerate(CLASSES[Category.GRASP_TYPES]))
    for s in SPLITS:
        per = yaml.safe_load((exported / f"{s.value}.yaml").read_text())
        assert per["val"] == f"images/{s.value}" and per["train"] == "images/train-s"


@pytest.mark.parametrize("split", SPLITS)
def test_every_image_has_its_label_where_ultralytics_looks(exported, tiny_root, split):
    data = yaml.safe_load((exported / f"{split.value}.yaml").read_text())
    ims = _images(data, "val")
    gt = load_split(tiny_root, split)
    assert [Path(p).name for p in ims] == sorted(r.file_name for r in gt.images)
    by_name = {r.file_name: r for r in gt.images}
    nc = len(data["names"])
    for p in ims:
        label = Path(_img2label(p))
        assert label.is_file(), label
        rec = by_name[Path(p).name]
        lines = [ln.split() for ln in label.read_text().splitlines()]
        want = [i for i in rec.of(Category.GRASP_TYPES) if i.polygons]
        assert len(lines) == len(want)
        for parts, inst in zip(lines, want, strict=True):
            assert int(parts[0]) == inst.class_id and 0 <= int(parts[0]) < nc
            xy = np.array(parts[1:], float).reshape(-1, 2)
            assert (xy >= 0).all() and (xy <= 1).all()
            if len(inst.polygons) == 1:  # the ring is the polygon, to the 6 decimals YOLO TXT keeps
                np.testing.assert_allclose(
                    xy * (rec.width, rec.height), inst.polygons[0], atol=1e-6 * rec.width + 1e-9
                )
        # the image is the dataset's own file (a hard link here), not a copy of other bytes
        assert Path(p).read_bytes() == gt.image_path(rec).read_bytes()


def test_the_export_records_where_it_came_from(exported, tiny_root):
    doc = json.loads((exported / "export.json").read_text())
    assert doc["source"]["root"] == str(tiny_root) and doc["category"] == "grasp_types"
    assert doc["splits"]["val-s1"]["images"] == len(load_split(tiny_root, Split.VAL_S1).images)


def test_symlinks_to_single_files_are_followed_as_ultralytics_does(tiny_root, tmp_path):
    out = tmp_path / "y"
    code, _, err = run_cli("export", "yolo", tiny_root, out, "--category", "objects", "--split", "val-s1",
                           "--link", "symlink")  # fmt: skip
    assert code == 0, err
    data = yaml.safe_load((out / "val-s1.yaml").read_text())
    ims = _images(data, "val")
    assert ims and all(Path(p).is_symlink() for p in ims)
    assert all(Path(_img2label(p)).is_file() for p in ims)  # the folder is real: labels sit beside it
    assert not (out / "train-s.yaml").exists()


def test_the_same_command_writes_the_same_bytes(tiny_root, tmp_path):
    outs = []
    for name in ("a", "b"):
        code, _, err = run_cli("export", "yolo", tiny_root, tmp_path / name, "--category", "task_regions",
                               "--split", "val-s2", "--link", "copy")  # fmt: skip
        assert code == 0, err
        outs.append(
            {p.relative_to(tmp_path / name): p.read_bytes() for p in sorted((tmp_path / name).rglob("*.txt"))}
        )
    assert outs[0] == outs[1] and outs[0]


def test_an_existing_folder_is_kept_and_a_missing_image_leaves_nothing(tiny_copy, tmp_path):
    out = tmp_path / "y"
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    code, _, err = run_cli("export", "yolo", tiny_copy, out, "--category", "objects")
    assert_one_line_error(code, err, 2, str(out), "--overwrite")
    assert (out / "keep.txt").read_text() == "mine"
    victim = sorted((tiny_copy / "test-i" / "images").iterdir())[0]
    victim.unlink()
    code, _, err = run_cli("export", "yolo", tiny_copy, tmp_path / "z", "--category", "objects")
    assert_one_line_error(code, err, 2, str(victim), "not found")
    assert not (tmp_path / "z").exists() and not list(tmp_path.glob(".z*"))


def test_an_unknown_category_is_one_line(tiny_root, tmp_path):
    code, _, err = run_cli("export", "yolo", tiny_root, tmp_path / "y", "--category", "affordances")
    assert_one_line_error(code, err, 2, "affordances")
