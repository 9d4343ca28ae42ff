"""Benchmark: momaviz eval vs plain pycocotools on the same files (issue: eval at least 10x faster).

Builds a 2,500-image split (960x540) with three categories, about 10 ground-truth polygons and 20
detections (boxes + RLE masks) per image per category, as files on disk. Then, alternating A/B,
times (A) momaviz's evaluation (read + validate predictions, both IoU types, all categories,
results document) and (B) plain pycocotools COCOeval with iouThrs=[0.5] after the same score filter,
loading the same files. Prints the medians, the ratio, and whether the per-class APs agree to 1e-9.

usage: python scripts/bench_eval.py [--images 2500] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np
from coco_reference import load_gt, per_class_ap, polygon_annotation
from pycocotools import mask as mask_utils

from momaviz.data.taxonomy import CATEGORIES, CLASSES, Category, Split
from momaviz.pipelines import evaluate_dir

W, H = 960, 540


def _poly(rng: np.random.Generator, cx: float, cy: float, r: float) -> np.ndarray:
    t = np.sort(rng.uniform(0, 2 * np.pi, 8))
    rad = r * rng.uniform(0.6, 1.0, 8)
    return np.stack([np.clip(cx + rad * np.cos(t), 0, W - 1), np.clip(cy + rad * np.sin(t), 0, H - 1)], 1)


def build(root: Path, pred: Path, n_images: int, seed: int = 0) -> None:
    rng = np.random.default_rng(seed)
    split = Split.TEST_S
    (root / split.value / "annotations").mkdir(parents=True)
    (pred / split.value).mkdir(parents=True)
    images = [
        {"id": i + 1, "file_name": f"{i + 1:06d}.jpg", "width": W, "height": H} for i in range(n_images)
    ]
    for c in CATEGORIES:
        k = len(CLASSES[c])
        anns, dets = [], []
        for im in images:
            for _ in range(10):
                cx, cy, r = rng.uniform(40, W - 40), rng.uniform(40, H - 40), rng.uniform(10, 40)
                p = _poly(rng, cx, cy, r)
                cls = int(rng.integers(k)) + 1
                anns.append(polygon_annotation(len(anns) + 1, im["id"], cls, p, H, W))
                for j in range(2):  # one near match, one loose / random detection
                    q = p + rng.normal(0, 2 if j == 0 else 15, 2)
                    q = np.clip(q, 0, [W - 1, H - 1])
                    rle = mask_utils.frPyObjects([q.reshape(-1).tolist()], H, W)[0]
                    rle["counts"] = rle["counts"].decode()
                    qx0, qy0 = q.min(0)
                    qx1, qy1 = q.max(0)
                    dets.append(
                        {
                            "image_id": im["id"],
                            "category_id": cls if rng.random() < 0.8 else int(rng.integers(k)) + 1,
                            "score": round(float(rng.uniform(0.2, 1.0)), 4),
                            "bbox": [round(qx0, 2), round(qy0, 2), round(qx1 - qx0, 2), round(qy1 - qy0, 2)],
                            "segmentation": rle,
                        }
                    )
        gt = {
            "images": images,
            "annotations": anns,
            "categories": [{"id": i + 1, "name": n} for i, n in enumerate(CLASSES[c])],
        }
        (root / split.value / "annotations" / f"{c.value}.json").write_text(json.dumps(gt))
        (pred / split.value / f"{c.value}.json").write_text(json.dumps(dets))


def run_momaviz(root: Path, pred: Path) -> dict:
    return evaluate_dir(root, "bench", pred, splits=(Split.TEST_S,))


def run_pycocotools(root: Path, pred: Path) -> dict:
    out = {}
    for c in CATEGORIES:
        gt = load_gt(str(root / "test-s" / "annotations" / f"{c.value}.json"))
        dets = [d for d in json.loads((pred / "test-s" / f"{c.value}.json").read_text()) if d["score"] >= 0.5]
        for t in ("bbox", "segm"):
            out[(c.value, t)] = per_class_ap(gt, dets, t)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--images", type=int, default=2500)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        root, pred = Path(d) / "ds", Path(d) / "pred"
        t0 = time.perf_counter()
        build(root, pred, a.images)
        print(f"built {a.images} images x 3 categories in {time.perf_counter() - t0:.1f} s")
        ta, tb = [], []
        for _ in range(a.repeats):
            t0 = time.perf_counter()
            doc = run_momaviz(root, pred)
            ta.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            ref = run_pycocotools(root, pred)
            tb.append(time.perf_counter() - t0)
            print(f"  momaviz {ta[-1]:.2f} s   pycocotools {tb[-1]:.2f} s   ratio {tb[-1] / ta[-1]:.1f}x")
        worst = 0.0
        for (c, t), aps in ref.items():
            got = list(doc.block(Split.TEST_S, Category(c), t).ap.values())
            worst = max(worst, max(abs(x - y) for x, y in zip(got, aps, strict=True)))
        ma, mb = statistics.median(ta), statistics.median(tb)
        print(f"momaviz eval (median of {a.repeats}): {ma:.2f} s")
        print(f"pycocotools  (median of {a.repeats}): {mb:.2f} s")
        print(
            f"speed-up: {mb / ma:.1f}x (target >= 10x); largest per-class AP difference: {worst:.2e} (target <= 1e-9)"
        )


if __name__ == "__main__":
    main()
