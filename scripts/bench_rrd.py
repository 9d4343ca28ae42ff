"""Benchmark: recording size and logging speed (issue: size <= 1.3x the JPEGs, >= 150 images/s).

Synthesizes a 960x540 Val-S1 split (default 500 images, half-resolution objects), then writes a
`momaviz view` recording of it several times and prints the recording's size divided by the total
size of the split's JPEG files, and the images logged per second (median of the runs).

usage: python scripts/bench_rrd.py [--images 500] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from momaviz.record import record_view
from momaviz.synth.generate import Preset, SynthConfig, synthesize
from momaviz.taxonomy import Split


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--images", type=int, default=500)
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        root = Path(d) / "ds"
        cfg = SynthConfig(
            preset=Preset.FULL,
            resolution=0.5,
            size=(960, 540),
            scale=a.images / 2500,
            splits=(Split.VAL_S1,),
            workers=2,
        )
        synthesize(root, cfg)
        jpgs = list((root / "val-s1" / "images").glob("*.jpg"))
        jpeg_bytes = sum(p.stat().st_size for p in jpgs)
        times, sizes = [], []
        for i in range(a.repeats):
            out = Path(d) / f"v{i}.rrd"
            t0 = time.perf_counter()
            n = record_view(out, root, [Split.VAL_S1])
            times.append(time.perf_counter() - t0)
            sizes.append(out.stat().st_size)
            print(f"  run {i + 1}: {n / times[-1]:.0f} images/s, {sizes[-1] / 2**20:.1f} MiB")
        t = statistics.median(times)
        print(f"split: {len(jpgs)} images 960x540, JPEG total {jpeg_bytes / 2**20:.1f} MiB")
        print(f"recording size / JPEG size: {statistics.median(sizes) / jpeg_bytes:.3f} (target <= 1.3)")
        print(f"logging speed: {len(jpgs) / t:.0f} images/s (median of {a.repeats}; target >= 150)")


if __name__ == "__main__":
    main()
