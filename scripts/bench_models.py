"""Benchmark: MAD-Net vs three single-category Mask R-CNNs (issue: train <= 0.50x, inference <= 0.45x).

On the same images (a synthesized Val-S1 split at 960x540, resized by the models to 512 px), with the
resnet50 backbone (torchvision's standard Mask R-CNN sizes), measures the median time of:
  - one MAD-Net training step (forward + backward + SGD, batch 2; its default shared ROI sample, and
    torchvision's per-head sampling for comparison) vs the sum of one step of each of the three
    per-category Mask R-CNNs on the same batch;
  - one MAD-Net inference (batch 2) vs the three Mask R-CNN inferences, at two loads: torchvision's
    cap of 100 detections per image and category (the worst case), and as many detections as the
    batch has ground-truth instances (what a trained model keeps at score >= 0.5); the score
    threshold is set to 0 so that every head returns exactly that many.
Then prints end-to-end `eval --checkpoint` speed (predict + evaluate, images/s) for the light
backbone. Pass --device cuda on a GPU machine (and --size 800 for the thesis's resolution).

usage: python scripts/bench_models.py [--steps 3] [--device cpu] [--size 512]
       [--light-checkpoint CKPT --light-root ROOT]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import torch

from momaviz.data.dataset import load_split
from momaviz.data.taxonomy import CATEGORIES, Split
from momaviz.inference.predict import load_checkpoints, predict_splits
from momaviz.models.build import build_model
from momaviz.models.checkpoint import save_checkpoint
from momaviz.models.config import ModelConfig
from momaviz.scoring.evaluate import EvalRequest, evaluate
from momaviz.synth.generate import Preset, SynthConfig, synthesize
from momaviz.training.meta import TrainingMeta
from momaviz.training.samples import DetectionDataset, collate


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def interleaved(fns: dict[str, Callable[[], None]], steps: int, device: str) -> dict[str, list[float]]:
    """Seconds of each function per round, the functions taking turns (A B C A B C ...) after one
    warm-up each, so that drift in the machine's speed hits all of them alike."""
    for fn in fns.values():
        fn()
    ts: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(steps):
        for k, fn in fns.items():
            _sync(device)
            t0 = time.perf_counter()
            fn()
            _sync(device)
            ts[k].append(time.perf_counter() - t0)
    return ts


