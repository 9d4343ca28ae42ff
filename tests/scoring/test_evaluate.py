import contextlib
import io
import json

import msgspec
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pycocotools import mask as mask_utils
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from momaviz.data.dataset import load_split
from momaviz.data.taxonomy import CATEGORIES, CLASSES, EVAL_SPLITS, Category, Split
from momaviz.pipelines import evaluate_dir
from momaviz.predictions.oracle import oracle_results, write_oracle_predictions
from momaviz.scoring.engine import Engine, Protocol, prepare_dets, run_engine
from momaviz.scoring.results import NotEvaluated, load_results_file

from ..conftest import assert_one_line_error, run_cli

CAT = Category.GRASP_TYPES  # 7 classes
K = len(CLASSES[CAT])


def reference_ap50(gt: dict, dets: list[dict], iou_type: str, k_classes: int = K) -> list[float | None]:
    """Per-class AP50 straight from pycocotools COCOeval (the independent reference)."""
    if not dets:
        return [None] * k_classes  # pycocotools cannot load an empty list; handled separately
    with contextlib.redirect_stdout(io.StringIO()):
        g = COCO()
        g.dataset = json.loads(json.dumps(gt))
        g.createIndex()
        d = g.loadRes(json.loads(msgspec.json.encode(list(dets))))
        e = COCOeval(g, d, iou_type)
        e.params.iouThrs = np.array([0.5])
        e.evaluate()
        e.accumulate()
    out = []
    for k in range(k_classes):
        p = e.eval["precision"][0, :, k, 0, -1]
        p = p[p > -1]
        out.append(float(p.mean()) if p.size else None)
    return out


def _rect_rle(x, y, w, h, H, W):
    m = np.zeros((H, W), np.uint8, order="F")
    m[int(y) : int(y + h), int(x) : int(x + w)] = 1
    r = mask_utils.encode(m)
    r["counts"] = r["counts"].decode()
    return r


@st.composite
def problems(draw):
    H = W = 64
    n_img = draw(st.integers(1, 4))
    images = [{"id": i + 1, "file_name": f"{i}.jpg", "width": W, "height": H} for i in range(n_img)]
    anns, dets = [], []
    classes = st.integers(1, 4)  # classes 5..7 never have ground truth
    for im in images:
        for _ in range(draw(st.integers(0, 5))):
            x, y = draw(st.integers(0, 40)), draw(st.integers(0, 40))
            w, h = draw(st.integers(3, 20)), draw(st.integers(3, 20))
            c = draw(classes)
            anns.append(
                {
                    "id": len(anns) + 1,
                    "image_id": im["id"],
                    "category_id": c,
                    "bbox": [x, y, w, h],
                    "area": w * h,
                    "iscrowd": int(draw(st.integers(0, 9)) == 0),
                    "segmentation": [[x, y, x + w, y, x + w, y + h, x, y + h]],
                }
            )
            for _ in range(draw(st.integers(0, 2))):
                dx, dy = draw(st.integers(-4, 4)), draw(st.integers(-4, 4))
                cc = c if draw(st.booleans()) else draw(st.integers(1, K))
                bx, by = max(x + dx, 0), max(y + dy, 0)
                dets.append(
                    {
                        "image_id": im["id"],
                        "category_id": cc,
                        "score": draw(st.sampled_from([0.5, 0.6, 0.75, 0.9, 1.0])),
                        "bbox": [bx, by, w, h],
                        "segmentation": _rect_rle(bx, by, w, h, H, W),
                    }
                )
        for _ in range(draw(st.integers(0, 2))):  # background false positives, some on classes without GT
            x, y = draw(st.integers(0, 50)), draw(st.integers(0, 50))
            dets.append(
                {
                    "image_id": im["id"],
                    "category_id": draw(st.integers(1, K)),
                    "score": draw(st.sampled_from([0.5, 0.8])),
                    "bbox": [x, y, 8, 8],
                    "segmentation": _rect_rle(x, y, 8, 8, H, W),
                }
            )
    gt = {
        "images": images,
        "annotations": anns,
        "categories": [{"id": i + 1, "name": n} for i, n in enumerate(CLASSES[CAT])],
    }
    return gt, dets


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems(), st.sampled_from(["bbox", "segm"]), st.sampled_from(list(Engine)))
def test_per_class_ap_equals_pycocotools(problem, iou_type, engine):
    gt, dets = problem
    prepared = prepare_dets(dets, iou_type, Protocol.THESIS)
    ours = run_engine(gt, prepared, CAT, iou_type, Protocol.THESIS, engine)
    ref = reference_ap50(gt, prepared, iou_type)
    if not prepared:  # no detections: AP 0 for classes with (non-crowd) ground truth, null otherwise
        n_gt = [
            sum(1 for a in gt["annotations"] if a["category_id"] == k + 1 and not a["iscrowd"])
            for k in range(K)
        ]
        ref = [0.0 if n else None for n in n_gt]
    for a, b in zip(ours.ap50, ref, strict=True):
        if b is None:
            assert a is None
        else:
            assert a == pytest.approx(b, abs=1e-9)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(problems(), st.sampled_from(["bbox", "segm"]))
