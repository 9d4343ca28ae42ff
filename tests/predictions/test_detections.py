"""Results files as other tools write them (``../shared/INTEROP.md``), scored identically to
pycocotools on the same files. The Ultralytics file is real (``shared/fixtures/ultralytics-8.4``:
Ultralytics 8.4.190's own ``val(save_json=True)`` output); the others are built from it the way each
tool's writer lays its entries out (YOLOv5: 0-based ids; YOLO tools: ``int(stem)`` or the stem)."""

from __future__ import annotations

import contextlib
import copy
import io
import json
from pathlib import Path

import numpy as np
import pytest
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from momaviz.data.taxonomy import CLASSES, Category

from ..conftest import assert_one_line_error, run_cli

FIXTURE = (
    Path(__file__).parents[1] / "fixtures" / "ultralytics-8.4"
)  # a copy of shared/fixtures/ultralytics-8.4
NAMES = CLASSES[Category.OBJECTS]


def _fixture() -> tuple[dict, list[dict]]:
    return json.loads((FIXTURE / "objects.json").read_text()), json.loads(
        (FIXTURE / "predictions.json").read_text()
    )


def pycocotools_ap50(gt: dict, dets: list[dict], iou_type: str, min_score: float = 0.0) -> list[float | None]:
    """Per-class AP at IoU 0.5 straight from pycocotools (bbox dropped for masks, as COCO advises)."""
    dets = [dict(d) for d in dets if d["score"] >= min_score]
    if iou_type == "segm":
        for d in dets:
            d.pop("bbox", None)
    with contextlib.redirect_stdout(io.StringIO()):
        g = COCO()
        g.dataset = copy.deepcopy(gt)
        g.createIndex()
        e = COCOeval(g, g.loadRes(dets), iou_type)
        e.params.iouThrs = np.array([0.5])
        e.params.areaRng, e.params.areaRngLbl = [[0, 1e10]], ["all"]
        e.evaluate()
        e.accumulate()
    p = e.eval["precision"][0, :, :, 0, -1]
    return [float(p[:, k][p[:, k] > -1].mean()) if (p[:, k] > -1).any() else None for k in range(p.shape[1])]


COCO_PROTOCOL = ("--protocol", "coco")  # every score: the fixture's weak model scores only below 0.5


def _nonzero(ap: list[float | None]) -> list[float | None]:
    assert any(ap), "a reference of zeros would prove nothing"
    return ap


def _layout(tmp: Path, gt: dict, entries: list[dict], name: str = "objects.json") -> tuple[Path, Path]:
    root, pred = tmp / "ds", tmp / "pred"
    (root / "val-s1" / "annotations").mkdir(parents=True)
    (root / "val-s1" / "annotations" / "objects.json").write_text(json.dumps(gt))
    (pred / "val-s1").mkdir(parents=True)
    (pred / "val-s1" / name).write_text(json.dumps(entries))
    return root, pred


def _eval(root: Path, pred: Path, out: Path, *extra: str) -> tuple[int, dict | None, str]:
    args = ("--splits", "val-s1", "--category", "objects", "-o", out, *extra)
    code, _, err = run_cli("eval", root, "--predictions", pred, *args)
    return code, (json.loads(out.read_text()) if out.exists() else None), err


def _ap(doc: dict, iou_type: str) -> list[float | None]:
    return [doc["splits"]["val-s1"]["objects"][iou_type]["ap"][n] for n in NAMES]


@pytest.mark.parametrize("protocol", ["coco", "thesis"])
def test_a_real_ultralytics_file_scores_as_pycocotools(tmp_path, protocol):
    gt, preds = _fixture()
    root, pred = _layout(tmp_path, gt, preds)
    code, doc, err = _eval(root, pred, tmp_path / "r.json", "--protocol", protocol)
    assert code == 0, err
    thr = 0.5 if protocol == "thesis" else 0.0
    n_det = sum(doc["splits"]["val-s1"]["objects"]["bbox"]["n_det"].values())
    assert n_det == sum(d["score"] >= thr for d in preds) > 0
    for t in ("bbox", "segm"):
        ref = pycocotools_ap50(gt, preds, t, thr)
        if protocol == "coco":  # the weak model's one detection >= 0.5 misses: AP 0 under the thesis's
            assert any(v for v in ref), "the fixture should have detections that score"
        assert _ap(doc, t) == pytest.approx(ref, abs=1e-9)


