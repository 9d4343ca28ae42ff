import pytest

from .conftest import assert_one_line_error, run_cli


def test_help_lists_every_command():
    code, out, _ = run_cli("--help")
    assert code == 0
    for cmd in (
        "synth",
        "check",
        "view",
        "train",
        "predict",
        "eval",
        "tables",
        "analyze",
        "demo",
        "foregrounds",
        "compare",
        "curves",
        "detect",
        "export",
        "import",
        "audit",
        "plant",
    ):
        assert f"  {cmd} " in out


def test_choices_come_from_the_enums():
    _, out, _ = run_cli("eval", "--help")
    assert "[thesis|coco]" in out and "[hotcoco|pycocotools]" in out
    _, out, _ = run_cli("train", "--help")
    assert "[madnet|maskrcnn|fcn]" in out and "[shared|per-head]" in out


def test_eval_needs_exactly_one_source(tiny_root):
    code, _, err = run_cli("eval", tiny_root)
    assert_one_line_error(code, err, 2, "exactly one of --predictions")


def test_a_bad_rrd_limit_is_refused_before_any_work(tiny_root, oracle_dir, tmp_path):
    args = (
        "--predictions",
        oracle_dir,
        "--rrd",
        tmp_path / "x.rrd",
        "--rrd-limit",
        "-1",
        "-o",
        tmp_path / "r.json",
    )
    code, _, err = run_cli("eval", tiny_root, *args)
    assert_one_line_error(code, err, 2, "--rrd-limit")
    assert not (tmp_path / "r.json").exists()


@pytest.mark.parametrize("split", ["val-s7", "Val S1"])
def test_an_unknown_split_is_a_one_line_usage_error(tiny_root, oracle_dir, split):
    code, _, err = run_cli("eval", tiny_root, "--predictions", oracle_dir, "--splits", split)
    assert_one_line_error(code, err, 2)


def test_splits_take_either_spelling_and_commas(tiny_root, oracle_dir, tmp_path):
    out = tmp_path / "r.json"
    code, stdout, err = run_cli(
        "eval", tiny_root, "--predictions", oracle_dir, "--splits", "Val-S1,test-i", "-o", out
    )
    assert code == 0, err
    assert "Val-S1" in stdout and "Test-I" in stdout and "Val-S2" not in stdout
