"""Benchmark: `momaviz eval` on a YOLO-val-sized results file (issue: bring your own model, scale).

A YOLO `val` keeps detections down to conf 0.001, up to 300 per image, so one 2,500-image split is
about 750K entries with RLE masks. This builds such a file as Ultralytics 8.4 writes it (`image_id`
int(stem), `file_name`, 1-based `category_id`, `bbox` xywh to 3 decimals, `score` to 5, RLE
`counts` as str), with ground truth for one category (grasp types, 7 classes, ~8 polygons per
image, 960x540). Then it runs the real command line, `momaviz eval ROOT --predictions PRED ...`, in a
child process, with the thesis protocol (targets <= 10 s) and the COCO protocol (<= 30 s), alternating,
and prints the median wall time and the child's peak resident memory (target <= 4 GB), and the
ratio to the target. Side by side (same file, same run) it times pycocotools' COCOeval on the thesis
protocol (score >= 0.5, IoU 0.5, boxes and masks, json load included) and checks that the per-class
APs agree; `--pycocotools-coco` also times pycocotools on all 750K entries (minutes).

usage: python scripts/bench_yolo_scale.py [--images 2500] [--per-image 300] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import msgspec
import numpy as np
from coco_reference import load_gt, per_class_ap, polygon_annotation
from pycocotools import mask as mask_utils

from momaviz.data.taxonomy import CLASSES, Category, Split

W, H = 960, 540
CAT = Category.GRASP_TYPES
SPLIT = Split.TEST_S


def _poly(rng: np.random.Generator, cx: float, cy: float, r: float) -> np.ndarray:
    t = np.sort(rng.uniform(0, 2 * np.pi, 10))
    rad = r * rng.uniform(0.6, 1.0, 10)
    return np.stack([np.clip(cx + rad * np.cos(t), 0, W - 1), np.clip(cy + rad * np.sin(t), 0, H - 1)], 1)


def _entry(image_id: int, cls: int, score: float, q: np.ndarray) -> dict:
    rle = mask_utils.frPyObjects([q.reshape(-1).tolist()], H, W)[0]
    x0, y0 = q.min(0)
    x1, y1 = q.max(0)
    return {
        "image_id": image_id,
        "file_name": f"{image_id:06d}.jpg",
        "category_id": cls,
        "bbox": [round(float(v), 3) for v in (x0, y0, x1 - x0, y1 - y0)],
        "score": round(score, 5),
        "segmentation": {"size": [H, W], "counts": rle["counts"].decode()},
    }


def build(root: Path, pred: Path, n_images: int, per_image: int, seed: int = 0) -> int:
    """Ground truth and an Ultralytics-style results file; returns the number of entries."""
    rng = np.random.default_rng(seed)
    k = len(CLASSES[CAT])
    (root / SPLIT.value / "annotations").mkdir(parents=True)
    (pred / SPLIT.value).mkdir(parents=True)
    images = [
        {"id": i + 1, "file_name": f"{i + 1:06d}.jpg", "width": W, "height": H} for i in range(n_images)
    ]
    # low-confidence clutter: shapes drawn from a pool (encoding 700K polygons would take minutes)
    pool = []
    for _ in range(3000):
        r = rng.uniform(8, 80)
        pool.append(_poly(rng, rng.uniform(r, W - r), rng.uniform(r, H - r), r))
    anns: list[dict] = []
    dets: list[dict | None] = []
    for im in images:
        n_gt = int(rng.integers(5, 12))
        for _ in range(n_gt):
            r = rng.uniform(12, 60)
            p = _poly(rng, rng.uniform(r, W - r), rng.uniform(r, H - r), r)
            cls = int(rng.integers(k)) + 1
            anns.append(polygon_annotation(len(anns) + 1, im["id"], cls, p, H, W))
            # a confident near match (sometimes the wrong class) and a weaker duplicate
            q = np.clip(p + rng.normal(0, 2, 2), 0, [W - 1, H - 1])
            good = cls if rng.random() < 0.8 else int(rng.integers(k)) + 1
            dets.append(_entry(im["id"], good, float(rng.uniform(0.3, 0.97)), q))
            q = np.clip(p + rng.normal(0, 6, 2), 0, [W - 1, H - 1])
            dets.append(_entry(im["id"], int(rng.integers(k)) + 1, float(rng.uniform(0.01, 0.6)), q))
        dets.extend([None] * (per_image - 2 * n_gt))  # clutter, filled below
    # fill the clutter with pooled encodings (same shapes, so encode each pool entry once)
    encoded = [_entry(0, 1, 0.0, q) for q in pool]
    rng2 = np.random.default_rng(seed + 1)
    img_of = np.repeat([im["id"] for im in images], per_image)
    for i, e in enumerate(dets):
        if e is None:
            src = encoded[int(rng2.integers(len(encoded)))]
            iid = int(img_of[i])
            dets[i] = {
                **src,
                "image_id": iid,
                "file_name": f"{iid:06d}.jpg",
                "category_id": int(rng2.integers(k)) + 1,
                "score": round(float(rng2.uniform(0.001, 0.25)), 5),
            }
    gt = {
        "images": images,
        "annotations": anns,
        "categories": [{"id": i + 1, "name": n} for i, n in enumerate(CLASSES[CAT])],
    }
    (root / SPLIT.value / "annotations" / f"{CAT.value}.json").write_bytes(msgspec.json.encode(gt))
    (pred / SPLIT.value / f"{CAT.value}.json").write_bytes(msgspec.json.encode(dets))
    return len(dets)


def run_cli(root: Path, pred: Path, protocol: str, out: Path) -> tuple[float, int]:
    """Wall seconds and peak resident bytes of one `momaviz eval` child process."""
    cmd = [sys.executable, "-m", "momaviz", "eval", str(root), "--predictions", str(pred),
           "--split", SPLIT.value, "--category", CAT.value, "--protocol", protocol, "-o", str(out)]  # fmt: skip
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(p.pid, 0)
    dt = time.perf_counter() - t0
    if os.waitstatus_to_exitcode(status) != 0:
        raise SystemExit(f"momaviz eval failed: {p.stderr.read().decode()[-2000:]}")  # type: ignore[union-attr]
    return dt, usage.ru_maxrss * 1024


def run_pycocotools(root: Path, pred: Path, min_score: float, iou_thrs: list[float] | None) -> dict:
    """Per-class AP at IoU 0.5 per IoU type; ``iou_thrs=None``: COCOeval's ten thresholds."""
    gt = load_gt(str(root / SPLIT.value / "annotations" / f"{CAT.value}.json"))
    path = pred / SPLIT.value / f"{CAT.value}.json"
    dets = [d for d in json.loads(path.read_text()) if d["score"] >= min_score]
    return {t: per_class_ap(gt, dets, t, iou_thrs) for t in ("bbox", "segm")}


