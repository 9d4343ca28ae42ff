import shutil

import pytest

from momaviz.data.taxonomy import CATEGORIES, Category, Split
from momaviz.errors import PredictionsError
from momaviz.predictions.store import GroundTruthHeads, load_predictions, predictions_file, write_predictions


def test_load_reads_every_file_there_and_records_where_it_came_from(tiny_root, oracle_dir):
    preds = load_predictions(tiny_root, oracle_dir, (Split.VAL_S1, Split.TEST_I), CATEGORIES)
    assert set(preds) == {(s, c) for s in (Split.VAL_S1, Split.TEST_I) for c in CATEGORIES}
    assert preds.files[(Split.VAL_S1, Category.OBJECTS)] == oracle_dir / "val-s1" / "objects.json"
    assert preds.from_files and preds.get(Split.VAL_S1, Category.OBJECTS)


def test_a_missing_file_is_absent_not_empty(tiny_root, oracle_dir, tmp_path):
    d = tmp_path / "p"
    shutil.copytree(oracle_dir, d)
    (d / "val-s1" / "objects.json").unlink()
    preds = load_predictions(tiny_root, d, (Split.VAL_S1,), CATEGORIES)
    assert preds.get(Split.VAL_S1, Category.OBJECTS) is None
    assert preds.categories() == (Category.GRASP_TYPES, Category.TASK_REGIONS)


def test_the_split_folder_may_use_the_thesis_spelling(oracle_dir, tmp_path):
    (tmp_path / "Val-S1").mkdir()
    shutil.copy(oracle_dir / "val-s1" / "objects.json", tmp_path / "Val-S1" / "objects.json")
    assert predictions_file(tmp_path, Split.VAL_S1, Category.OBJECTS) == tmp_path / "Val-S1" / "objects.json"


def test_write_then_load_gives_the_same_entries(tiny_root, oracle_dir, tmp_path):
    preds = load_predictions(tiny_root, oracle_dir, (Split.VAL_S2,), CATEGORIES)
    write_predictions(tmp_path / "again", preds)
    back = load_predictions(tiny_root, tmp_path / "again", (Split.VAL_S2,), CATEGORIES)
    assert back.entries == preds.entries


def test_a_missing_folder_is_a_predictions_error(tiny_root, tmp_path):
    with pytest.raises(PredictionsError, match="predictions folder not found"):
        load_predictions(tiny_root, tmp_path / "nope", (Split.VAL_S1,), CATEGORIES)


def test_ground_truth_heads_are_read_once(tiny_root):
    heads = GroundTruthHeads(tiny_root)
    assert heads.get(Split.VAL_S1, Category.OBJECTS) is heads.get(Split.VAL_S1, Category.OBJECTS)


def test_a_stem_two_images_share_is_refused_not_guessed(tiny_copy, oracle_dir, tmp_path):
    """0001.jpg and 0001.png both in the ground truth: an entry keyed by the stem "000001" could be
    either. It is one line naming both files and the --match-by to use, never scored on the first."""
    import json
    import shutil

    from ..conftest import assert_one_line_error, run_cli

    ann = tiny_copy / "val-s1" / "annotations"
    for c in ("objects", "grasp_types", "task_regions"):
        d = json.loads((ann / f"{c}.json").read_text())
        d["images"][1]["file_name"] = "000001.png"
        (ann / f"{c}.json").write_text(json.dumps(d))
    shutil.copy(
        tiny_copy / "val-s1" / "images" / "000002.jpg", tiny_copy / "val-s1" / "images" / "000001.png"
    )
    src = json.loads((oracle_dir / "val-s1" / "objects.json").read_text())
    first = [e for e in src if e["image_id"] in (1, 2)]
    pred = tmp_path / "p" / "val-s1"
    pred.mkdir(parents=True)
    (pred / "objects.json").write_text(json.dumps([{**e, "image_id": "000001"} for e in first]))
    code, _, err = run_cli("eval", tiny_copy, "--predictions", tmp_path / "p", "--split", "val-s1",
                           "-o", tmp_path / "r.json")  # fmt: skip
    assert_one_line_error(code, err, 1, "'000001' is ambiguous", "000001.jpg", "000001.png", "--match-by")
    names = {1: "000001.jpg", 2: "000001.png"}
    (pred / "objects.json").write_text(json.dumps([{**e, "file_name": names[e["image_id"]]} for e in first]))
    code, _, err = run_cli("eval", tiny_copy, "--predictions", tmp_path / "p", "--split", "val-s1",
                           "--match-by", "file_name", "-o", tmp_path / "r.json")  # fmt: skip
    assert code == 0, err
