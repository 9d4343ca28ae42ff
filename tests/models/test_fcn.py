"""The ResNet-34 FCN (Sec. 3.1.1): shapes, the decoder as described, training, checkpoint, eval."""

import json

import torch

from momaviz.data.taxonomy import Category
from momaviz.models.checkpoint import read_raw
from momaviz.models.config import FCNConfig
from momaviz.models.fcn import ResNet34FCN, fcn_from
from momaviz.scoring.results import load_results_file

from ..conftest import assert_one_line_error, run_cli


def test_shapes_and_the_decoder_of_sec_3_1_1():
    m = ResNet34FCN(8).eval()
    with torch.no_grad():
        y = m(torch.rand(2, 3, 64, 96))
    assert y.shape == (2, 8, 64, 96)  # logits at the input size
    convs = [layer for layer in m.decoder if isinstance(layer, torch.nn.ConvTranspose2d)]
    assert [(c.in_channels, c.out_channels, c.kernel_size) for c in convs] == [
        (576, 288, (1, 1)), (288, 144, (1, 1)), (144, 72, (1, 1))
    ]  # fmt: skip
    assert m.classifier.in_channels == 72 and m.classifier.out_channels == 8


def test_train_round_trip_and_eval_through_the_cli(tiny_root, tmp_path):
    ck = tmp_path / "fcn.pt"
    code, out, err = run_cli("train", tiny_root, "--model", "fcn", "--category", "task_regions", "--fcn-size", "64",
                             "--batch-size", "8", "--epochs", "1", "--max-iters", "2", "-o", ck)  # fmt: skip
    assert code == 0, err
    assert "2 iterations" in out and "binary cross-entropy" in err and "random weights" in err
    data = read_raw(ck)
    model, cfg, meta = fcn_from(data, ck)
    assert cfg == FCNConfig(Category.TASK_REGIONS, 64) and meta.iterations == 2
    assert meta.loss_history[0].epoch == 1 and meta.loss_history[0].val_s1_loss is not None
    x = torch.rand(1, 3, 64, 64)
    fresh = ResNet34FCN(3).eval()
    fresh.load_state_dict(data["state_dict"])
    with torch.no_grad():
        assert torch.equal(model(x), fresh(x))  # the checkpoint holds the trained weights
    res = tmp_path / "r.json"
    rrd = tmp_path / "m.rrd"
    code, out, err = run_cli("eval", tiny_root, "--checkpoint", ck, "--split", "val-s1", "-o", res,
                             "--rrd", rrd, "--rrd-limit", "3")  # fmt: skip
    assert code == 0, err
    from ..record.test_recordings import _rows, _summary

    assert (
        _rows(rrd, "/image") == 3 and _rows(rrd, "/fill/maps/gt") == 3 and _rows(rrd, "/fill/maps/pred") == 3
    )
    assert "/legend" in _summary(rrd) and "/tables rows=1 static=True" in _summary(rrd)
    doc = load_results_file(res)
    sec = doc.semantic["val-s1"]["task_regions"]
    assert doc.model.kind == "fcn" and doc.splits == {} and 0 <= sec.eq35 <= 1
    assert "Eq. 3.5" in out
    code, md, _ = run_cli("tables", res)
    assert code == 0 and "Per-pixel maps" in md and "| " + doc.model.name + " | Val-S1 | task_regions |" in md
    code, stdout, _ = run_cli("curves", ck, "-o", tmp_path / "c.rrd")
    assert code == 0 and "1 epochs" in stdout
    assert json.loads(res.read_text())["model"]["training"]["departures"]


def test_fcn_refusals(tiny_root, tmp_path):
    code, _, err = run_cli("train", tiny_root, "--model", "fcn", "-o", tmp_path / "f.pt")
    assert_one_line_error(code, err, 2, "--category")
    bad = tmp_path / "bad.pt"
    torch.save(
        {"format": "momaviz-fcn", "config": {"category": "objects", "size": 64}, "state_dict": {}}, bad
    )
    code, _, err = run_cli(
        "eval", tiny_root, "--checkpoint", bad, "--split", "val-s1", "-o", tmp_path / "r.json"
    )
    assert_one_line_error(code, err, 2, "bad.pt", "FCN")
    assert not (tmp_path / "r.json").exists()
