"""Benchmark: what the training recording costs (issue: watch it as it happens; target <= 5% of the
training time at the defaults, --watch-images 4, --watch-every 50). The same short training of
the demo's light MAD-Net, with and without `--rrd`, run in turn as whole `momaviz train` processes
(plain, recorded, plain, recorded, ...); prints each pair's ratio and their median.

usage: python scripts/bench_train_rrd.py DATA [--iters 100] [--pairs 3]
       DATA: a MOMA dataset with Train-S and Val-S1 (e.g. `momaviz synth DATA --preset mini`)
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# the demo's model and recipe as they were before `--recipe cpu` (what the figure in docs/benchmarks.md
# was measured with), as train options; the demo now trains with `--recipe cpu`
DEMO = ["--backbone", "mobilenet_v3_large", "--min-size", "180", "--max-size", "320", "--batch-size", "4",
        "--optimizer", "adamw", "--lr", "3e-3", "--schedule", "cosine", "--weight-decay", "0.05",
        "--workers", "1"]  # fmt: skip


def run(data: Path, out: Path, iters: int, rrd: Path | None) -> float:
    cmd = [
        sys.executable,
        "-m",
        "momaviz",
        "train",
        str(data),
        *DEMO,
        "--max-iters",
        str(iters),
        "-o",
        str(out),
    ]
    if rrd is not None:
        cmd += ["--rrd", str(rrd)]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, timeout=3600)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", type=Path)
    ap.add_argument("--iters", type=int, default=100)
    ap.add_argument("--pairs", type=int, default=3)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        run(a.data, tmp / "warm.pt", 2, None)  # imports and caches warm
        plain, recorded, ratios = [], [], []
        for k in range(a.pairs):
            p = run(a.data, tmp / f"p{k}.pt", a.iters, None)
            r = run(a.data, tmp / f"r{k}.pt", a.iters, tmp / f"r{k}.rrd")
            plain.append(p)
            recorded.append(r)
            ratios.append(r / p)
            print(f"pair {k + 1}: plain {p:.1f} s, recorded {r:.1f} s, ratio {r / p:.3f}", flush=True)
        size = statistics.median((tmp / f"r{k}.rrd").stat().st_size for k in range(a.pairs))
    med = statistics.median(ratios)
    print(
        f"train --rrd, {a.iters} iterations of the demo's light MAD-Net, defaults (4 watched images every 50 "
        f"iterations and at the epoch's end): plain {statistics.median(plain):.1f} s, recorded "
        f"{statistics.median(recorded):.1f} s (medians of {a.pairs}); ratio {med:.3f} (median of pairs), "
        f"overhead {100 * (med - 1):+.1f}% (target <= +5%); recording {size / 1e6:.1f} MB"
    )


if __name__ == "__main__":
    main()
