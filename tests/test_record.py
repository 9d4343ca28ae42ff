import pyarrow as pa
import pytest
from rerun.chunk import RrdReader

from momaviz.dataset import load_split
from momaviz.matching import match_splits
from momaviz.oracle import write_oracle_predictions
from momaviz.pipelines import evaluate_dir
from momaviz.predictions import load_predictions
from momaviz.record import record_evaluation, record_view
from momaviz.taxonomy import CATEGORIES, EVAL_SPLITS, Split

from .conftest import assert_one_line_error, run_cli


def _content(path):
    """Every chunk's data without Rerun's time-based row ids, in a stable order."""
    out = []
    for ch in RrdReader(path).store().stream().to_chunks():
        rb = ch.to_record_batch()
        keep = [n for n in rb.schema.names if n != "rerun.controls.RowId"]
        t = pa.Table.from_batches([rb]).select(keep)
        out.append((ch.entity_path, t.to_pylist().__repr__()))
    return sorted(out)


def _summary(path):
    return RrdReader(path).store().summary()


def _column(path, entity, column):
    """One component column of ``entity``, one list entry per logged row."""
    ch = RrdReader(path).store().stream().filter(content=entity).to_chunks()
    return pa.Table.from_batches([c.to_record_batch() for c in ch]).column(column).to_pylist()


def _rows(path, entity):
    return sum(ch.num_rows for ch in RrdReader(path).store().stream().filter(content=entity).to_chunks())


def test_view_recording_has_images_layers_and_blueprint(tiny_root, tmp_path):
    out = tmp_path / "v.rrd"
    code, stdout, err = run_cli(
        "view", tiny_root, "--split", "val-s1", "--split", "Test-I", "--limit", "4", "-o", out
    )
    assert code == 0, err
    assert "rerun" in stdout
    summary = _summary(out)
    for c in CATEGORIES:
        assert f"/{c.value} rows=1 static=True" in summary  # annotation context
        assert f"/{c.value}/gt/outlines" in summary and f"/{c.value}/gt/boxes" in summary
    assert _rows(out, "/image") == 8  # 4 images of each of the two splits on one timeline
    assert len(RrdReader(out).blueprints()) == 1
    # class ids of the object boxes are 1-based taxonomy ids
    data = load_split(tiny_root, Split.VAL_S1)
    ids = [v for row in _column(out, "/objects/gt/boxes", "Boxes2D:class_ids") for v in row]
    expect = [i.class_id + 1 for r in data.images[:4] for i in r.of(CATEGORIES[0])]
    assert ids[: len(expect)] == expect
    assert not list(tmp_path.glob(".v.rrd*"))


def test_view_recording_content_is_deterministic(tiny_root, tmp_path):
    a, b = tmp_path / "a.rrd", tmp_path / "b.rrd"
    record_view(a, tiny_root, [Split.TEST_S], limit=3)
    record_view(b, tiny_root, [Split.TEST_S], limit=3)
    assert _content(a) == _content(b)


def test_view_check_logs_findings(tiny_copy, tmp_path):
    (tiny_copy / "val-s1" / "images" / "000001.jpg").unlink()
    out = tmp_path / "c.rrd"
    code, stdout, err = run_cli("view", tiny_copy, "--split", "val-s1", "--limit", "2", "--check", "-o", out)
    assert code == 1, err  # as check: an error found; the recording is written all the same
    assert "1 error(s)" in stdout and out.is_file()
    text = _column(out, "/findings", "TextDocument:text")
    assert "missing_image" in repr(text)


def test_eval_recording_has_gt_pred_pr_curves_and_tables(tiny_root, tmp_path):
    pred = tmp_path / "pred"
    write_oracle_predictions(pred, {s: load_split(tiny_root, s) for s in EVAL_SPLITS})
    out = tmp_path / "e.rrd"
    code, stdout, err = run_cli(
        "eval", tiny_root, "--predictions", pred, "-o", tmp_path / "r.json", "--rrd", out, "--rrd-limit", "2"
    )
    assert code == 0, err
    summary = _summary(out)
    for c in CATEGORIES:
        for part in ("gt/boxes", "gt/missed/boxes", "pred/boxes", "pred/outlines"):
            assert f"/{c.value}/{part}" in summary, part
        for s in EVAL_SPLITS:
            for t in ("bbox", "segm"):
                assert f"/pr/{t}/{c.value}/{s.value}/curves" in summary
    assert _rows(out, "/image") == 8
    assert "/tables rows=1 static=True" in summary
    tables = repr(_column(out, "/tables", "TextDocument:text"))
    assert "Table 4.1" in tables and "MAD-Net (thesis)" in tables and "Average mAP" in tables
    # one PR line per class with ground truth, 101 points each
    strips = _column(out, "/pr/bbox/objects/val-s1/curves", "LineStrips2D:strips")[0]
    assert len(strips) == 4 and all(len(s) == 101 for s in strips)
    # predictions are labelled with class, score and TP/FP
    labels = [v for row in _column(out, "/objects/pred/boxes", "Boxes2D:labels") for v in row]
    assert labels and all(lab.endswith((" TP", " FP")) for lab in labels)
    assert any(lab.endswith(" TP") for lab in labels)


def test_eval_recording_library_entry_is_deterministic(tiny_root, tmp_path):
    pred = tmp_path / "pred"
    write_oracle_predictions(pred, {s: load_split(tiny_root, s) for s in (Split.VAL_S1,)})
    doc = evaluate_dir(tiny_root, "x", pred, splits=(Split.VAL_S1,))
    preds = load_predictions(tiny_root, pred, (Split.VAL_S1,), CATEGORIES)
    matches = match_splits([load_split(tiny_root, Split.VAL_S1)], preds, 0.5, 2)
    a, b = tmp_path / "a.rrd", tmp_path / "b.rrd"
    for p in (a, b):
        record_evaluation(p, doc, matches, "# tables", 2)
    assert _content(a) == _content(b)


@pytest.mark.parametrize("args", [["--limit", "0"], ["--split", "val-s7"]])
def test_view_bad_arguments(tiny_root, tmp_path, args):
    code, _, err = run_cli("view", tiny_root, *args, "-o", tmp_path / "x.rrd")
    assert_one_line_error(code, err, 2)
    assert not (tmp_path / "x.rrd").exists()
