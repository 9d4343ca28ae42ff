"""Benchmark: the time `analyze` takes on one split with and without the AP-by-slice section
(issue: AP by slice), interleaved runs in one process, medians.

usage: python scripts/bench_slices.py DATA PRED_DIR [--split val-s1] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

from momaviz.analysis import analyze as analyze_mod
from momaviz.data.taxonomy import CATEGORIES, Split
from momaviz.predictions.store import load_predictions


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", type=Path)
    ap.add_argument("pred", type=Path)
    ap.add_argument("--split", default="val-s1")
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    split = Split(a.split)
    preds = load_predictions(a.data, a.pred, (split,), CATEGORIES)
    real = analyze_mod.slice_section
    times: dict[str, list[float]] = {"with slices": [], "without": []}
    for _ in range(a.repeats):
        for label in times:
            analyze_mod.slice_section = real if label == "with slices" else (lambda *_a, **_k: {})
            t0 = time.perf_counter()
            analyze_mod.analyze(a.data, preds, (split,))
            times[label].append(time.perf_counter() - t0)
    analyze_mod.slice_section = real
    w, wo = (statistics.median(v) for v in times.values())
    print(
        f"analyze {split.display}: with slices {w:.2f} s, without {wo:.2f} s (medians of {a.repeats}): {w / wo:.2f}x"
    )


if __name__ == "__main__":
    main()
