"""`momaviz import coco|yolo`: datasets from elsewhere into the MOMA layout.

Sources are written by hand to the formats (a merged COCO file with another tool's class spellings,
a YOLO dataset as `export yolo` or Ultralytics lays it out), not with momaviz's dataset writer.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from momaviz.dataset import load_split
from momaviz.oracle import write_oracle_predictions
from momaviz.taxonomy import CATEGORIES, Category, Split
from tests.conftest import assert_one_line_error, run_cli
from tests.test_validate import pycocotools_ap


def merged_coco(
    root: Path, split: str, out: Path, spell=lambda n: n.replace("_", " ").title(), drop_area=True
) -> None:
    """One COCO file with the three categories' classes (ids offset), as another tool writes it."""
    cats, anns, images = [], [], None
    for c in CATEGORIES:
        d = json.loads((root / split / "annotations" / f"{c.value}.json").read_text())
        images = d["images"]
        off = len(cats)
        cats += [
            {"id": off + k["id"], "name": spell(k["name"]), "supercategory": "moma"} for k in d["categories"]
        ]
        for a in d["annotations"]:
            a = {**a, "id": len(anns) + 1, "category_id": a["category_id"] + off}
            if drop_area:
                a.pop("area")
            anns.append(a)
    out.write_text(json.dumps({"images": images, "annotations": anns, "categories": cats}))


def test_a_merged_coco_file_with_other_spellings_imports_and_scores_the_same(tiny_root, tmp_path):
    src = tmp_path / "all.json"
    merged_coco(tiny_root, "val-s1", src)
    out = tmp_path / "m"
    code, stdout, err = run_cli(
        "import", "coco", out, "--split", "val-s1", src, tiny_root / "val-s1" / "images"
    )
    assert code == 0, err
    assert "class 'Adducted Thumb' read as 'adducted_thumb'" in stdout
    code, _, err = run_cli("check", out)
    assert code == 0, err
    manifest = json.loads((out / "dataset.json").read_text())
    assert manifest["import"]["splits"]["val-s1"]["annotations"][0]["path"] == str(src)
    assert manifest["import"]["renamed_classes"]["Prismatic 4 Finger"] == "prismatic_4_finger"
    a, b = load_split(tiny_root, Split.VAL_S1), load_split(out, Split.VAL_S1)
    for c in CATEGORIES:
        assert [[i.class_id for i in r.of(c)] for r in a.images] == [
            [i.class_id for i in r.of(c)] for r in b.images
        ]
    # the same predictions score the same, and as pycocotools scores them on the original files
    pred = tmp_path / "pred"
    write_oracle_predictions(pred, {Split.VAL_S1: a})
    code, _, err = run_cli("eval", out, "--predictions", pred, "--split", "val-s1", "-o", tmp_path / "r.json")
    assert code == 0, err
    doc = json.loads((tmp_path / "r.json").read_text())
    for c in CATEGORIES:
        for t in ("bbox", "segm"):
            mine = list(doc["splits"]["val-s1"][c.value][t]["ap"].values())
            ref = pycocotools_ap(tiny_root, pred, c, t)
            np.testing.assert_allclose(
                [m for m in mine if m is not None], [r for r in ref if r is not None], atol=1e-9
            )


def test_one_file_per_category_with_a_class_map(tiny_root, tmp_path):
    files = []
    for c in CATEGORIES:
        d = json.loads((tiny_root / "test-s" / "annotations" / f"{c.value}.json").read_text())
        for k in d["categories"]:
            k["name"] = {"hammer": "Mallet"}.get(k["name"], k["name"])
        files.append(tmp_path / f"{c.value}-theirs.json")
        files[-1].write_text(json.dumps(d))
    (tmp_path / "map.json").write_text(json.dumps({"Mallet": "hammer"}))
    out = tmp_path / "m"
    code, _, err = run_cli("import", "coco", out, "--split", "test-s", ",".join(map(str, files)),
                           tiny_root / "test-s" / "images", "--class-map", tmp_path / "map.json")  # fmt: skip
    assert code == 0, err
    assert run_cli("check", out)[0] == 0
    n = sum(len(r.of(Category.OBJECTS)) for r in load_split(out, Split.TEST_S).images)
    assert n == sum(len(r.of(Category.OBJECTS)) for r in load_split(tiny_root, Split.TEST_S).images)


