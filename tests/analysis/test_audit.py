"""``momaviz audit``: planted errors of every kind found with a good model's predictions, the
ranking, the structural checks, the audit file and its list, and the bad inputs."""

import json

import msgspec
import pytest

from momaviz.analysis.audit import AuditDoc, AuditSource, Kind, audit, rank, read_audit_file
from momaviz.data.dataset import load_split
from momaviz.data.plant import plant_errors
from momaviz.data.taxonomy import CATEGORIES, CLASSES, Category, Split
from momaviz.predictions.detections import Result
from momaviz.predictions.oracle import oracle_results, write_oracle_predictions
from momaviz.predictions.store import Predictions

from ..conftest import assert_one_line_error, run_cli

S = Split.VAL_S1
PERFECT = dict(miss=0.0, swap=0.0, false_pos=0.0, jitter=0.0, score_range=(0.9, 1.0))


def _perfect(data) -> Predictions:
    return Predictions(
        {(S, c): [msgspec.convert(e, Result) for e in oracle_results(data, c, **PERFECT)] for c in CATEGORIES}
    )


@pytest.fixture(scope="module")
def planted(tiny_root, tmp_path_factory):
    out = tmp_path_factory.mktemp("planted") / "ds"
    doc = plant_errors(tiny_root, out, 0.1, seed=3, splits=(S,))
    return out, doc


def test_perfect_predictions_on_a_clean_set_raise_no_model_candidate(tiny_root):
    data = load_split(tiny_root, S)
    doc = audit([data], _perfect(data), CATEGORIES, AuditSource(str(tiny_root), None, "perfect"))
    model_kinds = {Kind.MISSING, Kind.WRONG_CLASS, Kind.BAD_LOCATION, Kind.SPURIOUS}
    assert not [c for c in doc.candidates if c.kind in model_kinds]


def test_every_planted_error_is_found_with_a_good_models_predictions(tiny_root, planted):
    root, doc = planted
    assert {e.kind for e in doc.errors} == {"missing", "wrong_class", "bad_location", "spurious"}
    res = audit(
        [load_split(root, S)],
        _perfect(load_split(tiny_root, S)),
        CATEGORIES,
        AuditSource(str(root), None, "p"),
    )
    by_ann = {(c.kind, c.category, c.image_id, c.annotation_id) for c in res.candidates}
    for e in doc.errors:
        if e.kind == "missing":  # found where the removed instance was, with its class
            hits = [c for c in res.candidates if c.kind == "missing" and c.category == e.category
                    and c.image_id == e.image_id and c.class_name == e.class_name]  # fmt: skip
            assert hits, e
        else:
            assert (e.kind, e.category, e.image_id, e.annotation_id) in by_ann, e
    wrong = {(c.image_id, c.annotation_id): c for c in res.candidates if c.kind == "wrong_class"}
    for e in doc.errors:
        if e.kind == "wrong_class":  # the class it should have is suggested
            assert wrong[(e.image_id, e.annotation_id)].suggested_class == e.original_class


def test_candidates_are_ranked_by_score_with_evidence(tiny_root, planted):
    root, _ = planted
    res = audit(
        [load_split(root, S)],
        _perfect(load_split(tiny_root, S)),
        CATEGORIES,
        AuditSource(str(root), None, "p"),
    )
    scores = [c.score for c in res.candidates]
    assert scores == sorted(scores, reverse=True) and all(0 <= s <= 1 for s in scores)
    assert [c.rank for c in res.candidates] == list(range(1, len(scores) + 1))
    assert rank(list(reversed(res.candidates))) == res.candidates  # the same inputs, the same ranking
    assert res.counts == {k.value: sum(c.kind == k.value for c in res.candidates) for k in Kind}
    for c in res.candidates:
        if c.kind in ("missing", "wrong_class", "bad_location"):
            assert c.evidence.detection_score is not None and c.evidence.iou is not None
        if c.kind in ("missing", "bad_location"):
            assert c.suggested_bbox is not None and c.suggested_segmentation is not None


def test_the_structure_is_checked_without_a_model(tiny_root, planted):
    """A removed object leaves its grasp-type regions on no object: the model-free check says so,
    with predictions of the grasp types only."""
    root, doc = planted
    data = load_split(root, S)
    gone = [e for e in doc.errors if e.kind == "missing" and e.category == Category.OBJECTS.value]
    assert gone
    preds = Predictions({(S, Category.GRASP_TYPES): []})
    res = audit([data], preds, (Category.GRASP_TYPES,), AuditSource(str(root), None, "none"))
    outside = [c for c in res.candidates if c.kind == "region_outside_objects"]
    assert {c.image_id for c in outside} & {e.image_id for e in gone}
    assert all(c.evidence.inside_share is not None and c.evidence.inside_share < 0.5 for c in outside)


