"""Class names decide over ids: a ground-truth file's ``categories`` (remapped by name, or refused),
and a model's own class order (``--class-names``: data.yaml, COCO JSON, classes.txt)."""

from __future__ import annotations

import json
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from momaviz.data.class_ids import class_ids_of
from momaviz.data.dataset import load_split
from momaviz.data.taxonomy import CLASSES, Category, Split
from momaviz.errors import UsageError
from momaviz.pipelines import evaluate_dir
from momaviz.predictions.class_names import read_class_names
from momaviz.predictions.oracle import write_oracle_predictions
from momaviz.scoring.results import load_results_file

from ..conftest import assert_one_line_error, run_cli

S = Split.VAL_S1
OBJ = Category.OBJECTS
# COCO's 80 classes with their 91-slot ids (the dataset's ids a COCO-trained model writes)
_COCO80 = (
    "person bicycle car motorcycle airplane bus train truck boat traffic_light fire_hydrant stop_sign "
    "parking_meter bench bird cat dog horse sheep cow elephant bear zebra giraffe backpack umbrella "
    "handbag tie suitcase frisbee skis snowboard sports_ball kite baseball_bat baseball_glove skateboard "
    "surfboard tennis_racket bottle wine_glass cup fork knife spoon bowl banana apple sandwich orange "
    "broccoli carrot hot_dog pizza donut cake chair couch potted_plant bed dining_table toilet tv laptop "
    "mouse remote keyboard cell_phone microwave oven toaster sink refrigerator book clock vase scissors "
    "teddy_bear hair_drier toothbrush"
)
COCO80 = _COCO80.split()
COCO80_IDS = [i for i in range(1, 91) if i not in (12, 26, 29, 30, 45, 66, 68, 69, 71, 83)]


@pytest.fixture(scope="module")
def val_root(tiny_root, tmp_path_factory) -> Path:
    """The tiny set's Val-S1 alone (annotations, manifest) and oracle predictions of it (``pred``)."""
    root = tmp_path_factory.mktemp("names") / "ds"
    shutil.copytree(tiny_root / S.value / "annotations", root / S.value / "annotations")
    shutil.copy(tiny_root / "dataset.json", root / "dataset.json")
    write_oracle_predictions(root.parent / "pred", {S: load_split(tiny_root, S)}, seed=2)
    return root


def _aps(doc, category: Category) -> dict[str, tuple]:
    """Per class: (box AP, mask AP, TP, FP) of Val-S1."""
    b, m = doc.block(S, category, "bbox"), doc.block(S, category, "segm")
    return {n: (b.ap[n], m.ap[n], b.tp[n], b.fp[n]) for n in CLASSES[category]}


def _permuted(root: Path, out: Path, category: Category, ids: list[int], names: list[str]) -> Path:
    """A copy of ``root`` whose ``category`` file gives class i the id ``ids[i]`` and the name
    ``names[i]`` (annotations moved with it), its ``categories`` listed in ``ids``' sorted order."""
    shutil.copytree(root, out)
    p = out / S.value / "annotations" / f"{category.value}.json"
    d = json.loads(p.read_text())
    for a in d["annotations"]:
        a["category_id"] = ids[a["category_id"] - 1]
    d["categories"] = sorted(
        ({"id": i, "name": n} for i, n in zip(ids, names, strict=True)), key=lambda c: c["id"]
    )
    p.write_text(json.dumps(d))
    return out


# ------------------------------------------------------------------------- ground truth: names decide


def test_names_in_order_are_the_taxonomy_and_other_orders_remap():
    assert class_ids_of([(1, "bottle"), (2, "Cup"), (3, "hammer"), (4, "knife")], OBJ).remap is None
    assert class_ids_of([(1, None), (2, None)], OBJ).remap is None  # no names: ids as they are
    ids = class_ids_of([(1, "cup"), (2, "bottle")], OBJ)
    assert dict(ids.remap) == {1: 2, 2: 1} and not ids.problems
    assert ids.lookup(np.array([1, 2, 3])).tolist() == [2, 1, 0]  # 3: not in the file's names
    bad = class_ids_of([(1, "mug"), (2, "bottle")], OBJ)
    assert bad.problems and "'mug'" in bad.problems[0] and "bottle" in bad.problems[0]
    other = class_ids_of([(1, "hook")], OBJ)
    assert "a grasp_types class" in other.problems[0]
    twice = class_ids_of([(1, "bottle"), (2, "Bottle")], OBJ)
    assert twice.problems and "already" in twice.problems[0]


