import json

import pytest

from momaviz.data.taxonomy import CATEGORIES

from ..conftest import run_cli


def test_predict_writes_one_results_file_per_split_and_category(tiny_root, trained, tmp_path):
    args = ("--split", "val-s1", "--score-threshold", "0.0", "--workers", "0", "-o", tmp_path / "pred")
    code, out, err = run_cli("predict", tiny_root, "--checkpoint", trained, *args)
    assert code == 0, err
    for c in CATEGORIES:
        assert (tmp_path / "pred" / "val-s1" / f"{c.value}.json").is_file()
    assert "detections in 3 files" in out


@pytest.fixture(scope="module")
def evals(tiny_root, trained, tmp_path_factory):
    """``eval --checkpoint`` under both protocols: {protocol: results document as JSON}."""
    d = tmp_path_factory.mktemp("evals")
    out = {}
    for protocol in ("thesis", "coco"):
        p = d / f"{protocol}.json"
        args = ("--splits", "val-s1", "--protocol", protocol, "-o", p)
        code, _, err = run_cli("eval", tiny_root, "--checkpoint", trained, *args)
        assert code == 0, err
        out[protocol] = json.loads(p.read_text())
    return out


def test_eval_checkpoint_records_the_model_and_its_training(evals):
    doc = evals["thesis"]
    assert doc["model"]["kind"] == "madnet" and doc["model"]["training"]["iterations"] == 3
    assert set(doc["splits"]["val-s1"]) >= {c.value for c in CATEGORIES}


def test_the_coco_protocol_predicts_below_the_thesis_threshold(evals):
    for c in CATEGORIES:
        n = {p: sum(evals[p]["splits"]["val-s1"][c.value]["bbox"]["n_det"].values()) for p in evals}
        assert n["coco"] > n["thesis"]
