import json

import cv2

from momaviz.data.check import check_dataset
from momaviz.data.dataset import annotation_path
from momaviz.data.findings import FindingKind
from momaviz.data.taxonomy import Category, Split

from ..conftest import run_cli


def test_generated_dataset_is_clean(tiny_root):
    report = check_dataset(tiny_root)
    assert [f.message for f in report.findings] == []
    assert len(report.splits) == 5
    code, out, _ = run_cli("check", tiny_root)
    assert code == 0
    assert "clean" in out


def _load(path):
    return json.loads(path.read_text())


def _save(path, data):
    path.write_text(json.dumps(data))


def plant_every_problem(root):
    """Damage val-s1 with one problem of each kind; returns the kinds planted."""
    s = Split.VAL_S1
    d = root / s.value
    objs_p = annotation_path(root, s, Category.OBJECTS)
    gt_p = annotation_path(root, s, Category.GRASP_TYPES)
    tr_p = annotation_path(root, s, Category.TASK_REGIONS)
    objs, gts, trs = _load(objs_p), _load(gt_p), _load(tr_p)
    ims = objs["images"]
    # missing image file
    (d / "images" / ims[0]["file_name"]).unlink()
    # size mismatch
    p1 = d / "images" / ims[1]["file_name"]
    img = cv2.imread(str(p1))
    cv2.imwrite(str(p1), cv2.resize(img, (img.shape[1] + 3, img.shape[0])))
    # duplicate image id (in every file, so the image lists still agree)
    for data in (objs, gts, trs):
        data["images"].append(dict(data["images"][2]))
    # duplicate annotation id
    objs["annotations"][1]["id"] = objs["annotations"][0]["id"]
    # degenerate polygon (2 points) and zero-area polygon
    gts["annotations"][0]["segmentation"] = [[1, 1, 5, 5]]
    gts["annotations"][1]["segmentation"] = [[1, 1, 5, 5, 9, 9]]
    # coordinates outside the image
    w = ims[3]["width"]
    a = next(a for a in trs["annotations"] if a["image_id"] == ims[3]["id"])
    a["segmentation"][0][0] = w + 50
    # unknown category id
    trs["annotations"][-1]["category_id"] = 9
    # a grasp-type region outside every object
    h = ims[4]["height"]
    gts["annotations"].append(
        {
            "id": 99999,
            "image_id": ims[4]["id"],
            "category_id": 3,
            "iscrowd": 0,
            "segmentation": [[0, h - 1, 3, h - 1, 3, h - 4, 0, h - 4]],
            "bbox": [0, h - 4, 3, 3],
            "area": 9,
        }
    )
    # an object with no grasp-type region: drop every grasp part of image 5
    gts["annotations"] = [g for g in gts["annotations"] if g["image_id"] != ims[5]["id"]]
    # an image with no annotation at all
    iid = ims[6]["id"]
    for data in (objs, gts, trs):
        data["annotations"] = [x for x in data["annotations"] if x["image_id"] != iid]
    _save(objs_p, objs)
    _save(gt_p, gts)
    _save(tr_p, trs)
    return {
        FindingKind.MISSING_IMAGE,
        FindingKind.SIZE_MISMATCH,
        FindingKind.DUPLICATE_IMAGE_ID,
        FindingKind.DUPLICATE_ANNOTATION_ID,
        FindingKind.DEGENERATE_POLYGON,
        FindingKind.OUT_OF_BOUNDS,
        FindingKind.UNKNOWN_CATEGORY,
        FindingKind.REGION_OUTSIDE_OBJECTS,
        FindingKind.OBJECT_WITHOUT_GRASP_TYPES,
        FindingKind.UNANNOTATED_IMAGE,
    }


def test_check_finds_every_planted_problem(tiny_copy, tmp_path):
    planted = plant_every_problem(tiny_copy)
    report = check_dataset(tiny_copy, [Split.VAL_S1])
    found = {f.kind for f in report.findings}
    assert planted <= found, planted - found
    degenerate = [f for f in report.findings if f.kind is FindingKind.DEGENERATE_POLYGON]
    assert len(degenerate) == 2
    assert all(f.split is Split.VAL_S1 for f in report.findings)
    out_json = tmp_path / "findings.json"
    code, out, _ = run_cli("check", tiny_copy, "--split", "Val-S1", "--json", out_json)
    assert code == 1
    assert "error(s) found" in out
    data = json.loads(out_json.read_text())
    assert data["clean"] is False
    assert {f["kind"] for f in data["splits"][0]["findings"]} >= {k.value for k in planted}


def test_image_list_mismatch_is_reported(tiny_copy):
    p = annotation_path(tiny_copy, Split.TEST_S, Category.TASK_REGIONS)
    data = _load(p)
    gone = data["images"].pop()["id"]
    data["annotations"] = [a for a in data["annotations"] if a["image_id"] != gone]
    _save(p, data)
    kinds = {f.kind for f in check_dataset(tiny_copy, [Split.TEST_S]).findings}
    assert FindingKind.IMAGE_LIST_MISMATCH in kinds