@pytest.mark.parametrize("engine", ["hotcoco", "pycocotools"])
def test_a_file_with_swapped_names_scores_by_name(val_root, tmp_path, engine):
    """cup and bottle swap ids (names and annotations together): every class's AP is the same, a
    warning says so, and the provenance keeps the mapping."""
    ref = evaluate_dir(val_root, "m", val_root.parent / "pred", (S,), (OBJ,), engine=engine)
    root = _permuted(val_root, tmp_path / "sw", OBJ, [2, 1, 3, 4], ["bottle", "Cup", "hammer", "knife"])
    code, out, err = run_cli("eval", root, "--predictions", val_root.parent / "pred", "--split", "val-s1",
                             "--category", "objects", "--engine", engine, "-o", tmp_path / "r.json")  # fmt: skip
    assert code == 0, err
    doc = load_results_file(tmp_path / "r.json")
    assert _aps(doc, OBJ) == _aps(ref, OBJ)
    assert any(w.kind == "classes_remapped" for w in doc.warnings)
    assert doc.provenance.ground_truth_class_ids == {
        "val-s1": {"objects": {"1": "cup", "2": "bottle", "3": "hammer", "4": "knife"}}
    }
    assert "scored by their class names" in out
    code, out, _ = run_cli("check", root, "--split", "val-s1", "--no-images")
    assert code == 0 and "classes_remapped" in out


def test_the_same_ids_with_the_names_swapped_are_not_scored_by_position(val_root, tmp_path):
    """The issue's file: only the names swapped. Its id-1 annotations are cups now: the oracle's
    bottles (id 1) no longer match them: bottle's and cup's AP are not those a by-position read gives."""
    root = _permuted(val_root, tmp_path / "ns", OBJ, [1, 2, 3, 4], ["cup", "bottle", "hammer", "knife"])
    ref = _aps(evaluate_dir(val_root, "m", val_root.parent / "pred", (S,), (OBJ,)), OBJ)
    got = _aps(evaluate_dir(root, "m", val_root.parent / "pred", (S,), (OBJ,)), OBJ)
    assert got["hammer"] == ref["hammer"] and got["knife"] == ref["knife"]
    assert got["bottle"] != ref["bottle"] and got["cup"] != ref["cup"]


def test_an_unknown_class_name_is_refused_everywhere(val_root, tmp_path):
    root = _permuted(val_root, tmp_path / "un", OBJ, [1, 2, 3, 4], ["mug", "cup", "hammer", "knife"])
    code, _, err = run_cli("eval", root, "--predictions", val_root.parent / "pred", "--split", "val-s1",
                           "-o", tmp_path / "r.json")  # fmt: skip
    assert_one_line_error(code, err, 2, "objects.json", "id 1", "'mug'", "bottle")
    assert not (tmp_path / "r.json").exists()
    code, out, _ = run_cli("check", root, "--split", "val-s1", "--no-images")
    assert code == 1 and "unknown_class_name" in out and "'mug'" in out


def test_an_annotation_of_an_id_the_names_do_not_cover_is_refused(val_root, tmp_path):
    root = _permuted(val_root, tmp_path / "gap", OBJ, [7, 5, 3, 9], ["bottle", "cup", "hammer", "knife"])
    p = root / S.value / "annotations" / "objects.json"
    d = json.loads(p.read_text())
    d["annotations"][0]["category_id"] = 4  # listed by no entry of 'categories'
    p.write_text(json.dumps(d))
    code, _, err = run_cli("eval", root, "--predictions", val_root.parent / "pred", "--split", "val-s1",
                           "-o", tmp_path / "r.json")  # fmt: skip
    assert_one_line_error(code, err, 2, "category id 4", "not in the file's 'categories'")


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.integers(0, 40), min_size=7, max_size=7, unique=True), st.booleans())
def test_permuting_category_ids_leaves_every_ap_unchanged(val_root, ids, spell):
    """Any ids (0 too), listed in any order, names and annotations moved together, names spelled as
    people type them or not: every class's AP, TP and FP unchanged."""
    cat = Category.GRASP_TYPES
    names = [n.replace("_", " ").title() if spell else n for n in CLASSES[cat]]
    ref = _aps(evaluate_dir(val_root, "m", val_root.parent / "pred", (S,), (cat,)), cat)
    with tempfile.TemporaryDirectory() as t:
        root = _permuted(val_root, Path(t) / "p", cat, ids, names)
        got = _aps(evaluate_dir(root, "m", val_root.parent / "pred", (S,), (cat,)), cat)
    assert got == ref


