import numpy as np
import pytest

from momaviz.errors import DatasetError
from momaviz.io import atomic_path, dumps_json, read_json, write_json_atomic


def test_a_failed_write_leaves_neither_the_file_nor_a_temporary(tmp_path):
    target = tmp_path / "out.json"
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []


def test_a_write_replaces_the_file_whole(tmp_path):
    target = tmp_path / "out.json"
    target.write_text("old")
    write_json_atomic(target, {"a": 1})
    assert target.read_text() == '{"a":1}\n'


def test_numpy_values_encode_as_plain_json():
    assert (
        dumps_json({"x": np.float32(0.5), "y": np.arange(3), "z": np.int64(2)})
        == '{"x":0.5,"y":[0,1,2],"z":2}'
    )


def test_malformed_json_names_file_line_and_column(tmp_path):
    p = tmp_path / "bad.json"
    p.write_text('{\n  "a": }')
    with pytest.raises(DatasetError, match=r"bad.json: malformed JSON at line 2 column"):
        read_json(p, DatasetError)


def test_a_missing_file_names_what_was_expected(tmp_path):
    with pytest.raises(DatasetError, match="manifest not found"):
        read_json(tmp_path / "dataset.json", DatasetError, "manifest")


def test_read_json_takes_what_the_standard_library_takes(tmp_path):
    """msgspec reads first; what it refuses (NaN, integers past 64 bits) still reads as the standard
    library reads it, and malformed JSON still names line and column."""
    import math

    p = tmp_path / "x.json"
    p.write_text('{"a": [1, NaN], "b": 123456789012345678901234567890, "c": 0.1}')
    got = read_json(p, DatasetError)
    assert math.isnan(got["a"][1]) and got["b"] == 123456789012345678901234567890 and got["c"] == 0.1
    p.write_text('{"a": [1,\n 2,, 3]}')
    with pytest.raises(DatasetError, match=r"x.json: malformed JSON at line 2 column 4"):
        read_json(p, DatasetError)
