"""Make the README's recording screenshots (docs/recording-*.png) as the Rerun web viewer draws them.

Builds each recording through the CLI on a mini set (synthesized here unless --data is given), with
noisy-oracle predictions for the evaluation and comparison views, then takes a screenshot with the
shared screenshot tool (headless Chromium + the rerun CLI's web viewer). With --checkpoint (a
MAD-Net, e.g. demo-out/madnet.pt) it also shows the loss curves and `detect` on Test-I photos.

usage: python scripts/docs_screenshots.py --tool ../shared/tools/rrd_screenshot.py [--checkpoint CK]
       [--only NAME ...] [--wait 30]
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

from momaviz.data.dataset import load_split
from momaviz.data.taxonomy import EVAL_SPLITS, Split
from momaviz.predictions.oracle import write_oracle_predictions

REPO = Path(__file__).resolve().parent.parent
CLI = [sys.executable, "-m", "momaviz.cli"]


def cli(*args: object) -> None:
    subprocess.run([*CLI, *map(str, args)], check=True, stdout=subprocess.DEVNULL)


def shoot(tool: Path, rrd: Path, png: Path, wait: float) -> None:
    rerun = Path(sys.executable).parent / "rerun"
    subprocess.run(
        [sys.executable, str(tool), str(rrd), str(png), "--rerun", str(rerun), "--wait", str(wait)],
        check=True,
    )
    print(f"wrote {png}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tool", type=Path, required=True, help="the shared rrd_screenshot.py")
    ap.add_argument("--data", type=Path, help="a MOMA root (default: a mini set synthesized here)")
    ap.add_argument("--checkpoint", type=Path, help="a MAD-Net checkpoint for the curves and detect shots")
    ap.add_argument("--out", type=Path, default=REPO / "docs")
    ap.add_argument("--only", nargs="*", help="only these shots (names as in docs/recording-NAME.png)")
    ap.add_argument("--wait", type=float, default=30)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        root = a.data
        if root is None:
            root = d / "mini"
            cli("synth", root, "--workers", "2")
        splits = {s: load_split(root, s) for s in EVAL_SPLITS}
        write_oracle_predictions(d / "oracle-a", splits, seed=0)
        write_oracle_predictions(d / "oracle-b", splits, seed=7)
        # planted defects for the check view: a box reaching past the border, an unknown class id
        bad = d / "bad"
        shutil.copytree(root, bad)
        f = bad / "test-i" / "annotations" / "grasp_types.json"
        coco = json.loads(f.read_text())
        a0 = coco["annotations"][0]
        width = next(im["width"] for im in coco["images"] if im["id"] == a0["image_id"])
        a0["bbox"][0] = width - a0["bbox"][2] / 2  # half the box past the right border
        coco["annotations"][1]["category_id"] = 99
        f.write_text(json.dumps(coco))
        ev = [
            "--predictions",
            d / "oracle-a",
            "-o",
            d / "r.json",
            "--rrd-limit",
            "10",
            "--rrd-order",
            "worst",
        ]
        shots = {
            "view": (["view", root, "--split", "test-i", "--limit", "10"], None),
            "counts": (["view", root], "Instances per class"),
            "check": (["view", bad, "--split", "test-i", "--limit", "1", "--check"], None),
            "eval": (["eval", root, *ev, "--rrd"], None),
            "pr": (["eval", root, *ev, "--rrd"], "PR curves (box)"),
            "compare": (
                [
                    "compare",
                    root,
                    "--predictions",
                    d / "oracle-a",
                    "--predictions",
                    d / "oracle-b",
                    "--name",
                    "oracle-a",
                    "--name",
                    "oracle-b",
                    "--limit",
                    "5",
                ],
                None,
            ),  # fmt: skip
        }
        shots["analyze"] = (
            ["analyze", root, "--predictions", d / "oracle-a", "-o", d / "a.json", "--splits", "test-i",
             "--rrd-limit", "5", "--rrd"],
            None,
        )  # fmt: skip
        shots["compare-pr"] = (
            shots["compare"][0],
            "PR curves per class (box): one line per model/grasp_types",
        )
        if not a.only or "dense" in a.only:
            # a thesis-size image (1920x1080, Table 3.3's object counts): the evaluation recording of
            # the Test-S image with the most grasp-type errors, one image (the viewer shows the last)
            full = d / "full"
            cli(
                "synth",
                full,
                "--preset",
                "full",
                "--scale",
                "0.003",
                "--split",
                "test-s",
                "--seed",
                "3",
                "--workers",
                "2",
            )
            write_oracle_predictions(
                d / "oracle-full", {Split.TEST_S: load_split(full, Split.TEST_S)}, seed=0
            )
            shots["dense"] = (
                [
                    "eval", full, "--predictions", d / "oracle-full", "-o", d / "rf.json", "--split", "test-s",
                    "--rrd-limit", "1", "--rrd-order", "worst", "--rrd-worst-by", "grasp_types", "--rrd",
                ],
                None,
            )  # fmt: skip
        if a.checkpoint is not None:
            shots["curves"] = (["curves", a.checkpoint], None)
            shots["detect"] = (
                [
                    "detect",
                    *sorted((root / "test-i" / "images").glob("*.jpg"))[:5],
                    "--checkpoint",
                    a.checkpoint,
                    "--score",
                    "0.3",  # the demo's light model seldom scores an object 0.5
                ],
                None,
            )
        for name, (args, tab) in shots.items():
            if a.only and name not in a.only:
                continue
            rrd = d / f"{name}.rrd"
            out_flag = [rrd] if args[-1] == "--rrd" else ["-o", rrd]
            open_tab = ["--open-tab", tab] if tab else []
            subprocess.run([*CLI, *map(str, args), *map(str, out_flag), *open_tab], stdout=subprocess.DEVNULL)
            shoot(a.tool, rrd, a.out / f"recording-{name}.png", a.wait)


if __name__ == "__main__":
    main()
