import shutil

import pytest

from momaviz.errors import PredictionsError
from momaviz.predictions import GroundTruthHeads, load_predictions, predictions_file, write_predictions
from momaviz.taxonomy import CATEGORIES, Category, Split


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
