"""Numbers you can trust: every defect that would change a number is refused by eval (and analyze)
with one line naming the file, the entry and ``momaviz check``, shown by ``view --check``; valid but
unusual inputs are scored exactly as pycocotools scores them.

The datasets here are written by hand as COCO files (not with momaviz's writer), small enough that a
property test can corrupt them many times.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from pycocotools import mask as mask_utils
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from momaviz.data.rle import bad_rle_counts
from momaviz.data.taxonomy import CATEGORIES, CLASSES, Category
from tests.conftest import assert_one_line_error, run_cli

W, H = 64, 48
SPLIT = "val-s1"


def _poly(rng: np.random.Generator) -> list[float]:
    cx, cy, r = rng.uniform(12, W - 12), rng.uniform(12, H - 12), rng.uniform(4, 10)
    t = np.sort(rng.uniform(0, 2 * np.pi, 6))
    return np.round(np.c_[cx + r * np.cos(t), cy + r * np.sin(t)].reshape(-1), 2).tolist()


def _ann(i: int, image_id: int, cls: int, poly: list[float]) -> dict:
    rle = mask_utils.frPyObjects([poly], H, W)[0]
    x, y, w, h = mask_utils.toBbox(rle).tolist()
    return {"id": i, "image_id": image_id, "category_id": cls, "segmentation": [poly], "area": float(mask_utils.area(rle)),
            "bbox": [x, y, w, h], "iscrowd": 0}  # fmt: skip


def make_dataset(root: Path, seed: int = 0, n_images: int = 4) -> tuple[Path, Path]:
    """ROOT/val-s1/annotations/<category>.json and PRED/val-s1/<category>.json, by hand."""
    rng = np.random.default_rng(seed)
    images = [
        {"id": i + 1, "file_name": f"{i + 1:06d}.jpg", "width": W, "height": H} for i in range(n_images)
    ]
    (root / SPLIT / "annotations").mkdir(parents=True)
    pred = root.parent / "pred"
    (pred / SPLIT).mkdir(parents=True)
    for c in CATEGORIES:
        k = len(CLASSES[c])
        anns, dets = [], []
        for im in images:
            for _ in range(int(rng.integers(1, 4))):
                cls = int(rng.integers(1, k + 1))
                poly = _poly(rng)
                anns.append(_ann(len(anns) + 1, im["id"], cls, poly))
                q = (np.asarray(poly) + rng.normal(0, 1, len(poly))).clip(0, W - 1).tolist()
                rle = mask_utils.frPyObjects([q], H, W)[0]
                dets.append({"image_id": im["id"], "category_id": cls if rng.random() < 0.8 else int(rng.integers(1, k + 1)),
                             "score": round(float(rng.uniform(0.3, 1)), 3), "bbox": mask_utils.toBbox(rle).tolist(),
                             "segmentation": {"size": [H, W], "counts": rle["counts"].decode()}})  # fmt: skip
        gt = {
            "images": images,
            "annotations": anns,
            "categories": [{"id": i + 1, "name": n} for i, n in enumerate(CLASSES[c])],
        }
        (root / SPLIT / "annotations" / f"{c.value}.json").write_text(json.dumps(gt))
        (pred / SPLIT / f"{c.value}.json").write_text(json.dumps(dets))
    return root, pred


@pytest.fixture
def ds(tmp_path: Path) -> tuple[Path, Path]:
    return make_dataset(tmp_path / "ds")


def _gt(root: Path, c: Category = Category.OBJECTS) -> Path:
    return root / SPLIT / "annotations" / f"{c.value}.json"


def _edit(path: Path, fn) -> None:
    d = json.loads(path.read_text())
    fn(d)
    path.write_text(json.dumps(d))


def _eval(root: Path, pred: Path, out: Path, *extra: str) -> tuple[int, str, str]:
    return run_cli("eval", root, "--predictions", pred, "--split", SPLIT, "-o", out, *extra)


def pycocotools_ap(
    root: Path, pred: Path, c: Category, iou_type: str, min_score: float = 0.5
) -> list[float | None]:
    """Per-class AP at IoU 0.5 (thesis protocol) by pycocotools on the same files."""
    with contextlib.redirect_stdout(io.StringIO()):
        gt = COCO()
        gd = json.loads(_gt(root, c).read_text())
        gd["annotations"] = [{"iscrowd": 0, **a} for a in gd["annotations"]]
        gt.dataset = gd
        gt.createIndex()
        dets = [
            d for d in json.loads((pred / SPLIT / f"{c.value}.json").read_text()) if d["score"] >= min_score
        ]
        if iou_type == "segm":
            dets = [{k: v for k, v in d.items() if k != "bbox"} for d in dets]
        else:  # an entry without a box is boxed by its mask, as pycocotools boxes a mask-only file
            dets = [
                d
                if d.get("bbox") is not None
                else {**d, "bbox": mask_utils.toBbox(d["segmentation"]).tolist()}
                for d in dets
            ]
        k = len(CLASSES[c])
        if not dets:
            n = [
                sum(1 for a in gd["annotations"] if a["category_id"] == j + 1 and not a["iscrowd"])
                for j in range(k)
            ]
            return [0.0 if x else None for x in n]
        e = COCOeval(gt, gt.loadRes(dets), iou_type)
        e.params.iouThrs = np.array([0.5])
        e.params.catIds = list(range(1, k + 1))
        e.params.areaRng, e.params.areaRngLbl = [[0.0, 1e10]], ["all"]
        e.evaluate()
        e.accumulate()
    p = e.eval["precision"][0, :, :, 0, -1]
    return [float(p[:, j][p[:, j] > -1].mean()) if (p[:, j] > -1).any() else None for j in range(k)]


def assert_same_as_pycocotools(root: Path, pred: Path, out: Path) -> None:
    doc = json.loads(out.read_text())
    for c in CATEGORIES:
        for t in ("bbox", "segm"):
            if t not in doc["splits"][SPLIT][c.value]:  # a box-only file: listed, never scored as 0
                assert {
                    "split": SPLIT,
                    "category": c.value,
                    "iou_type": t,
                    "reason": "predictions have no masks",
                } in doc["not_evaluated"]
                assert not any(
                    "segmentation" in e for e in json.loads((pred / SPLIT / f"{c.value}.json").read_text())
                )
                continue
            mine = list(doc["splits"][SPLIT][c.value][t]["ap"].values())
            ref = pycocotools_ap(root, pred, c, t)
            assert [m is None for m in mine] == [r is None for r in ref], (c, t, mine, ref)
            np.testing.assert_allclose(
                [m for m in mine if m is not None], [r for r in ref if r is not None], atol=1e-9
            )


# ------------------------------------------------------------------------------ one test per defect

_RLE_BAD = {"size": [H, W], "counts": "0!0"}


def _first_ann(d: dict) -> dict:
    return d["annotations"][0]


GT_DEFECTS = {
    "no segmentation": (lambda d: _first_ann(d).pop("segmentation"), "no 'segmentation'"),
    "no bbox": (lambda d: _first_ann(d).pop("bbox"), "no 'bbox'"),
    "no area": (lambda d: _first_ann(d).pop("area"), "no 'area'"),
    "no segmentation nor bbox": (
        lambda d: [_first_ann(d).pop(k) for k in ("segmentation", "bbox")],
        "no 'segmentation'",
    ),
    "annotation on an unlisted image": (
        lambda d: _first_ann(d).update(image_id=99),
        "image id 99 is not in 'images'",
    ),
    "two-point polygon": (
        lambda d: _first_ann(d).update(segmentation=[[1, 1, 20, 20]]),
        "fewer than 3 points",
    ),
    "zero-area polygon": (lambda d: _first_ann(d).update(segmentation=[[1, 1, 5, 5, 9, 9]]), "zero area"),
    "odd polygon": (lambda d: _first_ann(d).update(segmentation=[[1, 1, 5, 5, 9]]), "odd number"),
    "unknown category id": (lambda d: _first_ann(d).update(category_id=9), "category id 9"),
    "negative box": (lambda d: _first_ann(d).update(bbox=[1, 1, -3, 4]), "'bbox'"),
    "negative area": (lambda d: _first_ann(d).update(area=-1), "'area' -1"),
    "duplicate image id": (lambda d: d["images"].append(dict(d["images"][0])), "image id 1 appears 2 times"),
    "duplicate annotation id": (
        lambda d: d["annotations"][1].update(id=d["annotations"][0]["id"]),
        "appears 2 times",
    ),
    "RLE of another size": (
        lambda d: _first_ann(d).update(segmentation={"size": [10, 10], "counts": "0"}),
        "RLE size",
    ),
    "RLE with bad counts": (lambda d: _first_ann(d).update(segmentation=_RLE_BAD), "not a valid RLE"),
    "RLE runs too short": (
        lambda d: _first_ann(d).update(segmentation={"size": [H, W], "counts": [5, 5]}),
        "not a valid RLE",
    ),
}


@pytest.mark.parametrize("name", list(GT_DEFECTS))
def test_eval_refuses_each_ground_truth_defect(ds, tmp_path, name):
    root, pred = ds
    fn, needle = GT_DEFECTS[name]
    _edit(_gt(root), fn)
    code, _, err = _eval(root, pred, tmp_path / "r.json")
    assert_one_line_error(code, err, 2, "objects.json", needle, "momaviz check")
    assert not (tmp_path / "r.json").exists()
    # check and eval share the rules: check names the same defect as an error
    code, out, _ = run_cli("check", root, "--no-images")
    assert code == 1 and needle in out


def test_image_sizes_that_differ_between_a_splits_files_are_refused(ds, tmp_path):
    root, pred = ds
    _edit(_gt(root, Category.TASK_REGIONS), lambda d: d["images"][2].update(width=W + 1))
    code, _, err = _eval(root, pred, tmp_path / "r.json", "--category", "objects")
    assert_one_line_error(code, err, 2, "task_regions.json", "image 3 is 65x48 here", "momaviz check")


def test_a_duplicate_image_id_blames_the_ground_truth_not_the_predictions(ds, tmp_path):
    root, pred = ds
    _edit(_gt(root), lambda d: d["images"][1].update(id=1))
    code, _, err = _eval(root, pred, tmp_path / "r.json")
    assert_one_line_error(code, err, 2, "annotations/objects.json", "image id 1 appears 2 times")
    assert "pred" not in err.split(":")[0]


def test_analyze_refuses_by_the_same_rules(ds, tmp_path):
    root, pred = ds
    _edit(_gt(root, Category.GRASP_TYPES), lambda d: _first_ann(d).pop("segmentation"))
    code, _, err = run_cli(
        "analyze", root, "--predictions", pred, "--split", SPLIT, "-o", tmp_path / "a.json"
    )
    assert_one_line_error(code, err, 2, "grasp_types.json", "no 'segmentation'", "momaviz check")
    assert not (tmp_path / "a.json").exists()


@pytest.mark.parametrize(
    "edit, needle",
    [
        (
            lambda d: d[0]["segmentation"].update(counts=d[0]["segmentation"]["counts"][:-2]),
            "not a valid RLE",
        ),
        (lambda d: d[0]["segmentation"].update(counts="~~~~"), "not a valid RLE"),
        (lambda d: d[0]["segmentation"].update(size=[H, W + 1]), "RLE size"),
        (lambda d: d[0].update(image_id=77), "unknown image id 77"),
    ],
)
def test_eval_refuses_a_broken_prediction_entry(ds, tmp_path, edit, needle):
    root, pred = ds
    path = pred / SPLIT / "objects.json"
    _edit(path, lambda d: (d[0].update(score=0.9), edit(d)))
    code, _, err = _eval(root, pred, tmp_path / "r.json")
    assert_one_line_error(code, err, 1, str(path), "entry 0", needle)
    assert not (tmp_path / "r.json").exists()


def test_structure_is_checked_below_the_threshold_too(ds, tmp_path):
    root, pred = ds
    path = pred / SPLIT / "objects.json"
    _edit(path, lambda d: (d[0].update(score=0.01), d[0]["segmentation"].update(size=[3, 3])))
    code, _, err = _eval(root, pred, tmp_path / "r.json")
    assert_one_line_error(code, err, 1, "entry 0", "RLE size")


# ---------------------------------------------------------------------------- view --check draws them


@pytest.mark.parametrize("name", list(GT_DEFECTS))
def test_view_check_records_a_split_with_defects(ds, tmp_path, name):
    from tests.record.test_recordings import _column, _summary

    root, _ = ds
    fn, needle = GT_DEFECTS[name]
    _edit(_gt(root), fn)
    out = tmp_path / "v.rrd"
    code, stdout, err = run_cli("view", root, "--split", SPLIT, "--check", "-o", out)
    assert code == 1, err  # as check: errors found
    assert out.is_file() and "Traceback" not in err
    assert needle in repr(_column(out, "/findings", "TextDocument:text"))
    if name in ("unknown category id", "two-point polygon"):  # drawable: in the problem style, labelled
        labels = repr(_column(out, "/objects/gt/boxes", "Boxes2D:labels"))  # the shown ones: findings
        kind = "unknown_category" if name == "unknown category id" else "degenerate_polygon"
        assert kind in labels
        assert needle in repr(_column(out, "/info", "TextDocument:text"))  # the text beside the image
        assert "/fill/objects/gt" in _summary(out)
    # without --check: it draws what it can, or says in one line to add --check; never a traceback
    code, _, err = run_cli("view", root, "--split", SPLIT, "-o", tmp_path / "w.rrd")
    assert "Traceback" not in err
    if code != 0:
        assert "--check" in err and len(err.strip().splitlines()) == 1
        assert not (tmp_path / "w.rrd").exists()
    else:
        assert (tmp_path / "w.rrd").is_file()


# -------------------------------------------------------------- valid but unusual: scored, as pycocotools


def test_unusual_but_valid_inputs_are_scored_as_pycocotools_scores_them(ds, tmp_path):
    root, pred = ds

    def unusual(d: dict) -> None:
        crowd = {"size": [H, W], "counts": None}
        m = np.zeros((H, W), np.uint8, order="F")
        m[2:10, 2:12] = 1
        crowd["counts"] = mask_utils.encode(m)["counts"].decode()
        d["annotations"].append({"id": 500, "image_id": 1, "category_id": 1, "segmentation": crowd, "area": 80.0,
                                 "bbox": [2, 2, 10, 8], "iscrowd": 1})  # fmt: skip
        d["annotations"][0]["bbox"][2] = (
            W - d["annotations"][0]["bbox"][0] + 1
        )  # spills a pixel past the border
        d["images"].append({"id": 9, "file_name": "000009.jpg", "width": W, "height": H})  # no annotations
        d["annotations"] = [
            a for a in d["annotations"] if a["category_id"] != 4 or a["id"] == 500
        ]  # a class without GT
        d["annotations"][1].pop("iscrowd")
        d["annotations"][2]["bbox"][2] *= 3  # a box three times its polygon's width: scored, reported

    for c in CATEGORIES:
        _edit(_gt(root, c), unusual)
        # tied scores
        _edit(pred / SPLIT / f"{c.value}.json", lambda d: [e.update(score=0.75) for e in d[:4]])
    code, out, err = _eval(root, pred, tmp_path / "r.json")
    assert code == 0, err
    assert_same_as_pycocotools(root, pred, tmp_path / "r.json")
    doc = json.loads((tmp_path / "r.json").read_text())
    kinds = {(w["file"].split("/")[-1], w["kind"]) for w in doc["warnings"]}
    assert {
        ("objects.json", "crowd_region"),
        ("objects.json", "out_of_bounds"),
        ("objects.json", "no_iscrowd"),
        ("objects.json", "box_mismatch"),
    } <= kinds
    assert "warning: val-s1/annotations/objects.json" in out
    assert doc["splits"][SPLIT]["objects"]["bbox"]["ap"]["knife"] is None  # no ground truth: not 0
    code, stdout, _ = run_cli("check", root, "--no-images")
    assert code == 0 and "warning" in stdout  # warnings do not fail check either


# ---------------------------------------------------------------------------------- RLE validity


def test_rle_counts_checks_agree_with_a_plain_decoder():
    rng = np.random.default_rng(1)
    strs, areas, want = [], [], []
    for i in range(400):
        h, w = int(rng.integers(1, 30)), int(rng.integers(1, 30))
        m = (rng.random((h, w)) < rng.random()).astype(np.uint8)
        s = mask_utils.encode(np.asfortranarray(m))["counts"].decode()
        kind = i % 5
        s = {0: s, 1: s[:-1], 2: s + "1", 3: "!" + s, 4: s[: len(s) // 2]}[kind]
        strs.append(s)
        areas.append(h * w)
        want.append(_plain_bad(s, h * w))
    assert bad_rle_counts(strs, np.array(areas), chunk_chars=100).tolist() == want
    assert sum(want) > 100 and not all(want)


def _plain_bad(s: str, n: int) -> bool:
    """COCO's rleFrString, written out, plus the checks a valid RLE meets."""
    cnts, p = [], 0
    while p < len(s):
        x, k, more = 0, 0, True
        while more:
            if p >= len(s):
                return True
            c = ord(s[p]) - 48
            if not 0 <= c <= 63:
                return True
            x |= (c & 0x1F) << 5 * k
            more = bool(c & 0x20)
            p, k = p + 1, k + 1
            if not more and c & 0x10:
                x |= -1 << 5 * k
        if len(cnts) > 2:
            x += cnts[-2]
        cnts.append(x)
    return not s or any(c < 0 for c in cnts) or sum(cnts) != n


