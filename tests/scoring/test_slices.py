"""AP by slice against pycocotools: COCO's area ranges, and a visible-share slice as the same
ground truth with the instances outside it ignored (COCO's own mechanism, through their area)."""

import contextlib
import copy
import io
import json
import re

import numpy as np
import pytest
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

from momaviz.data.taxonomy import CLASSES, Category, Split
from momaviz.predictions.detections import Result
from momaviz.scoring.protocol import THESIS_SCORE
from momaviz.scoring.slices import OUTSIDE, SLICES, SliceKind, slice_ap, slice_section

K = len(CLASSES[Category.OBJECTS])


def _problem(seed: int, images: int = 6) -> tuple[dict, list[Result]]:
    """Random boxes of every size (some small, some large), visible shares, and detections near
    them or anywhere, with random scores."""
    rng = np.random.default_rng(seed)
    anns, dets, aid = [], [], 1
    for im in range(1, images + 1):
        for _ in range(int(rng.integers(1, 7))):
            w, h = (float(v) for v in rng.uniform(4, 160, 2))
            x, y = (float(v) for v in rng.uniform(0, 300, 2))
            c = int(rng.integers(1, K + 1))
            anns.append(
                {"id": aid, "image_id": im, "category_id": c, "bbox": [x, y, w, h], "area": w * h,
                 "segmentation": [[x, y, x + w, y, x + w, y + h, x, y + h]],
                 "iscrowd": 0, "visible": round(float(rng.uniform(0.25, 1)), 4)}
            )  # fmt: skip
            aid += 1
            if rng.random() < 0.8:  # found, more or less well, sometimes as another class
                j = rng.normal(0, 0.15 * min(w, h), 4)
                cc = c if rng.random() < 0.85 else int(rng.integers(1, K + 1))
                dets.append(
                    Result(
                        im,
                        cc,
                        float(rng.random()),
                        [float(v) for v in (x + j[0], y + j[1], w + j[2], h + j[3])],
                    )
                )
        for _ in range(int(rng.integers(0, 3))):  # false positives anywhere
            w, h = (float(v) for v in rng.uniform(4, 160, 2))
            x, y = (float(v) for v in rng.uniform(0, 300, 2))
            dets.append(Result(im, int(rng.integers(1, K + 1)), float(rng.random()), [x, y, w, h]))
    gt = {
        "images": [
            {"id": i, "file_name": f"{i:06d}.jpg", "width": 480, "height": 480} for i in range(1, images + 1)
        ],
        "annotations": anns,
        "categories": [{"id": i + 1, "name": n} for i, n in enumerate(CLASSES[Category.OBJECTS])],
    }
    return gt, dets


def _reference(gt: dict, dets: list[Result], area: tuple[float, float]) -> list[float | None]:
    """pycocotools' box AP at IoU 0.5 per class, over the area range given, of the detections the
    thesis protocol keeps (score >= 0.5)."""
    dets = [d for d in dets if d.score >= THESIS_SCORE]
    with contextlib.redirect_stdout(io.StringIO()):
        g = COCO()
        g.dataset = copy.deepcopy(gt)
        g.createIndex()
        d = g.loadRes([{"image_id": r.image_id, "category_id": r.category_id, "score": r.score,
                        "bbox": list(r.bbox)} for r in dets])  # fmt: skip
        ev = COCOeval(g, d, "bbox")
        ev.params.iouThrs = np.array([0.5])
        ev.params.areaRng = [list(area)]
        ev.params.areaRngLbl = ["slice"]
        ev.params.maxDets = [100]
        ev.evaluate()
        ev.accumulate()
    p = ev.eval["precision"][0, :, :, 0, 0]  # [R, K]
    return [None if (p[:, k] < 0).all() else float(p[:, k].mean()) for k in range(K)]


def _ours(gt, dets, sl):
    r = slice_ap(gt, dets, Category.OBJECTS, sl, "bbox")
    return [r.ap[n] for n in CLASSES[Category.OBJECTS]], r


