"""Benchmark: MAD-Net vs three single-category Mask R-CNNs (issue: train <= 0.50x, inference <= 0.45x).

On the same images (a synthesized Val-S1 split at 960x540, resized by the models to 512 px), with the
resnet50 backbone (torchvision's standard Mask R-CNN sizes), measures the median time of:
  - one MAD-Net training step (forward + backward + SGD, batch 2; its default shared ROI sample, and
    torchvision's per-head sampling for comparison) vs the sum of one step of each of the three
    per-category Mask R-CNNs on the same batch;
  - one MAD-Net inference (batch 2) vs the three Mask R-CNN inferences, at two loads: torchvision's
    cap of 100 detections per image and category (random weights fill it: the worst case), and as
    many detections as the batch has ground-truth instances (a trained model at score >= 0.5).
Then prints end-to-end `eval --checkpoint` speed (predict + evaluate, images/s) for the light
backbone. Pass --device cuda on a GPU machine (and --size 800 for the thesis's resolution).

usage: python scripts/bench_models.py [--steps 3] [--device cpu] [--size 512]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import torch

from momaviz.dataset import load_split
from momaviz.evaluate import EvalRequest, evaluate
from momaviz.models import ModelConfig, build_model, save_checkpoint
from momaviz.predict import predict_splits
from momaviz.synth.generate import Preset, SynthConfig, synthesize
from momaviz.taxonomy import CATEGORIES, Split
from momaviz.train import DetectionDataset, collate


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def timed(fn, steps: int, device: str) -> float:  # noqa: ANN001
    fn()  # warm-up
    ts = []
    for _ in range(steps):
        _sync(device)
        t0 = time.perf_counter()
        fn()
        _sync(device)
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--size", type=int, default=512)
    ap.add_argument("--backbone", default="resnet50")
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
                for name, h in heads.items():
                    h.detections_per_img = 100 if caps is None else caps[name]
                with torch.inference_mode():
                    model(images)

            return run

        # operating point: as many detections per image as the batch has ground-truth instances per
        # category (what a trained model keeps at the thesis's score >= 0.5); random weights otherwise
        # fill every head to torchvision's cap of 100 per image (the worst case).
        gt = {
            c.value: max(1, round(sum(len(t[c.value]["boxes"]) for t in targets) / len(targets)))
            for c in CATEGORIES
        }

        t_mad = timed(step(mad, targets), a.steps, a.device)  # shared ROI sample (the default)
        per_head = build_model(
            ModelConfig(kind="madnet", backbone=a.backbone, roi_sampling="per_head", **size)
        )
        t_mad_ph = timed(step(per_head.to(a.device), targets), a.steps, a.device)
        t_three = sum(
            timed(step(m, [t[c.value] for t in targets]), a.steps, a.device) for c, m in mrc.items()
        )
        i_mad = timed(infer(mad), a.steps, a.device)
        i_three = sum(timed(infer(m), a.steps, a.device) for m in mrc.values())
        o_mad = timed(infer(mad, gt), a.steps, a.device)
        o_three = sum(timed(infer(m, {None: gt[c.value]}), a.steps, a.device) for c, m in mrc.items())
        print(f"backbone {a.backbone}, {a.size} px, batch 2, device {a.device}")
        print(
            f"train step: MAD-Net {t_mad:.2f} s, three Mask R-CNNs {t_three:.2f} s, ratio {t_mad / t_three:.2f} (target <= 0.50)"
        )
        print(
            f"train step, MAD-Net with per-head ROI sampling (torchvision's): {t_mad_ph:.2f} s, ratio {t_mad_ph / t_three:.2f}"
        )
        print(
            f"inference, 100 detections per image per category (random weights, worst case): MAD-Net {i_mad:.2f} s, "
            f"three Mask R-CNNs {i_three:.2f} s, ratio {i_mad / i_three:.2f} (target <= 0.45)"
        )
        print(
            f"inference, detections per image = ground-truth instances per image {gt}: MAD-Net {o_mad:.2f} s, "
            f"three Mask R-CNNs {o_three:.2f} s, ratio {o_mad / o_three:.2f} (target <= 0.45)"
        )
        print(f"MAD-Net inference: {2 / i_mad:.1f} images/s (forward only, batch 2)")
        # end-to-end eval --checkpoint for the light backbone (predict + evaluate, one split)
        light = ModelConfig(kind="madnet", backbone="mobilenet_v3_large", min_size=180, max_size=320)
        ck = Path(d) / "light.pt"
        save_checkpoint(ck, build_model(light), light, {"epochs": 0, "batch_size": 4})
        n = len(load_split(root, Split.VAL_S1).images)
        t0 = time.perf_counter()
        preds, block = predict_splits(root, ck, (Split.VAL_S1,), device=a.device, workers=0)
        evaluate(EvalRequest(root, "light", splits=(Split.VAL_S1,), model=block), preds)
        dt = time.perf_counter() - t0
        print(
            f"eval --checkpoint, light backbone (mobilenet_v3_large, 320 px): {n / dt:.1f} images/s over {n} images"
        )


if __name__ == "__main__":
    main()
