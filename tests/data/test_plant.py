"""``momaviz plant``: known errors of each kind at the rate asked, said exactly in planted.json,
the same errors for the same seed, a copy that passes check, the original untouched."""

import json

from momaviz.data.check import check_dataset
from momaviz.data.dataset import annotation_path, load_split
from momaviz.data.plant import PLANTED, plant_errors, read_planted
from momaviz.data.taxonomy import CATEGORIES, Split

from ..conftest import assert_one_line_error, run_cli

S = Split.VAL_S1


def test_errors_are_planted_at_the_rate_and_said_exactly(tiny_root, tmp_path):
    before = {c: annotation_path(tiny_root, S, c).read_bytes() for c in CATEGORIES}
    doc = plant_errors(tiny_root, tmp_path / "p", 0.1, seed=5, splits=(S,))
    clean, dirty = load_split(tiny_root, S), load_split(tmp_path / "p", S)
    for c in CATEGORIES:
        n = sum(len(r.of(c)) for r in clean.images)
        per = {
            k: sum(e.kind == k and e.category == c.value for e in doc.errors) for k in ("missing", "spurious")
        }
        assert per["missing"] == round(0.1 * n)
        removed = sum(len(r.of(c)) for r in clean.images) - sum(len(r.of(c)) for r in dirty.images)
        assert removed == per["missing"] - per["spurious"]
    ids = {(c, r.id, g.id): g for c in CATEGORIES for r in dirty.images for g in r.of(c)}
    orig = {(c, r.id, g.id): g for c in CATEGORIES for r in clean.images for g in r.of(c)}
    for e in doc.errors:
        key = (next(c for c in CATEGORIES if c.value == e.category), e.image_id, e.annotation_id)
        if e.kind == "missing":
            assert key not in ids and key in orig
        elif e.kind == "spurious":
            assert key in ids and key not in orig
        elif e.kind == "wrong_class":
            assert ids[key].class_id != orig[key].class_id
        else:
            assert ids[key].bbox_xywh != orig[key].bbox_xywh
    assert read_planted(tmp_path / "p" / PLANTED) == doc
    assert {c: annotation_path(tiny_root, S, c).read_bytes() for c in CATEGORIES} == before  # untouched
    report = check_dataset(tmp_path / "p")
    assert report.clean, [f.message for f in report.errors][:3]


def test_the_same_seed_plants_the_same_errors(tiny_root, tmp_path):
    for name in ("a", "b"):
        code, out, err = run_cli(
            "plant", tiny_root, tmp_path / name, "--rate", "0.1", "--seed", "2", "--split", "val-s1"
        )
        assert code == 0, err
        assert "errors planted" in out
    for c in CATEGORIES:
        assert (
            annotation_path(tmp_path / "a", S, c).read_bytes()
            == annotation_path(tmp_path / "b", S, c).read_bytes()
        )
    a = json.loads((tmp_path / "a" / PLANTED).read_text())
    assert a == json.loads((tmp_path / "b" / PLANTED).read_text()) and a["errors"]


def test_bad_rates_and_roots_are_refused(tiny_root, tmp_path):
    code, _, err = run_cli("plant", tiny_root, tmp_path / "x", "--rate", "0.5")
    assert_one_line_error(code, err, 2, "--rate must be in (0, 0.2]")
    code, _, err = run_cli("plant", tmp_path / "nothing", tmp_path / "y")
    assert code != 0 and "Traceback" not in err
    assert not (tmp_path / "x").exists() and not (tmp_path / "y").exists()