def test_view_and_analyze_read_the_remapped_classes(val_root, tmp_path):
    root = _permuted(val_root, tmp_path / "sw", OBJ, [2, 1, 3, 4], ["bottle", "cup", "hammer", "knife"])
    a, b = load_split(val_root, S), load_split(root, S)
    assert [[i.class_id for i in r.of(OBJ)] for r in a.images] == [
        [i.class_id for i in r.of(OBJ)] for r in b.images
    ]


# -------------------------------------------------------------------------- a model's own class order


def _reorder_predictions(pred: Path, out: Path, category: Category, order: list[str], ids: list[int]) -> Path:
    """``pred``'s ``category`` file with each class written as ``ids[order.index(name)]``."""
    src = json.loads((pred / S.value / f"{category.value}.json").read_text())
    for e in src:
        e["category_id"] = ids[order.index(CLASSES[category][e["category_id"] - 1])]
    (out / S.value).mkdir(parents=True)
    (out / S.value / f"{category.value}.json").write_text(json.dumps(src))
    return out


@pytest.mark.parametrize("form", ["list", "dict", "txt"])
def test_class_names_from_a_data_yaml_in_another_order(val_root, tmp_path, form):
    order = ["knife", "Hammer", "cup", "bottle"]
    pred = _reorder_predictions(
        val_root.parent / "pred", tmp_path / "p", OBJ, [n.lower() for n in order], [1, 2, 3, 4]
    )  # fmt: skip  (Ultralytics: index + 1)
    if form == "txt":
        names = tmp_path / "classes.txt"
        names.write_text("# my classes\n" + "\n".join(order) + "\n")
    else:
        names = tmp_path / "data.yaml"
        body = "".join(f"  - {n}\n" for n in order) if form == "list" else "".join(
            f"  {i}: {n}\n" for i, n in enumerate(order))  # fmt: skip
        names.write_text(f"path: /x\ntrain: images/train\nnames:\n{body}")
    ref = evaluate_dir(val_root, "m", val_root.parent / "pred", (S,), (OBJ,))
    code, _, err = run_cli("eval", val_root, "--predictions", pred, "--split", "val-s1", "--category", "objects",
                           "--class-names", names, "-o", tmp_path / "r.json")  # fmt: skip
    assert code == 0, err
    doc = load_results_file(tmp_path / "r.json")
    assert _aps(doc, OBJ) == _aps(ref, OBJ)
    assert doc.provenance.class_names.mapping["objects"]["1 'knife'"] == "knife"
    # without the list the same file is scored by position: knife's boxes as bottles
    code, _, err = run_cli("eval", val_root, "--predictions", pred, "--split", "val-s1", "--category", "objects",
                           "-o", tmp_path / "wrong.json")  # fmt: skip
    assert _aps(load_results_file(tmp_path / "wrong.json"), OBJ) != _aps(ref, OBJ)


def test_a_zero_based_file_with_class_names(val_root, tmp_path):
    order = ["cup", "bottle", "knife", "hammer"]
    pred = _reorder_predictions(val_root.parent / "pred", tmp_path / "p", OBJ, order, [0, 1, 2, 3])
    (tmp_path / "data.yaml").write_text("names: [cup, bottle, knife, hammer]\n")
    ref = evaluate_dir(val_root, "m", val_root.parent / "pred", (S,), (OBJ,))
    code, _, err = run_cli("eval", val_root, "--predictions", pred, "--split", "val-s1", "--category", "objects",
                           "--class-names", tmp_path / "data.yaml", "--category-ids", "0", "-o", tmp_path / "r.json")  # fmt: skip
    assert code == 0, err
    assert _aps(load_results_file(tmp_path / "r.json"), OBJ) == _aps(ref, OBJ)