@pytest.mark.parametrize("seed", range(8))
def test_an_area_slice_is_cocos_area_range(seed):
    gt, dets = _problem(seed)
    for sl in (*SLICES[SliceKind.AREA], *SLICES[SliceKind.PART_AREA]):
        ours, r = _ours(gt, dets, sl)
        want = _reference(gt, dets, (sl.lo, sl.hi))
        assert ours == pytest.approx(want, abs=1e-6), sl.name
        n = [sum(1 for a in gt["annotations"] if a["category_id"] == k + 1 and sl.lo <= a["area"] <= sl.hi)
             for k in range(K)]  # fmt: skip
        assert list(r.instances.values()) == n


@pytest.mark.parametrize("seed", range(8))
def test_a_visible_share_slice_ignores_the_instances_outside_it(seed):
    gt, dets = _problem(seed)
    for sl in SLICES[SliceKind.VISIBLE]:
        ours, r = _ours(gt, dets, sl)
        marked = copy.deepcopy(gt)
        for a in marked["annotations"]:
            if not sl.lo <= a["visible"] < sl.hi:
                a["area"] = OUTSIDE  # outside the range: ignored, as COCO ignores out-of-range areas
        assert ours == pytest.approx(_reference(marked, dets, (0, 1e10)), abs=1e-6), sl.name
        vals = [v for v in ours if v is not None]
        assert r.all == (pytest.approx(sum(vals) / len(vals), abs=1e-6) if vals else None)
        assert r.few == [n for n, m in r.instances.items() if 0 < m < 10]


def test_a_crowding_slice_evaluates_its_images_alone():
    gt, dets = _problem(3, images=10)
    per = {im["id"]: 0 for im in gt["images"]}
    for a in gt["annotations"]:
        per[a["image_id"]] += 1
    for sl in SLICES[SliceKind.CROWDING]:
        keep = {i for i, n in per.items() if sl.lo <= n < sl.hi}
        sub = {**gt, "images": [im for im in gt["images"] if im["id"] in keep],
               "annotations": [a for a in gt["annotations"] if a["image_id"] in keep]}  # fmt: skip
        ours, _ = _ours(gt, dets, sl)
        if not keep:
            assert all(v is None for v in ours)
            continue
        assert ours == pytest.approx(
            _reference(sub, [d for d in dets if d.image_id in keep], (0, 1e10)), abs=1e-6
        )


def test_data_without_the_visible_key_has_no_such_slice(tmp_path):
    import json

    gt, dets = _problem(1)
    for a in gt["annotations"]:
        del a["visible"]
    f = tmp_path / "objects.json"
    f.write_text(json.dumps(gt))
    out = slice_section(f, f, dets, Category.OBJECTS)
    assert out["visible"] == "not available"  # never a guess
    assert set(out["area"]) == {s.name for s in SLICES[SliceKind.AREA]}


def test_synthesized_files_carry_the_visible_share_and_analyze_slices_by_it(tiny_root, tmp_path):
    """synth writes each annotation's visible share (COCO key ``visible``: objects at or above
    ``--min-visible``); analyze then has the slice, and its report the table."""
    import json

    from momaviz.data.dataset import load_split
    from momaviz.data.taxonomy import EVAL_SPLITS
    from momaviz.predictions.oracle import write_oracle_predictions

    from ..conftest import run_cli

    coco = json.loads((tiny_root / "val-s1" / "annotations" / "objects.json").read_text())
    vis = [a["visible"] for a in coco["annotations"]]
    assert vis and all(0.25 <= v <= 1 for v in vis)
    assert load_split(tiny_root, Split.VAL_S1).images[0].of(Category.OBJECTS)[0].visible == vis[0]
    pred = tmp_path / "pred"
    write_oracle_predictions(pred, {s: load_split(tiny_root, s) for s in EVAL_SPLITS})
    out = tmp_path / "a.json"
    code, _, err = run_cli("analyze", tiny_root, "--predictions", pred, "--splits", "val-s1", "-o", out)
    assert code == 0, err
    sl = json.loads(out.read_text())["splits"]["val-s1"]["objects"]["slices"]
    assert set(sl["visible"]) == {s.name for s in SLICES[SliceKind.VISIBLE]}
    n = sum(sum(v["bbox"]["instances"].values()) for v in sl["visible"].values())
    assert n == sum(not a.get("iscrowd", 0) for a in coco["annotations"])  # a partition
    assert "AP by visible share" in out.with_suffix(".md").read_text()