def test_audit_through_the_cli_writes_the_file_and_the_list(tiny_root, planted, tmp_path):
    root, doc = planted
    pred = tmp_path / "pred"
    write_oracle_predictions(pred, {S: load_split(tiny_root, S)}, **PERFECT)
    out, md = tmp_path / "a.json", tmp_path / "a.md"
    code, stdout, err = run_cli(
        "audit", root, "--predictions", pred, "--split", "val-s1", "-o", out, "--md", md
    )
    assert code == 0, err
    a = read_audit_file(out)
    assert isinstance(a, AuditDoc) and a.candidates and a.candidates[0].rank == 1
    assert a.source.dataset_sha256 and len(a.source.predictions) == 3
    text = md.read_text()
    assert text.count("\n| ") >= len(a.candidates) and "| rank | score | kind |" in text
    assert "audit written to" in stdout and "| 1 |" in stdout
    code2, _, _ = run_cli(
        "audit", root, "--predictions", pred, "--split", "val-s1", "-o", tmp_path / "b.json"
    )
    assert code2 == 0 and (tmp_path / "b.json").read_bytes() == out.read_bytes()  # deterministic


def test_bad_inputs_are_refused_in_one_line_and_nothing_is_written(tiny_root, tmp_path):
    pred = tmp_path / "pred"
    write_oracle_predictions(pred, {S: load_split(tiny_root, S)})
    for c in CATEGORIES:  # another dataset's predictions: no image in common
        f = pred / S.value / f"{c.value}.json"
        f.write_text(
            json.dumps([{**e, "image_id": e["image_id"] + 10_000} for e in json.loads(f.read_text())])
        )
    out = tmp_path / "a.json"
    code, _, err = run_cli("audit", tiny_root, "--predictions", pred, "--split", "val-s1", "--match-by", "image_id",
                           "-o", out)  # fmt: skip
    assert_one_line_error(code, err, 1, "unknown image id")  # read as eval reads them: refused
    assert not out.exists()
    code, _, err = run_cli("audit", tiny_root, "-o", out)
    assert_one_line_error(code, err, 2, "exactly one of --predictions")
    code, _, err = run_cli("audit", tmp_path / "nothing", "--predictions", pred, "-o", out)
    assert code != 0 and "Traceback" not in err and not out.exists()


def _true_error_ranks(res, planted_doc) -> list[int]:
    """The ranks of the candidates that name a planted error (kind and annotation; a missing one by place)."""
    keys = {
        (e.kind, e.category, e.image_id, e.annotation_id) for e in planted_doc.errors if e.kind != "missing"
    }
    gone = [e for e in planted_doc.errors if e.kind == "missing"]
    ranks = []
    for c in res.candidates:
        if (
            (c.kind, c.category, c.image_id, c.annotation_id) in keys
            or c.kind == "missing"
            and any(
                e.category == c.category and e.image_id == c.image_id and _box_iou(e.bbox, c.bbox) >= 0.5
                for e in gone
            )
        ):
            ranks.append(c.rank)
    return ranks


def _box_iou(a, b) -> float:
    from pycocotools import mask as mask_utils

    return float(mask_utils.iou([a], [b], [0])[0][0])


def _mask_iou(seg_a, seg_b, h, w) -> float:
    from pycocotools import mask as mask_utils

    ra = mask_utils.merge(mask_utils.frPyObjects(seg_a, h, w))
    rb = mask_utils.merge(mask_utils.frPyObjects(seg_b, h, w))
    return float(mask_utils.iou([ra], [rb], [0])[0][0])


