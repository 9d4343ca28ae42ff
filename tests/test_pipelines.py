"""pipelines: each job reads a split's annotation files once and hands the loaded split on to
every stage (predict, score, per-pixel maps, recording; view: the check)."""

from __future__ import annotations

import builtins
import pathlib
from collections import Counter

import pytest

import momaviz.data.dataset as dataset
import momaviz.data.validate as validate
from momaviz.data.taxonomy import CATEGORIES, Split
from momaviz.pipelines import AnalysisJob, CompareJob, EvalJob, run_analysis, run_compare, run_eval, run_view

SPLITS = (Split.VAL_S1, Split.TEST_I)


@pytest.fixture
def reads(monkeypatch):
    """Every annotation file the job reads from disk (any ``Path.read_bytes`` or ``open`` of it) and
    every time it is decoded: as records (``dataset.read_coco_file``, which ``load_split`` reads
    through) and as a validated file (``validate._decode``)."""
    opened, loaded, validated = Counter(), Counter(), Counter()
    read, decode = dataset.read_coco_file, validate._decode
    read_bytes, real_open = pathlib.Path.read_bytes, builtins.open

    def counting_read(path, strict=True, raw=None):
        loaded[str(path)] += 1
        return read(path, strict, raw)

    def counting_decode(path, raw=None):
        validated[str(path)] += 1
        return decode(path, raw)

    def counting_read_bytes(self):
        opened[str(self)] += 1
        return read_bytes(self)

    def counting_open(file, *args, **kwargs):
        if isinstance(file, (str, pathlib.Path)) and str(file).endswith(".json"):
            opened[str(file)] += 1
        return real_open(file, *args, **kwargs)

    monkeypatch.setattr(dataset, "read_coco_file", counting_read)
    monkeypatch.setattr(validate, "_decode", counting_decode)
    monkeypatch.setattr(pathlib.Path, "read_bytes", counting_read_bytes)
    monkeypatch.setattr(builtins, "open", counting_open)
    return opened, loaded, validated


def _once_each(counter: Counter, root, times: int = 1) -> None:
    want = {str(dataset.annotation_path(root, s, c)) for s in SPLITS for c in CATEGORIES}
    got = {k: v for k, v in counter.items() if v and k.startswith(str(root)) and "annotations" in k}
    assert got == dict.fromkeys(want, times)


def _all_once(reads, root, decoded: int = 1) -> None:
    """Each file read from disk once and validated once; decoded as plain JSON ``decoded`` times
    from those bytes (the records; analyze: also the engine's COCO dict)."""
    for counter, times in zip(reads, (1, decoded, 1), strict=True):
        _once_each(counter, root, times)
        counter.clear()


@pytest.mark.timeout(600)
def test_eval_with_a_checkpoint_maps_and_a_recording_reads_each_file_once(
    tiny_root, trained, tmp_path, reads
):
    job = EvalJob(tiny_root, checkpoint=(trained,), splits=SPLITS, output=tmp_path / "r.json",
                  rrd=tmp_path / "e.rrd", rrd_limit=2, semantic=True, device="cpu")  # fmt: skip
    out = run_eval(job)
    assert out.doc.semantic and (tmp_path / "e.rrd").is_file()
    _all_once(reads, tiny_root)


@pytest.mark.timeout(300)
def test_compare_and_analyze_read_each_file_once(tiny_root, oracle_dir, tmp_path, reads):
    run_compare(CompareJob(tiny_root, (oracle_dir, oracle_dir), tmp_path / "c.rrd", ("A", "B"), splits=SPLITS,
                           limit=2))  # fmt: skip
    _all_once(reads, tiny_root)
    run_analysis(AnalysisJob(tiny_root, tmp_path / "a.json", predictions=oracle_dir, splits=SPLITS,
                             rrd=tmp_path / "a.rrd", rrd_limit=2))  # fmt: skip
    _all_once(reads, tiny_root, decoded=2)


@pytest.mark.timeout(300)
def test_eval_of_prediction_files_with_a_recording_reads_each_file_once(
    tiny_root, oracle_dir, tmp_path, reads
):
    run_eval(EvalJob(tiny_root, predictions=oracle_dir, splits=SPLITS, output=tmp_path / "r.json",
                     rrd=tmp_path / "e.rrd", rrd_limit=2))  # fmt: skip
    _all_once(reads, tiny_root)


@pytest.mark.timeout(300)
def test_view_records_the_splits_it_checked_without_reading_them_again(tiny_root, tmp_path, reads):
    out = run_view(tiny_root, SPLITS, tmp_path / "v.rrd", limit=2, with_check=True)
    assert out.images == 4 and out.errors == 0
    _all_once(reads, tiny_root)
    run_view(tiny_root, SPLITS, tmp_path / "w.rrd", limit=2)
    opened, loaded, validated = reads
    _once_each(opened, tiny_root)
    _once_each(loaded, tiny_root)
    assert not validated


@pytest.mark.timeout(120)
def test_a_checkpoint_that_does_not_load_is_named_before_any_record_is_built(tiny_root, tmp_path, reads):
    from momaviz.errors import CheckpointError

    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(CheckpointError, match="bad.pt"):
        run_eval(
            EvalJob(tiny_root, checkpoint=(bad,), splits=SPLITS, output=tmp_path / "r.json", device="cpu")
        )
    opened, loaded, validated = reads
    _once_each(validated, tiny_root)  # the ground truth is checked first (a refused file costs nothing)
    assert not loaded and not (tmp_path / "r.json").exists()