@pytest.mark.parametrize("seed", range(4))
def test_a_parent_object_slice_ignores_the_parts_on_other_objects(seed):
    from momaviz.scoring.slices import slice_ap

    gt, dets = _problem(seed)
    rng = np.random.default_rng(seed)
    parents = {a["id"]: (None if rng.random() < 0.1 else int(rng.integers(0, K))) for a in gt["annotations"]}
    for sl in SLICES[SliceKind.PARENT]:
        r = slice_ap(gt, dets, Category.OBJECTS, sl, "bbox", parents=parents)
        marked = copy.deepcopy(gt)
        for a in marked["annotations"]:
            if parents[a["id"]] != sl.lo:
                a["area"] = OUTSIDE
        ours = [r.ap[n] for n in CLASSES[Category.OBJECTS]]
        assert ours == pytest.approx(_reference(marked, dets, (0, 1e10)), abs=1e-6), sl.name
    assert (
        slice_ap(gt, dets, Category.OBJECTS, SLICES[SliceKind.PARENT][0], "bbox") is None
    )  # no parents: no slice


def test_a_part_lies_on_the_object_it_was_pasted_with(tiny_root):
    """dataset.parent_objects (the grasp menu's rule: at least half its pixels inside) finds, for
    synthesized parts, the object of the same foreground."""
    from momaviz.data.dataset import load_split, parent_objects

    data = load_split(tiny_root, Split.VAL_S1)
    parents = parent_objects(data, Category.GRASP_TYPES)
    same = total = 0
    for rec in data.images:
        by_source = {o.source: o.class_id for o in rec.of(Category.OBJECTS)}
        for g in rec.of(Category.GRASP_TYPES):
            total += 1
            same += parents[g.id] == by_source.get(g.source)
    assert total and same / total > 0.9


def test_tables_slices_compares_models_slice_by_slice_and_the_recording_plots_them(tiny_root, tmp_path):
    import json

    from momaviz.data.dataset import load_split
    from momaviz.data.taxonomy import EVAL_SPLITS
    from momaviz.predictions.oracle import write_oracle_predictions

    from ..conftest import assert_one_line_error, run_cli
    from ..record.test_recordings import _blueprint_text, _column

    outs = []
    for seed, name in ((1, "A"), (2, "B")):
        pred = tmp_path / f"p{seed}"
        write_oracle_predictions(pred, {s: load_split(tiny_root, s) for s in EVAL_SPLITS}, seed=seed)
        out = tmp_path / f"{name}.json"
        extra = ["--rrd", tmp_path / "a.rrd"] if name == "A" else []
        code, _, err = run_cli(
            "analyze",
            tiny_root,
            "--predictions",
            pred,
            "--splits",
            "val-s1",
            "-o",
            out,
            "--name",
            name,
            *extra,
        )
        assert code == 0, err
        outs.append(out)
    code, md, err = run_cli("tables", "--slices", *outs)
    assert code == 0, err
    doc = json.loads(outs[0].read_text())["splits"]["val-s1"]["objects"]["slices"]["area"]
    small = next(iter(doc))
    b, m = doc[small]["bbox"]["all"], doc[small]["segm"]["all"]
    fmt = lambda v: "-" if v is None else f"{v:.3f}"  # noqa: E731
    assert "## Val-S1 objects: by instance area (px)" in md
    assert f"| A | {fmt(b)} / {fmt(m)}" in md and "| B | " in md
    # a results file is not an analysis file: one line, exit 2
    (tmp_path / "x.json").write_text("[1, 2]")
    code, _, err = run_cli("tables", "--slices", tmp_path / "x.json")
    assert_one_line_error(code, err, 2, "x.json", "not an analysis file")
    # the analysis recording plots them: a tab per split, the slices named beside their bars
    labels = _column(tmp_path / "a.rrd", "/slices/val-s1", "Points2D:labels")[0]
    assert (
        small in labels
        and "on a hammer" in labels
        and f"{fmt(b)} (n {sum(doc[small]['bbox']['instances'].values())})" in labels
    )
    assert "AP by slice (box)" in _blueprint_text(tmp_path / "a.rrd")


