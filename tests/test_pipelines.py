"""pipelines: each job reads a split's annotation files once and hands the loaded split on to
every stage (predict, score, per-pixel maps, recording; view: the check)."""

from __future__ import annotations

from collections import Counter

import pytest

import momaviz.dataset as dataset
import momaviz.validate as validate
from momaviz.pipelines import AnalysisJob, CompareJob, EvalJob, run_analysis, run_compare, run_eval, run_view
from momaviz.taxonomy import CATEGORIES, Split

SPLITS = (Split.VAL_S1, Split.TEST_I)


@pytest.fixture
def reads(monkeypatch):
    """Every annotation file the job opens, counted: as records (``dataset.read_coco_file``, which
    ``load_split`` reads through) and as validated files (``validate._decode``)."""
    loaded, validated = Counter(), Counter()
    read, decode = dataset.read_coco_file, validate._decode

    def counting_read(path, strict=True):
        loaded[str(path)] += 1
        return read(path, strict)

    def counting_decode(path):
        validated[str(path)] += 1
        return decode(path)

    monkeypatch.setattr(dataset, "read_coco_file", counting_read)
    monkeypatch.setattr(validate, "_decode", counting_decode)
    return loaded, validated


def _once_each(counter: Counter, root) -> None:
    want = {str(dataset.annotation_path(root, s, c)) for s in SPLITS for c in CATEGORIES}
    got = {k: v for k, v in counter.items() if v}
    assert got == dict.fromkeys(want, 1)


@pytest.mark.timeout(600)
def test_eval_with_a_checkpoint_maps_and_a_recording_reads_each_file_once(
    tiny_root, trained, tmp_path, reads
):
    loaded, validated = reads
    job = EvalJob(tiny_root, checkpoint=(trained,), splits=SPLITS, output=tmp_path / "r.json",
                  rrd=tmp_path / "e.rrd", rrd_limit=2, semantic=True, device="cpu")  # fmt: skip
    out = run_eval(job)
    assert out.doc.semantic and (tmp_path / "e.rrd").is_file()
    _once_each(loaded, tiny_root)
    _once_each(validated, tiny_root)


@pytest.mark.timeout(300)
def test_compare_and_analyze_read_each_file_once(tiny_root, oracle_dir, tmp_path, reads):
    loaded, validated = reads
    run_compare(CompareJob(tiny_root, (oracle_dir, oracle_dir), tmp_path / "c.rrd", ("A", "B"), splits=SPLITS,
                           limit=2))  # fmt: skip
    _once_each(loaded, tiny_root)
    _once_each(validated, tiny_root)
    loaded.clear()
    validated.clear()
    run_analysis(AnalysisJob(tiny_root, tmp_path / "a.json", predictions=oracle_dir, splits=SPLITS,
                             rrd=tmp_path / "a.rrd", rrd_limit=2))  # fmt: skip
    _once_each(loaded, tiny_root)
    _once_each(validated, tiny_root)


@pytest.mark.timeout(300)
def test_view_records_the_splits_it_checked_without_reading_them_again(tiny_root, tmp_path, reads):
    loaded, validated = reads
    out = run_view(tiny_root, SPLITS, tmp_path / "v.rrd", limit=2, with_check=True)
    assert out.images == 4 and out.errors == 0
    _once_each(loaded, tiny_root)
    _once_each(validated, tiny_root)
    loaded.clear()
    run_view(tiny_root, SPLITS, tmp_path / "w.rrd", limit=2)
    _once_each(loaded, tiny_root)
