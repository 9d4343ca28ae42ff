"""`momaviz import coco|yolo`: datasets from elsewhere into the MOMA layout.

Sources are written by hand to the formats (a merged COCO file with another tool's class spellings,
a YOLO dataset as `export yolo` or Ultralytics lays it out), not with momaviz's dataset writer.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from momaviz.data.dataset import load_split
from momaviz.data.taxonomy import CATEGORIES, Category, Split
from momaviz.predictions.oracle import write_oracle_predictions
from tests.conftest import assert_one_line_error, run_cli
from tests.data.test_validate import pycocotools_ap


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


# ------------------------------------------------------------------ real data: LabelMe and labelme2coco

FIXTURES = Path(__file__).parents[1] / "fixtures"
SCENES = FIXTURES / "labelme-scenes"  # LabelMe JSON written by labelme 6.3.1 (see its README)
SCENES_COCO = FIXTURES / "labelme-scenes-coco"  # labelme2coco.py's output of the same folder


def _polygons(root: Path) -> dict:
    """category -> sorted (image file, class, polygons) of a MOMA dataset's Test-I."""
    out = {}
    for c in CATEGORIES:
        d = json.loads((root / "test-i" / "annotations" / f"{c.value}.json").read_text())
        name = {im["id"]: im["file_name"] for im in d["images"]}
        out[c.value] = sorted(
            (name[a["image_id"]], a["category_id"], a["segmentation"]) for a in d["annotations"]
        )
    return out


def test_labelme_scenes_and_their_labelme2coco_file_import_alike(tmp_path):
    """The two routes of real annotations: LabelMe's JSON files and labelme2coco.py's COCO file of
    them (ids from 0, a '_background_' category, 'JPEGImages/' in file names) give the same polygons
    and classes for the classes kept."""
    a, b = tmp_path / "a", tmp_path / "b"
    code, out_a, err = run_cli("import", "labelme", a, SCENES, "--split", "test-i", "--other-classes", "drop")
    assert code == 0, err
    code, out_b, err = run_cli("import", "coco", b, "--split", "test-i", SCENES_COCO / "annotations.json",
                               SCENES_COCO, "--other-classes", "drop")  # fmt: skip
    assert code == 0, err
    pa, pb = _polygons(a), _polygons(b)
    assert pa == pb
    assert len(pa["objects"]) == 8 and len(pa["grasp_types"]) == 17
    assert any(len(seg) == 2 for _, _, seg in pa["objects"])  # the two pieces of one group_id: one instance
    man_a = json.loads((a / "dataset.json").read_text())["import"]
    man_b = json.loads((b / "dataset.json").read_text())["import"]
    assert man_a["left_out"]["annotations_of_other_classes"] == {"test-i": {"__ignore__": 3, "person": 3}}
    assert man_a["left_out"]["shapes"] == {"test-i": {"circle": 1, "line": 1, "point": 1}}
    assert man_b["left_out"]["annotations_of_other_classes"] == {"test-i": {"person": 3}}
    assert man_b["left_out"]["renumbered_image_ids"] == {"test-i": {"0": 1, "1": 2, "2": 3}}
    assert man_a["renamed_classes"]["Lateral Tripod"] == "lateral_tripod"
    assert "left out 6 annotations of other classes: __ignore__ 3, person 3" in out_a
    assert "skipped shapes with no polygon: 1 circle, 1 line, 1 point" in out_a
    for root in (a, b):
        code, out, err = run_cli("check", root)
        assert code == 0, out
    # the embedded image (scene_3 has no file beside it) was written out whole
    assert (a / "test-i" / "images" / "scene_3.jpg").stat().st_size > 1000
    assert not (a / "test-i" / "images" / "scene_3.jpg").is_symlink()


