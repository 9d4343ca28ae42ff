import json
import re

import msgspec
import numpy as np
import pytest
from pycocotools import mask as mask_utils

from momaviz.analysis.menus import grasp_menu, menu_scores
from momaviz.analysis.tide import ERROR_TYPES, error_breakdown
from momaviz.data.dataset import ImageRecord, Instance, load_split
from momaviz.data.taxonomy import CATEGORIES, EVAL_SPLITS, Category, Split
from momaviz.data.twins import twin_pairs as find_twins
from momaviz.predictions.detections import Result
from momaviz.predictions.oracle import oracle_results, write_oracle_predictions
from momaviz.record.analysis import NO_GRASP

from ..conftest import assert_one_line_error, run_cli


def _sq(x, y, s=20):
    return [x, y, x + s, y, x + s, y + s, x, y + s]


def _gt_file(tmp_path, boxes):
    anns = [
        {
            "id": i + 1,
            "image_id": 1,
            "category_id": c,
            "bbox": [x, y, 20, 20],
            "area": 400,
            "iscrowd": 0,
            "segmentation": [_sq(x, y)],
        }
        for i, (c, x, y) in enumerate(boxes)
    ]
    p = tmp_path / "gt.json"
    p.write_text(
        json.dumps(
            {
                "images": [{"id": 1, "file_name": "a.jpg", "width": 200, "height": 200}],
                "annotations": anns,
                "categories": [{"id": k} for k in range(1, 5)],
            }
        )
    )
    return p


def _det(c, x, y, s=0.9, size=20):
    return Result(image_id=1, category_id=c, score=s, bbox=[x, y, size, size])


# ground truth: one bottle at (10, 10) and one cup at (100, 100)
PLANTS = {
    "Cls": [_det(1, 100, 100, 0.95), _det(1, 10, 10)],  # cup GT detected as a bottle (+ a correct bottle)
    "Loc": [_det(1, 10, 10, 0.95), _det(2, 108, 108)],  # cup found with IoU ~0.22
    "Both": [_det(1, 10, 10, 0.95), _det(3, 108, 108, 0.9), _det(2, 100, 100, 0.5)],
    "Dupe": [_det(1, 10, 10, 0.95), _det(1, 11, 11, 0.9), _det(2, 100, 100, 0.9)],
    "Bkg": [_det(1, 10, 10, 0.95), _det(2, 100, 100, 0.9), _det(3, 160, 20, 0.9)],
    "Miss": [_det(1, 10, 10, 0.95)],
}


@pytest.mark.parametrize("kind", list(PLANTS))
def test_one_planted_error_gives_exactly_that_type(tmp_path, kind):
    gt = _gt_file(tmp_path, [(1, 10, 10), (2, 100, 100)])
    e = error_breakdown(gt, PLANTS[kind], Category.OBJECTS, "bbox")
    assert e.counts[kind] == 1, e.counts
    assert all(e.counts[k] == 0 for k in ERROR_TYPES if k != kind), e.counts
    assert e.delta_ap[kind] >= 0


def _rec(insts):
    return ImageRecord(1, "a.jpg", 100, 100, {Category.TASK_REGIONS: tuple(insts)})


def test_planted_twins_are_found():
    square = np.array([[10, 10], [40, 10], [40, 40], [10, 40]], float)
    almost = square + [[0, 0], [1, 0], [1, 0], [0, 0]]
    other = square + 50
    rec = _rec([Instance(0, (square,)), Instance(2, (almost,)), Instance(1, (other,)), Instance(0, (other,))])
    assert find_twins(rec, Category.TASK_REGIONS) == [(0, 1), (2, 3)]
    same_class = _rec([Instance(0, (square,)), Instance(0, (square,))])
    assert find_twins(same_class, Category.TASK_REGIONS) == []


def test_synthesized_hammers_have_carry_use_twins(tiny_root):
    data = load_split(tiny_root, Split.TRAIN_S)
    assert sum(len(find_twins(r, Category.TASK_REGIONS)) for r in data.images) > 0


def test_menu_of_perfect_prediction_equals_ground_truth_menu(tiny_root):
    data = load_split(tiny_root, Split.VAL_S1)
    perfect = {
        c: [
            msgspec.convert(e, Result)
            for e in oracle_results(data, c, miss=0, swap=0, false_pos=0, jitter=0, score_range=(0.9, 1.0))
        ]
        for c in CATEGORIES
    }
    m = menu_scores(data, perfect)
    assert m.objects_gt > 0
    assert m.precision == pytest.approx(1.0) and m.recall == pytest.approx(1.0)


