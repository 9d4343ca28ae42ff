"""Benchmark: how long a recording takes to show what it opens on, in the real Rerun web viewer
(issue 44: a training recording's curves within 2x of the demo recording's first image).

Each recording is opened as ``../shared/tools/rrd_screenshot.py`` opens it (``rerun FILE
--web-viewer``, headless Chromium with SwiftShader WebGL, a 1600x1000 page) and screenshotted every
``--every`` seconds up to ``--max``. What the viewer draws of the data (curves, images, fills) is
coloured; its own chrome is grey: a screenshot's *drawn* share is its pixels of saturation >= 0.25.
A recording counts as shown at the first screenshot reaching ``--share`` (0.5) of the drawn share it
ends with (the last ``--settle`` screenshots' median); that time, from the page's request (the
viewer's own start included, the same for every file), is printed per file, the files in turn,
``--repeats`` times, with each file's median and its ratio to the first file's.

usage: python scripts/bench_rrd_open.py REFERENCE.rrd OTHER.rrd [...] [--every 2] [--max 300]
       [--repeats 3] [--rerun .venv/bin/rerun] [--keep DIR]
"""

from __future__ import annotations

import argparse
import io
import os
import random
import shutil
import signal
import statistics
import subprocess
import time
import urllib.request
from pathlib import Path

import numpy as np
from PIL import Image

ARGS = ["--no-sandbox", "--disable-quic", "--no-first-run", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]  # fmt: skip


def drawn_share(png: bytes) -> float:
    """The share of a screenshot's pixels that are coloured (HSV saturation >= 0.25, value >= 0.15)."""
    rgb = np.asarray(Image.open(io.BytesIO(png)).convert("RGB"), np.float32) / 255
    hi, lo = rgb.max(axis=2), rgb.min(axis=2)
    sat = np.where(hi > 0, (hi - lo) / np.maximum(hi, 1e-6), 0)
    return float(((sat >= 0.25) & (hi >= 0.15)).mean())


def timeline(
    rrd: Path, rerun: str, every: float, limit: float, keep: Path | None
) -> list[tuple[float, float]]:
    """(seconds since the page was asked for, drawn share) of each screenshot."""
    from playwright.sync_api import sync_playwright

    wport = random.randint(20000, 29000)
    srv = subprocess.Popen([rerun, str(rrd), "--web-viewer", "--web-viewer-port", str(wport), "--port", str(wport + 1),
                            "--bind", "127.0.0.1"], env={**os.environ, "BROWSER": "true"}, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL, start_new_session=True)  # fmt: skip
    out: list[tuple[float, float]] = []
    try:
        for _ in range(60):
            try:
                urllib.request.urlopen(f"http://127.0.0.1:{wport}/", timeout=1)
                break
            except Exception:  # noqa: BLE001  (not up yet)
                time.sleep(0.5)
        url = (f"http://127.0.0.1:{wport}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{wport + 1}%2Fproxy"
               "&renderer=webgl")  # fmt: skip
        with sync_playwright() as p:
            b = p.chromium.launch(executable_path=os.environ.get("CHROMIUM") or shutil.which("chromium"),
                                  headless=True, args=ARGS)  # fmt: skip
            pg = b.new_page(viewport={"width": 1600, "height": 1000})
            t0 = time.monotonic()
            pg.goto(url)
            while time.monotonic() - t0 < limit:
                png = pg.screenshot()
                out.append((time.monotonic() - t0, drawn_share(png)))
                if keep is not None:
                    (keep / f"{rrd.stem}-{out[-1][0]:06.1f}.png").write_bytes(png)
                time.sleep(max(0.0, every - (time.monotonic() - t0 - out[-1][0])))
            b.close()
    finally:
        os.killpg(srv.pid, signal.SIGTERM)
        srv.wait(timeout=10)
    return out


def shown_at(tl: list[tuple[float, float]], share: float, settle: int) -> float | None:
    """The first time the drawn share reaches ``share`` of its settled value (None: never drawn)."""
    final = statistics.median(s for _, s in tl[-settle:])
    if final <= 0.001:
        return None
    return next(t for t, s in tl if s >= share * final)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("rrd", nargs="+", type=Path)
    ap.add_argument("--every", type=float, default=2.0)
    ap.add_argument("--max", type=float, default=300.0)
    ap.add_argument("--share", type=float, default=0.5)
    ap.add_argument("--settle", type=int, default=5)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--rerun", default=str(Path(__file__).resolve().parents[1] / ".venv/bin/rerun"))
    ap.add_argument("--keep", type=Path, help="keep every screenshot here")
    a = ap.parse_args()
    if a.keep:
        a.keep.mkdir(parents=True, exist_ok=True)
    times: dict[Path, list[float]] = {p: [] for p in a.rrd}
    for _ in range(a.repeats):
        for p in a.rrd:
            tl = timeline(p, a.rerun, a.every, a.max, a.keep)
            t = shown_at(tl, a.share, a.settle)
            times[p].append(float("nan") if t is None else t)
            print(f"{p.name}: shown at {t if t is None else round(t, 1)} s (settled drawn share "
                  f"{statistics.median(s for _, s in tl[-a.settle:]):.3f})", flush=True)  # fmt: skip
    ref = statistics.median(times[a.rrd[0]])
    for p in a.rrd:
        m = statistics.median(times[p])
        print(f"{p.name:<28} {p.stat().st_size / 1e6:6.1f} MB  shown at {m:6.1f} s (median of {a.repeats})  "
              f"x{m / ref:.2f} of {a.rrd[0].name}")  # fmt: skip


if __name__ == "__main__":
    main()
