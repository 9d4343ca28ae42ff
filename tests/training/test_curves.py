"""Loss curves: read from checkpoints and results files, drawn with the right values."""

import msgspec
import numpy as np
import pytest
import torch

from momaviz.record.plots import PLOT, loss_cells, nice_top
from momaviz.training.curves import LossCurve, curve_from_history, curves_from_file
from momaviz.training.meta import EpochRecord

from ..conftest import assert_one_line_error, run_cli
from ..record.test_recordings import _column, _rgba

HISTORY = [
    {"epoch": 1, "iterations": 10, "train_loss": 2.0, "val_s1_loss": 2.5},
    {"epoch": 2, "iterations": 20, "train_loss": 1.5, "val_s1_loss": 2.0},
    {"epoch": 3, "iterations": 30, "train_loss": 1.0},
]


def _history(rows):
    return msgspec.convert(rows, list[EpochRecord])


def test_history_becomes_a_curve():
    c = curve_from_history("m", _history(HISTORY))
    assert c.epochs == (1, 2, 3) and c.train == (2.0, 1.5, 1.0) and c.val == (2.5, 2.0, None)
    with pytest.raises(ValueError, match="epochs"):
        LossCurve("x", (1, 2), (1.0,), (None, None))


def test_cells_scale_every_run_alike():
    a = curve_from_history("a", _history(HISTORY))
    b = LossCurve("b", (1, 2, 3, 4), (4.0, 3.0, 2.0, 1.0), (None,) * 4)
    train, val = loss_cells([a, b], [(1, 2, 3), (4, 5, 6)])
    assert [lab for lab, *_ in train.lines] == ["a", "b"]
    _, _, x, y = train.lines[0]
    assert np.allclose(x, [0.25, 0.5, 0.75]) and np.allclose(y, [0.5, 0.375, 0.25])  # top = 4, last = 4
    assert [lab for lab, *_ in val.lines] == ["a"]  # b has no validation loss
    assert np.allclose(val.lines[0][3], [2.5 / 4, 2.0 / 4])
    # the axes named; whole epochs only: a 4-epoch axis is ticked at 2, a 5-epoch run on 0..6 at 3
    assert train.y_ticks[-1] == "loss 4" and train.x_ticks == ("0", "2", "4 epochs")
    odd = LossCurve("odd", (1, 2, 3, 4, 5), (1.0,) * 5, (None,) * 5)
    (cell, _) = loss_cells([odd], [(1, 2, 3)])
    assert cell.x_ticks == ("0", "3", "6 epochs") and np.allclose(cell.lines[0][2], np.arange(1, 6) / 6)
    # the axis ends at a round number above the largest loss: 7.83 is drawn on 0..8, ticked at 4
    c = LossCurve("c", (1, 2), (7.83, 5.1), (6.9, None))
    train, _ = loss_cells([c], [(1, 2, 3)])
    assert train.y_ticks == ("0", "4", "loss 8") and np.allclose(train.lines[0][3], [7.83 / 8, 5.1 / 8])


@pytest.mark.parametrize(
    ("v", "top"),
    [(7.83, 8), (4, 4), (2.5, 2.5), (0.93, 1), (0.0123, 0.015), (1234, 1500), (10.01, 12), (0, 1)],
)
def test_nice_top(v, top):
    assert nice_top(v) == pytest.approx(top)


def test_curves_command_reads_a_checkpoint_and_a_results_file(tiny_root, oracle_dir, tmp_path):
    import json

    ck = tmp_path / "m.pt"
    torch.save({"format": "momaviz", "meta": {"loss_history": HISTORY}}, ck)
    res = tmp_path / "r.json"
    code, _, err = run_cli("eval", tiny_root, "--predictions", oracle_dir, "--name", "joint", "-o", res)
    assert code == 0, err
    doc = json.loads(res.read_text())
    doc["model"]["training"] = {"loss_history": HISTORY[:2]}  # as a checkpoint's eval writes it
    res.write_text(json.dumps(doc))
    out = tmp_path / "c.rrd"
    code, stdout, err = run_cli("curves", ck, res, "-o", out)
    assert code == 0, err
    assert "m: 3 epochs, train loss 2.000 -> 1.000" in stdout and "joint: 2 epochs" in stdout
    tagged = _column(out, "/loss", "LineStrips2D:labels")[0]  # frames and grid lines: ""
    strips = [s for s, t in zip(_column(out, "/loss", "LineStrips2D:strips")[0], tagged, strict=True) if t]
    labels = [t for t in tagged if t]
    assert labels == ["m", "joint", "m", "joint"]  # train cell, then the Val-S1 cell (in their details)
    # the runs' legend right of the cells: each name once, its swatch in its line's colour
    texts = _column(out, "/loss", "Points2D:labels")[0]
    assert texts.count("m") == 1 and texts.count("joint") == 1
    line_colors = {
        _rgba(v) for t, v in zip(tagged, _column(out, "/loss", "LineStrips2D:colors")[0], strict=True) if t
    }
    swatches = {_rgba(v) for v in _column(out, "/loss", "Boxes2D:colors")[0]}
    assert line_colors <= swatches and len(line_colors) == 2
    top = 2.5
    ys = [PLOT - p[1] for p in strips[0]]  # the plot is y-up on a 0..100 square
    assert np.allclose(ys, [v / top * PLOT for v in (2.0, 1.5, 1.0)], atol=1e-3)


def test_files_without_a_history_are_refused(tmp_path):
    ck = tmp_path / "tv.pt"
    torch.save({"model": {"w": torch.zeros(1)}}, ck)
    code, _, err = run_cli("curves", ck, "-o", tmp_path / "c.rrd")
    assert_one_line_error(code, err, 2, "tv.pt")
    empty = tmp_path / "e.pt"
    torch.save({"meta": {"loss_history": []}}, empty)
    with pytest.raises(Exception, match="no loss history"):
        curves_from_file(empty)
    code, _, err = run_cli("curves", tmp_path / "missing.pt", "-o", tmp_path / "c.rrd")
    assert_one_line_error(code, err, 2, "missing.pt")
    assert not (tmp_path / "c.rrd").exists()


def test_a_history_that_does_not_read_is_one_line_naming_the_file_and_field(tmp_path):
    bad = tmp_path / "bad.pt"
    torch.save({"format": "momaviz", "meta": {"loss_history": [{"epoch": 1, "train_loss": "high"}]}}, bad)
    code, _, err = run_cli("curves", bad, "-o", tmp_path / "c.rrd")
    assert_one_line_error(code, err, 2, "bad.pt: its training metadata does not read")
    assert "$.loss_history[0].train_loss" in err
    assert not (tmp_path / "c.rrd").exists()
