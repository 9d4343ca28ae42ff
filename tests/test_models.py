import os
import pickle

import numpy as np
import pytest
import torch

from momaviz.errors import CheckpointError
from momaviz.models.build import build_model
from momaviz.models.checkpoint import load_checkpoint, save_checkpoint
from momaviz.models.config import ModelConfig
from momaviz.taxonomy import CATEGORIES, CLASSES
from momaviz.train_data import DetectionDataset, rotate_target

from .conftest import assert_one_line_error, run_cli

TINY = dict(backbone="resnet18", min_size=64, max_size=128)
TINY_TRAIN = ["--backbone", "resnet18", "--min-size", "64", "--max-size", "128", "--workers", "0"]


def _targets(h, w):
    t = {}
    for c in CATEGORIES:
        m = torch.zeros(1, h, w, dtype=torch.uint8)
        m[0, 10:40, 12:50] = 1
        t[c.value] = {
            "boxes": torch.tensor([[12.0, 10, 50, 40]]),
            "labels": torch.tensor([len(CLASSES[c])]),
            "masks": m,
        }
    return t


def test_madnet_forward_returns_all_three_categories():
    torch.manual_seed(0)
    model = build_model(ModelConfig(**TINY))
    model.train()
    losses = model([torch.rand(3, 64, 96), torch.rand(3, 70, 90)], [_targets(64, 96), _targets(70, 90)])
    for c in CATEGORIES:
        assert {f"{c.value}_loss_classifier", f"{c.value}_loss_box_reg", f"{c.value}_loss_mask"} <= set(
            losses
        )
    assert {"loss_objectness", "loss_rpn_box_reg"} <= set(losses)
    sum(losses.values()).backward()
    model.eval()
    with torch.no_grad():
        out = model([torch.rand(3, 64, 96)])
    assert set(out[0]) == {c.value for c in CATEGORIES}
    for c in CATEGORIES:
        d = out[0][c.value]
        k = len(d["boxes"])
        assert d["boxes"].shape == (k, 4) and d["scores"].shape == (k,) and d["masks"].shape == (k, 1, 64, 96)
        if k:
            assert int(d["labels"].min()) >= 1 and int(d["labels"].max()) <= len(CLASSES[c])


@pytest.mark.parametrize("k", [1, -1])
def test_rotation_moves_boxes_with_the_pixels(k):
    h, w = 30, 50
    m = np.zeros((h, w), np.uint8)
    m[5:12, 20:41] = 1  # box x 20..41, y 5..12
    r = np.rot90(m, k)
    ys, xs = np.nonzero(r)
    box = rotate_target(np.array([[20.0, 5, 41, 12]]), w, h, k)[0]
    np.testing.assert_allclose(box, [xs.min(), ys.min(), xs.max() + 1, ys.max() + 1])


def test_dataset_targets_match_records(tiny_root):
    from momaviz.dataset import load_split
    from momaviz.taxonomy import Split

    ds = DetectionDataset(load_split(tiny_root, Split.VAL_S1), CATEGORIES)
    img, t = ds[0]
    assert (
        img.dtype == torch.float32 and img.shape[0] == 3 and float(img.min()) >= 0 and float(img.max()) <= 1
    )
    for c in CATEGORIES:
        n = len(t[c.value]["boxes"])
        assert t[c.value]["masks"].shape == (n, *img.shape[1:]) and t[c.value]["labels"].min() >= 1


def test_flip_moves_boxes_and_masks_with_the_pixels(tiny_root):
    from momaviz.dataset import load_split
    from momaviz.taxonomy import Split

    data = load_split(tiny_root, Split.VAL_S1)
    plain = DetectionDataset(data, CATEGORIES)
    flipped = DetectionDataset(data, CATEGORIES, flip=True)
    seen = 0
    for i in range(len(plain)):
        img, _ = plain[i]
        img_f, t = flipped[i]
        if torch.equal(img_f, img):
            continue
        assert torch.equal(img_f, img.flip(-1))
        seen += 1
        for c in CATEGORIES:
            for box, m in zip(t[c.value]["boxes"], t[c.value]["masks"], strict=True):
                ys, xs = torch.nonzero(m, as_tuple=True)
                if len(xs):
                    got = [float(xs.min()), float(ys.min()), float(xs.max()) + 1, float(ys.max()) + 1]
                    np.testing.assert_allclose(box.numpy(), got, atol=1.01)
    assert seen > 0


