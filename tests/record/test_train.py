"""train --rrd / --connect: the live training recording (record/training_run.py, watch.py and the
train job's watcher): loss terms per iteration, the watched images' detections every K iterations,
their AP, a resumed run going on on the same timeline, streaming to a viewer."""

from __future__ import annotations

from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from momaviz.data.dataset import load_split, to_coco
from momaviz.data.taxonomy import Category, Split
from momaviz.models.checkpoint import load_checkpoint
from momaviz.scoring.engine import prepare_dets, run_engine
from momaviz.scoring.protocol import Engine, Protocol
from momaviz.training.watch import watch_point, watch_set

from ..conftest import TINY_TRAIN, assert_one_line_error, run_cli
from .test_recordings import _blueprint_text, _column
from .test_save import entities, stop, viewer  # noqa: F401  (the stand-in viewer fixture)

FAST = [*TINY_TRAIN, "--optimizer", "adamw", "--lr", "3e-3"]


def _iterations(path: Path, entity: str) -> list[int]:
    out: list[int] = []
    for ch in RrdReader(path).stream().filter(content=entity).to_chunks():
        rb = ch.to_record_batch()
        if "iteration" in rb.schema.names:
            out += [int(v) for v in rb.column("iteration").to_pylist()]
    return sorted(out)


@pytest.mark.timeout(600)
def test_train_rrd_records_losses_and_the_watched_images(tiny_root, tmp_path):
    ck, rrd = tmp_path / "m.pt", tmp_path / "t.rrd"
    code, out, err = run_cli("train", tiny_root, *FAST, "--max-iters", "4", "-o", ck, "--rrd", rrd,
                             "--watch-every", "2", "--watch-images", "2")  # fmt: skip
    assert code == 0, err
    assert f"recording written to {rrd}" in out
    ents = entities(rrd)
    assert {"/train/loss/shared/loss", "/train/lr", "/watch/0/image", "/watch_info"} <= ents
    assert {"/watch/0/objects/pred/boxes", "/watch/0/objects/gt/boxes", "/watch_ap/objects/all"} <= ents
    n_val = len(load_split(tiny_root, Split.VAL_S1).images)
    assert ("/watch/1/image" in ents) == (n_val >= 2) and "/watch/2/image" not in ents
    assert _iterations(rrd, "/train/loss/shared/loss") == [1, 2, 3, 4]  # every step
    watched = _iterations(rrd, "/watch_info")
    assert watched[:2] == [2, 4] and set(watched) <= {2, 4}  # every 2, and the epoch's end once
    assert len(RrdReader(rrd).blueprints()) == 1
    # the loss terms in a view per head (few lines a legend: it stays whole), legends off the data
    assert {"/train/loss/objects/objects_loss_mask", "/train/loss/shared/loss_objectness"} <= ents
    assert not any(e.count("/") == 3 and e.startswith("/train/loss/") and e.split("/")[3] not in
                   ("shared", "objects", "grasp_types", "task_regions") for e in ents)  # fmt: skip
    bp = _blueprint_text(rrd)
    for name in (
        "loss: the sum and the RPN's terms",
        "loss: the objects head's terms",
        "loss: the task_regions head's terms",
    ):
        assert name in bp
    assert "1.05" in bp  # the AP axes: 0 to 1.05
    # each class's AP line in its class colour (the other recordings' palette), "all" neutral
    from momaviz.data.taxonomy import CLASSES, COLORS
    from momaviz.record.train import ALL_COLOR

    from .test_recordings import _rgba, _static

    for k, name in enumerate(CLASSES[Category.OBJECTS]):
        (got,) = [v for _, v in _static(rrd, f"/watch_ap/objects/{name}", "SeriesLines:colors")]
        assert _rgba(got[0])[:3] == COLORS[Category.OBJECTS][k]
    (got,) = [v for _, v in _static(rrd, "/watch_ap/objects/all", "SeriesLines:colors")]
    assert _rgba(got[0])[:3] == ALL_COLOR
    # the watched images' panel: a row an image (whole in its panel), each view framed to its image
    info = _column(rrd, "/watch_info", "TextDocument:text")[-1][0]
    import re

    assert len(re.findall(r"\n\| #\d", info)) == len(load_split(tiny_root, Split.VAL_S1).images[:2])
    from .test_recordings import _image_view_bounds

    img = load_split(tiny_root, Split.VAL_S1).images[0]
    assert _image_view_bounds(rrd)["#1 ground truth"] == {
        "x_range": [0.0, img.width],
        "y_range": [0.0, img.height],
    }