def test_a_coco_80_model_scores_bottle_cup_and_knife_only(val_root, tmp_path):
    """A COCO-trained model's results: its ids are COCO's; the 77 other classes are dropped and
    counted, hammer (not a COCO class) is not evaluated, never a miss."""
    pred = val_root.parent / "pred"
    src = json.loads((pred / S.value / "objects.json").read_text())
    coco = {"bottle": 44, "cup": 47, "knife": 49}
    out = []
    for e in src:
        name = CLASSES[OBJ][e["category_id"] - 1]
        out.append({**e, "category_id": coco.get(name, 1)})  # its hammers seen as people
    out.append({**src[0], "category_id": 62, "score": 0.9})  # and a chair
    p = tmp_path / "p" / S.value
    p.mkdir(parents=True)
    (p / "objects.json").write_text(json.dumps(out))
    cats = tmp_path / "instances_val2017.json"
    cats.write_text(json.dumps({"categories": [{"id": i, "name": n.replace("_", " ")}
                                               for i, n in zip(COCO80_IDS, COCO80, strict=True)]}))  # fmt: skip
    code, stdout, err = run_cli("eval", val_root, "--predictions", tmp_path / "p", "--split", "val-s1",
                                "--category", "objects", "--class-names", cats, "-o", tmp_path / "r.json")  # fmt: skip
    assert code == 0, err
    doc = load_results_file(tmp_path / "r.json")
    ref = _aps(evaluate_dir(val_root, "m", pred, (S,), (OBJ,)), OBJ)
    got = _aps(doc, OBJ)
    for n in ("bottle", "cup", "knife"):
        assert got[n] == ref[n]
    b = doc.block(S, OBJ, "bbox")
    assert b.ap["hammer"] is None and b.n_gt["hammer"] == 0 and b.fn["hammer"] == 0
    assert b.all == pytest.approx(np.mean([ref[n][0] for n in ("bottle", "cup", "knife")]), abs=1e-12)
    assert [(ne.category, ne.class_name) for ne in doc.not_evaluated] == [("objects", "hammer")]
    n_hammers = sum(1 for e in src if e["category_id"] == 3)
    assert doc.provenance.class_names.dropped == {"val-s1": {"objects": {"chair": 1, "person": n_hammers}}}
    assert doc.provenance.class_names.not_evaluated["objects"] == ["hammer"]
    assert "not evaluated: Val-S1 objects hammer" in stdout
    assert any(w.kind == "classes_dropped" and w.count == n_hammers + 1 for w in doc.warnings)


def test_bootstrap_leaves_a_class_the_model_lacks_out(val_root, tmp_path):
    pred = _reorder_predictions(val_root.parent / "pred", tmp_path / "p", OBJ, ["bottle", "cup", "knife", "hammer"],
                                [1, 2, 3, 4])  # fmt: skip
    (tmp_path / "c.txt").write_text("bottle\ncup\nknife\nspoon\n")  # no hammer; its 'spoon' (id 4) dropped
    code, _, err = run_cli("eval", val_root, "--predictions", pred, "--split", "val-s1", "--category", "objects",
                           "--class-names", tmp_path / "c.txt", "--bootstrap", "20", "-o", tmp_path / "r.json")  # fmt: skip
    assert code == 0, err
    b = load_results_file(tmp_path / "r.json").block(S, OBJ, "bbox")
    assert b.ap_ci95["hammer"] is None and b.ap["hammer"] is None
    lo, hi = b.all_ci95
    assert lo <= b.all <= hi