def test_labelme_refuses_other_classes_unless_asked_and_can_drop_empty_images(tmp_path):
    code, _, err = run_cli("import", "labelme", tmp_path / "x", SCENES, "--split", "test-i")
    assert_one_line_error(code, err, 2, "scene_1.json", "'person'", "--other-classes drop")
    assert not (tmp_path / "x").exists()
    src = tmp_path / "src"
    src.mkdir()
    for f in SCENES.glob("scene_*"):
        (src / f.name).write_bytes(f.read_bytes())
    d = json.loads((src / "scene_2.json").read_text())
    d["shapes"] = [s for s in d["shapes"] if s["label"] == "person"]  # nothing MOMA's left on it
    (src / "scene_2.json").write_text(json.dumps(d))
    cmap = tmp_path / "map.json"
    cmap.write_text(json.dumps({"person": None, "__ignore__": None, "Cup": "cup"}))
    code, out, err = run_cli(
        "import", "labelme", tmp_path / "y", src, "--split", "test-i", "--class-map", cmap
    )
    assert code == 0, err  # null entries leave those classes out, no --other-classes needed
    assert (
        json.loads((tmp_path / "y" / "test-i" / "annotations" / "objects.json").read_text())["images"][1][
            "file_name"
        ]
        == "scene_2.jpg"
    )
    code, out, err = run_cli("import", "labelme", tmp_path / "z", src, "--split", "test-i", "--class-map", cmap,
                             "--drop-empty-images")  # fmt: skip
    assert code == 0, err
    assert "left out 1 images without annotations" in out
    names = [
        im["file_name"]
        for im in json.loads((tmp_path / "z" / "test-i" / "annotations" / "objects.json").read_text())[
            "images"
        ]
    ]
    assert names == ["scene_1.jpg", "scene_3.jpg"]
    assert json.loads((tmp_path / "z" / "dataset.json").read_text())["import"]["left_out"][
        "empty_images"
    ] == {"test-i": 1}


def test_labelme_category_and_bad_files(tmp_path):
    code, out, err = run_cli("import", "labelme", tmp_path / "g", SCENES, "--split", "test-i", "--category",
                             "grasp_types", "--other-classes", "drop")  # fmt: skip
    assert code == 0, err
    data = load_split(tmp_path / "g", Split.TEST_I)
    assert sum(len(r.of(Category.OBJECTS)) for r in data.images) == 0
    assert sum(len(r.of(Category.GRASP_TYPES)) for r in data.images) == 17
    src = tmp_path / "bad"
    src.mkdir()
    (src / "a.json").write_text("{not json")
    code, _, err = run_cli("import", "labelme", tmp_path / "o", src, "--split", "test-i")
    assert_one_line_error(code, err, 2, "a.json")
    (src / "a.json").write_text(json.dumps({"shapes": [], "imagePath": "nowhere.jpg"}))
    code, _, err = run_cli("import", "labelme", tmp_path / "o", src, "--split", "test-i")
    assert_one_line_error(code, err, 2, "a.json", "'nowhere.jpg' not found", "imageData")
    d = json.loads((SCENES / "scene_1.json").read_text())
    (src / "scene_1.jpg").write_bytes((SCENES / "scene_1.jpg").read_bytes())
    d["shapes"] = [{"label": "cup", "points": [[1, 1], [5, 5]], "shape_type": "polygon", "group_id": None}]
    (src / "a.json").write_text(json.dumps(d))
    code, _, err = run_cli("import", "labelme", tmp_path / "o", src, "--split", "test-i")
    assert_one_line_error(code, err, 2, "a.json", "shapes[0]", "2 points")
    d["imageWidth"] = 999
    d["shapes"] = []
    (src / "a.json").write_text(json.dumps(d))
    code, _, err = run_cli("import", "labelme", tmp_path / "o", src, "--split", "test-i")
    assert_one_line_error(code, err, 2, "a.json", "999x135")
    code, _, err = run_cli("import", "labelme", tmp_path / "o", tmp_path / "nope", "--split", "test-i")
    assert_one_line_error(code, err, 2, "nope", "not found")
    assert not (tmp_path / "o").exists() and not list(tmp_path.glob(".o*"))


def test_import_coco_keeps_moma_classes_of_a_foreign_file(tiny_root, tmp_path):
    """A COCO file with other classes beside MOMA's: with --other-classes drop, MOMA's annotations
    stay exactly, the others are counted per class, and it scores as the trimmed file."""
    src = tmp_path / "all.json"
    merged_coco(tiny_root, "val-s1", src, spell=lambda n: n)
    d = json.loads(src.read_text())
    d["categories"] = [{"id": 0, "name": "_background_"}, {"id": 99, "name": "person"}, *d["categories"]]
    n_person = 5
    for i in range(n_person):
        d["annotations"].append({**d["annotations"][i], "id": 1000 + i, "category_id": 99})
    src.write_text(json.dumps(d))
    code, out, err = run_cli("import", "coco", tmp_path / "m", "--split", "val-s1", src,
                             tiny_root / "val-s1" / "images", "--other-classes", "drop")  # fmt: skip
    assert code == 0, err
    assert f"left out {n_person} annotations of other classes: person {n_person}" in out
    a, b = load_split(tiny_root, Split.VAL_S1), load_split(tmp_path / "m", Split.VAL_S1)
    for c in CATEGORIES:
        assert [[(i.class_id, len(i.polygons)) for i in r.of(c)] for r in a.images] == [
            [(i.class_id, len(i.polygons)) for i in r.of(c)] for r in b.images
        ]
