"""momaviz compare: two models side by side, PR curves per class with a line per model, the order by
disagreement, and its refusals."""

import pytest

from momaviz.data.dataset import load_split
from momaviz.data.taxonomy import CATEGORIES, CLASSES, EVAL_SPLITS, Split
from momaviz.pipelines import evaluate_dir
from momaviz.predictions.oracle import write_oracle_predictions
from momaviz.predictions.store import load_predictions
from momaviz.record.plots import MODEL_COLORS
from momaviz.scoring.matching import disagreements, match_models
from momaviz.scoring.protocol import Order

from ..conftest import assert_one_line_error, run_cli
from ..record.test_recordings import _blueprint_text, _column, _grid_cells, _rows, _summary


@pytest.fixture(scope="module")
def two_models(tiny_root, tmp_path_factory):
    d = tmp_path_factory.mktemp("cmp")
    splits = {s: load_split(tiny_root, s) for s in EVAL_SPLITS}
    write_oracle_predictions(d / "a", splits, seed=1)
    write_oracle_predictions(d / "b", splits, seed=2)
    return d / "a", d / "b"


def test_compare_records_both_models_their_curves_and_tables(tiny_root, two_models, tmp_path):
    a, b = two_models
    out = tmp_path / "c.rrd"
    code, stdout, err = run_cli(
        "compare", tiny_root, "--predictions", a, "--predictions", b, "--name", "A", "--name", "B",
        "--split", "val-s1,test-i", "--limit", "3", "-o", out,
    )  # fmt: skip
    assert code == 0, err
    assert "logged 6 images" in stdout
    summary = _summary(out)
    for c in CATEGORIES:
        for k in (0, 1):
            assert (
                f"/model{k}/{c.value}/pred/boxes" in summary and f"/fill/model{k}/{c.value}/pred" in summary
            )
    assert "/ rows=1 static=True timelines=[] cols=['AnnotationContext:context']" in summary  # names all
    assert _rows(out, "/image") == 6
    # PR curves: a grid per category, a cell per split and class, a line per model in its colour,
    # the key listing each model's AP (as evaluate computes it) after a stroke of that colour, and
    # the models' names as the legend
    docs = [
        evaluate_dir(tiny_root, n, p, splits=(Split.VAL_S1, Split.TEST_I)) for n, p in (("A", a), ("B", b))
    ]
    for c in CATEGORIES:
        entity, empty = f"/pr/bbox/{c.value}", 0
        cells = _grid_cells(out, entity)
        assert len(cells) == len(CLASSES[c]) * 2
        for s in (Split.VAL_S1, Split.TEST_I):
            for name in CLASSES[c]:
                curves, key = cells[f"{name} {s.display}"]
                aps = [d.block(s, c, "bbox").ap[name] for d in docs]
                shown = [(k, f"{ap:.3f}") for k, ap in enumerate(aps) if ap is not None]
                assert key == [(f"{'AB'[k]} {t}", MODEL_COLORS[k]) for k, t in shown]  # whose AP, named
                assert curves == [(f"{'AB'[k]} AP {t}", MODEL_COLORS[k]) for k, t in shown]
                empty += not shown
        legend = _column(out, entity, "Points2D:labels")[0]
        assert "A" in legend and "B" in legend
        assert legend.count("no ground truth") == empty  # a class a split has no instance of
        assert "not evaluated" not in legend
    bp = _blueprint_text(out)
    assert "PR curves per class (box): one line per model" in bp and "'/pr/segm/task_regions'" in bp
    tables = _column(out, "/tables", "TextDocument:text")[0][0]
    assert "| A |" in tables and "| B |" in tables


def test_disagreement_order_is_by_instances_one_model_finds_and_another_misses(tiny_root, two_models):
    a, b = two_models
    datas = [load_split(tiny_root, Split.VAL_S1)]
    preds = [load_predictions(tiny_root, p, (Split.VAL_S1,), CATEGORIES) for p in two_models]
    cs = match_models(datas, preds, 0.5, None, Order.DISAGREE)[0]
    d = [disagreements(cs.models, img, CATEGORIES) for img in cs.images]
    assert d == sorted(d, reverse=True) and d[0] > 0
    # by hand for the first image: instances matched by exactly one of the two models
    img = cs.images[0]
    n = 0
    for c in CATEGORIES:
        ma, mb = cs.models[0][(img.id, c)], cs.models[1][(img.id, c)]
        n += sum(
            x != y and not cr for x, y, cr in zip(ma.gt_matched, mb.gt_matched, ma.gt_crowd, strict=True)
        )
    assert d[0] == n
    # the same predictions twice never disagree; only-differences then records nothing
    same = match_models(datas, [preds[0], preds[0]], 0.5, None, Order.DISAGREE, errors_only=True)[0]
    assert same.images == ()


@pytest.mark.parametrize(
    "extra, needle",
    [
        ([], "two or more"),
        (["--predictions", "B", "--name", "x"], "one --name per"),
        (["--predictions", "A"], "two models named"),
    ],
)
def test_compare_refusals(tiny_root, two_models, tmp_path, extra, needle):
    a, b = two_models
    extra = [str({"A": a, "B": b}.get(v, v)) for v in extra]
    out = tmp_path / "c.rrd"
    code, _, err = run_cli("compare", tiny_root, "--predictions", a, *extra, "-o", out)
    assert_one_line_error(code, err, 2, needle)
    assert not out.exists()


