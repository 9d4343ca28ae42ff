import json

import numpy as np
from pycocotools import mask as mask_utils

from momaviz.data.dataset import load_split
from momaviz.data.geometry import polygons_to_rle
from momaviz.data.labels import labelme_dict, read_labelme, read_yolo_split
from momaviz.data.taxonomy import CATEGORIES, Category, Split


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