@pytest.mark.timeout(600)
def test_resume_goes_on_on_the_same_timeline_in_the_same_file(tiny_root, tmp_path):
    ck, rrd = tmp_path / "m.pt", tmp_path / "t.rrd"
    args = ["train", tiny_root, *FAST, "--epochs", "1", "-o", ck, "--rrd", rrd, "--watch-every", "1000"]
    code, _, err = run_cli(*args)
    assert code == 0, err
    first = _iterations(rrd, "/train/loss/shared/loss")
    code, _, err = run_cli(
        *args[:-6], "--epochs", "2", "-o", ck, "--rrd", rrd, "--resume", "--watch-every", "1000"
    )
    assert code == 0, err
    both = _iterations(rrd, "/train/loss/shared/loss")
    assert both[: len(first)] == first and len(both) == 2 * len(first)
    assert both == list(range(1, len(both) + 1))  # the resumed run goes on from where it stopped
    assert not list(tmp_path.glob("*.part")) and not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


@pytest.mark.timeout(600)
def test_train_streams_into_a_running_viewer(viewer, tiny_root, tmp_path):  # noqa: F811
    p, url, received = viewer
    port = url.rsplit(":", 1)[1].split("/")[0]
    code, out, err = run_cli("train", tiny_root, *FAST, "--max-iters", "2", "-o", tmp_path / "m.pt",
                             "--connect", port, "--watch-every", "1")  # fmt: skip
    assert code == 0, err
    assert f"streamed to the viewer at {url}" in out
    stop(p)
    assert {"/train/loss/shared/loss", "/watch/0/objects/pred/boxes"} <= entities(received)


def test_training_recording_refuses_what_it_cannot_do(tiny_root, tmp_path):
    code, _, err = run_cli("train", tiny_root, *FAST, "-o", tmp_path / "m.pt", "--rrd", tmp_path / "m.rrd",
                           "--watch-every", "0")  # fmt: skip
    assert_one_line_error(code, err, 2, "--watch-every must be at least 1")
    assert not list(tmp_path.iterdir())


@pytest.mark.timeout(600)
def test_the_fcn_records_its_maps_of_the_watched_images(tiny_root, tmp_path):
    rrd = tmp_path / "f.rrd"
    code, out, err = run_cli("train", tiny_root, "--model", "fcn", "--category", "grasp_types", "--fcn-size", "64",
                             "--max-iters", "3", "--batch-size", "2", "-o", tmp_path / "f.pt", "--rrd", rrd,
                             "--watch-every", "1")  # fmt: skip
    assert code == 0, err
    assert f"recording written to {rrd}" in out
    ents = entities(rrd)
    assert {
        "/watch/0/fill/maps/gt",
        "/watch/0/fill/maps/pred",
        "/watch_miou/grasp_types/mean",
        "/watch_info",
    } <= ents
    assert _iterations(rrd, "/train/loss/shared/loss") == [1, 2, 3]
    assert _iterations(rrd, "/watch/0/fill/maps/pred") == [1, 2, 3]
    static = [ch for ch in RrdReader(rrd).stream().filter(content="/watch/0/fill/maps/gt").to_chunks()]
    assert static and all("iteration" not in ch.to_record_batch().schema.names for ch in static)
    legend = _column(rrd, "/legend", "Points2D:labels")[0]
    assert "precision_disk" in legend and not any("(TP)" in n for n in legend)  # maps: no match codes
    bp = _blueprint_text(rrd)
    assert (
        "grasp_types: mIoU (Eq. 3.5) of the watched images" in bp and "learning rate (constant 0.001)" in bp
    )


