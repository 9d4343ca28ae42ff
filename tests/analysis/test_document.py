"""analysis_doc: the typed analysis document reads the files earlier versions wrote, writes them
back byte for byte, and refuses what is not one in one line."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from momaviz.analysis.document import AnalysisDoc, analysis_json, read_analysis_file
from momaviz.data.taxonomy import Category
from momaviz.errors import UsageError
from momaviz.report.text import analysis_markdown, slices_tables

DOCS = Path(__file__).parents[1] / "fixtures" / "documents"


def test_a_file_of_the_previous_version_loads_and_writes_back_the_same_bytes():
    path = DOCS / "analysis-0.x.json"
    doc = read_analysis_file(path)
    assert isinstance(doc, AnalysisDoc) and doc.model == "oracle"
    assert analysis_json(doc) == path.read_bytes()
    ca = doc.of("val-s1", Category.GRASP_TYPES)
    assert ca is not None and ca.twins is not None and ca.twins.verdict
    assert set(ca.errors) == {"bbox", "segm"} and ca.slices


def test_a_file_from_before_slices_loads_with_none():
    doc = read_analysis_file(DOCS / "analysis-pre-slices.json")
    ca = doc.of("val-s1", Category.OBJECTS)
    assert ca is not None and ca.slices == {}
    assert "Errors (masks, IoU 0.5)" in analysis_markdown(doc, "old")
    with pytest.raises(UsageError, match="no slices in these files"):
        slices_tables([DOCS / "analysis-pre-slices.json"])


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ("{", "malformed JSON"),
        ('{"splits": []}', "not an analysis file"),
        ('{"twin_iou": 0.9, "splits": {}, "schema_version": 7}', "schema version 7"),
    ],
)
def test_what_is_not_an_analysis_file_is_one_line(tmp_path, text, needle):
    p = tmp_path / "x.json"
    p.write_text(text)
    with pytest.raises(UsageError, match=needle) as e:
        read_analysis_file(p)
    assert str(p) in str(e.value) and "\n" not in str(e.value)
    with pytest.raises(UsageError, match="not found"):
        read_analysis_file(tmp_path / "none.json")


def test_the_recording_menus_stay_out_of_the_file():
    doc = read_analysis_file(DOCS / "analysis-0.x.json")
    from momaviz.analysis.document import MenuObject

    sb = doc.splits["val-s1"]
    assert sb.grasp_menu is not None
    sb.grasp_menu.menus = {1: [MenuObject("hammer", 0.9, {}, [0.0, 0.0, 1.0, 1.0])]}
    assert "menus" not in json.loads(analysis_json(doc))["splits"]["val-s1"]["grasp_menu"]
