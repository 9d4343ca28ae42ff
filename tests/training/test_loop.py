import os
import shutil

import numpy as np
import pytest

from momaviz.models.checkpoint import load_checkpoint
from momaviz.models.config import ModelConfig

from ..conftest import TINY, TINY_TRAIN, assert_one_line_error, run_cli


def test_train_records_iterations_budget_and_options(trained):
    meta = load_checkpoint(trained).meta
    assert meta.iterations == 3 and meta.batch_size == 2 and meta.stopped_by == "max_iters"
    opts = meta.options
    assert opts["optimizer"] == "adamw" and opts["schedule"] == "cosine" and opts["weight_decay"] == 0.05
    assert opts["zoom"] == 0.3 and opts["color"] == 0.2


def test_train_records_the_val_s1_loss_per_epoch(trained):
    history = load_checkpoint(trained).meta.loss_history
    assert history and history[0].val_s1_loss is not None and history[0].train_loss > 0


def test_bad_zoom_is_a_one_line_error_and_writes_nothing(tiny_root, tmp_path):
    code, _, err = run_cli("train", tiny_root, *TINY_TRAIN, "--zoom", "1.5", "-o", tmp_path / "z.pt")
    assert_one_line_error(code, err, 2, "--zoom", "[0, 1)")
    assert not (tmp_path / "z.pt").exists()


def test_resume_needs_the_same_optimizer(tiny_root, trained, tmp_path):
    ck = tmp_path / "m.pt"
    shutil.copy(trained, ck)
    code, _, err = run_cli("train", tiny_root, *TINY_TRAIN, "--max-iters", "5", "--resume", "-o", ck)
    assert_one_line_error(code, err, 2, "m.pt", "--optimizer adamw")


def test_resume_continues_the_iteration_count(tiny_root, trained, tmp_path):
    ck = tmp_path / "m.pt"
    shutil.copy(trained, ck)
    args = ("--max-iters", "5", "--optimizer", "adamw", "--resume", "-o", ck)
    code, _, err = run_cli("train", tiny_root, *TINY_TRAIN, *args)
    assert code == 0, err
    assert load_checkpoint(ck).meta.iterations == 5


def test_train_says_when_the_epoch_budget_ends_a_timed_run(tiny_root, tmp_path):
    args = ("train", tiny_root, *TINY_TRAIN, "--epochs", "1", "--batch-size", "8", "--minutes", "30")
    code, out, err = run_cli(*args, "-o", tmp_path / "e.pt")
    assert code == 0, err
    assert "--epochs 1 ended the run before --minutes 30" in err
    meta = load_checkpoint(tmp_path / "e.pt").meta
    assert meta.epochs == 1 and meta.stopped_by == "epochs"


def test_maskrcnn_per_category_trains(tiny_root, tmp_path):
    ck = tmp_path / "g.pt"
    code, _, err = run_cli(
        "train",
        tiny_root,
        "--model",
        "maskrcnn",
        "--category",
        "grasp_types",
        "--backbone",
        "mobilenet_v3_large",
        "--min-size",
        "64",
        "--max-size",
        "128",
        "--max-iters",
        "2",
        "--workers",
        "0",
        "-o",
        ck,
    )
    assert code == 0, err
    c = load_checkpoint(ck)
    assert c.config.kind.value == "maskrcnn" and c.config.category.value == "grasp_types"
    code, _, err = run_cli("train", tiny_root, "--model", "maskrcnn", "-o", tmp_path / "x.pt")
    assert_one_line_error(code, err, 2, "--category")


def _ddp_worker(rank: int, root: str, out_dir: str, port: int) -> None:
    os.environ.update(
        RANK=str(rank), WORLD_SIZE="2", LOCAL_RANK=str(rank), MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port)
    )
    from momaviz.training.loop import train
    from momaviz.training.recipe import TrainOptions

    meta = train(
        root, ModelConfig(**TINY), TrainOptions(max_iters=2, workers=0, val_loss=False), f"{out_dir}/ddp.pt"
    )
    with open(f"{out_dir}/rank{rank}.txt", "w") as f:
        f.write(meta.weights_sha256)


def test_ddp_two_cpu_ranks_agree_on_weights(tiny_root, tmp_path):
    import random

    import torch.multiprocessing as tmp

    port = random.randint(29500, 29900)
    tmp.spawn(_ddp_worker, args=(str(tiny_root), str(tmp_path), port), nprocs=2, join=True)
    a, b = (tmp_path / "rank0.txt").read_text(), (tmp_path / "rank1.txt").read_text()
    assert a == b and len(a) == 64
    meta = load_checkpoint(tmp_path / "ddp.pt").meta
    assert meta.world_size == 2 and meta.batch_size == 4


def test_learning_rate_warms_up_then_follows_the_schedule():
    from momaviz.training.recipe import TrainOptions, learning_rate

    const = TrainOptions(lr=0.1, warmup_iters=10)
    assert learning_rate(const, 0, 100, 0.0) == pytest.approx(0.01)
    assert learning_rate(const, 50, 100, 0.0) == pytest.approx(0.1)
    cos = TrainOptions(lr=0.1, warmup_iters=10, schedule="cosine")
    assert learning_rate(cos, 50, 100, 0.0) == pytest.approx(0.05)
    assert learning_rate(cos, 100, 100, 0.0) == pytest.approx(0.0, abs=1e-12)
    timed = TrainOptions(lr=0.1, warmup_iters=1, schedule="cosine", minutes=1.0)
    assert learning_rate(timed, 5, 10**6, 30.0) == pytest.approx(0.05)  # half the minutes gone
    with pytest.raises(Exception, match="optimizer"):
        TrainOptions(optimizer="adam")