def test_fast_tp_fp_counts_equal_the_per_image_records(problem, iou_type):
    gt, dets = problem
    for a in gt["annotations"]:
        a["iscrowd"] = 0  # the fast path applies to crowd-free ground truth
    prepared = prepare_dets(dets, iou_type, Protocol.THESIS)
    if not prepared:
        return
    fast = run_engine(gt, prepared, CAT, iou_type, Protocol.THESIS)
    exact = run_engine(gt, prepared, CAT, iou_type, Protocol.THESIS, exact_counts=True)
    assert (fast.tp, fast.fp, fast.n_gt) == (exact.tp, exact.fp, exact.n_gt)


def test_hand_computed_case():
    gt = {
        "images": [{"id": 1, "file_name": "a.jpg", "width": 100, "height": 100}],
        "annotations": [
            {
                "id": 1,
                "image_id": 1,
                "category_id": 1,
                "bbox": [0, 0, 10, 10],
                "area": 100,
                "iscrowd": 0,
                "segmentation": [[0, 0, 10, 0, 10, 10, 0, 10]],
            },
            {
                "id": 2,
                "image_id": 1,
                "category_id": 1,
                "bbox": [50, 50, 10, 10],
                "area": 100,
                "iscrowd": 0,
                "segmentation": [[50, 50, 60, 50, 60, 60, 50, 60]],
            },
        ],
        "categories": [],
    }
    dets = [
        {"image_id": 1, "category_id": 1, "score": 0.9, "bbox": [0, 0, 10, 10]},  # TP
        {"image_id": 1, "category_id": 1, "score": 0.8, "bbox": [30, 30, 10, 10]},  # FP
        {"image_id": 1, "category_id": 1, "score": 0.7, "bbox": [50, 50, 10, 10]},  # TP
        {"image_id": 1, "category_id": 1, "score": 0.4, "bbox": [80, 80, 10, 10]},
    ]  # below 0.5: dropped
    c = run_engine(gt, prepare_dets(dets, "bbox", Protocol.THESIS), CAT, "bbox", Protocol.THESIS)
    # precision 1 up to recall 0.5 (51 of 101 points), then 2/3 (50 points)
    assert c.ap50[0] == pytest.approx((51 * 1 + 50 * 2 / 3) / 101, abs=1e-12)
    assert (c.tp[0], c.fp[0], c.n_gt[0]) == (2, 1, 2)
    assert c.ap50[1:] == [None] * (K - 1)


def test_perfect_predictions_score_one(tiny_root, tmp_path):
    pred = tmp_path / "perfect"
    write_oracle_predictions(
        pred,
        {Split.VAL_S1: load_split(tiny_root, Split.VAL_S1)},
        miss=0,
        swap=0,
        false_pos=0,
        jitter=0,
        score_range=(0.6, 1.0),
    )
    doc = evaluate_dir(tiny_root, "perfect", pred, splits=(Split.VAL_S1,))
    for c in CATEGORIES:
        for t in ("bbox", "segm"):
            r = doc.block(Split.VAL_S1, c, t)
            assert r.all == pytest.approx(1.0)
            assert sum(r.fp.values()) == 0 and sum(r.fn.values()) == 0


def test_cli_eval_writes_results_and_matches_pycocotools(tiny_root, oracle_dir, tmp_path):
    out = tmp_path / "r.json"
    code, stdout, err = run_cli("eval", tiny_root, "--predictions", oracle_dir, "--name", "oracle", "-o", out)
    assert code == 0, err
    assert "Average mAP" in stdout and "\nobjects\nclass " in stdout and "prismatic_4_finger " in stdout
    doc = load_results_file(out)
    assert doc.schema_version == 1 and doc.model.name == "oracle"
    assert doc.provenance.predictions["val-s1"]["objects"].sha256
    data = load_split(tiny_root, Split.TEST_I)
    gt = json.loads((tiny_root / "test-i" / "annotations" / "task_regions.json").read_text())
    entries = oracle_results(data, Category.TASK_REGIONS)
    for t in ("bbox", "segm"):
        ref = reference_ap50(
            gt | {"categories": [{"id": i + 1} for i in range(3)]},
            prepare_dets(entries, t, Protocol.THESIS),
            t,
            3,
        )
        got = [
            doc.block(Split.TEST_I, Category.TASK_REGIONS, t).ap[n] for n in CLASSES[Category.TASK_REGIONS]
        ]
        assert got == pytest.approx(ref, abs=1e-9)
    r = doc.block(Split.VAL_S1, Category.OBJECTS, "bbox")
    assert len(r.precision["bottle"]) == 101 and len(r.scores["bottle"]) == 101
    s = doc.summary_of(Category.OBJECTS, "bbox")
    vals = [doc.block(x, Category.OBJECTS, "bbox").all for x in EVAL_SPLITS]
    assert s.average["all"] == pytest.approx(np.mean(vals))
    assert s.validation["all"] == pytest.approx(np.mean(vals[:2]))


