"""The twin share: carry regions whose mask a use region nearly repeats (hand-made records)."""

import json

import numpy as np

from momaviz.data.dataset import ImageRecord, Instance
from momaviz.data.taxonomy import Category
from momaviz.data.twins import CARRY, USE, twin_share
from tests.conftest import run_cli

SQUARE = np.array([[10, 10], [40, 10], [40, 40], [10, 40]], float)


def _rec(*inst: Instance) -> ImageRecord:
    return ImageRecord(1, "a.jpg", 64, 64, {Category.TASK_REGIONS: inst})


def test_a_carry_region_with_a_use_twin_counts_once():
    nearly = SQUARE + [[0, 0], [1, 0], [1, 0], [0, 0]]  # IoU 30*30 / 31*30 = 0.968
    elsewhere = SQUARE + 15
    rec = _rec(Instance(CARRY, (SQUARE,), 1), Instance(USE, (nearly,), 2), Instance(CARRY, (elsewhere,), 3))
    tw = twin_share([rec])
    assert (tw.carry, tw.carry_with_use_twin, tw.share) == (2, 1, 0.5)
    half = SQUARE * [1, 0.5] + [0, 5]  # IoU 0.5: not a twin
    assert (
        twin_share([_rec(Instance(CARRY, (SQUARE,), 1), Instance(USE, (half,), 2))]).carry_with_use_twin == 0
    )
    assert twin_share([]).share is None


def test_check_and_the_manifest_report_the_share(tiny_root, tmp_path):
    manifest = json.loads((tiny_root / "dataset.json").read_text())
    tw = manifest["splits"]["val-s1"]["twins"]
    assert tw["carry"] > 0 and 0 < tw["share"] <= 1
    code, out, _ = run_cli(
        "check", tiny_root, "--split", "val-s1", "--no-images", "--json", tmp_path / "f.json"
    )
    assert code == 0 and "of carry regions have a use twin" in out
    assert json.loads((tmp_path / "f.json").read_text())["splits"][0]["counts"]["twins"] == tw


def test_manifest_and_check_report_sizes(tiny_root):
    import json

    from momaviz.data.dataset import MANIFEST

    man = json.loads((tiny_root / MANIFEST).read_text())
    sizes = man["splits"]["val-s1"]["sizes"]
    assert sizes["grasp_types"]["instances"] > 0 and 0 <= sizes["grasp_types"]["share_under_256_px2"] <= 1
    from ..conftest import run_cli

    code, out, _ = run_cli("check", tiny_root, "--split", "val-s1")
    assert code == 0 and "sizes grasp_types" in out and "under 64 px²" in out
