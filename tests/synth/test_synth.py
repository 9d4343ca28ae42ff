import hashlib

import numpy as np
import pytest

from momaviz.data.check import check_dataset
from momaviz.data.dataset import load_split
from momaviz.data.geometry import polygon_area
from momaviz.data.taxonomy import CATEGORIES, Category, Split
from momaviz.synth.compose import Placement, composite
from momaviz.synth.foreground import Foreground
from momaviz.synth.generate import SynthConfig, synthesize
from momaviz.synth.library import PART_TABLE, build_library
from momaviz.synth.sources import export_builtin

from ..conftest import TINY_DATA, assert_one_line_error, run_cli


def _sources(root, split):
    data = load_split(root, split)
    srcs = {i.source for r in data.images for c in CATEGORIES for i in r.of(c)}
    assert None not in srcs
    bgs = {r.background.split("/")[0] for r in data.images}
    return srcs, bgs


def test_splits_use_the_foregrounds_and_backgrounds_table_3_4_assigns(tiny_root):
    lib = {e.spec.object_id: e for e in build_library(TINY_DATA.seed)}
    used = {s: _sources(tiny_root, s) for s in Split}

    def objects(s):
        return {p.split("/")[0] for p in used[s][0]}

    def pose_index(p):
        return int(p.split("/pose-")[1])

    for s in (Split.TRAIN_S, Split.VAL_S1, Split.VAL_S2):
        assert {lib[o].role for o in objects(s)} == {"train"}
        assert {lib[o].spec.object_set for o in objects(s)} == {"standard"}
    n_train = {o: len(e.train_poses) for o, e in lib.items()}
    assert all(
        pose_index(p) < n_train[p.split("/")[0]] for p in used[Split.TRAIN_S][0] | used[Split.VAL_S1][0]
    )
    assert all(pose_index(p) >= n_train[p.split("/")[0]] for p in used[Split.VAL_S2][0])
    assert not used[Split.VAL_S2][0] & used[Split.TRAIN_S][0]  # Val-S2 poses differ from Train-S poses
    assert {lib[o].role for o in objects(Split.TEST_S)} == {"test"}
    assert not objects(Split.TEST_S) & objects(Split.TRAIN_S)  # no Test-S object in Train-S
    assert {lib[o].spec.object_set for o in objects(Split.TEST_I)} == {"irregular"}
    assert used[Split.TRAIN_S][1] == {"train"}
    assert used[Split.VAL_S1][1] == used[Split.VAL_S2][1] == {"b1"}
    assert used[Split.TEST_S][1] == used[Split.TEST_I][1] == {"b2"}


def test_every_object_class_appears_and_task_regions_overlap(tiny_root):
    data = load_split(tiny_root, Split.TRAIN_S)
    classes = {i.class_id for r in data.images for i in r.of(Category.OBJECTS)}
    assert classes == {0, 1, 2, 3}
    # hammers: carry and use are both the whole handle (twins); the knife blade is in no task region
    assert set(PART_TABLE["hammer"]["shaft"][1]) == {"carry", "use"}
    assert PART_TABLE["knife"]["blade"][1] == ()


