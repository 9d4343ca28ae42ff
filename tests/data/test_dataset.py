import json

import numpy as np

from momaviz.data.dataset import (
    ImageRecord,
    Instance,
    annotation_path,
    load_split,
    to_coco,
)
from momaviz.data.taxonomy import CATEGORIES, Category, Split

from ..conftest import assert_one_line_error, run_cli


def test_coco_round_trip_is_lossless(tiny_root):
    data = load_split(tiny_root, Split.VAL_S1)
    for c in CATEGORIES:
        original = json.loads(annotation_path(tiny_root, Split.VAL_S1, c).read_text())
        again = to_coco(data.images, c)
        assert again["images"] == original["images"]
        assert again["annotations"] == original["annotations"]
        assert again["categories"] == original["categories"]


def test_instance_defaults_box_and_area():
    inst = Instance(0, (np.array([[0, 0], [10, 0], [10, 5], [0, 5]]),))
    assert inst.bbox_xywh == (0.0, 0.0, 10.0, 5.0)
    assert inst.area == 50.0
    assert inst.bbox_xyxy == (0.0, 0.0, 10.0, 5.0)
    rec = ImageRecord(1, "a.jpg", 64, 64, {Category.OBJECTS: (inst,)})
    assert rec.of(Category.TASK_REGIONS) == ()


def test_bad_inputs_give_one_line_errors(tiny_copy, tmp_path):
    code, _, err = run_cli("check", tmp_path / "nowhere")
    assert_one_line_error(code, err, 2, "nowhere", "not found")
    path = annotation_path(tiny_copy, Split.VAL_S1, Category.OBJECTS)
    path.write_text('{"images": [')
    code, _, err = run_cli("check", tiny_copy, "--split", "val-s1")
    assert_one_line_error(code, err, 2, "objects.json", "malformed JSON")
    path.write_text('{"hello": 1}')
    code, _, err = run_cli("check", tiny_copy, "--split", "val-s1")
    assert_one_line_error(code, err, 2, "objects.json", "not a COCO")
    path.write_text('{"images": [{"id": "x"}], "annotations": [], "categories": []}')
    code, _, err = run_cli("check", tiny_copy, "--split", "val-s1")
    assert_one_line_error(code, err, 2, "images[0]", "'id'")
    code, _, err = run_cli("check", tiny_copy, "--split", "val-s9")
    assert_one_line_error(code, err, 2, "unknown split")


def test_a_loaded_split_decodes_its_files_from_the_bytes_it_was_loaded_from(tiny_copy):
    data = load_split(tiny_copy, Split.VAL_S1)
    path = annotation_path(tiny_copy, Split.VAL_S1, Category.GRASP_TYPES)
    original = json.loads(path.read_text())
    path.unlink()  # the engine's dict comes from the kept bytes, not from disk
    got = data.coco(Category.GRASP_TYPES)
    assert got["annotations"] == original["annotations"] and got["images"] == original["images"]