def test_zoom_crops_pixels_and_targets_together(tiny_root):
    from momaviz.dataset import load_split
    from momaviz.taxonomy import Split
    from momaviz.train_data import crop_targets, zoom_window

    data = load_split(tiny_root, Split.VAL_S1)
    plain = DetectionDataset(data, CATEGORIES)
    zoomed = DetectionDataset(data, CATEGORIES, zoom=0.5, seed=3)
    smaller = 0
    for i in range(len(plain)):
        img, t0 = plain[i]
        img_z, t = zoomed[i]
        h, w = img_z.shape[1:]
        smaller += (h, w) != tuple(img.shape[1:])
        # the crop is a window of the plain image with the same aspect ratio (within rounding)
        assert abs(w / h - img.shape[2] / img.shape[1]) < 0.1
        found = [
            (y, x)
            for y in range(img.shape[1] - h + 1)
            for x in range(img.shape[2] - w + 1)
            if torch.equal(img[:, y : y + h, x : x + w], img_z)
        ]
        assert found
        for c in CATEGORIES:
            boxes, masks, n0 = t[c.value]["boxes"], t[c.value]["masks"], len(t0[c.value]["boxes"])
            assert masks.shape[1:] == (h, w) and len(boxes) == len(t[c.value]["labels"]) <= n0
            for box, m in zip(boxes, masks, strict=True):
                ys, xs = torch.nonzero(m, as_tuple=True)
                got = [float(xs.min()), float(ys.min()), float(xs.max()) + 1, float(ys.max()) + 1]
                np.testing.assert_allclose(box.numpy(), got, atol=1.01)
    assert smaller > 0
    # an instance outside the window is dropped, one the window cuts keeps the box of what is left
    m = np.zeros((2, 20, 30), np.uint8)
    m[0, 2:6, 2:6] = 1
    m[1, 10:18, 12:28] = 1
    boxes = np.array([[2, 2, 6, 6], [12, 10, 28, 18]], np.float32)
    b, mk, lab = crop_targets(boxes, m, np.array([1, 2]), (10, 8, 25, 18))
    assert lab.tolist() == [2] and b.tolist() == [[2, 2, 15, 10]] and mk.shape == (1, 10, 15)
    x0, y0, x1, y1 = zoom_window(np.random.default_rng(0), 30, 20, 0.5)
    assert 0 <= x0 < x1 <= 30 and 0 <= y0 < y1 <= 20 and x1 - x0 >= 15


def test_color_jitter_changes_pixels_only(tiny_root):
    from momaviz.dataset import load_split
    from momaviz.taxonomy import Split
    from momaviz.train_data import jitter_colors

    data = load_split(tiny_root, Split.VAL_S1)
    img, t0 = DetectionDataset(data, CATEGORIES)[0]
    a, t = DetectionDataset(data, CATEGORIES, color=0.4, seed=1)[0]
    b, _ = DetectionDataset(data, CATEGORIES, color=0.4, seed=1)[0]
    assert torch.equal(a, b) and not torch.equal(a, img)  # seeded, and it does change the image
    assert float(a.min()) >= 0 and float(a.max()) <= 1
    for c in CATEGORIES:
        assert torch.equal(t[c.value]["boxes"], t0[c.value]["boxes"])
    assert torch.allclose(jitter_colors(img, np.ones(3)), img)
    x = torch.full((3, 2, 2), 0.25)
    assert torch.allclose(jitter_colors(x, np.array([2.0, 1.0, 1.0])), torch.full((3, 2, 2), 0.5))


