"""The metric interface: every block of ``CategoryAnalysis`` comes from one metric of the analysis
driver's list, each metric's block has its field's type, and the driver's document is what the
metrics compute (so a metric is added in its module, not in the driver)."""

import msgspec

from momaviz.analysis.analyze import CATEGORY_METRICS, analyze
from momaviz.analysis.document import CategoryAnalysis
from momaviz.data.dataset import load_split
from momaviz.data.taxonomy import CATEGORIES, Category, Split
from momaviz.predictions.detections import Result
from momaviz.predictions.oracle import oracle_results
from momaviz.predictions.store import Predictions
from momaviz.scoring.metric import MetricInputs
from momaviz.scoring.semantic import SEMANTIC, split_scores

S = Split.VAL_S1


def _results(data, c: Category, seed: int) -> list[Result]:
    return [msgspec.convert(e, Result) for e in oracle_results(data, c, seed=seed)]


def test_the_metrics_fill_every_field_of_the_block_once():
    keys = [m.key for m in CATEGORY_METRICS]
    assert sorted(keys) == sorted(CategoryAnalysis.__struct_fields__) and len(set(keys)) == len(keys)


def test_each_metric_returns_its_fields_type_and_the_driver_writes_what_they_compute(tiny_root):
    data = load_split(tiny_root, S)
    preds = Predictions({(S, c): _results(data, c, 4) for c in CATEGORIES})
    doc = analyze(tiny_root, preds, (S,), datas={S: data})
    hints = msgspec.structs.fields(CategoryAnalysis)
    decoded: dict = {}
    for c in CATEGORIES:
        x = MetricInputs(data, c, preds.get(S, c) or [], decoded=decoded)
        block = getattr(doc.splits[S.value], c.value)
        for m in CATEGORY_METRICS:
            got = m.compute(x)
            typ = next(h.type for h in hints if h.name == m.key)
            assert msgspec.convert(msgspec.to_builtins(got), typ) == got, m.key
            assert msgspec.to_builtins(getattr(block, m.key)) == msgspec.to_builtins(got), (c, m.key)
    assert set(decoded) == set(CATEGORIES)  # each file decoded once for every metric


def test_the_semantic_metric_is_the_per_pixel_scores_of_the_masks(tiny_root):
    data = load_split(tiny_root, S)
    entries = _results(data, Category.GRASP_TYPES, 1)
    x = MetricInputs(data, Category.GRASP_TYPES, entries, score_threshold=0.5)
    assert SEMANTIC.key == "semantic"
    assert (
        SEMANTIC.compute(x).to_json()
        == split_scores(data.images, Category.GRASP_TYPES, entries, 0.5).to_json()
    )
