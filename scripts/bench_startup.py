"""Benchmark: start-up of ``momaviz --help`` and of every command's ``--help`` against another
checkout (issue 47: unchanged within 10%), interleaved: wall seconds and the package's import time
(``python -X importtime``, cumulative microseconds of ``momaviz.cli``), per command and pooled
(medians).

usage: python scripts/bench_startup.py BEFORE_TREE [--after TREE] [--repeats 7]
  (a tree: a checkout's root, e.g. ``git worktree add /tmp/base 2f04917``)
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import subprocess
import sys
import time
from pathlib import Path

COMMANDS = [[], ["eval"], ["train"], ["view"], ["analyze"], ["compare"], ["detect"], ["predict"], ["check"],
            ["synth"], ["import", "coco"], ["export", "yolo"], ["tables"], ["curves"], ["demo"], ["audit"]]  # fmt: skip
IMPORT = re.compile(r"\|\s+(\d+) \|\s+momaviz\.cli$", re.M)


def one(tree: Path, cmd: list[str]) -> tuple[float, int]:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-X", "importtime", "-m", "momaviz", *cmd, "--help"], capture_output=True,
                       text=True, env=env, cwd=tree, timeout=120)  # fmt: skip
    wall = time.perf_counter() - t0
    if r.returncode != 0:  # a command the older checkout does not have
        return float("nan"), 0
    m = IMPORT.search(r.stderr)
    return wall, int(m.group(1)) if m else 0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("before", type=Path)
    ap.add_argument("--after", type=Path, default=Path(__file__).resolve().parents[1])
    ap.add_argument("--repeats", type=int, default=7)
    a = ap.parse_args()
    res: dict[str, dict[str, list[tuple[float, int]]]] = {"before": {}, "after": {}}
    for _ in range(a.repeats):
        for cmd in COMMANDS:
            for k, tree in (("before", a.before), ("after", a.after)):
                res[k].setdefault(" ".join(cmd) or "--help", []).append(one(tree, cmd))
    print(
        f"{'command':<14}{'before':>9}{'after':>9}{'ratio':>7}{'import before':>15}{'after':>9}{'ratio':>7}"
    )
    pooled: dict[str, list[tuple[float, int]]] = {"before": [], "after": []}
    for cmd, b in res["before"].items():
        af = res["after"][cmd]
        if any(x[0] != x[0] for x in b):  # nan: not in the older checkout
            continue
        pooled["before"] += b
        pooled["after"] += af
        bw, aw = statistics.median(x[0] for x in b), statistics.median(x[0] for x in af)
        bi, ai = statistics.median(x[1] for x in b), statistics.median(x[1] for x in af)
        print(
            f"{cmd:<14}{bw:>8.3f}s{aw:>8.3f}s{aw / bw:>7.3f}{bi / 1000:>13.1f}ms{ai / 1000:>7.1f}ms{ai / bi:>7.3f}"
        )
    bw, aw = (statistics.median(x[0] for x in pooled[k]) for k in ("before", "after"))
    bi, ai = (statistics.median(x[1] for x in pooled[k]) for k in ("before", "after"))
    print(f"pooled ({len(pooled['before'])} runs each): wall {bw:.3f} s -> {aw:.3f} s (x{aw / bw:.3f}); "
          f"import {bi / 1000:.1f} ms -> {ai / 1000:.1f} ms (x{ai / bi:.3f})")  # fmt: skip


if __name__ == "__main__":
    main()