@pytest.mark.timeout(300)
def test_the_watched_images_ap_equals_pycocotools(tiny_root, trained):
    ck = load_checkpoint(trained)
    model = ck.model("cpu")
    ws = watch_set(tiny_root, 3, ck.config.categories)
    assert [im.id for im in ws.images] == [
        im.id for im in watch_set(tiny_root, 3, ck.config.categories).images
    ]
    import torch

    pt = watch_point(model, ck.config, ws, 7, torch.device("cpu"))
    assert pt.iteration == 7 and set(pt.matches) == {(im.id, c) for im in ws.images for c in ws.categories}
    from momaviz.training.watch import _outputs

    outs = _outputs(model, ck.config, ws, torch.device("cpu"))
    from momaviz.inference.predict import to_results

    for c in ws.categories:
        dets = [r for im, o in zip(ws.images, outs, strict=True) for r in to_results(im.id, o[c.value])]
        ref = run_engine(to_coco(list(ws.images), c), prepare_dets(dets, "bbox", Protocol.THESIS), c, "bbox",
                         Protocol.THESIS, engine=Engine.PYCOCOTOOLS)  # fmt: skip
        assert pt.class_ap[c] == pytest.approx(ref.ap50, abs=1e-9)
    assert isinstance(pt.all_ap[Category.OBJECTS], float | None)


@pytest.mark.timeout(600)
def test_a_per_category_mask_rcnn_records_its_one_category(tiny_root, tmp_path):
    rrd = tmp_path / "m.rrd"
    code, _, err = run_cli("train", tiny_root, *FAST, "--model", "maskrcnn", "--category", "grasp_types",
                           "--max-iters", "2", "-o", tmp_path / "m.pt", "--rrd", rrd, "--watch-every", "1")  # fmt: skip
    assert code == 0, err
    ents = entities(rrd)
    assert {"/watch/0/grasp_types/pred/boxes", "/watch_ap/grasp_types/all"} <= ents
    assert not any(e.startswith(("/watch/0/objects", "/watch_ap/objects")) for e in ents)


@pytest.mark.timeout(600)
@pytest.mark.parametrize("model", ["madnet", "fcn"])
def test_the_recording_leaves_the_trained_weights_as_they_were(model, tiny_root, tmp_path, monkeypatch):
    """The same seed trains the same weights with and without --rrd (drawn at every iteration), and
    the same Val-S1 loss from the split the recording's watch set loaded (Val-S1 read once)."""
    import pathlib
    from collections import Counter

    import torch

    args = (
        [*FAST, "--max-iters", "3"]
        if model == "madnet"
        else [
            "--model",
            "fcn",
            "--category",
            "objects",
            "--fcn-size",
            "64",
            "--max-iters",
            "3",
            "--batch-size",
            "2",
        ]
    )
    val_files = {str(p) for p in (tiny_root / "val-s1" / "annotations").glob("*.json")}
    read_bytes, opened = pathlib.Path.read_bytes, Counter()

    def counting(self):
        opened[str(self)] += 1
        return read_bytes(self)

    monkeypatch.setattr(pathlib.Path, "read_bytes", counting)
    for name, extra in (("plain", []), ("recorded", ["--rrd", tmp_path / "r.rrd", "--watch-every", "1"])):
        opened.clear()
        code, _, err = run_cli("train", tiny_root, *args, "-o", tmp_path / f"{name}.pt", *extra)
        assert code == 0, err
        assert {k: v for k, v in opened.items() if k in val_files} == dict.fromkeys(val_files, 1)
    a, b = (torch.load(tmp_path / f"{n}.pt", weights_only=True) for n in ("plain", "recorded"))
    assert a["state_dict"].keys() == b["state_dict"].keys()
    assert all(torch.equal(a["state_dict"][k], b["state_dict"][k]) for k in a["state_dict"])
    losses = [[e["val_s1_loss"] for e in ck["meta"]["loss_history"]] for ck in (a, b)]
    assert losses[0] == losses[1] and losses[0][0] is not None
    assert (tmp_path / "r.rrd").is_file()