def ratio(ts: dict[str, list[float]], a: str, b: str) -> str:
    """Median times of ``a`` and ``b`` and the median of their per-round ratios."""
    r = statistics.median(x / y for x, y in zip(ts[a], ts[b], strict=True))
    return f"{statistics.median(ts[a]):.2f} s vs {statistics.median(ts[b]):.2f} s, ratio {r:.2f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--backbone", default="resnet50")
    ap.add_argument("--light-checkpoint", type=Path, help="a trained light MAD-Net for the eval figure")
    ap.add_argument("--light-root", type=Path, help="the dataset it was trained on (Val-S1 is used)")
    a = ap.parse_args()
    torch.manual_seed(0)
    with tempfile.TemporaryDirectory() as d:
        root = Path(d) / "ds"
        synthesize(
            root,
            SynthConfig(
                preset=Preset.FULL, resolution=0.5, size=(960, 540), scale=0.004, splits=(Split.VAL_S1,)
            ),
        )
        ds = DetectionDataset(load_split(root, Split.VAL_S1), CATEGORIES)
        images, targets = collate([ds[0], ds[1]])
        images = [im.to(a.device) for im in images]
        targets = [{c: {k: v.to(a.device) for k, v in t.items()} for c, t in tg.items()} for tg in targets]
        size = dict(min_size=a.size, max_size=int(a.size * 16 / 9))
        mad = build_model(ModelConfig(kind="madnet", backbone=a.backbone, **size)).to(a.device)
        mrc = {
            c: build_model(ModelConfig(kind="maskrcnn", category=c, backbone=a.backbone, **size)).to(a.device)
            for c in CATEGORIES
        }

        def step(model, tg):  # noqa: ANN001, ANN202
            opt = torch.optim.SGD(model.parameters(), lr=1e-4)

            def run() -> None:
                model.train()
                loss = sum(model(images, tg).values())
                opt.zero_grad()
                loss.backward()
                opt.step()

            return run

        def infer(model, caps=None):  # noqa: ANN001, ANN202
            heads = model.heads if hasattr(model, "heads") else {None: model.roi_heads}

            def run() -> None:
                model.eval()
                for name, h in heads.items():  # exactly this many detections per image and head
                    h.score_thresh = 0.0
                    h.detections_per_img = 100 if caps is None else caps[name]
                with torch.inference_mode():
                    model(images)

            return run

        # operating point: as many detections per image as the batch has ground-truth instances per
        # category (what a trained model keeps at the thesis's score >= 0.5); the worst case is
        # torchvision's cap of 100 per image.
        gt = {
            c.value: max(1, round(sum(len(t[c.value]["boxes"]) for t in targets) / len(targets)))
            for c in CATEGORIES
        }

        per_head = build_model(
            ModelConfig(kind="madnet", backbone=a.backbone, roi_sampling="per_head", **size)
        ).to(a.device)
        three_steps = [step(m, [t[c.value] for t in targets]) for c, m in mrc.items()]
        train_ts = interleaved(
            {
                "madnet": step(mad, targets),  # shared ROI sample (the default)
                "per_head": step(per_head, targets),
                "three": lambda: [f() for f in three_steps],
            },
            a.steps,
            a.device,
        )
        # inference on freshly built models: after the training steps above each model's RPN keeps a
        # different number of proposals, which would make the load differ between the two sides
        torch.manual_seed(0)
        mad = build_model(ModelConfig(kind="madnet", backbone=a.backbone, **size)).to(a.device)
        mrc = {
            c: build_model(ModelConfig(kind="maskrcnn", category=c, backbone=a.backbone, **size)).to(a.device)
            for c in CATEGORIES
        }
        loads = {"worst": None, "gt": gt}
        infer_fns: dict[str, Callable[[], None]] = {}
        for load, caps in loads.items():
            three_infer = [infer(m, None if caps is None else {None: caps[c.value]}) for c, m in mrc.items()]
            infer_fns[f"madnet_{load}"] = infer(mad, caps)
            infer_fns[f"three_{load}"] = lambda fs=three_infer: [f() for f in fs]
        infer_ts = interleaved(infer_fns, a.steps, a.device)
        print(f"backbone {a.backbone}, {a.size} px, batch 2, device {a.device}, {a.steps} interleaved rounds")
        print(
            f"train step: MAD-Net vs three Mask R-CNNs: {ratio(train_ts, 'madnet', 'three')} (target <= 0.50)"
        )
        print(
            "train step, MAD-Net with per-head ROI sampling (torchvision's) vs three Mask R-CNNs: "
            + ratio(train_ts, "per_head", "three")
        )
        print(
            "inference, 100 detections per image per category (the worst case): "
            + ratio(infer_ts, "madnet_worst", "three_worst")
            + " (target <= 0.45)"
        )
        print(
            f"inference, detections per image = ground-truth instances per image {gt}: "
            + ratio(infer_ts, "madnet_gt", "three_gt")
            + " (target <= 0.45)"
        )
        i_mad = statistics.median(infer_ts["madnet_worst"])
        print(f"MAD-Net inference: {2 / i_mad:.2f} images/s at the worst case (forward only, batch 2)")
        # end-to-end eval --checkpoint for the light backbone (predict + evaluate, one split)
        if a.light_checkpoint:
            ck, eroot = a.light_checkpoint, a.light_root or root
        else:  # random weights: few detections pass score 0.5, so little mask pasting and encoding
            light = ModelConfig(kind="madnet", backbone="mobilenet_v3_large", min_size=180, max_size=320)
            ck, eroot = Path(d) / "light.pt", root
            save_checkpoint(ck, build_model(light), light, TrainingMeta(epochs=0, batch_size=4))
        n = len(load_split(eroot, Split.VAL_S1).images)
        t0 = time.perf_counter()
        preds, block = predict_splits(
            [load_split(eroot, Split.VAL_S1)], load_checkpoints([ck]), device=a.device, workers=0
        )
        evaluate(EvalRequest(eroot, "light", splits=(Split.VAL_S1,), model=block), preds)
        dt = time.perf_counter() - t0
        ndet = sum(len(v) for v in preds.entries.values())
        print(
            f"eval --checkpoint, light backbone ({'trained ' + str(ck) if a.light_checkpoint else 'random weights'}): "
            f"{n / dt:.1f} images/s over {n} Val-S1 images of {eroot}, {ndet} detections kept"
        )


if __name__ == "__main__":
    main()
