"""The GPU figures (issue: measure on a CUDA machine what the CPU cannot): R50 MAD-Net vs the three
per-category Mask R-CNNs at the thesis's 800-1344 px input.

Runs from the source tree on whatever Python, torch and torchvision the machine has: it imports only
`momaviz.models` (no rerun, no dataset code, no files read) and makes its own batch, two 1920x1080
images with ten boxes and masks per category (fixed seed). Measures, after warm-up, interleaved
rounds (medians; ratios are medians of per-round ratios):
  - one training step (forward, backward, SGD) of MAD-Net (shared ROI sample and per-head) vs the
    three Mask R-CNNs on the same batch, and peak memory (reserved and allocated) of each;
  - inference images/s of MAD-Net vs the three, at torchvision's 100 detections per image and head;
  - then, when the rest of momaviz's dependencies are there (numpy, cv2, pycocotools, hotcoco,
    msgspec), `momaviz eval --checkpoint` on a small synthesized split through the real pipeline:
    its images/s as the results file's timing block records it.
Stops itself before --budget seconds (default 420: under the 8 minutes the issue allows).

usage: python scripts/gpu_check.py [--rounds 5] [--budget 420] [--device cuda]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from momaviz.data.taxonomy import CATEGORIES, CLASSES  # noqa: E402
from momaviz.models.build import build_model  # noqa: E402
from momaviz.models.config import ModelConfig  # noqa: E402

T0 = time.perf_counter()
SMOKE = False


def batch(device: str, n: int = 2, h: int = 1080, w: int = 1920) -> tuple[list, list]:
    g = torch.Generator().manual_seed(0)
    images = [torch.rand(3, h, w, generator=g).to(device) for _ in range(n)]
    targets = []
    for _ in range(n):
        t = {}
        for c in CATEGORIES:
            xy = torch.rand(10, 2, generator=g) * torch.tensor([w * 0.8, h * 0.8])
            wh = w * 0.02 + torch.rand(10, 2, generator=g) * w * 0.08
            boxes = torch.cat([xy, xy + wh], 1)
            masks = torch.zeros(10, h, w, dtype=torch.uint8)
            for k, (x0, y0, x1, y1) in enumerate(boxes.round().int().tolist()):
                masks[k, y0:y1, x0:x1] = 1
            labels = torch.randint(1, len(CLASSES[c]) + 1, (10,), generator=g)
            t[c.value] = {"boxes": boxes.to(device), "labels": labels.to(device), "masks": masks.to(device)}
        targets.append(t)
    return images, targets


def sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def timed(fn, device: str) -> float:  # noqa: ANN001
    sync(device)
    t = time.perf_counter()
    fn()
    sync(device)
    return time.perf_counter() - t


def peak(fn, device: str) -> tuple[int | None, int | None]:  # noqa: ANN001
    """(reserved, allocated) peak bytes of one call, from a clean slate."""
    if not device.startswith("cuda"):
        fn()
        return None, None
    torch.cuda.empty_cache()
    torch.cuda.reset_peak_memory_stats()
    fn()
    sync(device)
    return torch.cuda.max_memory_reserved(), torch.cuda.max_memory_allocated()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--budget", type=float, default=420.0)
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    ap.add_argument("--json", type=Path, help="also write the figures here")
    ap.add_argument("--smoke", action="store_true", help="tiny sizes and resnet18: check the script on a CPU")
    a = ap.parse_args()
    dev = a.device
    global SMOKE
    SMOKE = a.smoke
    print(
        f"torch {torch.__version__}, device {dev}"
        + (f" ({torch.cuda.get_device_name()})" if dev == "cuda" else "")
    )
    torch.manual_seed(0)
    images, targets = batch(dev, h=180, w=320) if a.smoke else batch(dev)
    size = dict(min_size=800, max_size=1344, norm="batch")
    if a.smoke:
        size = dict(min_size=96, max_size=160, norm="batch", backbone="resnet18")
    models = {
        "madnet": build_model(ModelConfig(kind="madnet", **size)),
        "madnet per-head": build_model(ModelConfig(kind="madnet", roi_sampling="per_head", **size)),
        **{c.value: build_model(ModelConfig(kind="maskrcnn", category=c, **size)) for c in CATEGORIES},
    }
    models = {k: m.to(dev) for k, m in models.items()}
    opts = {k: torch.optim.SGD(m.parameters(), lr=1e-3, momentum=0.9) for k, m in models.items()}

    def step(k: str):  # noqa: ANN202
        m = models[k]
        tg = targets if k.startswith("madnet") else [t[k] for t in targets]

        def run() -> None:
            m.train()
            loss = sum(m(images, tg).values())
            opts[k].zero_grad()
            loss.backward()
            opts[k].step()

        return run

    def infer(k: str):  # noqa: ANN202
        m = models[k]
        heads = m.heads.values() if hasattr(m, "heads") else [m.roi_heads]

        def run() -> None:
            m.eval()
            for h in heads:
                h.score_thresh, h.detections_per_img = 0.0, 100
            with torch.inference_mode():
                m(images)

        return run

    out: dict = {"device": dev, "torch": torch.__version__, "input": "2 x 1920x1080, min 800 / max 1344"}
    for k in models:  # warm-up (cuDNN autotuning, allocator) and the memory peaks
        step(k)()
        infer(k)()
    out["peak_memory_bytes"] = {
        k: dict(zip(("reserved", "allocated"), peak(step(k), dev), strict=True)) for k in models
    }
    train: dict[str, list[float]] = {k: [] for k in models}
    inf: dict[str, list[float]] = {k: [] for k in models}
    for r in range(a.rounds):
        if time.perf_counter() - T0 > a.budget * 0.6:
            print(f"budget: stopped after {r} rounds")
            break
        for k in models:
            train[k].append(timed(step(k), dev))
            inf[k].append(timed(infer(k), dev))
    n = len(train["madnet"])
    three_t = [sum(train[c.value][i] for c in CATEGORIES) for i in range(n)]
    three_i = [sum(inf[c.value][i] for c in CATEGORIES) for i in range(n)]
    med = statistics.median
    out["train_step_s"] = {
        "madnet": med(train["madnet"]),
        "madnet per-head": med(train["madnet per-head"]),
        "three": med(three_t),
    }
    out["train_ratio"] = {
        "shared": med(x / y for x, y in zip(train["madnet"], three_t, strict=True)),
        "per-head": med(x / y for x, y in zip(train["madnet per-head"], three_t, strict=True)),
    }
    out["inference_images_per_s"] = {"madnet": 2 / med(inf["madnet"]), "three": 2 / med(three_i)}
    out["inference_ratio"] = med(x / y for x, y in zip(inf["madnet"], three_i, strict=True))
    res = [v["reserved"] for k, v in out["peak_memory_bytes"].items() if k in [c.value for c in CATEGORIES]]
    if all(v is not None for v in res):
        out["memory_ratio_reserved"] = out["peak_memory_bytes"]["madnet"]["reserved"] / max(res)
    print(json.dumps(out, indent=1))
    out["eval_checkpoint"] = eval_throughput(dev, a.budget)
    print(json.dumps({"eval_checkpoint": out["eval_checkpoint"]}, indent=1))
    if a.json:
        a.json.write_text(json.dumps(out, indent=1))


def eval_throughput(dev: str, budget: float) -> dict:
    """``eval --checkpoint`` of a fresh R50 MAD-Net on a small synthesized split, through the real
    pipeline; its timing block. Skipped (with the reason) where momaviz's other dependencies are
    missing or the time budget is spent."""
    if time.perf_counter() - T0 > budget * 0.75:
        return {"skipped": "time budget"}
    try:
        from momaviz.data.taxonomy import Split
        from momaviz.models.checkpoint import save_checkpoint
        from momaviz.pipelines import EvalJob, run_eval
        from momaviz.synth.generate import Preset, SynthConfig, synthesize
        from momaviz.training.meta import TrainingMeta
    except ImportError as e:
        return {"skipped": f"missing dependency: {e.name}"}
    with tempfile.TemporaryDirectory() as d:
        root = Path(d) / "ds"
        scale, res = (0.004, 0.25) if SMOKE else (0.02, 1.0)
        synthesize(
            root,
            SynthConfig(preset=Preset.FULL, resolution=res, scale=scale, splits=(Split.VAL_S1,), workers=4),
        )
        cfg = ModelConfig(kind="madnet", min_size=800, max_size=1344, norm="batch")
        if SMOKE:
            cfg = ModelConfig(kind="madnet", min_size=96, max_size=160, norm="batch", backbone="resnet18")
        ck = Path(d) / "madnet.pt"
        save_checkpoint(
            ck, build_model(cfg), cfg, TrainingMeta(epochs=0, departures=["random weights: a speed figure"])
        )
        job = EvalJob(
            root,
            checkpoint=(ck,),
            splits=(Split.VAL_S1,),
            output=Path(d) / "r.json",
            device=dev,
            batch_size=4,
        )
        r = run_eval(job)
        return dict(r.doc.timing)["predict"]  # type: ignore[arg-type]


if __name__ == "__main__":
    main()