# ------------------------------------------------------------------------------ the property test


def _corrupt(data: st.DataObject, root: Path, pred: Path) -> None:
    """One random corruption of the ground truth or of the predictions."""
    c = data.draw(st.sampled_from(CATEGORIES))
    target = data.draw(st.sampled_from(["gt", "pred"]))
    path = _gt(root, c) if target == "gt" else pred / SPLIT / f"{c.value}.json"
    how = data.draw(st.sampled_from(["drop", "retype", "id", "truncate", "rle", "polygon"]))
    text = path.read_text()
    if how == "truncate":
        path.write_text(text[: data.draw(st.integers(0, len(text) - 1))])
        return
    d = json.loads(text)
    entries = d["annotations"] if target == "gt" else d
    if not entries:
        return
    e = entries[data.draw(st.integers(0, len(entries) - 1))]
    keys = sorted(e)
    key = data.draw(st.sampled_from(keys))
    if how == "drop":
        e.pop(key)
    elif how == "retype":
        e[key] = data.draw(st.sampled_from(["x", None, [], {}, 1.5, True]))
    elif how == "id":
        k = data.draw(st.sampled_from(["image_id", "category_id"] + (["id"] if target == "gt" else [])))
        e[k] = data.draw(st.integers(-1, 12))
    elif how == "rle":
        seg = e.get("segmentation")
        if isinstance(seg, dict) and isinstance(seg.get("counts"), str):
            s = seg["counts"]
            cut = data.draw(st.integers(0, len(s)))
            seg["counts"] = data.draw(st.sampled_from([s[:cut], s[:cut] + "~" + s[cut:], s + "0"]))
            e["score"] = data.draw(st.sampled_from([e.get("score", 0.5), 0.9]))
    elif how == "polygon" and target == "gt" and isinstance(e.get("segmentation"), list):
        e["segmentation"] = [e["segmentation"][0][: data.draw(st.integers(0, 6))]]
    path.write_text(json.dumps(d))


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_corrupted_inputs_give_one_line_errors_or_pycocotools_numbers(data):
    with tempfile.TemporaryDirectory() as d:
        root, pred = make_dataset(Path(d) / "ds", seed=data.draw(st.integers(0, 3)), n_images=3)
        original = copy.deepcopy({p: p.read_text() for p in sorted(Path(d).rglob("*.json"))})
        _corrupt(data, root, pred)
        out = Path(d) / "r.json"
        code, stdout, err = _eval(root, pred, out)
        assert "Traceback" not in err and "Traceback" not in stdout
        if code != 0:
            lines = [ln for ln in err.strip().splitlines() if ln.strip()]
            assert len(lines) == 1 and len(lines[0]) < 400, err
            assert not out.exists()
        else:
            assert_same_as_pycocotools(root, pred, out)
        assert original  # the fixture files were there to corrupt