def test_grasp_menu_is_capped_and_ranked():
    def rle(x0, x1):
        m = np.zeros((50, 100), np.uint8, order="F")
        m[10:40, x0:x1] = 1
        return mask_utils.encode(m)

    obj = [(2, 0.9, rle(0, 90))]  # a hammer
    grasps = [
        (1, 0.9, rle(0, 30)),
        (4, 0.6, rle(30, 60)),
        (2, 0.8, rle(60, 90)),
    ]  # cylindrical, light_tool, hook
    tasks = [(0, 0.9, rle(0, 60)), (1, 0.7, rle(60, 90))]  # carry over the handle, handover over the head
    menu = grasp_menu(obj, grasps, tasks, max_grasps=2)[0][0].menu
    assert [o.grasp for o in menu["carry"]] == ["cylindrical", "light_tool"]
    assert menu["handover"] == []  # the cap (2 grasps) is used up by the carry options
    full = grasp_menu(obj, grasps, tasks, max_grasps=8)[0][0].menu
    assert [o.grasp for o in full["handover"]] == ["hook"]


def test_analyze_cli(tiny_root, tmp_path):
    pred = tmp_path / "pred"
    write_oracle_predictions(pred, {s: load_split(tiny_root, s) for s in EVAL_SPLITS})
    out = tmp_path / "a.json"
    rrd = tmp_path / "a.rrd"
    code, stdout, err = run_cli(
        "analyze",
        tiny_root,
        "--predictions",
        pred,
        "--splits",
        "val-s1",
        "-o",
        out,
        "--rrd",
        rrd,
        "--rrd-limit",
        "3",
    )
    assert code == 0, err
    from rerun.chunk import RrdReader

    summary = RrdReader(rrd).store().summary()
    assert "/objects/pred/boxes" in summary and "/tables rows=1 static=True" in summary
    assert len(RrdReader(rrd).blueprints()) == 1
    doc = json.loads(out.read_text())
    b = doc["splits"]["val-s1"]
    assert set(b["objects"]["errors"]["segm"]["counts"]) == set(ERROR_TYPES)
    assert len(b["grasp_types"]["confusion"]["matrix"]) == 8
    assert "verdict" in b["task_regions"]["twins"]
    assert 0 <= b["grasp_menu"]["precision"] <= 1
    # as eval draws them: the objects' ground truth coded TP / FN beside the detections coded TP / FP;
    # each detection with a menu numbered as in the menu list, its menu in its details
    from momaviz.record.style import Code

    from ..record.test_recordings import _blueprint_text, _column, _rgba

    assert "/objects/gt/boxes" in summary and "objects: ground truth" in _blueprint_text(rrd)
    labels = _column(rrd, "/objects/pred/boxes", "Boxes2D:labels")
    details = _column(rrd, "/objects/pred/boxes", "detail")
    colors = _column(rrd, "/objects/pred/boxes", "Boxes2D:colors")
    moved = _column(rrd, "/objects/pred/labels", "Points2D:labels") or [[]] * len(labels)
    panels = [t[0] for t in _column(rrd, "/info", "TextDocument:text")]
    assert len(labels) == len(details) == len(panels) == 3
    # worst first, the viewer opening on the worst (the timeline's last frame)
    ranks = [int(re.match(r"\*\*#(\d+) of 3\*\* by errors \(objects' FP \+ FN\), most first", t).group(1))
             for t in panels]  # fmt: skip
    assert ranks == [3, 2, 1]
    from momaviz.predictions.store import load_predictions
    from momaviz.scoring.matching import image_errors, match_splits

    val = load_split(tiny_root, Split.VAL_S1)
    (sm,) = match_splits([val], load_predictions(tiny_root, pred, [Split.VAL_S1], CATEGORIES), 0.5, None)
    errors = {img.file_name: image_errors(sm, img, (Category.OBJECTS,)) for img in val.images}
    shown = [errors[re.search(r"`(\d+\.jpg)`", t).group(1)] for t in panels]
    assert shown == sorted(shown)  # the most at the last frame
    numbered = 0
    for ls, ds, cs, mv, md in zip(labels, details, colors, moved, panels, strict=True):
        listed = {
            int(k): (name, score, code, sub)
            for k, name, score, code, sub in re.findall(
                r"^- \*\*#(\d+) (\w+)\*\* \((\d\.\d\d)\)( TP| FP)?((?:\n  - .*)*)", md, re.M
            )
        }
        assert sorted(listed) == list(range(1, len(listed) + 1))
        said = list(mv)  # labels drawn above their boxes (under them would leave the image)
        for lab, det, c in zip(ls or [""] * len(ds), ds, cs, strict=True):
            lead = det.split(" | ")[0]
            if re.fullmatch(r"(FP )?#\d+", lab or ""):  # only its number fits: the whole label leads
                assert lead.startswith(lab + " "), (lab, det)
                lab = ""
            if lab or re.match(r"(FP )?#\d", lead):  # on the image, or (no room) leading its details
                said.append(lab or lead)
                assert _rgba(c)[:3] == (Code.FP.color if (lab or lead).startswith("FP") else Code.TP.color)
        for t in said:
            fp, k, name, score = re.fullmatch(r"(FP )?#(\d+) (\w+) (\d\.\d\d)", t).groups()
            assert listed[int(k)][:3] == (name, score, " FP" if fp else " TP")  # the number ties them
            numbered += 1
        assert sorted(int(t.split("#")[1].split()[0]) for t in said) == sorted(listed)
        # each numbered box's details end with its menu, as the list gives it
        menus = set()
        for _, _, _, sub in listed.values():
            opts = [(t, re.sub(r" \d\.\d\d", "", g)) for t, g in re.findall(r"\n  - (\w+): (.*)", sub)]
            menus.add(" | ".join(f"{t}: {g}" for t, g in opts if g != "none") or NO_GRASP)
        tails = set()
        for d in ds:
            if d.startswith(("#", "FP #")):
                d = d.split(" | ", 1)[1]  # a label without room leads its details
            if " | " in d:
                tails.add(d.split(" | ", 1)[1])  # after the score: the menu
        assert tails and tails <= menus
    assert numbered > 0
    # it takes --open-tab
    code, _, err = run_cli(
        "analyze", tiny_root, "--predictions", pred, "--splits", "val-s1", "-o", out, "--rrd", rrd,
        "--rrd-limit", "1", "--open-tab", "Report",
    )  # fmt: skip
    assert code == 0, err
    code, _, err = run_cli(
        "analyze", tiny_root, "--predictions", pred, "--splits", "val-s1", "-o", out, "--rrd", rrd,
        "--rrd-limit", "1", "--open-tab", "nope",
    )  # fmt: skip
    assert_one_line_error(code, err, 2, "no tab 'nope'")
    assert out.with_suffix(".md").is_file() and "Twin instances" in stdout
    code, _, err = run_cli("analyze", tiny_root, "--predictions", tmp_path / "nope", "-o", out)
    assert_one_line_error(code, err, 1, "nope", "not found")