def test_export_then_import_gives_the_same_annotations(tiny_root, tmp_path):
    code, _, err = run_cli("export", "yolo", tiny_root, tmp_path / "y", "--category", "grasp_types")
    assert code == 0, err
    out = tmp_path / "back"
    code, _, err = run_cli(
        "import", "yolo", out, "--data", tmp_path / "y" / "data.yaml", "--category", "grasp_types"
    )
    assert code == 0, err
    assert run_cli("check", out, "--no-images")[0] == 0
    for s in (Split.TRAIN_S, Split.VAL_S1, Split.TEST_S):
        a = {r.file_name: r for r in load_split(tiny_root, s).images}
        b = load_split(out, s).images
        assert sorted(r.file_name for r in b) == sorted(a)
        for rb in b:
            ra = a[rb.file_name]
            ia, ib = [i for i in ra.of(Category.GRASP_TYPES) if i.polygons], rb.of(Category.GRASP_TYPES)
            assert [i.class_id for i in ia] == [i.class_id for i in ib]
            for x, y in zip(ia, ib, strict=True):
                if len(x.polygons) == 1:  # to the precision YOLO TXT keeps (6 decimals of the size)
                    np.testing.assert_allclose(y.polygons[0], x.polygons[0], atol=1e-6 * rb.width + 0.006)
                assert y.area == pytest.approx(x.area, rel=0.02, abs=2)  # bridged pieces: the same pixels


def test_import_yolo_with_other_class_spellings_and_a_split_map(tiny_root, tmp_path):
    run_cli("export", "yolo", tiny_root, tmp_path / "y", "--category", "task_regions", "--split", "val-s2")
    data = tmp_path / "y" / "val-s2.yaml"
    data.write_text(data.read_text().replace("handover", "Hand-Over").replace("carry", "CARRY"))
    args = ["--data", data, "--category", "task_regions", "--split-map", "val=val-s2"]
    code, _, err = run_cli("import", "yolo", tmp_path / "m", *args)
    # 'Hand-Over' normalises to 'hand_over', not a class: refused, with the way out named
    assert_one_line_error(code, err, 2, "names[1]", "'Hand-Over'", "--class-map")
    assert not (tmp_path / "m").exists()
    (tmp_path / "map.json").write_text(json.dumps({"Hand-Over": "handover"}))
    code, stdout, err = run_cli("import", "yolo", tmp_path / "m", *args, "--class-map", tmp_path / "map.json")
    assert code == 0, err
    assert "'CARRY' read as 'carry'" in stdout
    assert (tmp_path / "m" / "val-s2" / "annotations" / "task_regions.json").is_file()
    a = load_split(tiny_root, Split.VAL_S2).images
    b = load_split(tmp_path / "m", Split.VAL_S2).images
    assert sum(len(r.of(Category.TASK_REGIONS)) for r in a) == sum(
        len(r.of(Category.TASK_REGIONS)) for r in b
    )


def test_refusals_are_one_line_and_leave_nothing(tiny_root, tmp_path):
    src = tmp_path / "all.json"
    merged_coco(tiny_root, "val-s1", src, spell=lambda n: "spoon" if n == "cup" else n)
    out = tmp_path / "m"
    code, _, err = run_cli("import", "coco", out, "--split", "val-s1", src, tiny_root / "val-s1" / "images")
    assert_one_line_error(code, err, 2, str(src), "class 'spoon' is not in the taxonomy", "--class-map")
    merged_coco(tiny_root, "val-s1", src)
    d = json.loads(src.read_text())
    d["annotations"][3]["image_id"] = 999
    src.write_text(json.dumps(d))
    code, _, err = run_cli("import", "coco", out, "--split", "val-s1", src, tiny_root / "val-s1" / "images")
    assert_one_line_error(code, err, 2, "annotations[3]", "image id 999")
    merged_coco(tiny_root, "val-s1", src)
    code, _, err = run_cli("import", "coco", out, "--split", "val-s1", src, tmp_path)
    assert_one_line_error(code, err, 2, "images[0]", "not found")
    merged_coco(tiny_root, "val-s1", src)
    d = json.loads(src.read_text())
    d["annotations"][0]["segmentation"] = [[1, 1, 2, 2]]
    src.write_text(json.dumps(d))
    code, _, err = run_cli("import", "coco", out, "--split", "val-s1", src, tiny_root / "val-s1" / "images")
    assert_one_line_error(code, err, 2, "does not pass check", "fewer than 3 points")
    assert not out.exists() and not list(tmp_path.glob(".m*"))