def test_missing_category_is_not_evaluated_not_zero(tiny_root, oracle_dir, tmp_path):
    import shutil

    pred = tmp_path / "p"
    shutil.copytree(oracle_dir, pred)
    (pred / "val-s2" / "objects.json").unlink()
    doc = evaluate_dir(tiny_root, "x", pred)
    assert doc.splits["val-s2"].of(Category.OBJECTS) is None
    assert NotEvaluated("val-s2", "objects", None, "no predictions file") in doc.not_evaluated
    assert doc.summary_of(Category.OBJECTS, "bbox").average is None
    assert doc.summary_of(Category.OBJECTS, "bbox").test is not None


def test_coco_protocol_and_match_by_file_name(tiny_root, tmp_path):
    data = load_split(tiny_root, Split.VAL_S1)
    names = {r.id: r.file_name for r in data.images}
    pred = tmp_path / "p" / "Val-S1"
    pred.mkdir(parents=True)
    entries = oracle_results(data, Category.OBJECTS)
    for e in entries:
        e["image_id"] = names[e["image_id"]]
    (pred / "objects.json").write_text(json.dumps(entries))
    doc = evaluate_dir(
        tiny_root,
        "x",
        tmp_path / "p",
        splits=(Split.VAL_S1,),
        categories=(Category.OBJECTS,),
        protocol=Protocol.COCO,
        match_by="file_name",
    )
    r = doc.block(Split.VAL_S1, Category.OBJECTS, "bbox")
    assert r.ap_50_95_all <= r.all
    assert set(r.ap75) == set(CLASSES[Category.OBJECTS])


BAD = [
    ("[{", "malformed JSON"),
    ('[{"image_id": 1, "category_id": 1, "bbox": [0, 0, 5, 5]}]', "'score' missing"),
    ('[{"image_id": 99999, "category_id": 1, "score": 0.9, "bbox": [0, 0, 5, 5]}]', "unknown image id 99999"),
    ('[{"image_id": 1, "category_id": 8, "score": 0.9, "bbox": [0, 0, 5, 5]}]', "category id 8"),
    ('[{"image_id": 1, "category_id": 1, "score": 0.9, "bbox": [0, 0, NaN, 5]}]', "finite"),
    ('[{"image_id": 1, "category_id": 1, "score": 0.9, "bbox": [0, 0, -3, 5]}]', "negative"),
    (
        '[{"image_id": 1, "category_id": 1, "score": 0.9, "bbox": [0, 0, 5, 5], "segmentation": {"size": [3, 3], "counts": "9"}}]',
        "RLE size",
    ),
    ('{"annotations": []}', "not a COCO results file"),
]


@pytest.mark.parametrize(("text", "needle"), BAD)
def test_bad_predictions_give_one_line_error_and_no_results(tiny_root, oracle_dir, tmp_path, text, needle):
    import shutil

    pred = tmp_path / "p"
    shutil.copytree(oracle_dir, pred)
    valid = json.loads((pred / "val-s1" / "objects.json").read_text())
    bad_path = pred / "val-s1" / "objects.json"
    bad_path.write_text(
        text if text.startswith("{") or text == "[{" else json.dumps(valid[:2])[:-1] + ", " + text[1:]
    )
    out = tmp_path / "r.json"
    code, _, err = run_cli("eval", tiny_root, "--predictions", pred, "-o", out)
    assert_one_line_error(code, err, 1, "objects.json", needle)
    if text.startswith('[{"'):
        assert "entry 2" in err
    assert not out.exists()
    assert not list(tmp_path.glob(".r.json*"))


def test_a_numeric_name_is_not_read_as_an_image_id(tiny_root, oracle_dir, tmp_path):
    """Under --match-by image_id, "1" (a string) is refused, not read as image 1."""
    import shutil

    pred = tmp_path / "p"
    shutil.copytree(oracle_dir, pred)
    path = pred / "val-s1" / "objects.json"
    valid = json.loads(path.read_text())
    valid[1]["image_id"] = str(valid[1]["image_id"])
    path.write_text(json.dumps(valid))
    out = tmp_path / "r.json"
    code, _, err = run_cli("eval", tiny_root, "--predictions", pred, "--match-by", "image_id", "-o", out)
    assert_one_line_error(code, err, 1, "objects.json", "entry 1: 'image_id' is not an integer")
    assert not out.exists()