def test_checkpoint_round_trip_and_rejections(tmp_path):
    cfg = ModelConfig(**TINY)
    model = build_model(cfg).eval()
    p = tmp_path / "m.pt"
    save_checkpoint(p, model, cfg, {"epochs": 1, "batch_size": 2, "train_seconds": 3.0})
    ck = load_checkpoint(p)
    assert ck.config == cfg and ck.meta["epochs"] == 1
    again = ck.model()
    x = [torch.rand(3, 64, 80)]
    torch.manual_seed(1)
    with torch.no_grad():
        a = model(x)[0]["objects"]["scores"]
        b = again(x)[0]["objects"]["scores"]
    assert torch.equal(a, b)
    with pytest.raises(CheckpointError, match="expected maskrcnn"):
        load_checkpoint(p, expect=ModelConfig(kind="maskrcnn", category="objects", **TINY))
    # other classes
    data = torch.load(p, weights_only=True)
    data["meta"]["taxonomy"] = {"objects": ["spoon"]}
    torch.save(data, tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="other classes"):
        load_checkpoint(tmp_path / "other.pt")
    # weights of another architecture under a MAD-Net config
    data = torch.load(p, weights_only=True)
    data["config"]["backbone"] = "mobilenet_v3_large"
    torch.save(data, tmp_path / "mixed.pt")
    with pytest.raises(CheckpointError, match="do not fit"):
        load_checkpoint(tmp_path / "mixed.pt").model()

    # a pickle that would run code is refused, not executed
    class Evil:
        def __reduce__(self):
            return (os.system, ("touch " + str(tmp_path / "pwned"),))

    (tmp_path / "evil.pt").write_bytes(pickle.dumps({"format": "momaviz-checkpoint", "x": Evil()}))
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        load_checkpoint(tmp_path / "evil.pt")
    assert not (tmp_path / "pwned").exists()
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    code, _, err = run_cli("predict", tmp_path, "--checkpoint", tmp_path / "junk.pt", "-o", tmp_path / "p")
    assert_one_line_error(code, err, 2, "junk.pt", "not a readable checkpoint")


def test_cli_train_predict_eval_checkpoint(tiny_root, tmp_path):
    ck = tmp_path / "m.pt"
    code, out, err = run_cli(
        "train",
        tiny_root,
        *TINY_TRAIN,
        "--max-iters",
        "3",
        "--optimizer",
        "adamw",
        "--schedule",
        "cosine",
        "--weight-decay",
        "0.05",
        "--zoom",
        "0.3",
        "--color",
        "0.2",
        "-o",
        ck,
    )
    assert code == 0, err
    meta = load_checkpoint(ck).meta
    assert meta["iterations"] == 3 and meta["batch_size"] == 2 and meta["loss_history"]
    assert meta["stopped_by"] == "max_iters"
    opts = meta["options"]
    assert opts["optimizer"] == "adamw" and opts["schedule"] == "cosine" and opts["weight_decay"] == 0.05
    assert opts["zoom"] == 0.3 and opts["color"] == 0.2
    code, _, err = run_cli("train", tiny_root, *TINY_TRAIN, "--zoom", "1.5", "-o", tmp_path / "z.pt")
    assert_one_line_error(code, err, 2, "--zoom", "[0, 1)")
    assert not (tmp_path / "z.pt").exists()
    assert "val_s1_loss" in meta["loss_history"][0]
    code, out, err = run_cli(
        "predict",
        tiny_root,
        "--checkpoint",
        ck,
        "--split",
        "val-s1",
        "--score-threshold",
        "0.0",
        "--workers",
        "0",
        "-o",
        tmp_path / "pred",
    )
    assert code == 0, err
    for c in CATEGORIES:
        assert (tmp_path / "pred" / "val-s1" / f"{c.value}.json").is_file()
    res = tmp_path / "r.json"
    code, out, err = run_cli("eval", tiny_root, "--checkpoint", ck, "--splits", "val-s1", "-o", res)
    assert code == 0, err
    import json

    doc = json.loads(res.read_text())
    assert doc["model"]["kind"] == "madnet" and doc["model"]["training"]["iterations"] == 3
    # the COCO protocol sees the detections under 0.5 as well
    code, _, err = run_cli(
        "eval",
        tiny_root,
        "--checkpoint",
        ck,
        "--splits",
        "val-s1",
        "--protocol",
        "coco",
        "-o",
        tmp_path / "c.json",
    )
    assert code == 0, err
    coco = json.loads((tmp_path / "c.json").read_text())
    for c in CATEGORIES:
        n_thesis = sum(doc["splits"]["val-s1"][c.value]["bbox"]["n_det"].values())
        n_coco = sum(coco["splits"]["val-s1"][c.value]["bbox"]["n_det"].values())
        assert n_coco > n_thesis
    assert set(doc["splits"]["val-s1"]) >= {c.value for c in CATEGORIES}
    # resume continues the iteration count
    code, _, err = run_cli("train", tiny_root, *TINY_TRAIN, "--max-iters", "5", "--resume", "-o", ck)
    assert_one_line_error(code, err, 2, "m.pt", "--optimizer adamw")
    code, _, err = run_cli(
        "train", tiny_root, *TINY_TRAIN, "--max-iters", "5", "--optimizer", "adamw", "--resume", "-o", ck
    )
    assert code == 0, err
    assert load_checkpoint(ck).meta["iterations"] == 5