def test_eval_refuses_the_disagreement_order(tiny_root, two_models, tmp_path):
    code, _, err = run_cli(
        "eval",
        tiny_root,
        "--predictions",
        two_models[0],
        "--rrd",
        tmp_path / "e.rrd",
        "--rrd-order",
        "disagree",
    )
    assert code == 2 and "disagree" in err and "'id', 'worst'" in err  # not offered: one model
    from momaviz.errors import UsageError
    from momaviz.scoring.matching import match_splits
    from momaviz.scoring.protocol import Order

    with pytest.raises(UsageError, match="two or more models"):  # the library says why
        match_splits([], {}, 0.5, None, Order.DISAGREE)


def test_compare_opens_on_a_tab_inside_a_tab(tiny_root, two_models, tmp_path):
    """``--open-tab OUTER/INNER``: the outer tab is the root's active one, the inner the outer's."""
    from rerun.chunk import RrdReader

    a, b = two_models
    outer = "PR curves per class (box): one line per model"
    args = ["compare", tiny_root, "--predictions", a, "--predictions", b, "--split", "val-s1", "--limit", "1"]
    out = tmp_path / "c.rrd"
    code, _, err = run_cli(*args, "-o", out, "--open-tab", f"{outer}/grasp_types")
    assert code == 0, err
    r = RrdReader(out)
    props: dict[str, dict] = {}
    for ch in r.stream(store=r.blueprints()[0]).to_chunks():
        rb = ch.to_record_batch()
        for n in rb.schema.names:
            if n.endswith((":active_tab", ":display_name")):
                props.setdefault(ch.entity_path, {})[n.split(":")[-1]] = rb.column(n).to_pylist()[0][0]
    active = {e: "/" + p["active_tab"] for e, p in props.items() if "active_tab" in p}
    opened = [props[t].get("display_name") for t in active.values()]
    assert outer in opened and "grasp_types" in opened
    outer_path = next(e for e, p in props.items() if p.get("display_name") == outer)
    assert props[active[outer_path]]["display_name"] == "grasp_types"
    bad = tmp_path / "bad.rrd"
    code, _, err = run_cli(*args, "-o", bad, "--open-tab", f"{outer}/hooks")
    assert_one_line_error(code, err, 2, "no tab 'hooks'", "'grasp_types'")
    assert not bad.exists()


def test_compare_marks_misses_on_the_ground_truth_naming_whose(tiny_root, two_models, tmp_path):
    """As ``eval``: a missed instance is drawn on the ground truth's panel (black), saying which
    model missed it; the models' panels show their detections only. The per-image panel names the
    models whole."""
    from ..record.test_recordings import _rgba

    a, b = two_models
    out = tmp_path / "c.rrd"
    names = ("oracle with a long name", "B")
    code, _, err = run_cli(
        "compare", tiny_root, "--predictions", a, "--predictions", b, "--name", names[0], "--name", names[1],
        "--split", "val-s1", "--order", "disagree", "--limit", "1", "-o", out,
    )  # fmt: skip
    assert code == 0, err
    datas = [load_split(tiny_root, Split.VAL_S1)]
    preds = [load_predictions(tiny_root, p, (Split.VAL_S1,), CATEGORIES) for p in two_models]
    cs = match_models(datas, preds, 0.5, 1, Order.DISAGREE)[0]
    img, misses = cs.images[0], 0
    for c in CATEGORIES:
        ma, mb = cs.models[0][(img.id, c)], cs.models[1][(img.id, c)]
        want = []
        for g, x, y, crowd in zip(img.of(c), ma.gt_matched, mb.gt_matched, ma.gt_crowd, strict=True):
            if not crowd and not (x and y):
                who = "all" if not x and not y else names[0] if not x else names[1]
                want.append(f"FN {CLASSES[c][g.class_id]}: {who}")
        gt = f"/{c.value}/gt/boxes"
        colors = [_rgba(v)[:3] for v in _column(out, gt, "Boxes2D:colors")[0]]
        labels = _column(out, gt, "Boxes2D:labels")[0] or [""] * len(colors)
        details = _column(out, gt, "detail")[0] or [""] * len(colors)
        moved = _column(out, f"/{c.value}/gt/labels", "Points2D:labels")
        moved = moved[0] if moved else []  # labels drawn above their box (it is at the image's bottom)
        # each miss says whose: in its label (under or above its box), or (no room) leading its details
        said = [t for t in labels if t] + moved
        said += [d for t, d, col in zip(labels, details, colors, strict=True) if col == (0, 0, 0) and not t]
        said = [t.split(" | ")[0] for t in said]
        assert sorted(t for t in said if t.startswith("FN")) == sorted(want)
        misses += len(want)
        for k in (0, 1):
            labels = _column(out, f"/model{k}/{c.value}/pred/boxes", "Boxes2D:labels")
            assert not any(t.startswith("FN") for row in labels for t in row)
    assert misses > 0  # the image the viewer opens on has disagreements
    info = _column(out, "/info", "TextDocument:text")[0][0]
    assert f"**{names[0]}**" in info and f"**{names[1]}**" in info
