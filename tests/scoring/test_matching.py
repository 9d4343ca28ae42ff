import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from momaviz.data.dataset import ImageRecord, Instance
from momaviz.data.taxonomy import Category
from momaviz.predictions.detections import Result, Rle
from momaviz.scoring.engine import Engine, Protocol, prepare_dets, run_engine
from momaviz.scoring.matching import match_image, match_one, result_box_xywh

from .test_evaluate import CAT, K, _rect_rle, problems


def test_greedy_matching_by_score_takes_each_ground_truth_once():
    gt = np.array([[0, 0, 10, 10], [20, 20, 10, 10]], float)
    det = np.array([[0, 0, 10, 10], [1, 1, 10, 10], [40, 40, 5, 5]], float)
    m = match_image(
        gt, np.array([0, 0]), np.array([0, 0]), det, np.array([0, 0, 0]), np.array([0.5, 0.9, 0.7])
    )
    assert m.det_tp.tolist() == [False, True, False]  # the higher-scored duplicate takes the instance
    assert m.gt_matched.tolist() == [True, False]
    assert m.det_fp.tolist() == [True, False, True]


def test_crowd_regions_are_never_matched_or_missed_and_what_lies_on_them_is_ignored():
    gt = np.array([[0, 0, 10, 10]], float)
    m = match_image(gt, np.array([0]), np.array([1]), gt.copy(), np.array([0]), np.array([0.9]))
    assert not m.det_tp.any() and not m.gt_matched.any()
    assert m.det_ignored.tolist() == [True] and not m.det_fp.any()  # COCO: neither TP nor FP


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


# ------------------------------------------------- one matching: pinned to pycocotools' per-image records


def test_an_instance_beats_a_crowd_region_and_ties_in_iou_go_to_the_last():
    gt = np.array([[0, 0, 10, 10], [0, 0, 10, 10], [0, 0, 10, 10]], float)  # two equal instances, a crowd
    m = match_image(
        gt, np.array([0, 0, 0]), np.array([0, 0, 1]), gt[:1].copy(), np.array([0]), np.array([0.9])
    )
    assert m.gt_matched.tolist() == [False, True, False]  # equal IoU: COCO updates on >=, the last wins
    assert m.det_tp.tolist() == [True]


def test_only_the_100_best_of_a_class_on_an_image_are_evaluated():
    gt = np.array([[0, 0, 10, 10]], float)
    det = np.tile([[50, 50, 5, 5]], (150, 1)).astype(float)
    det[149] = [0, 0, 10, 10]  # the match is the lowest scored: past the 100 best, so not evaluated
    scores = np.linspace(0.99, 0.5, 150)
    m = match_image(gt, np.array([0]), np.array([0]), det, np.zeros(150, int), scores)
    assert m.det_fp.sum() == 100 and m.det_ignored.sum() == 50 and not m.gt_matched.any()


def _reference_counts(gt: dict, dets: list, iou_type: str) -> dict[tuple[int, int], tuple[int, int, int]]:
    """(image, class) -> (TP, FP, FN) from pycocotools' own per-image records (``evalImgs``) at IoU 0.5."""
    import contextlib
    import io
    import json

    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    with contextlib.redirect_stdout(io.StringIO()):
        g = COCO()
        g.dataset = json.loads(json.dumps(gt))
        g.createIndex()
        d = g.loadRes(json.loads(json.dumps(dets)))
        e = COCOeval(g, d, iou_type)
        e.params.iouThrs = np.array([0.5])
        e.params.areaRng, e.params.areaRngLbl, e.params.maxDets = [[0, 1e10]], ["all"], [100]
        e.evaluate()
    out = {}
    for r in e.evalImgs:
        if r is None:
            continue
        matched = np.asarray(r["dtMatches"][0]) > 0
        ign = np.asarray(r["dtIgnore"][0], bool)
        tp = int((matched & ~ign).sum())
        out[(r["image_id"], r["category_id"])] = (tp, int((~matched & ~ign).sum()),
                                                  int((~np.asarray(r["gtIgnore"], bool)).sum()) - tp)  # fmt: skip
    return out


@st.composite
def hard_problems(draw):
    """``test_evaluate.problems`` (crowd regions, tied scores, images without ground truth, classes
    without any) plus: a copy of an instance (ties in IoU) and, on one image, more than 100
    detections of one class."""
    gt, dets = draw(problems())
    if gt["annotations"] and draw(st.booleans()):
        a = draw(st.sampled_from(gt["annotations"]))
        gt["annotations"].append({**a, "id": len(gt["annotations"]) + 1, "iscrowd": 0})
    if draw(st.booleans()):
        img = gt["images"][0]["id"]
        n = draw(st.integers(101, 140))
        for i in range(n):
            x, y = (i * 7) % 50, (i * 13) % 50
            dets.append({"image_id": img, "category_id": 1, "score": draw(st.sampled_from([0.5, 0.7, 0.9])),
                         "bbox": [x, y, 10, 10], "segmentation": _rect_rle(x, y, 10, 10, 64, 64)})  # fmt: skip
    return gt, dets


def _records(gt: dict) -> dict[int, ImageRecord]:
    per: dict[int, list[Instance]] = {im["id"]: [] for im in gt["images"]}
    for a in gt["annotations"]:
        x, y, w, h = a["bbox"]
        per[a["image_id"]].append(Instance(class_id=a["category_id"] - 1, polygons=(np.array(a["segmentation"][0],
                                  float).reshape(-1, 2),), id=a["id"], iscrowd=bool(a["iscrowd"]),
                                  bbox_xywh=(x, y, w, h), area=a["area"]))  # fmt: skip
    return {
        im["id"]: ImageRecord(
            im["id"], im["file_name"], im["width"], im["height"], {CAT: tuple(per[im["id"]])}
        )
        for im in gt["images"]
    }


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(hard_problems(), st.sampled_from(["bbox", "segm"]))
def test_per_image_counts_equal_pycocotools_records_and_sum_to_the_results(problem, iou_type):
    """What a recording draws, the image panel counts and ``worst`` sorts by, per image and class,
    equals pycocotools' per-image record; summed, it equals the results file's TP / FP / FN."""
    gt, dets = problem
    records = _records(gt)
    results = [Result(**{k: v for k, v in d.items() if k != "segmentation"},
                      segmentation=Rle(**d["segmentation"])) for d in dets]  # fmt: skip
    ref = _reference_counts(gt, dets, iou_type) if dets else {}
    total = np.zeros((K, 3), int)
    for iid, img in records.items():
        m = match_one(img, CAT, [r for r in results if r.image_id == iid])
        tp, ign, gm = m.outcome(iou_type)
        labels = np.array([r.category_id for r in m.detections], int)
        g_labels = np.array([g.class_id + 1 for g in img.of(CAT)], int)
        for k in range(1, K + 1):
            mine = (int((tp & (labels == k)).sum()), int((~tp & ~ign & (labels == k)).sum()),
                    int((~gm & ~m.gt_crowd & (g_labels == k)).sum()))  # fmt: skip
            want = ref.get((iid, k), (0, 0, int(((g_labels == k) & ~m.gt_crowd).sum())))
            assert mine == want, (iid, k, mine, want)
            total[k - 1] += mine
    if not dets:
        return
    prepared = prepare_dets(dets, iou_type, Protocol.THESIS)
    curves = run_engine(gt, prepared, CAT, iou_type, Protocol.THESIS, Engine.PYCOCOTOOLS)
    assert total[:, 0].tolist() == curves.tp and total[:, 1].tolist() == curves.fp
    assert (total[:, 0] + total[:, 2]).tolist() == curves.n_gt