def test_train_says_when_the_epoch_budget_ends_a_timed_run(tiny_root, tmp_path):
    args = ("train", tiny_root, *TINY_TRAIN, "--epochs", "1", "--batch-size", "8", "--minutes", "30")
    code, out, err = run_cli(*args, "-o", tmp_path / "e.pt")
    assert code == 0, err
    assert "--epochs 1 ended the run before --minutes 30" in err
    meta = load_checkpoint(tmp_path / "e.pt").meta
    assert meta["epochs"] == 1 and meta["stopped_by"] == "epochs"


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
    from momaviz.train import TrainOptions, train

    meta = train(
        root, ModelConfig(**TINY), TrainOptions(max_iters=2, workers=0, val_loss=False), f"{out_dir}/ddp.pt"
    )
    with open(f"{out_dir}/rank{rank}.txt", "w") as f:
        f.write(meta["weights_sha256"])


def test_ddp_two_cpu_ranks_agree_on_weights(tiny_root, tmp_path):
    import random

    import torch.multiprocessing as tmp

    port = random.randint(29500, 29900)
    tmp.spawn(_ddp_worker, args=(str(tiny_root), str(tmp_path), port), nprocs=2, join=True)
    a, b = (tmp_path / "rank0.txt").read_text(), (tmp_path / "rank1.txt").read_text()
    assert a == b and len(a) == 64
    meta = load_checkpoint(tmp_path / "ddp.pt").meta
    assert meta["world_size"] == 2 and meta["batch_size"] == 4


def test_multilabel_task_head_trains_and_gives_two_classes_for_one_proposal():
    from torchvision.models.detection.roi_heads import RoIHeads

    from momaviz.models.multilabel import MultiLabelRoIHeads

    torch.manual_seed(0)
    model = build_model(ModelConfig(task_head="multilabel", **TINY))
    assert isinstance(model.heads["task_regions"], MultiLabelRoIHeads)
    assert not isinstance(model.heads["objects"], MultiLabelRoIHeads)
    t = _targets(64, 96)
    box, mask = t["task_regions"]["boxes"], t["task_regions"]["masks"]
    t["task_regions"] = {
        "boxes": box.repeat(2, 1),
        "labels": torch.tensor([1, 3]),
        "masks": mask.repeat(2, 1, 1),
    }  # carry + use twins
    model.train()
    losses = model([torch.rand(3, 64, 96)], [t])
    assert torch.isfinite(sum(losses.values()))
    sum(losses.values()).backward()
    head = model.heads["task_regions"]
    head.score_thresh = 0.5
    proposal = [torch.tensor([[10.0, 10.0, 50.0, 40.0]])]
    logits = torch.tensor([[-4.0, 3.0, -4.0, 3.0]])  # background, carry, handover, use
    boxes, scores, labels = head.postprocess_detections(logits, torch.zeros(1, 16), proposal, [(64, 96)])
    assert sorted(labels[0].tolist()) == [1, 3] and bool((scores[0] >= 0.5).all())
    b2, s2, l2 = RoIHeads.postprocess_detections(head, logits, torch.zeros(1, 16), proposal, [(64, 96)])
    assert len(l2[0]) < 2  # softmax: the two classes share one proposal's probability mass


