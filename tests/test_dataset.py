import json

import numpy as np
from pycocotools import mask as mask_utils

from momaviz.dataset import (
    ImageRecord,
    Instance,
    annotation_path,
    labelme_dict,
    load_split,
    read_labelme,
    read_yolo_split,
    to_coco,
)
from momaviz.geometry import polygons_to_rle
from momaviz.taxonomy import CATEGORIES, Category, Split

from .conftest import assert_one_line_error, run_cli


def test_coco_round_trip_is_lossless(tiny_root):
    data = load_split(tiny_root, Split.VAL_S1)
    for c in CATEGORIES:
        original = json.loads(annotation_path(tiny_root, Split.VAL_S1, c).read_text())
        again = to_coco(data.images, c)
        assert again["images"] == original["images"]
        assert again["annotations"] == original["annotations"]
        assert again["categories"] == original["categories"]


def _union_mask(inst, h, w):
    return mask_utils.decode(polygons_to_rle(inst.polygons, h, w))


def test_yolo_round_trip_keeps_instances_and_masks(tiny_root):
    data = load_split(tiny_root, Split.TRAIN_S)
    back = read_yolo_split(tiny_root, Split.TRAIN_S, data.images)
    multi = 0
    for a, b in zip(data.images, back, strict=True):
        for c in CATEGORIES:
            assert len(a.of(c)) == len(b.of(c))
            for ia, ib in zip(a.of(c), b.of(c), strict=True):
                assert ia.class_id == ib.class_id
                if len(ia.polygons) == 1:  # one polygon: the same points to YOLO's 6 decimals
                    np.testing.assert_allclose(
                        ia.polygons[0], ib.polygons[0], atol=1e-6 * max(a.width, a.height) + 1e-9
                    )
                else:  # several pieces joined by zero-width bridges: the same pixels
                    multi += 1
                    ma, mb = _union_mask(ia, a.height, a.width), _union_mask(ib, a.height, a.width)
                    assert np.logical_xor(ma, mb).sum() <= 0.02 * ma.sum() + 2
    assert multi > 0, "the fixture should hold occlusion-split instances"


def test_labelme_round_trip(tmp_path):
    pts = np.array([[1.5, 2.0], [30.25, 2.0], [30.0, 40.0]])
    p = tmp_path / "x.grasp_types.json"
    p.write_text(json.dumps(labelme_dict("x.png", 64, 48, [("hook", pts)])))
    w, h, shapes = read_labelme(p, Category.GRASP_TYPES)
    assert (w, h) == (64, 48)
    assert shapes[0][0] == "hook"
    np.testing.assert_allclose(shapes[0][1], pts)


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
