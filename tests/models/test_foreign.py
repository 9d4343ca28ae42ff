"""torchvision Mask R-CNN checkpoints that momaviz did not write, through ``predict`` / ``eval``.

The reference is torchvision's own model with the same weights on the same images (random weights,
score threshold 0 so that every image has detections), not momaviz's loader.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from pycocotools import mask as mask_utils
from torchvision.models.detection import fasterrcnn_resnet50_fpn, mask_rcnn

from momaviz.data.dataset import load_split
from momaviz.data.taxonomy import Split
from tests.conftest import assert_one_line_error, run_cli

SIZE = ["--min-size", "96", "--max-size", "128"]  # small inputs: resnet50 on CPU in well under a second


def _torchvision(builder: str, num_classes: int, seed: int = 0) -> torch.nn.Module:
    torch.manual_seed(seed)
    return getattr(mask_rcnn, builder)(
        weights=None, weights_backbone=None, num_classes=num_classes, min_size=96, max_size=128
    ).eval()


@pytest.fixture(scope="module")
def saved(tmp_path_factory) -> dict[str, tuple[Path, torch.nn.Module]]:
    """Bare state dicts as a user saves them: ``torch.save(model.state_dict(), path)``."""
    d = tmp_path_factory.mktemp("tv")
    out = {}
    for name, builder, n in (
        ("v1_objects", "maskrcnn_resnet50_fpn", 5),
        ("v2_objects", "maskrcnn_resnet50_fpn_v2", 5),
        ("v1_grasp", "maskrcnn_resnet50_fpn", 8),
        ("v1_task", "maskrcnn_resnet50_fpn", 4),
    ):
        m = _torchvision(builder, n)
        torch.save(m.state_dict(), d / f"{name}.pth")
        out[name] = (d / f"{name}.pth", m)
    return out


def _reference(model: torch.nn.Module, root: Path, split: Split) -> dict[int, dict[str, torch.Tensor]]:
    model.roi_heads.score_thresh = 0.0
    data = load_split(root, split)
    out = {}
    with torch.inference_mode():
        for rec in data.images:
            img = cv2.cvtColor(cv2.imread(str(data.image_path(rec))), cv2.COLOR_BGR2RGB)
            x = torch.from_numpy(img).permute(2, 0, 1).float().div(255)
            out[rec.id] = model([x])[0]
    return out


@pytest.mark.parametrize("name", ["v1_objects", "v2_objects"])
def test_a_torchvision_state_dict_predicts_what_torchvision_does(saved, tiny_root, tmp_path, name):
    path, model = saved[name]
    code, out, err = run_cli(
        "predict", tiny_root, "--checkpoint", path, "--split", "val-s1", "--score-threshold", "0",
        "--batch-size", "1", *SIZE, "-o", tmp_path / "pred",
    )  # fmt: skip
    assert code == 0, err
    got = json.loads((tmp_path / "pred" / "val-s1" / "objects.json").read_text())
    assert not (tmp_path / "pred" / "val-s1" / "grasp_types.json").exists()
    ref = _reference(model, tiny_root, Split.VAL_S1)
    assert sum(len(r["boxes"]) for r in ref.values()) > 0
    for iid, r in ref.items():
        mine = [e for e in got if e["image_id"] == iid]
        assert len(mine) == len(r["boxes"]) > 0
        boxes = r["boxes"].numpy()
        xywh = np.c_[boxes[:, :2], boxes[:, 2:] - boxes[:, :2]]
        np.testing.assert_allclose([e["bbox"] for e in mine], xywh, atol=0.006)
        np.testing.assert_allclose([e["score"] for e in mine], r["scores"].numpy(), atol=1e-6)
        assert [e["category_id"] for e in mine] == r["labels"].tolist()
        masks = mask_utils.decode([e["segmentation"] for e in mine]).transpose(2, 0, 1)
        assert np.array_equal(masks, (r["masks"][:, 0] >= 0.5).numpy())


def test_a_wrapped_ddp_checkpoint_of_a_fine_tuned_model_evaluates(saved, tiny_root, tmp_path):
    """Under ``model`` with optimizer state and an epoch beside it, ``module.`` prefixes and no batch
    counters (FrozenBatchNorm2d): what a fine-tuning script with DDP saves."""
    path, model = saved["v1_grasp"]
    sd = {
        f"module.{k}": v
        for k, v in torch.load(path, weights_only=True).items()
        if "num_batches_tracked" not in k
    }
    torch.save({"model": sd, "optimizer": {"state": {}, "param_groups": []}, "epoch": 7}, tmp_path / "ft.pth")
    code, out, err = run_cli(
        "eval", tiny_root, "--checkpoint", tmp_path / "ft.pth", "--split", "val-s1", *SIZE,
        "-o", tmp_path / "r.json",
    )  # fmt: skip
    assert code == 0, err
    doc = json.loads((tmp_path / "r.json").read_text())
    assert list(doc["splits"]["val-s1"]) == ["images", "grasp_types"]
    assert doc["model"]["training"] == {
        "source": "torchvision", "builder": "maskrcnn_resnet50_fpn", "state_dict_key": "model",
        "saved_beside": {"epoch": 7},
    }  # fmt: skip
    assert doc["model"]["config"]["builder"] == "maskrcnn_resnet50_fpn"
    assert doc["model"]["config"]["min_size"] == 96
    # the predictions made are kept beside the results, and score the same from there
    kept = tmp_path / "r.predictions"
    assert (kept / "val-s1" / "grasp_types.json").is_file()
    assert f"predictions kept in {kept}" in out
    code, _, err = run_cli(
        "eval", tiny_root, "--predictions", kept, "--split", "val-s1", "-o", tmp_path / "r2.json"
    )
    assert code == 0, err
    again = json.loads((tmp_path / "r2.json").read_text())
    assert again["splits"] == doc["splits"]


def test_three_checkpoints_one_per_category_make_one_results_file(saved, tiny_root, tmp_path):
    ckpts = [saved[n][0] for n in ("v1_task", "v1_objects", "v1_grasp")]
    args = [a for p in ckpts for a in ("--checkpoint", p)]
    code, out, err = run_cli(
        "eval",
        tiny_root,
        *args,
        "--split",
        "val-s1",
        *SIZE,
        "--name",
        "Mask R-CNN (tv)",
        "-o",
        tmp_path / "r.json",
    )
    assert code == 0, err
    doc = json.loads((tmp_path / "r.json").read_text())
    assert list(doc["splits"]["val-s1"]) == ["images", "objects", "grasp_types", "task_regions"]
    assert doc["model"]["kind"] == "maskrcnn"
    assert doc["model"]["categories"] == ["objects", "grasp_types", "task_regions"]
    assert [p["checkpoint"] for p in doc["model"]["parts"]] == [str(p) for p in ckpts]
    assert [p["categories"] for p in doc["model"]["parts"]] == [
        ["task_regions"],
        ["objects"],
        ["grasp_types"],
    ]
    code, tables, err = run_cli("tables", tmp_path / "r.json")
    assert code == 0, err
    assert tables.count("Mask R-CNN (tv)") >= 9  # a row in each of Tables 4.1-4.9


def _save(tmp_path: Path, obj: object, name: str = "x.pth") -> Path:
    torch.save(obj, tmp_path / name)
    return tmp_path / name


def test_a_checkpoint_for_other_classes_is_one_line(tiny_root, tmp_path):
    p = _save(tmp_path, _torchvision("maskrcnn_resnet50_fpn", 91).state_dict())
    code, _, err = run_cli("predict", tiny_root, "--checkpoint", p, "-o", tmp_path / "pred")
    assert_one_line_error(
        code, err, 2, str(p), "91 classes", "5 (objects), 8 (grasp_types), 4 (task_regions)"
    )
    assert not (tmp_path / "pred").exists()


def test_a_category_that_does_not_fit_the_class_count_is_one_line(saved, tiny_root, tmp_path):
    p = saved["v1_objects"][0]
    code, _, err = run_cli(
        "eval", tiny_root, "--checkpoint", p, "--category", "grasp_types", "-o", tmp_path / "r.json"
    )
    assert_one_line_error(code, err, 2, "has 5 classes", "grasp_types needs 8")
    assert not (tmp_path / "r.json").exists()


def test_a_faster_rcnn_is_refused(tiny_root, tmp_path):
    torch.manual_seed(0)
    m = fasterrcnn_resnet50_fpn(weights=None, weights_backbone=None, num_classes=5)
    p = _save(tmp_path, {"state_dict": m.state_dict()})
    code, _, err = run_cli("eval", tiny_root, "--checkpoint", p, "-o", tmp_path / "r.json")
    assert_one_line_error(code, err, 2, "Faster R-CNN", "mask_fcn_logits")


def test_weights_of_the_wrong_shape_name_the_tensor(saved, tiny_root, tmp_path):
    sd = torch.load(saved["v1_objects"][0], weights_only=True)
    sd["backbone.fpn.layer_blocks.0.0.weight"] = torch.zeros(128, 256, 3, 3)
    p = _save(tmp_path, sd)
    code, _, err = run_cli("eval", tiny_root, "--checkpoint", p, *SIZE, "-o", tmp_path / "r.json")
    assert_one_line_error(
        code, err, 2, "backbone.fpn.layer_blocks.0.0.weight", "(128, 256, 3, 3)", "(256, 256, 3, 3)"
    )
    assert not (tmp_path / "r.json").exists()


@pytest.mark.parametrize(
    "obj, needle",
    [
        ({"epoch": 3, "lr": 0.1}, "found keys epoch, lr"),
        ({"backbone.body.conv1.weight": torch.zeros(1)}, "no roi_heads.box_predictor.cls_score.weight"),
        ([1, 2, 3], "a list"),
    ],
)
def test_what_is_no_model_at_all_is_one_line(tiny_root, tmp_path, obj, needle):
    p = _save(tmp_path, obj)
    code, _, err = run_cli("predict", tiny_root, "--checkpoint", p, "-o", tmp_path / "pred")
    assert_one_line_error(code, err, 2, "not a momaviz checkpoint", needle)


def test_two_checkpoints_for_one_category_are_refused(saved, tiny_root, tmp_path):
    p, q = saved["v1_objects"][0], saved["v2_objects"][0]
    code, _, err = run_cli("eval", tiny_root, "--checkpoint", p, "--checkpoint", q, "-o", tmp_path / "r.json")
    assert_one_line_error(code, err, 2, str(q), f"objects is predicted by {p} already")


def test_a_momaviz_checkpoint_and_a_category_it_lacks(trained, saved, tiny_root, tmp_path):
    code, _, err = run_cli(
        "eval",
        tiny_root,
        "--checkpoint",
        trained,
        "--checkpoint",
        saved["v1_objects"][0],
        "-o",
        tmp_path / "r.json",
    )
    assert_one_line_error(code, err, 2, "objects is predicted by", "already")