def test_applying_the_true_candidates_restores_the_clean_ground_truth(tiny_root, planted, tmp_path):
    root, pdoc = planted
    pred = tmp_path / "pred"
    write_oracle_predictions(pred, {S: load_split(tiny_root, S)}, **PERFECT)
    code, _, err = run_cli(
        "audit", root, "--predictions", pred, "--split", "val-s1", "-o", tmp_path / "a.json"
    )
    assert code == 0, err
    res = read_audit_file(tmp_path / "a.json")
    ranks = _true_error_ranks(res, pdoc)
    assert len(ranks) >= len(pdoc.errors)
    fixed = tmp_path / "fixed"
    code, out, err = run_cli(
        "audit", "apply", root, tmp_path / "a.json", "--accept", ",".join(map(str, ranks)), "-o", fixed
    )
    assert code == 0, err
    assert f"{len(ranks)} changes" in out
    clean = {(c, r.id): r for c in CATEGORIES for r in load_split(tiny_root, S).images}
    now = load_split(fixed, S)
    for e in pdoc.errors:
        c = next(k for k in CATEGORIES if k.value == e.category)
        rec = next(r for r in now.images if r.id == e.image_id)
        ours = {g.id: g for g in rec.of(c)}
        theirs = {g.id: g for g in clean[(c, e.image_id)].of(c)}
        if e.kind == "spurious":
            assert e.annotation_id not in ours
        elif e.kind == "wrong_class":
            assert ours[e.annotation_id].class_id == theirs[e.annotation_id].class_id
        elif e.kind == "bad_location":
            seg = [p.reshape(-1).tolist() for p in ours[e.annotation_id].polygons]
            want = [p.reshape(-1).tolist() for p in theirs[e.annotation_id].polygons]
            assert _mask_iou(seg, want, rec.height, rec.width) >= 0.8
        else:  # missing: added back where it was, with its class (the model's mask as a polygon:
            # the same place up to the outline of a tiny image's pixels)
            best = max((_mask_iou([p.reshape(-1).tolist() for p in g.polygons], e.original_segmentation, rec.height,
                                  rec.width), g) for g in ours.values() if g.id not in theirs or g.id > max(theirs))  # fmt: skip
            assert best[0] >= 0.8 and CLASSES[c][best[1].class_id] == e.original_class
    manifest = json.loads((fixed / "dataset.json").read_text())
    assert len(manifest["audit_applied"]["changes"]) == len(ranks)
    code, _, err = run_cli("check", fixed, "--split", "val-s1", "--no-images")
    assert code == 0, err


def test_apply_refuses_what_it_cannot_do_in_one_line(tiny_root, planted, tmp_path):
    root, _ = planted
    pred = tmp_path / "pred"
    write_oracle_predictions(pred, {S: load_split(tiny_root, S)}, **PERFECT)
    a = tmp_path / "a.json"
    assert run_cli("audit", root, "--predictions", pred, "--split", "val-s1", "-o", a)[0] == 0
    n = len(read_audit_file(a).candidates)
    out = tmp_path / "fixed"
    code, _, err = run_cli("audit", "apply", root, a, "--accept", f"{n + 1}", "-o", out)
    assert_one_line_error(code, err, 2, f"the audit has ranks 1..{n}")
    code, _, err = run_cli("audit", "apply", tiny_root, a, "--accept", "1", "-o", out)  # another dataset
    assert_one_line_error(code, err, 2, "audits another dataset")
    structural = next(c.rank for c in read_audit_file(a).candidates if c.kind == "region_outside_objects")
    code, _, err = run_cli("audit", "apply", root, a, "--accept", str(structural), "-o", out)
    assert_one_line_error(code, err, 2, "has no automatic fix")
    code, _, err = run_cli("audit", "apply", root, a, "--accept", "1", "-o", root)
    assert_one_line_error(code, err, 2, "must not be ROOT")
    d = tmp_path / "d.csv"
    d.write_text("rank,accept\n1,maybe\n")
    code, _, err = run_cli("audit", "apply", root, a, "--decisions", d, "-o", out)
    assert_one_line_error(code, err, 2, "d.csv:2")
    assert not out.exists()
    d.write_text("rank,accept\n1,yes\n2,\n")
    code, stdout, err = run_cli("audit", "apply", root, a, "--decisions", d, "-o", out)
    assert code == 0 and "1 changes" in stdout, err


def test_the_recording_opens_on_rank_1_one_frame_per_candidate(tiny_root, planted, tmp_path):
    from ..conftest import info_texts

    root, _ = planted
    pred = tmp_path / "pred"
    write_oracle_predictions(pred, {S: load_split(tiny_root, S)}, **PERFECT)
    rrd = tmp_path / "a.rrd"
    code, out, err = run_cli("audit", root, "--predictions", pred, "--split", "val-s1", "-o", tmp_path / "a.json",
                             "--rrd", rrd, "--rrd-top", "5")  # fmt: skip
    assert code == 0, err
    assert "recording written to" in out
    doc = read_audit_file(tmp_path / "a.json")
    texts = info_texts(rrd)
    assert len(texts) == min(5, len(doc.candidates))
    first = texts[max(texts)]  # the viewer opens on the timeline's last frame
    top = doc.candidates[0]
    assert first.startswith(f"**#1 of {len(doc.candidates)}**: {top.kind}") and top.file_name in first
    assert "**#2 of" in texts[max(texts) - 1]