@pytest.mark.timeout(240)
def test_torchrun_two_cpu_processes_train_with_the_val_s1_loss(tiny_root, tmp_path):
    """The command line a user runs, `torchrun --nproc_per_node 2 -m momaviz train ...`, on CPU (gloo)."""
    import random
    import subprocess
    import sys

    out = tmp_path / "tr.pt"
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node", "2",
           "--master_port", str(random.randint(29910, 29990)), "-m", "momaviz", "train", str(tiny_root),
           *TINY_TRAIN, "--batch-size", "2", "--max-iters", "3", "-o", str(out),
           "--rrd", str(tmp_path / "tr.rrd"), "--watch-every", "2"]  # fmt: skip
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=180, cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.count("checkpoint written to") == 1  # rank 0 alone talks
    assert r.stdout.count("recording written to") == 1  # and records
    from rerun.chunk import RrdReader

    its = sorted(
        int(v)
        for ch in RrdReader(tmp_path / "tr.rrd")
        .stream()
        .filter(content="/train/loss/shared/loss")
        .to_chunks()
        for v in ch.to_record_batch().column("iteration").to_pylist()
    )
    assert its == [1, 2, 3]
    meta = load_checkpoint(out).meta
    assert meta.world_size == 2 and meta.batch_size == 4 and meta.iterations == 3
    (entry,) = meta.loss_history
    assert np.isfinite(entry.train_loss) and np.isfinite(entry.val_s1_loss)


def test_thesis_recipe_reaches_the_optimizer_and_the_heads(tiny_root, tmp_path):
    import json

    from momaviz.models.checkpoint import read_raw

    ck = tmp_path / "t.pt"
    code, _, err = run_cli(
        "train", tiny_root, "--recipe", "thesis", *TINY_TRAIN, "--max-iters", "2", "-o", ck
    )  # the tiny sizes and backbone given on the command line win over the recipe's
    assert code == 0, err
    assert "random weights" in err and "COCO-pretrained" in err  # said, and the run goes on
    raw = read_raw(ck)
    opts, meta, cfg = raw["meta"]["options"], raw["meta"], raw["config"]
    assert (opts["optimizer"], opts["lr"], opts["momentum"], opts["weight_decay"]) == ("sgd", 1e-3, 0.9, 0.0)
    assert opts["warmup_iters"] == 0 and opts["clip_grad"] is None and opts["schedule"] == "constant"
    assert (opts["epochs"], opts["batch_size"], opts["rotate"], opts["flip"]) == (10, 2, True, False)
    assert cfg["roi_sampling"] == "per_head" and cfg["backbone"] == "resnet18" and cfg["min_size"] == 64
    assert (
        meta["recipe"] == "thesis"
        and meta.get("pretrained") is None  # not written when none
        and "random weights" in meta["departures"][0]
    )
    groups = raw["optimizer"]["param_groups"]
    assert all(g["momentum"] == 0.9 and g["weight_decay"] == 0.0 for g in groups)
    # the results of an eval of it say so too
    res = tmp_path / "r.json"
    code, _, err = run_cli("eval", tiny_root, "--checkpoint", ck, "--split", "val-s1", "-o", res)
    assert code == 0, err
    training = json.loads(res.read_text())["model"]["training"]
    assert training["recipe"] == "thesis" and training["departures"]
    # the default recipe: warm-up, clipping and weight decay as before
    ck2 = tmp_path / "d.pt"
    code, _, err = run_cli("train", tiny_root, *TINY_TRAIN, "--max-iters", "1", "--epochs", "1", "-o", ck2)
    assert code == 0 and "random weights" not in err
    o2 = read_raw(ck2)["meta"]["options"]
    assert (
        o2["weight_decay"] == 1e-4
        and o2["clip_grad"] == 10.0
        and read_raw(ck2)["meta"]["recipe"] == "default"
    )


def test_cpu_recipe_sets_its_options_and_says_its_departures(tiny_root, tmp_path):
    from momaviz.models.checkpoint import read_raw

    ck = tmp_path / "c.pt"
    code, _, err = run_cli("train", tiny_root, "--recipe", "cpu", *TINY_TRAIN, "--max-iters", "3", "-o", ck)
    assert code == 0, err
    raw = read_raw(ck)
    opts, meta, cfg = raw["meta"]["options"], raw["meta"], raw["config"]
    assert (opts["optimizer"], opts["lr"], opts["weight_decay"]) == ("adamw", 2e-3, 0.05)
    assert opts["schedule"] == "cosine"
    assert (opts["batch_size"], opts["epochs"], opts["minutes"]) == (4, 1000, 10.0)  # ten minutes unless told
    assert opts["group_orientation"] and opts["channels_last"] and opts["fused"] and opts["workers"] == 0
    assert cfg["profile"] == "cpu" and cfg["arch"]["roi_align"] == "gather" and cfg["arch"]["roi_batch"] == 32
    assert cfg["backbone"] == "resnet18" and cfg["min_size"] == 64  # given on the command line: they win
    assert meta["recipe"] == "cpu" and meta["iterations"] == 3 and meta["stopped_by"] == "max_iters"
    assert "random weights" in meta["departures"][0]
    assert sum("recipe cpu" in d for d in meta["departures"]) == 4
    assert "note: --recipe cpu departs from the thesis's setting in 5 ways" in err  # said, not printed whole
    # the checkpoint loads for inference with the gather pooling, and predicts
    code, out, err = run_cli(
        "eval", tiny_root, "--checkpoint", ck, "--split", "val-s1", "-o", tmp_path / "r.json"
    )
    assert code == 0, err
