"""momaviz compare: two models side by side, PR curves per class with a line per model, the order by
disagreement, and its refusals."""

import pytest

from momaviz.dataset import load_split
from momaviz.matching import disagreements, match_models
from momaviz.oracle import write_oracle_predictions
from momaviz.predictions import load_predictions
from momaviz.protocol import Order
from momaviz.taxonomy import CATEGORIES, CLASSES, EVAL_SPLITS, Split

from .conftest import assert_one_line_error, run_cli
from .test_record import _column, _rows, _summary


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
    labels = _column(out, "/pr/bbox", "LineStrips2D:labels")[0]
    texts = _column(out, "/pr/bbox", "Points2D:labels")[0]
    n_cells = sum(len(v) for v in CLASSES.values()) * 2
    assert sum(t.endswith(("Val-S1", "Test-I")) for t in texts) == n_cells  # a cell per class and split
    assert {lab.split()[0] for lab in labels if lab} == {"A", "B"}  # one line per model, named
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
    assert code == 2 and "disagree" in err
