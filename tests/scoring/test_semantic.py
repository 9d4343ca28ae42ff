"""Per-image mIoU (Eq. 3.5) and its variants, by hand; eval --semantic writes a valid section."""

import json

import numpy as np
import pytest

from momaviz.data.dataset import Instance
from momaviz.data.taxonomy import Category
from momaviz.scoring.results import load_results_file
from momaviz.scoring.semantic import image_scores, instance_maps

from ..conftest import run_cli


def _maps(*cells_per_class, h=2, w=4):
    m = np.zeros((len(cells_per_class), h, w), bool)
    for c, cells in enumerate(cells_per_class):
        for y, x in cells:
            m[c, y, x] = True
    return m


def test_eq35_by_hand_with_a_class_only_in_the_prediction():
    gt = _maps([(0, 0), (0, 1)], [(1, 0)], [])
    pred = _maps([(0, 0)], [], [(1, 3)])  # class 2 is only in the prediction
    s = image_scores(pred, gt)
    bg = 4 / 7  # uncovered by both: 4 pixels; uncovered by either: 7
    assert s["eq35"] == pytest.approx((0.5 + 0 + 0) / 3)
    assert s["eq35_bg"] == pytest.approx((0.5 + 0 + 0 + bg) / 4)
    assert s["present"] == pytest.approx(1 / 6)  # every class is in the prediction or the truth
    assert s["present_bg"] == pytest.approx(s["eq35_bg"])
    assert s["pixel_accuracy"] == pytest.approx(5 / 8)


def test_a_class_absent_from_both_counts_as_agreement_in_eq35_only():
    gt = _maps([(0, 0), (0, 1)], [(1, 0)], [])
    pred = _maps([(0, 0)], [], [])
    s = image_scores(pred, gt)
    assert s["eq35"] == pytest.approx((0.5 + 0 + 1) / 3)  # class 2: 0/0 read as 1
    assert s["present"] == pytest.approx((0.5 + 0) / 2)  # class 2 left out
    empty = np.zeros((3, 2, 4), bool)
    assert image_scores(empty, empty) == {"eq35": 1.0, "eq35_bg": 1.0, "present": 1.0, "present_bg": 1.0,
                                          "pixel_accuracy": 1.0}  # fmt: skip
    with pytest.raises(ValueError, match="differ"):
        image_scores(empty, np.zeros((2, 2, 4), bool))


def test_overlapping_regions_keep_both_classes():
    sq = np.array([[1.0, 1.0], [6.0, 1.0], [6.0, 6.0], [1.0, 6.0]])
    carry, use = Instance(0, (sq,)), Instance(2, (sq + 2,))
    m = instance_maps([carry, use], Category.TASK_REGIONS, 10, 10)
    assert m.shape == (3, 10, 10) and (m[0] & m[2]).any()  # one pixel, two classes
    assert image_scores(m, m)["pixel_accuracy"] == 1.0


def test_eval_semantic_writes_a_valid_section(tiny_root, oracle_dir, tmp_path):
    out = tmp_path / "r.json"
    code, stdout, err = run_cli(
        "eval", tiny_root, "--predictions", oracle_dir, "--semantic", "--split", "val-s1", "-o", out
    )
    assert code == 0, err
    assert "Eq. 3.5" in stdout
    doc = load_results_file(out)  # the typed document reads it back
    sec = doc.semantic["val-s1"]["task_regions"]
    assert sec.images == len(
        json.loads((tiny_root / "val-s1" / "annotations" / "objects.json").read_text())["images"]
    )
    assert all(0.0 <= v <= 1.0 for v in sec.values())
    code, _, _ = run_cli(
        "eval", tiny_root, "--predictions", oracle_dir, "--split", "val-s1", "-o", tmp_path / "p.json"
    )
    assert "semantic" not in json.loads((tmp_path / "p.json").read_text())  # only when asked for
