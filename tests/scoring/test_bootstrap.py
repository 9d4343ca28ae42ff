"""Bootstrap intervals: the weighted AP equals pycocotools' AP of the resampled image set."""

import contextlib
import io
import re

import numpy as np
import pytest
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from momaviz.scoring.bootstrap import ap_of_weights, bootstrap, interval, records_from_evalimgs
from momaviz.scoring.protocol import RECALL_THRESHOLDS

K = 3


def _problem(seed: int, n_images: int = 12):
    rng = np.random.default_rng(seed)
    images, anns, dets = [], [], []
    for i in range(1, n_images + 1):
        images.append({"id": i, "width": 100, "height": 100})
        for _ in range(int(rng.integers(0, 5))):
            x, y = (float(v) for v in rng.uniform(0, 70, 2))
            c = int(rng.integers(1, K + 1))
            anns.append({"id": len(anns) + 1, "image_id": i, "category_id": c, "bbox": [x, y, 20, 20],
                         "area": 400.0, "iscrowd": 0})  # fmt: skip
            if rng.random() < 0.8:  # found, more or less well
                dx, dy = (float(v) for v in rng.normal(0, 4, 2))
                dets.append({"image_id": i, "category_id": c, "bbox": [x + dx, y + dy, 20, 20],
                             "score": float(rng.random())})  # fmt: skip
        for _ in range(int(rng.integers(0, 3))):  # false positives
            x, y = (float(v) for v in rng.uniform(0, 70, 2))
            dets.append({"image_id": i, "category_id": int(rng.integers(1, K + 1)), "bbox": [x, y, 15, 15],
                         "score": float(rng.random())})  # fmt: skip
    gt = {"images": images, "annotations": anns, "categories": [{"id": c} for c in range(1, K + 1)]}
    return gt, dets


def _coco(gt, dets):
    with contextlib.redirect_stdout(io.StringIO()):
        g = COCO()
        g.dataset = gt
        g.createIndex()
        ev = COCOeval(g, g.loadRes(dets), "bbox")
        ev.params.iouThrs = np.array([0.5])
        ev.params.maxDets = [1, 10, 100]
        ev.params.areaRng = [[0.0, 1e10]]
        ev.params.areaRngLbl = ["all"]
        ev.evaluate()
        ev.accumulate()
    p = ev.eval["precision"][0, :, :, 0, -1]
    ap = [float(np.mean(p[:, k][p[:, k] > -1])) if (p[:, k] > -1).any() else np.nan for k in range(K)]
    return ev, np.array(ap)


@pytest.mark.parametrize("seed", range(5))
def test_weighted_ap_equals_pycocotools_on_the_resampled_set(seed):
    gt, dets = _problem(seed)
    ev, ap = _coco(gt, dets)
    rec = records_from_evalimgs(ev.evalImgs, [im["id"] for im in gt["images"]], K, 1, 0)
    assert np.allclose(ap_of_weights(rec, np.ones((1, 12)), RECALL_THRESHOLDS)[0], ap, equal_nan=True)
    # an explicit resample: image j drawn w[j] times, as new images in a COCO file of their own
    w = np.random.default_rng(seed + 100).integers(0, 3, 12)
    images, anns, rdets = [], [], []
    for j, im in enumerate(gt["images"]):
        for copy in range(int(w[j])):
            nid = len(images) + 1
            images.append({**im, "id": nid})
            anns += [
                {**a, "id": len(anns) + 1, "image_id": nid}
                for a in gt["annotations"]
                if a["image_id"] == im["id"]
            ]
            rdets += [{**d, "image_id": nid, "score": d["score"] - 1e-9 * copy}  # duplicates stay adjacent
                      for d in dets if d["image_id"] == im["id"]]  # fmt: skip
    for n, a in enumerate(anns, 1):  # annotation ids unique again (pycocotools keys on them)
        a["id"] = n
    _, ref = _coco({**gt, "images": images, "annotations": anns}, rdets)
    got = ap_of_weights(rec, w[None, :].astype(float), RECALL_THRESHOLDS)[0]
    assert np.allclose(got, ref, atol=1e-9, equal_nan=True)


def _explicit(gt: dict, dets: list, w: np.ndarray) -> tuple[dict, list]:
    """The resampled set written out: image j ``w[j]`` times, its copies given consecutive new ids
    in image order, scores exactly as they were (ties and all)."""
    images, anns, rdets = [], [], []
    for j, im in enumerate(gt["images"]):
        for _ in range(int(w[j])):
            nid = len(images) + 1
            images.append({**im, "id": nid})
            anns += [{**a, "image_id": nid} for a in gt["annotations"] if a["image_id"] == im["id"]]
            rdets += [{**d, "image_id": nid} for d in dets if d["image_id"] == im["id"]]
    for n, a in enumerate(anns, 1):
        a["id"] = n
    return {**gt, "images": images, "annotations": anns}, rdets