def test_a_yolov5_zero_based_file_needs_and_takes_category_ids_0(tmp_path):
    gt, preds = _fixture()
    zero = [
        {k: v for k, v in d.items() if k != "file_name"} | {"category_id": d["category_id"] - 1}
        for d in preds
    ]
    root, pred = _layout(tmp_path, gt, zero)
    code, doc, err = _eval(root, pred, tmp_path / "r.json")
    assert_one_line_error(code, err, 1, "objects.json", "category id 0", "--category-ids 0")
    assert doc is None
    code, doc, err = _eval(root, pred, tmp_path / "r.json", "--category-ids", "0", *COCO_PROTOCOL)
    assert code == 0, err
    assert _ap(doc, "bbox") == pytest.approx(_nonzero(pycocotools_ap50(gt, preds, "bbox")), abs=1e-9)
    assert doc["provenance"]["predictions"]["val-s1"]["objects"]["category_ids"] == 0


def test_category_ids_0_on_a_one_based_file_says_to_drop_it(tmp_path):
    gt, preds = _fixture()
    root, pred = _layout(tmp_path, gt, preds)
    code, doc, err = _eval(root, pred, tmp_path / "r.json", "--category-ids", "0")
    assert_one_line_error(code, err, 1, "category id 4", "drop --category-ids 0")


def _renamed(gt: dict, shift: int) -> tuple[dict, dict[int, str]]:
    """The same images under numeric file names that differ from their ids (id i -> i + shift)."""
    gt = copy.deepcopy(gt)
    names = {}
    for im in gt["images"]:
        im["file_name"] = f"{im['id'] + shift:06d}.jpg"
        names[im["id"]] = im["file_name"]
    return gt, names


def test_the_int_stem_trap_is_refused_until_the_user_says_how(tmp_path):
    gt, preds = _fixture()
    gt, names = _renamed(gt, 100)
    # a YOLO tool keys by int(stem): the image with id 1 is now 000101.jpg -> image_id 101
    yolo = [
        {k: v for k, v in d.items() if k != "file_name"} | {"image_id": d["image_id"] + 100} for d in preds
    ]
    root, pred = _layout(tmp_path, gt, yolo)
    code, doc, err = _eval(root, pred, tmp_path / "r.json")
    assert_one_line_error(code, err, 1, "ambiguous", "--match-by image_id", "--match-by stem")
    assert doc is None
    code, doc, err = _eval(root, pred, tmp_path / "r.json", "--match-by", "stem", *COCO_PROTOCOL)
    assert code == 0, err
    assert _ap(doc, "segm") == pytest.approx(_nonzero(pycocotools_ap50(gt, preds, "segm")), abs=1e-9)
    code, _, err = _eval(root, pred, tmp_path / "r2.json", "--match-by", "image_id")
    assert_one_line_error(code, err, 1, "unknown image id")  # ids 101.. are not the ground truth's


def test_file_names_in_the_entries_settle_the_trap(tmp_path):
    gt, preds = _fixture()
    gt, names = _renamed(gt, 100)
    with_names = [d | {"file_name": names[d["image_id"]], "image_id": d["image_id"] + 100} for d in preds]
    root, pred = _layout(tmp_path, gt, with_names)
    code, doc, err = _eval(root, pred, tmp_path / "r.json", *COCO_PROTOCOL)
    assert code == 0, err
    assert _ap(doc, "bbox") == pytest.approx(_nonzero(pycocotools_ap50(gt, preds, "bbox")), abs=1e-9)