def _twins(root):
    """The tiny set's Val-S1 task-region file, and the (image, kept, other) annotation ids of every
    twin pair (different classes, mask IoU >= 0.9), the closest pairs first."""
    from momaviz.data.dataset import annotation_path
    from momaviz.data.twins import twin_pairs

    path = annotation_path(root, S, Category.TASK_REGIONS)
    data = load_split(root, S)
    pairs = [(rec.id, rec.of(Category.TASK_REGIONS)[i].id, rec.of(Category.TASK_REGIONS)[j].id)
             for rec in data.images for i, j in twin_pairs(rec, Category.TASK_REGIONS)]  # fmt: skip
    assert pairs
    return path, pairs


def _twin_audit(root):
    preds = Predictions({(S, Category.TASK_REGIONS): []})
    res = audit([load_split(root, S)], preds, (Category.TASK_REGIONS,), AuditSource(str(root), None, "none"))
    return [c for c in res.candidates if c.kind in (Kind.MISSING_TWIN, Kind.TWINS_DISAGREE)]


def test_a_clean_set_raises_no_twin_candidate(tiny_root):
    assert _twin_audit(tiny_root) == []


def test_a_removed_twin_is_found_without_a_model_and_apply_adds_it_back(tiny_copy, tmp_path):
    path, pairs = _twins(tiny_copy)
    image, kept, gone = pairs[0]
    doc = json.loads(path.read_text())
    removed = next(a for a in doc["annotations"] if a["id"] == gone)
    doc["annotations"] = [a for a in doc["annotations"] if a["id"] != gone]
    path.write_text(json.dumps(doc))
    names = CLASSES[Category.TASK_REGIONS]
    found = _twin_audit(tiny_copy)
    assert [(c.kind, c.image_id, c.annotation_id) for c in found] == [("missing_twin", image, kept)]
    c = found[0]
    assert c.suggested_class == names[removed["category_id"] - 1]
    assert c.evidence.iou < 0.5 and 0.75 <= c.evidence.twin_share < 1 and c.evidence.twin_iou >= 0.9
    # through the CLI: the file, the list's words, and apply adds the region back as the twin's class
    a, pred = tmp_path / "a.json", tmp_path / "pred"
    write_oracle_predictions(pred, {S: load_split(tiny_copy, S)}, **PERFECT)
    code, _, err = run_cli("audit", tiny_copy, "--predictions", pred, "--split", "val-s1",
                           "--category", "task_regions", "-o", a, "--md", tmp_path / "a.md")  # fmt: skip
    assert code == 0, err
    twin = next(x for x in read_audit_file(a).candidates if x.kind == "missing_twin")
    assert f"no {twin.suggested_class} region over it" in (tmp_path / "a.md").read_text()
    fixed = tmp_path / "fixed"
    code, _, err = run_cli("audit", "apply", tiny_copy, a, "--accept", str(twin.rank), "-o", fixed)
    assert code == 0, err
    back = json.loads((fixed / path.relative_to(tiny_copy)).read_text())["annotations"]
    kept_ann = next(x for x in back if x["id"] == kept)
    added = [x for x in back if x["image_id"] == image and x["segmentation"] == kept_ann["segmentation"]
             and x["id"] != kept]  # fmt: skip
    assert len(added) == 1 and added[0]["category_id"] == removed["category_id"]
    assert run_cli("check", fixed, "--split", "val-s1", "--no-images")[0] == 0
    assert _twin_audit(fixed) == []


def test_twins_whose_shapes_disagree_are_found_once_a_pair(tiny_copy):
    import numpy as np

    path, pairs = _twins(tiny_copy)
    image, kept, moved = pairs[0]
    doc = json.loads(path.read_text())
    a = next(a for a in doc["annotations"] if a["id"] == moved)
    pts = np.asarray(a["segmentation"][0], float).reshape(-1, 2)
    c0 = pts.mean(axis=0)
    a["segmentation"] = [((pts - c0) * 0.8 + c0).round(2).reshape(-1).tolist()]  # 64% of its area, inside
    path.write_text(json.dumps(doc))
    found = _twin_audit(tiny_copy)
    assert [(c.kind, c.image_id) for c in found] == [("twins_disagree", image)]
    c = found[0]
    assert c.annotation_id in (kept, moved) and c.suggested_class is None
    assert 0.5 <= c.evidence.iou < c.evidence.twin_iou - 0.15 and 0 < c.score <= 1
