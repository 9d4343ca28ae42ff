"""Benchmark: training throughput of the demo's light MAD-Net on a CPU, today's recipe against
`--recipe cpu` (issue: a demo model worth looking at; target: >= 2.0x the iterations per second at
the same batch size, 4).

Both run as whole `momaviz train` processes on the same data, in turn (today's, cpu, today's, cpu,
...), each for the same number of iterations; a run's iterations per second is its checkpoint's
`iterations / train_seconds` (the training loop's wall time: data loading, steps, the Val-S1 loss
after each epoch and the checkpoints; not the start-up). Prints each pair and the median ratio.

"Today's" is the demo's recipe before `--recipe cpu` existed, given as options (the old
`DEMO_MODEL` / `DEMO_TRAIN`, one data-loading worker); `--before DIR` runs it on the code of a
checkout DIR (e.g. `git worktree add /tmp/before c4a3608`), so that the code before is what is timed.

usage: python scripts/bench_train_speed.py DATA [--iters 80] [--pairs 3] [--before DIR]
       DATA: a MOMA dataset with Train-S and Val-S1 (`momaviz synth DATA --preset mini`, the demo's)
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import torch

TODAY = ["--backbone", "mobilenet_v3_large", "--min-size", "180", "--max-size", "320", "--batch-size", "4",
         "--optimizer", "adamw", "--lr", "3e-3", "--schedule", "cosine", "--weight-decay", "0.05",
         "--epochs", "1000", "--workers", "1"]  # fmt: skip
CPU = ["--recipe", "cpu"]


def run(data: Path, out: Path, iters: int, options: list[str], code: Path | None) -> float:
    """One ``momaviz train`` process; its iterations per second (from the checkpoint's metadata)."""
    env = dict(os.environ)
    if code is not None:
        env["PYTHONPATH"] = str(code)
    cmd = [
        sys.executable,
        "-m",
        "momaviz",
        "train",
        str(data),
        *options,
        "--max-iters",
        str(iters),
        "-o",
        str(out),
    ]
    subprocess.run(cmd, check=True, capture_output=True, timeout=3600, env=env)
    meta = torch.load(out, map_location="cpu", weights_only=False)["meta"]
    return meta["iterations"] / meta["train_seconds"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("data", type=Path)
    ap.add_argument(
        "--iters", type=int, default=80, help="iterations of each run (80: two epochs of the mini set)"
    )
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--before", type=Path, help="a checkout of the code before, for today's recipe")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        run(a.data, tmp / "warm.pt", 2, CPU, None)  # imports and file caches warm
        ratios = []
        print(f"{a.iters} iterations a run, batch 4; iterations per second (train loop wall time)")
        for k in range(a.pairs):
            old = run(a.data, tmp / f"t{k}.pt", a.iters, TODAY, a.before)
            new = run(a.data, tmp / f"c{k}.pt", a.iters, CPU, None)
            ratios.append(new / old)
            print(
                f"pair {k + 1}: today's {old:.3f} it/s   --recipe cpu {new:.3f} it/s   ratio {new / old:.2f}x"
            )
        print(f"median ratio {statistics.median(ratios):.2f}x (target >= 2.0x)")


if __name__ == "__main__":
    main()
