import pytest

from momaviz.data import taxonomy as tx
from momaviz.errors import UsageError


def test_classes_in_thesis_order_and_ids():
    assert tx.CLASSES[tx.Category.OBJECTS] == ("bottle", "cup", "hammer", "knife")
    assert tx.CLASSES[tx.Category.TASK_REGIONS] == ("carry", "handover", "use")
    assert len(tx.CLASSES[tx.Category.GRASP_TYPES]) == 7
    assert tx.coco_id(tx.Category.GRASP_TYPES, "adducted_thumb") == 1
    assert tx.class_name(tx.Category.GRASP_TYPES, 7) == "prismatic_4_finger"
    for c in tx.CATEGORIES:
        assert len(set(tx.COLORS[c])) == len(tx.CLASSES[c])


@pytest.mark.parametrize("name", ["Val-S1", "val-s1", "VAL_S1", " val-s1 "])
def test_parse_split_accepts_both_spellings(name):
    assert tx.parse_split(name) is tx.Split.VAL_S1
    assert tx.Split.VAL_S1.display == "Val-S1"


def test_parse_split_unknown():
    with pytest.raises(UsageError, match="unknown split 'val-s3'"):
        tx.parse_split("val-s3")