@pytest.mark.parametrize("seed", range(8))
def test_weighted_ap_is_exact_with_tied_scores_inside_images(seed):
    """Scores rounded to one decimal (as quantising detectors give them): tied runs on one image
    with true and false positives mixed. Still pycocotools' AP of the explicitly resampled set."""
    gt, dets = _problem(seed)
    dets = [{**d, "score": round(d["score"], 1)} for d in dets]
    ev, ap = _coco(gt, dets)
    rec = records_from_evalimgs(ev.evalImgs, [im["id"] for im in gt["images"]], K, 1, 0)
    rng = np.random.default_rng(seed + 7)
    for _ in range(4):
        w = rng.integers(0, 4, 12)
        _, ref = _coco(*_explicit(gt, dets, w))
        got = ap_of_weights(rec, w[None, :].astype(float), RECALL_THRESHOLDS)[0]
        assert np.allclose(got, ref, atol=1e-9, equal_nan=True), (w, got, ref)


def test_the_issue_case_two_images_weights_2_and_0():
    """One image with two detections of one score, a true and a false positive, drawn twice."""
    gt = {"images": [{"id": 1, "width": 100, "height": 100}, {"id": 2, "width": 100, "height": 100}],
          "annotations": [{"id": 1, "image_id": 1, "category_id": 1, "bbox": [0, 0, 20, 20], "area": 400.0,
                           "iscrowd": 0},
                          {"id": 2, "image_id": 2, "category_id": 1, "bbox": [0, 0, 20, 20], "area": 400.0,
                           "iscrowd": 0}],
          "categories": [{"id": c} for c in range(1, K + 1)]}  # fmt: skip
    dets = [{"image_id": 1, "category_id": 1, "bbox": [60, 60, 20, 20], "score": 0.8},
            {"image_id": 1, "category_id": 1, "bbox": [0, 0, 20, 20], "score": 0.8},
            {"image_id": 2, "category_id": 1, "bbox": [0, 0, 20, 20], "score": 0.9}]  # fmt: skip
    ev, _ = _coco(gt, dets)
    rec = records_from_evalimgs(ev.evalImgs, [1, 2], K, 1, 0)
    w = np.array([2, 0])
    _, ref = _coco(*_explicit(gt, dets, w))
    got = ap_of_weights(rec, w[None, :].astype(float), RECALL_THRESHOLDS)[0]
    assert got[0] == pytest.approx(ref[0], abs=1e-9) and ref[0] < 1.0


def test_interval_covers_the_estimate_and_is_seeded():
    gt, dets = _problem(7, n_images=40)
    ev, ap = _coco(gt, dets)
    rec = records_from_evalimgs(ev.evalImgs, [im["id"] for im in gt["images"]], K, 1, 0)
    per, all_ = bootstrap(rec, RECALL_THRESHOLDS, 300, seed=1)
    lo, hi = interval(all_)
    assert lo < np.nanmean(ap) < hi and hi - lo < 0.6
    per2, all2 = bootstrap(rec, RECALL_THRESHOLDS, 300, seed=1)
    assert np.array_equal(all_, all2, equal_nan=True)
    assert interval(np.array([np.nan])) is None
    assert interval(np.arange(101.0)) == [2.5, 97.5]


def test_eval_writes_intervals_and_the_tables_mark_noise(tiny_root, oracle_dir, tmp_path):
    import json

    from momaviz.data.dataset import load_split
    from momaviz.data.taxonomy import Split
    from momaviz.predictions.oracle import write_oracle_predictions

    from ..conftest import run_cli

    other = tmp_path / "other"  # the same noise model, another draw: a difference within the noise
    write_oracle_predictions(other, {Split.VAL_S1: load_split(tiny_root, Split.VAL_S1)}, seed=5)
    weak = other / "val-s1" / "grasp_types.json"  # and a difference beyond it: a third of B's grasp types
    weak.write_text(json.dumps(json.loads(weak.read_text())[::3]))
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    for out, name, pred in ((a, "A", oracle_dir), (b, "B", other)):
        code, _, err = run_cli("eval", tiny_root, "--predictions", pred, "--name", name, "-o", out,
                               "--bootstrap", "200", "--split", "val-s1")  # fmt: skip
        assert code == 0, err
    doc = json.loads(a.read_text())
    blk = doc["splits"]["val-s1"]["objects"]["bbox"]
    lo, hi = blk["all_ci95"]
    assert lo <= blk["all"] <= hi
    assert doc["bootstrap"] == {
        "resamples": 200,
        "seed": 0,
        "level": 0.95,
        "over": "images of the split, with replacement",
    }
    code, md, _ = run_cli("tables", a, b)
    assert code == 0
    seen = set()
    for table in md.split("## Table")[1:7]:  # the per-class tables: the other row is marked by the rule
        cells = [
            ln.rsplit("|", 2)[-2]
            for ln in table.splitlines()
            if ln.startswith(("| A | Val-S1", "| B | Val-S1"))
        ]
        nums = [[float(v) for v in re.findall(r"\d\.\d+", c)] for c in cells]
        best = max(range(2), key=lambda i: nums[i][0])
        v, (lo, hi) = nums[1 - best][0], nums[best][1:]
        w_lo, w_hi = nums[1 - best][1:]
        noise = lo <= v <= hi or w_lo <= nums[best][0] <= w_hi
        assert "**" in cells[best] and ("≈" in cells[1 - best]) == noise, cells
        seen.add(noise)
    assert seen == {True, False}  # both cases occur in these tables
    assert "within the 95% bootstrap interval" in md
    code, _, err = run_cli(
        "eval", tiny_root, "--predictions", oracle_dir, "-o", tmp_path / "x.json", "--bootstrap", "1"
    )
    assert code == 2 and "bootstrap" in err