def _aps(path: Path) -> dict[str, list[float | None]]:
    doc = json.loads(path.read_text())
    block = doc["splits"][SPLIT.value][CAT.value]
    return {t: list(block[t]["ap"].values()) for t in ("bbox", "segm")}


def _worst(a: dict, b: dict) -> float:
    return max(
        abs(x - y) for t in a for x, y in zip(a[t], b[t], strict=True) if x is not None and y is not None
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--images", type=int, default=2500)
    ap.add_argument("--per-image", type=int, default=300)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--pycocotools-coco", action="store_true", help="also time pycocotools on every entry")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        root, pred = Path(d) / "ds", Path(d) / "pred"
        t0 = time.perf_counter()
        n = build(root, pred, a.images, a.per_image)
        size = (pred / SPLIT.value / f"{CAT.value}.json").stat().st_size
        print(
            f"built {a.images} images, {n} entries ({size / 1e6:.0f} MB) in {time.perf_counter() - t0:.1f} s"
        )
        times: dict[str, list[float]] = {"thesis": [], "coco": [], "pycocotools": []}
        peaks: dict[str, int] = {"thesis": 0, "coco": 0}
        for _ in range(a.repeats):
            for protocol in ("thesis", "coco"):
                dt, rss = run_cli(root, pred, protocol, Path(d) / f"{protocol}.json")
                times[protocol].append(dt)
                peaks[protocol] = max(peaks[protocol], rss)
            t0 = time.perf_counter()
            ref = run_pycocotools(root, pred, 0.5, [0.5])
            times["pycocotools"].append(time.perf_counter() - t0)
            print("  " + "   ".join(f"{k} {v[-1]:.2f} s" for k, v in times.items()))
        worst = _worst(_aps(Path(d) / "thesis.json"), ref)
        med = {k: statistics.median(v) for k, v in times.items()}
        for protocol, target in (("thesis", 10.0), ("coco", 30.0)):
            print(
                f"momaviz eval --protocol {protocol} (median of {a.repeats}, whole command): {med[protocol]:.2f} s, "
                f"{med[protocol] / target:.2f}x the {target:.0f} s target; peak memory {peaks[protocol] / 1e9:.2f} GB "
                f"({peaks[protocol] / 4e9:.2f}x the 4 GB target)"
            )
        print(
            f"pycocotools, thesis protocol, same file (median of {a.repeats}): {med['pycocotools']:.2f} s; "
            f"momaviz is {med['pycocotools'] / med['thesis']:.1f}x faster; largest per-class AP difference {worst:.1e}"
        )
        if a.pycocotools_coco:
            t0 = time.perf_counter()
            ref = run_pycocotools(root, pred, 0.0, None)
            dt = time.perf_counter() - t0
            worst = _worst(_aps(Path(d) / "coco.json"), ref)
            print(
                f"pycocotools, every entry, ten IoU thresholds: {dt:.1f} s; momaviz --protocol coco is "
                f"{dt / med['coco']:.1f}x faster; largest AP50 difference {worst:.1e}"
            )


if __name__ == "__main__":
    main()
