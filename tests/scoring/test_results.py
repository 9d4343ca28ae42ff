import json

import msgspec
import pytest

from momaviz.data.taxonomy import Category, Split
from momaviz.errors import ResultsError
from momaviz.pipelines import evaluate_dir
from momaviz.scoring.results import load_results_file, summarize, write_results_file


@pytest.fixture(scope="module")
def doc(tiny_root, oracle_dir):
    return evaluate_dir(tiny_root, "oracle", oracle_dir)


def test_a_results_file_reads_back_to_the_same_document_and_bytes(doc, tmp_path):
    a, b = tmp_path / "a.json", tmp_path / "b.json"
    write_results_file(a, doc)
    back = load_results_file(a)
    assert back == doc
    write_results_file(b, back)
    assert a.read_bytes() == b.read_bytes()


def test_optional_blocks_are_left_out_of_the_file(doc, tmp_path):
    write_results_file(tmp_path / "a.json", doc)
    raw = json.loads((tmp_path / "a.json").read_text())
    assert "warnings" not in raw and "timing" not in raw
    assert "ap_50_95" not in raw["splits"]["val-s1"]["objects"]["bbox"]  # thesis protocol


def test_block_and_summary_accessors_agree_with_the_file(doc):
    b = doc.block(Split.TEST_S, Category.GRASP_TYPES, "segm")
    assert b is not None and set(b.ap) >= {"hook", "cylindrical"}
    assert summarize(doc) == doc.summary


def test_another_schema_version_is_refused_naming_the_file(doc, tmp_path):
    p = tmp_path / "old.json"
    write_results_file(p, doc)
    raw = json.loads(p.read_text())
    raw["schema_version"] = 7
    p.write_text(json.dumps(raw))
    with pytest.raises(ResultsError, match="old.json: schema_version 7"):
        load_results_file(p)


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("{", "malformed JSON"),
        ("[]", "not a momaviz results file"),
        ('{"model": {}, "splits": {"val-s9": {}}, "schema_version": 1}', "unknown split"),
    ],
)
def test_bad_results_files_name_the_file(tmp_path, text, needle):
    p = tmp_path / "r.json"
    p.write_text(text)
    with pytest.raises(ResultsError, match=needle):
        load_results_file(p)


def test_a_results_file_of_the_previous_version_loads_its_training_block_typed(tmp_path):
    """Written by momaviz before the training block was typed (nulls written, no struct): it reads,
    the tables and the curves read its attributes, and the scores write back unchanged."""
    from pathlib import Path

    from momaviz.report.thesis import rows_from_docs
    from momaviz.training.curves import curves_from_doc

    path = Path(__file__).parents[1] / "fixtures" / "documents" / "results-0.x.json"
    doc = load_results_file(path)
    t = doc.model.training_info(Category.OBJECTS)
    assert (t.iterations, t.batch_size, t.device, t.recipe) == (2, 2, "cpu", "default")
    assert t.peak_gpu_memory_bytes is None and t.option("optimizer") == "sgd"
    cfg = doc.model.first_config()
    assert (cfg.backbone, cfg.category, cfg.sizes()) == ("resnet18", None, (64, 128)) and cfg.arch[
        "fpn_channels"
    ] == 64
    (h,) = t.loss_history
    assert h.epoch == 1 and h.val_s1_loss == pytest.approx(19.389333724975586)
    (curve,) = curves_from_doc(doc)
    assert curve.train == (h.train_loss,)
    (row,) = rows_from_docs([(str(path), doc)])
    assert row.summary[Category.OBJECTS]["batch_size"] == 2
    write_results_file(tmp_path / "r.json", doc)
    old, new = json.loads(path.read_text()), json.loads((tmp_path / "r.json").read_text())
    assert new["splits"] == old["splits"] and new["summary"] == old["summary"]
    gone = {k for k, v in old["model"]["training"].items() if v is None}
    assert gone == {"peak_gpu_memory_bytes", "peak_gpu_memory_reserved_bytes", "pretrained"}
    assert new["model"]["training"] == {k: v for k, v in old["model"]["training"].items() if k not in gone}


def test_the_model_block_of_several_checkpoints_is_their_union_with_each_as_a_part():
    from momaviz.scoring.results import ModelInfo, ModelPart

    a = ModelPart("madnet", "resnet50", ["objects", "grasp_types", "task_regions"], "a.pt")
    b = ModelPart("maskrcnn", "resnet50", ["objects"], "b.pt")
    one = ModelInfo.of_parts("m", [a])
    assert (one.name, one.kind, one.categories, one.checkpoint, one.parts) == (
        "m", "madnet", a.categories, "a.pt", msgspec.UNSET,
    )  # fmt: skip
    both = ModelInfo.of_parts("m", [b, a], predicted=[Category.TASK_REGIONS, Category.OBJECTS])
    assert (both.kind, both.backbone) == ("mixed", "resnet50")
    assert both.categories == ["objects", "task_regions"]  # what they predicted, in taxonomy order
    assert both.parts == [b, a] and both.checkpoint is msgspec.UNSET
    assert ModelInfo.of_parts("files", []) == ModelInfo(name="files")