def test_string_stems_as_ultralytics_writes_for_non_numeric_names(tmp_path):
    gt, preds = _fixture()
    gt = copy.deepcopy(gt)
    for im in gt["images"]:
        im["file_name"] = f"scene_{im['id']}.jpg"
    stems = [
        {k: v for k, v in d.items() if k != "file_name"} | {"image_id": f"scene_{d['image_id']}"}
        for d in preds
    ]
    root, pred = _layout(tmp_path, gt, stems)
    code, doc, err = _eval(root, pred, tmp_path / "r.json", *COCO_PROTOCOL)
    assert code == 0, err
    assert _ap(doc, "bbox") == pytest.approx(_nonzero(pycocotools_ap50(gt, preds, "bbox")), abs=1e-9)


def _yolact_pair(preds: list[dict]) -> tuple[list[dict], list[dict]]:
    """YOLACT's ``--output_coco_json``: bbox_detections.json (xywh to 0.1 px, no mask) and
    mask_detections.json (RLE, no box), one entry of each per detection, in the same order."""
    boxes = [
        {
            "image_id": d["image_id"],
            "category_id": d["category_id"],
            "bbox": [round(v, 1) for v in d["bbox"]],
            "score": d["score"],
        }
        for d in preds
    ]
    masks = [
        {
            "image_id": d["image_id"],
            "category_id": d["category_id"],
            "segmentation": d["segmentation"],
            "score": d["score"],
        }
        for d in preds
    ]
    return boxes, masks


def test_a_yolact_or_mmdetection_box_and_mask_pair_scores_each_file_for_its_own_iou_type(tmp_path):
    gt, preds = _fixture()
    boxes, masks = _yolact_pair(preds)
    root, pred = _layout(tmp_path, gt, boxes, name="objects.bbox.json")
    (pred / "val-s1" / "objects.segm.json").write_text(json.dumps(masks))
    code, doc, err = _eval(root, pred, tmp_path / "r.json", *COCO_PROTOCOL)
    assert code == 0, err
    assert _ap(doc, "bbox") == pytest.approx(_nonzero(pycocotools_ap50(gt, boxes, "bbox")), abs=1e-9)
    assert _ap(doc, "segm") == pytest.approx(_nonzero(pycocotools_ap50(gt, masks, "segm")), abs=1e-9)
    ref = doc["provenance"]["predictions"]["val-s1"]["objects"]
    assert ref["path"].endswith("objects.bbox.json") and ref["masks_path"].endswith("objects.segm.json")


def test_a_pair_written_one_to_one_gives_later_stages_boxes_with_their_masks(tmp_path):
    from momaviz.data.taxonomy import Split
    from momaviz.predictions.store import load_predictions

    gt, preds = _fixture()
    boxes, masks = _yolact_pair(preds)
    root, pred = _layout(tmp_path, gt, boxes, name="objects.bbox.json")
    (pred / "val-s1" / "objects.segm.json").write_text(json.dumps(masks))
    loaded = load_predictions(root, pred, (Split.VAL_S1,), (Category.OBJECTS,))
    merged = loaded.get(Split.VAL_S1, Category.OBJECTS)
    assert all(e.bbox is not None and e.segmentation is not None for e in merged)
    assert loaded.for_iou(Split.VAL_S1, Category.OBJECTS, "segm")[0].bbox is None


def test_a_detectron2_file_with_both_in_each_entry_scores_as_pycocotools(tmp_path):
    gt, preds = _fixture()
    d2 = [{k: v for k, v in d.items() if k != "file_name"} for d in preds]  # COCOEvaluator's entries
    root, pred = _layout(tmp_path, gt, d2)
    code, doc, err = _eval(root, pred, tmp_path / "r.json", *COCO_PROTOCOL)
    assert code == 0, err
    for t in ("bbox", "segm"):
        assert _ap(doc, t) == pytest.approx(_nonzero(pycocotools_ap50(gt, d2, t)), abs=1e-9)