@pytest.mark.parametrize("seed", range(4))
def test_a_slices_bootstrap_is_pycocotools_on_the_resampled_set_in_that_slice(seed):
    """One resample's weights on an area slice's records give pycocotools' AP of the resampled
    images written out, with the same area range: the interval is of the slice's AP."""
    from momaviz.scoring.bootstrap import ap_of_weights
    from momaviz.scoring.engine import prepare_dets, run_engine
    from momaviz.scoring.protocol import RECALL_THRESHOLDS, Protocol

    from .test_bootstrap import _explicit

    gt, dets = _problem(seed, images=8)
    sl = SLICES[SliceKind.AREA][1]  # medium: 32²-96²
    kept = [d for d in dets if d.score >= THESIS_SCORE]
    curves = run_engine(gt, prepare_dets(kept, "bbox", Protocol.THESIS), Category.OBJECTS, "bbox", Protocol.THESIS,
                        area_rng=(sl.lo, sl.hi), records=True)  # fmt: skip
    w = np.random.default_rng(seed).integers(0, 3, len(gt["images"])).astype(float)
    w[0] = max(w[0], 1)
    ours = ap_of_weights(curves.records, w[None, :], np.asarray(RECALL_THRESHOLDS))[0]
    g2, d2 = _explicit(gt, [{"image_id": d.image_id, "category_id": d.category_id, "score": d.score,
                             "bbox": list(d.bbox)} for d in kept], w)  # fmt: skip
    ref = _reference(
        g2, [Result(d["image_id"], d["category_id"], d["score"], d["bbox"]) for d in d2], (sl.lo, sl.hi)
    )
    for a, b in zip(ours, ref, strict=True):
        assert (b is None and np.isnan(a)) or a == pytest.approx(b, abs=1e-9)


def test_analyze_bootstrap_gives_each_slice_an_interval_around_its_ap(tiny_root, oracle_dir, tmp_path):
    from ..conftest import assert_one_line_error, run_cli

    out = tmp_path / "a.json"
    code, _, err = run_cli("analyze", tiny_root, "--predictions", oracle_dir, "--split", "val-s1", "-o", out,
                           "--bootstrap", "50", "--seed", "4")  # fmt: skip
    assert code == 0, err
    area = json.loads(out.read_text())["splits"]["val-s1"]["objects"]["slices"]["area"]
    seen = 0
    for per in area.values():
        b = per["bbox"]
        if b["all"] is not None and b["all_ci95"] is not None:
            lo, hi = b["all_ci95"]
            assert lo - 1e-9 <= hi and lo <= 1 and hi >= 0
            seen += 1
    assert seen
    md = (tmp_path / "a.md").read_text()
    assert re.search(r"\| \d\.\d{3} \[\d\.\d\d, \d\.\d\d\] / ", md), md[:2000]
    code, _, err = run_cli("analyze", tiny_root, "--predictions", oracle_dir, "-o", out, "--bootstrap", "1")
    assert_one_line_error(code, err, 2, "--bootstrap must be 0 (none) or at least 2")


def test_the_analysis_recording_shows_a_chosen_slices_images_first(tiny_root, oracle_dir, tmp_path):

    from momaviz.data.dataset import load_split
    from momaviz.scoring.slices import find_slice, slice_images

    from ..conftest import assert_one_line_error, info_texts, run_cli

    data = load_split(tiny_root, Split.VAL_S1)
    sl = find_slice("crowding:1-2")
    want = slice_images(data, sl)
    assert want == [
        im.id for im in data.images if 1 <= sum(not o.iscrowd for o in im.of(Category.OBJECTS)) <= 2
    ]
    rrd = tmp_path / "a.rrd"
    code, _, err = run_cli("analyze", tiny_root, "--predictions", oracle_dir, "--split", "val-s1",
                           "-o", tmp_path / "a.json", "--rrd", rrd, "--rrd-limit", "3",
                           "--rrd-slice", "crowding:1-2")  # fmt: skip
    assert code == 0, err
    texts = info_texts(rrd)
    order = [int(re.search(r"\(id (\d+),", texts[t]).group(1)) for t in sorted(texts, reverse=True)]
    assert (
        order == (want + [i.id for i in data.images if i.id not in want])[: len(order)]
    )  # opens on the first
    code, _, err = run_cli("analyze", tiny_root, "--predictions", oracle_dir, "-o", tmp_path / "b.json",
                           "--rrd", tmp_path / "b.rrd", "--rrd-slice", "crowding:lots")  # fmt: skip
    assert_one_line_error(code, err, 2, "give one of the crowding slices")
    assert not (tmp_path / "b.json").exists()
