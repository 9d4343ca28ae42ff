"""Benchmark: momaviz synth at full resolution (issue: >= 40 images/s with --workers 2).

Generates the Table 3.3 training mix (the four spec groups in equal parts, 1920x1080 down to
480x540, full resolution) with 1 and 2 workers, alternating, and prints images/s for each, the
speed-up of 2 workers, and the share of the 1-worker time spent in JPEG encoding (measured by
re-encoding the written images at the same quality).

usage: python scripts/bench_synth.py [--images 400] [--repeats 2]
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import tempfile
import time
from pathlib import Path

import cv2

from momaviz.data.taxonomy import Split
from momaviz.synth.generate import Preset, SynthConfig, synthesize


def run(out: Path, images: int, workers: int) -> float:
    cfg = SynthConfig(preset=Preset.FULL, scale=images / 10000, splits=(Split.TRAIN_S,), workers=workers)
    if out.exists():
        shutil.rmtree(out)
    t0 = time.perf_counter()
    synthesize(out, cfg)
    return time.perf_counter() - t0


def jpeg_seconds(folder: Path, quality: int = 90) -> float:
    imgs = [cv2.imread(str(p)) for p in sorted(folder.glob("*.jpg"))]
    t0 = time.perf_counter()
    for im in imgs:
        cv2.imencode(".jpg", im, [cv2.IMWRITE_JPEG_QUALITY, quality])
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--images", type=int, default=400)
    ap.add_argument("--repeats", type=int, default=2)
    a = ap.parse_args()
    t1, t2 = [], []
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "ds"
        for _ in range(a.repeats):
            t1.append(run(out, a.images, 1))
            t2.append(run(out, a.images, 2))
            print(f"  1 worker {a.images / t1[-1]:.1f} img/s   2 workers {a.images / t2[-1]:.1f} img/s")
        enc = jpeg_seconds(out / "train-s" / "images")
    m1, m2 = statistics.median(t1), statistics.median(t2)
    print(f"images: {a.images} (Table 3.3 train mix, full resolution)")
    print(f"--workers 1: {a.images / m1:.1f} images/s (median of {a.repeats})")
    print(f"--workers 2: {a.images / m2:.1f} images/s (median of {a.repeats}; target >= 40)")
    print(
        f"speed-up of 2 workers: {m1 / m2:.2f}x; full 20K set at this rate: {20000 / (a.images / m2) / 60:.1f} min"
    )
    print(f"JPEG encoding share of the 1-worker time: {enc / m1:.0%}")


if __name__ == "__main__":
    main()