def _tw(hi, lo):
    from momaviz.analysis.document import PairsFound, Rate, Twins, TwinsAt

    r = Rate({}, None, 0)
    per = {"0.5": TwinsAt(r, r, PairsFound(*hi)), "0.1": TwinsAt(r, r, PairsFound(*lo))}
    return Twins([0.5, 0.1], sum(hi), per)


def test_twin_verdict_tells_score_splitting_from_suppression():
    from momaviz.analysis.twin_recall import twin_verdict

    assert "split score" in twin_verdict(
        _tw((10, 30, 5), (5, 10, 30))
    )  # the second twin appears at low scores
    assert "suppressed" in twin_verdict(_tw((10, 30, 5), (8, 31, 6)))  # it does not
    assert "no twin problem" in twin_verdict(_tw((5, 2, 38), (5, 2, 38)))
    from momaviz.analysis.document import Twins

    assert "no twin instances" in twin_verdict(Twins([0.5], 0, {}))


def test_twin_verdict_mild_deficit():
    from momaviz.analysis.twin_recall import twin_verdict

    assert "mild twin deficit" in twin_verdict(_tw((66, 14, 22), (55, 9, 38)))


def test_a_detection_on_a_crowd_region_is_no_background_error_in_the_confusion(tiny_copy, tmp_path):
    """eval ignores a detection on a crowd region (COCO); the confusion matrix did count it as a
    background false positive. Now both leave it out."""
    import json

    from momaviz.analysis.confusion import confusion
    from momaviz.data.dataset import annotation_path, load_split
    from momaviz.data.taxonomy import Category, Split
    from momaviz.predictions.detections import Result

    from ..conftest import run_cli

    p = annotation_path(tiny_copy, Split.VAL_S1, Category.OBJECTS)
    d = json.loads(p.read_text())
    a = d["annotations"][0]
    a["iscrowd"] = 1
    p.write_text(json.dumps(d))
    det = Result(image_id=a["image_id"], category_id=a["category_id"], score=0.9, bbox=list(a["bbox"]))
    data = load_split(tiny_copy, Split.VAL_S1)
    bg = len(d["categories"])  # the background row
    engine = confusion(p, [det], Category.OBJECTS).matrix
    ours = confusion(p, [det], Category.OBJECTS, data=data).matrix
    assert engine[bg][a["category_id"] - 1] == 1  # what the engine's matrix alone says
    assert ours[bg][a["category_id"] - 1] == 0
    pred = tmp_path / "p" / "val-s1"
    pred.mkdir(parents=True)
    entry = {"image_id": det.image_id, "category_id": det.category_id, "score": 0.9, "bbox": det.bbox}
    (pred / "objects.json").write_text(json.dumps([entry]))
    code, _, err = run_cli("eval", tiny_copy, "--predictions", tmp_path / "p", "--split", "val-s1", "--category",
                           "objects", "-o", tmp_path / "r.json")  # fmt: skip
    assert code == 0, err
    r = json.loads((tmp_path / "r.json").read_text())
    assert sum(r["splits"]["val-s1"]["objects"]["bbox"]["fp"].values()) == 0