def test_weights_from_a_mask_rcnn_state_dict_map_into_madnet(tmp_path):
    from momaviz.models.weights import load_pretrained

    torch.manual_seed(3)
    donor = build_model(ModelConfig(kind="maskrcnn", category="objects", **TINY))
    p = tmp_path / "coco.pth"
    torch.save(donor.state_dict(), p)  # a plain torchvision-style state dict
    cfg = ModelConfig(**TINY)
    torch.manual_seed(4)
    mad = build_model(cfg)
    n = load_pretrained(mad, cfg, p)
    sd, dsd = mad.state_dict(), donor.state_dict()
    assert n > 0
    k = "backbone.body.conv1.weight"
    assert torch.equal(sd[k], dsd[k])
    for c in CATEGORIES:  # class-agnostic head layers go to every head
        assert torch.equal(sd[f"heads.{c.value}.box_head.fc6.weight"], dsd["roi_heads.box_head.fc6.weight"])
        assert torch.equal(sd[f"heads.{c.value}.mask_head.0.0.weight"], dsd["roi_heads.mask_head.0.0.weight"])
    # class-specific predictors are not copied, even where the shapes would fit (objects: 5 classes both)
    key = "box_predictor.cls_score.weight"
    assert not torch.equal(sd[f"heads.objects.{key}"], dsd[f"roi_heads.{key}"])
    with pytest.raises(CheckpointError, match="not found"):
        load_pretrained(mad, cfg, tmp_path / "none.pth")
    other = ModelConfig(backbone="mobilenet_v3_large", min_size=64, max_size=128)
    with pytest.raises(CheckpointError, match="shape"):
        load_pretrained(build_model(other), other, p)


def _roi_inputs(seed: int, n_gt: int = 3):
    """FPN-shaped features for two 64x64 images, random proposals and targets (tiny light profile)."""
    g = torch.Generator().manual_seed(seed)
    feats = {str(i): torch.rand(2, 64, 64 >> (i + 2), 64 >> (i + 2), generator=g) for i in range(4)}
    props, targets = [], []
    for _ in range(2):
        xy = torch.rand(80, 2, generator=g) * 40
        props.append(torch.cat([xy, xy + 4 + torch.rand(80, 2, generator=g) * 20], 1))
        gxy = torch.rand(n_gt, 2, generator=g) * 30
        boxes = torch.cat([gxy, gxy + 10 + torch.rand(n_gt, 2, generator=g) * 20], 1)
        masks = torch.zeros(n_gt, 64, 64, dtype=torch.uint8)
        for j, (x0, y0, x1, y1) in enumerate(boxes.round().int().tolist()):
            masks[j, y0:y1, x0:x1] = 1
        labels = torch.randint(1, 4, (n_gt,), generator=g)
        targets.append({"boxes": boxes, "labels": labels, "masks": masks})
    return feats, props, [(64, 64), (64, 64)], targets


def test_shared_roi_sample_with_one_head_gives_torchvision_losses():
    from momaviz.models.parts import make_roi_heads
    from momaviz.models.shared_rois import shared_losses

    torch.manual_seed(0)
    head = make_roi_heads(ModelConfig(**TINY), 4).train()
    feats, props, shapes, targets = _roi_inputs(1)
    torch.manual_seed(5)
    _, ref = head(feats, [p.clone() for p in props], shapes, targets)  # torchvision's own sampling
    torch.manual_seed(5)
    got = shared_losses({"h": head}, feats, props, shapes, {"h": targets})
    assert set(got) == {f"h_{k}" for k in ref}
    for k, v in ref.items():
        torch.testing.assert_close(got[f"h_{k}"], v, rtol=1e-5, atol=1e-6)


