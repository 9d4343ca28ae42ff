import numpy as np

from momaviz.dataset import ImageRecord, Instance
from momaviz.detections import Result, Rle
from momaviz.matching import match_image, match_one, result_box_xywh
from momaviz.taxonomy import Category


def test_greedy_matching_by_score_takes_each_ground_truth_once():
    gt = np.array([[0, 0, 10, 10], [20, 20, 10, 10]], float)
    det = np.array([[0, 0, 10, 10], [1, 1, 10, 10], [40, 40, 5, 5]], float)
    tp, matched = match_image(
        gt, np.array([0, 0]), np.array([0, 0]), det, np.array([0, 0, 0]), np.array([0.5, 0.9, 0.7])
    )
    assert tp.tolist() == [False, True, False]  # the higher-scored duplicate takes the instance
    assert matched.tolist() == [True, False]


def test_crowd_regions_are_never_matched_or_missed():
    gt = np.array([[0, 0, 10, 10]], float)
    tp, matched = match_image(gt, np.array([0]), np.array([1]), gt.copy(), np.array([0]), np.array([0.9]))
    assert not tp.any() and not matched.any()


def test_a_result_without_a_box_gets_the_box_of_its_mask():
    r = Result(image_id=1, category_id=1, score=0.9, segmentation=Rle(size=[4, 4], counts=[5, 2, 2, 2, 5]))
    assert result_box_xywh(r) == (1.0, 1.0, 2.0, 2.0)


def test_match_one_uses_1_based_result_ids_against_0_based_classes():
    inst = Instance(class_id=2, bbox_xywh=(0.0, 0.0, 10.0, 10.0))
    img = ImageRecord(id=1, file_name="a.jpg", width=20, height=20, instances={Category.OBJECTS: (inst,)})
    good = Result(image_id=1, category_id=3, score=0.8, bbox=[0, 0, 10, 10])
    wrong = Result(image_id=1, category_id=2, score=0.9, bbox=[0, 0, 10, 10])
    m = match_one(img, Category.OBJECTS, [wrong, good])
    assert m.det_tp.tolist() == [False, True] and m.gt_matched.tolist() == [True]
