"""Benchmark: recording size and logging speed of `view` and `eval --rrd` (issue: size <= 1.3x the
JPEG bytes shown, >= 150 images/s on 2 cores).

Synthesizes a 960x540 Val-S1 split (default 500 images, half-resolution objects) and noisy-oracle
predictions for it, then writes the `view` recording and the evaluation recording of every image
several times: prints each recording's size divided by the total size of the JPEG files it shows,
and the images logged per second (median of the runs; the logging only: splits and matches are
loaded once before the clock starts). Then the same two ratios on the mini preset's 40-image
Val-S1 (the demo's size), where a recording's fixed part (blueprint, static entities, the file's
chunk manifest) weighs most. The images/s depend on the machine's speed of the moment (this shared
2-core machine has run the same code at half and at full speed within an hour), so the run is
bracketed by a yardstick: two 10-million-step Python loops side by side (about 0.9 s when the
machine is quick).

usage: python scripts/bench_rrd.py [--images 500] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from momaviz.data.dataset import load_split
from momaviz.data.taxonomy import CATEGORIES, Split
from momaviz.pipelines import evaluate_dir
from momaviz.predictions.oracle import write_oracle_predictions
from momaviz.predictions.store import load_predictions
from momaviz.record.evaluation import record_evaluation
from momaviz.record.view import record_view
from momaviz.scoring.matching import match_splits
from momaviz.synth.generate import Preset, SynthConfig, synthesize

S = Split.VAL_S1


def measure(root: Path, d: Path, repeats: int, tag: str) -> None:
    data = load_split(root, S)
    jpeg = sum(data.image_path(i).stat().st_size for i in data.images)
    write_oracle_predictions(d / f"pred-{tag}", {S: data})
    doc = evaluate_dir(root, "oracle", d / f"pred-{tag}", splits=(S,))
    preds = load_predictions(root, d / f"pred-{tag}", (S,), CATEGORIES)
    matches = match_splits([data], preds, 0.5, None)
    runs = {
        "view": lambda out: record_view(out, [data]),  # the loaded split, as eval --rrd gets it
        "eval --rrd": lambda out: record_evaluation(out, doc, matches, "# tables", len(data.images)),
    }
    w, h = data.images[0].width, data.images[0].height
    print(f"{tag}: {len(data.images)} images {w}x{h}, JPEG total {jpeg / 2**20:.2f} MiB")
    for name, fn in runs.items():
        times, sizes = [], []
        for i in range(repeats):
            out = d / f"{tag}-{i}.rrd"
            t0 = time.perf_counter()
            n = fn(out)
            times.append(time.perf_counter() - t0)
            sizes.append(out.stat().st_size)
        t = statistics.median(times)
        print(
            f"  {name:10s} size / JPEG {statistics.median(sizes) / jpeg:.3f} (target <= 1.3), "
            f"{n / t:.0f} images/s (median of {repeats}; target >= 150)"
        )


LOOP = "s = 0\nfor i in range(10_000_000):\n    s += i\n"


def machine_speed() -> float:
    """Seconds that two 10-million-step Python loops take side by side, one process each, now
    (a yardstick for the images/s: both cores, as the painting uses them)."""
    t0 = time.perf_counter()
    procs = [subprocess.Popen([sys.executable, "-c", LOOP]) for _ in range(2)]
    for p in procs:
        p.wait()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--images", type=int, default=500)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    print(f"machine: two 10-million-step Python loops side by side take {machine_speed():.2f} s (before)")
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        big = SynthConfig(
            preset=Preset.FULL, resolution=0.5, size=(960, 540), scale=a.images / 2500, splits=(S,), workers=2
        )
        synthesize(d / "big", big)
        measure(d / "big", d, a.repeats, "960x540")
        synthesize(d / "mini", SynthConfig(splits=(S,), workers=2))
        measure(d / "mini", d, a.repeats, "mini")
    print(f"machine: two 10-million-step Python loops side by side take {machine_speed():.2f} s (after)")


if __name__ == "__main__":
    main()