def test_shared_roi_sample_respects_each_heads_quota_and_background():
    from torchvision.ops import box_iou

    from momaviz.models.parts import make_roi_heads
    from momaviz.models.shared_rois import sample_shared

    cfg = ModelConfig(**TINY)
    heads = {c.value: make_roi_heads(cfg, len(CLASSES[c]) + 1) for c in CATEGORIES}
    per = {}
    for j, c in enumerate(CATEGORIES):
        _, props, _, per[c.value] = _roi_inputs(10 + j, n_gt=2 + j)
    _, props, _, _ = _roi_inputs(1)
    torch.manual_seed(0)
    s = sample_shared(heads, props, per)
    quota = int(cfg.arch["roi_batch"] * cfg.arch["positive_fraction"])
    for i, p in enumerate(s.proposals):
        k = s.n_pos[i]
        assert len(p) >= cfg.arch["roi_batch"] - quota
        for n in heads:
            own = s.own[n][i]
            assert len(own) <= quota and bool((own < k).all())
            assert bool((s.labels[n][i][own] > 0).all())
            iou = box_iou(p, per[n][i]["boxes"]).max(1).values
            assert bool(((iou >= 0.5) == (s.labels[n][i] > 0)).all())
        # everything after the union of positives is background for all three heads
        assert all(bool((s.labels[n][i][k:] == 0).all()) for n in heads)


def test_mask_rois_caps_the_rows_that_train_each_mask(monkeypatch):
    from torchvision.ops import MultiScaleRoIAlign

    from momaviz.models.parts import make_roi_heads
    from momaviz.models.shared_rois import sample_shared, shared_losses

    cfg = ModelConfig(**TINY)
    heads = {c.value: make_roi_heads(cfg, len(CLASSES[c]) + 1).train() for c in CATEGORIES}
    feats, props, shapes, _ = _roi_inputs(1)
    per = {c.value: _roi_inputs(10 + j, n_gt=3 + j)[3] for j, c in enumerate(CATEGORIES)}
    torch.manual_seed(0)
    full = sample_shared(heads, props, per)
    torch.manual_seed(0)
    capped = sample_shared(heads, props, per, mask_rois=2)
    assert any(len(full.own[n][i]) > 2 for n in heads for i in range(2))
    for n in heads:
        for i in range(2):  # the same draw, cut to the first two positives
            assert torch.equal(capped.own[n][i], full.own[n][i][:2])
            assert torch.equal(capped.labels[n][i], full.labels[n][i])
    pooled = []
    forward = MultiScaleRoIAlign.forward
    monkeypatch.setattr(
        MultiScaleRoIAlign,
        "forward",
        lambda self, x, boxes, *a: pooled.append(sum(len(b) for b in boxes)) or forward(self, x, boxes, *a),
    )
    torch.manual_seed(0)
    losses = shared_losses(heads, feats, props, shapes, per, mask_rois=2)
    # box features for the whole sample, mask features for at most 2 rows per head and image
    assert pooled[0] == sum(len(p) for p in capped.proposals) and pooled[1] <= 2 * 3 * 2
    assert all(torch.isfinite(v) for v in losses.values())


@pytest.mark.parametrize(("sampling", "pools"), [("shared", 2), ("per_head", 6)])
def test_madnet_training_pools_rois_once_with_a_shared_sample(monkeypatch, sampling, pools):
    from torchvision.ops import MultiScaleRoIAlign

    calls = []
    forward = MultiScaleRoIAlign.forward
    monkeypatch.setattr(
        MultiScaleRoIAlign, "forward", lambda self, *a, **k: calls.append(1) or forward(self, *a, **k)
    )
    torch.manual_seed(0)
    model = build_model(ModelConfig(**TINY, roi_sampling=sampling)).train()
    losses = model([torch.rand(3, 64, 96)], [_targets(64, 96)])
    assert len(calls) == pools and len(losses) == 2 + 9
    sum(losses.values()).backward()


def test_learning_rate_warms_up_then_follows_the_schedule():
    from momaviz.train import TrainOptions, learning_rate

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