def _square_fg(name, size, colour):
    rgba = np.zeros((size, size, 4), np.uint8)
    rgba[...] = (*colour, 255)
    full = np.ones((size, size), bool)
    top = np.zeros((size, size), bool)
    top[: size // 2] = True
    layers = {
        Category.OBJECTS: [(0, full)],
        Category.GRASP_TYPES: [(1, top), (5, ~top)],
        Category.TASK_REGIONS: [(0, full)],
    }
    return Foreground(name, f"{name}/pose-00", "standard", rgba, layers)


def test_visible_area_clipping_on_two_overlapping_objects():
    bg = np.zeros((64, 96, 3), np.uint8)
    a, b = _square_fg("a", 40, (200, 0, 0)), _square_fg("b", 40, (0, 200, 0))
    # b covers the right half of a (x 20..40) and a's bottom-right quarter
    img, inst = composite(bg, [Placement(a, 1.0, 0, 0), Placement(b, 1.0, 20, 0)], min_visible=0.25)
    assert (img[10, 5] == (200, 0, 0)).all() and (img[10, 30] == (0, 200, 0)).all()
    objs = inst[Category.OBJECTS]
    assert len(objs) == 2
    area = [sum(polygon_area(p) for p in polys) for _, polys, _, _ in objs]
    assert area[0] == pytest.approx(20 * 40 - 40, rel=0.1)  # a keeps x 0..20 (contour area ~ 19 x 39)
    assert area[1] == pytest.approx(39 * 39, rel=0.05)
    xs = np.concatenate(objs[0][1])[:, 0]
    assert xs.max() < 20
    # each keeps its visible share of the pasted area: a about half, b all of it
    assert objs[0][3] == pytest.approx(0.5, abs=0.05) and objs[1][3] == 1.0
    # all of a's layers are clipped to its visible half
    parts_a = [p for p in inst[Category.GRASP_TYPES] if p[2] == "a/pose-00"]
    assert len(parts_a) == 2 and all(np.concatenate(polys)[:, 0].max() < 20 for _, polys, _, _ in parts_a)
    # with a threshold above a's visible share (0.5), a and all its layers are dropped
    _, inst2 = composite(bg, [Placement(a, 1.0, 0, 0), Placement(b, 1.0, 20, 0)], min_visible=0.6)
    assert [s for c in CATEGORIES for _, _, s, _ in inst2[c]] == ["b/pose-00"] * 4


def _digest(root):
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.is_file():
            h.update(str(p.relative_to(root)).encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def test_same_seed_same_bytes_with_one_and_two_workers(tmp_path):
    cfg = dict(scale=0.2, seed=11, splits=(Split.VAL_S1, Split.TEST_I))
    synthesize(tmp_path / "w1", SynthConfig(workers=1, **cfg))
    synthesize(tmp_path / "w2", SynthConfig(workers=2, **cfg))
    synthesize(tmp_path / "w1b", SynthConfig(workers=1, **cfg))
    assert _digest(tmp_path / "w1") == _digest(tmp_path / "w2") == _digest(tmp_path / "w1b")
    synthesize(tmp_path / "other", SynthConfig(workers=1, **{**cfg, "seed": 12}))
    assert _digest(tmp_path / "other") != _digest(tmp_path / "w1")


def test_real_foregrounds_folder_round_trip(tmp_path):
    n = export_builtin(tmp_path / "fg", seed=0, resolution=0.25)
    assert n > 100 and (tmp_path / "fg" / "manifest.json").is_file()
    code, out, err = run_cli("synth", tmp_path / "ds", "--scale", "0.2", "--foregrounds", tmp_path / "fg")
    assert code == 0, err
    assert check_dataset(tmp_path / "ds").clean


def test_synth_cli_refuses_bad_input(tmp_path):
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("x")
    code, _, err = run_cli("synth", tmp_path / "full")
    assert_one_line_error(code, err, 2, "not empty")
    code, _, err = run_cli("synth", tmp_path / "o", "--scale", "-1")
    assert_one_line_error(code, err, 2, "--scale")
    code, _, err = run_cli("synth", tmp_path / "o", "--foregrounds", tmp_path / "missing")
    assert_one_line_error(code, err, 2, "manifest")
    assert not (tmp_path / "o").exists()


def test_mini_preset_objects_are_larger_and_fewer_than_at_a_quarter(tmp_path):
    """The mini preset's objects are at half size on quarter-size canvases (half as many per
    image); ``--object-resolution 0.25`` gives back the quarter-size objects and ``--resolution``
    alone the thesis's proportions (Table 3.3's counts). The manifest says which."""
    import json

    from momaviz.data.split_stats import instance_sizes
    from momaviz.synth.generate import SPEC_GROUPS

    cfg = dict(scale=0.5, seed=2, splits=(Split.VAL_S1,))
    synthesize(tmp_path / "mini", SynthConfig(**cfg))
    synthesize(tmp_path / "quarter", SynthConfig(object_resolution=0.25, **cfg))
    sizes = {}
    for name in ("mini", "quarter"):
        data = load_split(tmp_path / name, Split.VAL_S1)
        assert {(r.width, r.height) for r in data.images} <= {(480, 270), (240, 135), (120, 135), (135, 120)}
        sizes[name] = instance_sizes(data.images)
    for c in CATEGORIES:
        assert sizes["mini"][c.value].median_px2 > 2.5 * sizes["quarter"][c.value].median_px2
    g = sizes["mini"][Category.GRASP_TYPES.value]
    assert g.share_under_64_px2 < 0.1 < sizes["quarter"][Category.GRASP_TYPES.value].share_under_64_px2
    gen = json.loads((tmp_path / "mini" / "dataset.json").read_text())["generator"]
    assert gen["resolution"] == 0.25 and gen["object_resolution"] == 0.5
    assert gen["objects_per_image"] == [[3, 5], [3, 5], [1, 3], [1, 2]]
    thesis = SynthConfig(resolution=0.5)
    assert thesis.object_res == 0.5 and [thesis.objects(i) for i in range(4)] == [
        g.objects for g in SPEC_GROUPS
    ]
    code, _, err = run_cli("synth", tmp_path / "bad", "--object-resolution", "0")
    assert_one_line_error(code, err, 2, "--object-resolution")