def test_class_name_files_that_do_not_fit(val_root, tmp_path):
    for text, name, needle in (
        ("names: 3\n", "bad.yaml", "no 'names'"),
        ("names: {0: a, 2: b}\n", "gap.yaml", "class 1 has no name"),
        ("[1, 2", "bad.json", "malformed JSON"),
        ('{"categories": [{"id": "1", "name": "cup"}]}', "ids.json", r"categories\[0\] needs"),
        ("\n# nothing\n", "empty.txt", "no class names"),
        ("cup\nCup\n", "twice.txt", "both name 'cup'"),
    ):
        (tmp_path / name).write_text(text)
        with pytest.raises(UsageError, match=needle):
            read_class_names(tmp_path / name).table(OBJ)
    with pytest.raises(UsageError, match="is a folder"):
        read_class_names(tmp_path)
    code, _, err = run_cli("eval", val_root, "--predictions", val_root.parent / "pred", "--split", "val-s1",
                           "--class-names", tmp_path / "nope.yaml", "-o", tmp_path / "r.json")  # fmt: skip
    assert_one_line_error(code, err, 2, "nope.yaml", "not found")
    (tmp_path / "short.txt").write_text("bottle\ncup\n")  # ids 1, 2: the oracle writes 3 and 4 too
    code, _, err = run_cli("eval", val_root, "--predictions", val_root.parent / "pred", "--split", "val-s1",
                           "--category", "objects", "--class-names", tmp_path / "short.txt", "-o", tmp_path / "r.json")  # fmt: skip
    assert code != 0 and "is not in the class list" in err and "Traceback" not in err
    assert not (tmp_path / "r.json").exists()


def test_compare_and_analyze_take_class_names(val_root, tmp_path):
    order = ["knife", "hammer", "cup", "bottle"]
    pred = _reorder_predictions(val_root.parent / "pred", tmp_path / "p", OBJ, order, [1, 2, 3, 4])
    (tmp_path / "data.yaml").write_text("names: [knife, hammer, cup, bottle]\n")
    code, out, err = run_cli("compare", val_root, "--predictions", pred, "--predictions", pred, "--name", "a",
                             "--name", "b", "--split", "val-s1", "--class-names", tmp_path / "data.yaml",
                             "-o", tmp_path / "c.rrd", "--limit", "2")  # fmt: skip
    assert code == 0, err
    code, _, err = run_cli("compare", val_root, "--predictions", pred, "--predictions", pred, "--predictions", pred,
                           "--name", "a", "--name", "b", "--name", "c", "--split", "val-s1", "--class-names",
                           tmp_path / "data.yaml", "--class-names", tmp_path / "data.yaml", "-o", tmp_path / "d.rrd")  # fmt: skip
    assert_one_line_error(code, err, 2, "one --class-names for every model or one per --predictions")
    code, out, err = run_cli("analyze", val_root, "--predictions", pred, "--split", "val-s1",
                             "--class-names", tmp_path / "data.yaml", "-o", tmp_path / "a.json")  # fmt: skip
    assert code == 0, err
    ref_code, ref_out, _ = run_cli("analyze", val_root, "--predictions", val_root.parent / "pred", "--split",
                                   "val-s1", "-o", tmp_path / "b.json")  # fmt: skip
    a = json.loads((tmp_path / "a.json").read_text())
    b = json.loads((tmp_path / "b.json").read_text())
    assert a["splits"]["val-s1"]["objects"] == b["splits"]["val-s1"]["objects"]


def test_analyze_leaves_a_class_the_model_lacks_out(val_root, tmp_path):
    pred = _reorder_predictions(val_root.parent / "pred", tmp_path / "p", OBJ, ["bottle", "cup", "knife", "hammer"],
                                [1, 2, 3, 4])  # fmt: skip
    (tmp_path / "c.txt").write_text("bottle\ncup\nknife\nspoon\n")  # no hammer
    full = tmp_path / "full.txt"
    full.write_text("bottle\ncup\nknife\nhammer\n")
    outs = {}
    for name, lst in (("lacks", tmp_path / "c.txt"), ("full", full)):
        code, _, err = run_cli("analyze", val_root, "--predictions", pred, "--split", "val-s1",
                               "--class-names", lst, "-o", tmp_path / f"{name}.json")  # fmt: skip
        assert code == 0, err
        outs[name] = json.loads((tmp_path / f"{name}.json").read_text())
    assert outs["lacks"]["class_names"]["not_evaluated"] == {"objects": ["hammer"]}
    hammer = CLASSES[OBJ].index("hammer")
    rows = outs["lacks"]["splits"]["val-s1"]["objects"]["confusion"]["matrix"]
    assert (
        sum(rows[hammer]) == 0
        and sum(outs["full"]["splits"]["val-s1"]["objects"]["confusion"]["matrix"][hammer]) > 0
    )
    miss = [
        o["splits"]["val-s1"]["objects"]["errors"]["bbox"]["counts"]["Miss"]
        for o in (outs["lacks"], outs["full"])
    ]
    assert miss[0] <= miss[1]
