import json
import re

import pytest

from momaviz.data.dataset import load_split
from momaviz.data.taxonomy import CLASSES, EVAL_SPLITS, Category
from momaviz.pipelines import evaluate_dir
from momaviz.predictions.oracle import write_oracle_predictions
from momaviz.report import Format, render, rows_from_results, rows_from_thesis, thesis_reference
from momaviz.scoring.results import write_results_file

from ..conftest import assert_one_line_error, run_cli


def _parse_md_tables(md: str) -> dict[str, list[list[str]]]:
    tables, current = {}, None
    for line in md.splitlines():
        m = re.match(r"## Table (4\.\d)", line)
        if line.startswith("## ") and not m:
            current = None  # e.g. the totals block
        if m:
            current = m.group(1)
            tables[current] = []
        elif current and line.startswith("| ") and not line.startswith("| Model"):
            cells = [re.sub(r" \[[a-z]\]$", "", c.strip().strip("*")) for c in line.strip("|").split("|")]
            tables[current].append(cells)  # footnote markers ("Test-S [a]") dropped
    return tables


def test_thesis_numbers_reproduce_tables_4_1_to_4_9():
    ref = thesis_reference()
    tables = _parse_md_tables(render(rows_from_thesis(ref), Format.MD))
    assert sorted(tables) == [f"4.{i}" for i in range(1, 10)]
    for t in ref["per_class"]:
        rows = tables[t["table"]]
        names = list(CLASSES[Category(t["category"])]) + ["all"]
        for model, sets in t["models"].items():
            for set_name, vals in sets.items():
                label = "Average mAP" if set_name == "average" else set_name
                row = next(r for r in rows if r[0] == f"{model} (thesis)" and r[1] == label)
                assert [float(x) for x in row[2:]] == pytest.approx([vals[n] for n in names], abs=5e-4)
    for t in ref["summary"]:
        rows = tables[t["table"]]
        for model, v in t["models"].items():
            row = next(r for r in rows if r[0] == f"{model} (thesis)")
            assert row[1] == str(v["epochs"]) and row[2] == str(v["batch_size"])
            assert row[3].removesuffix(" †") == v["training_time"]
            assert row[3].endswith("†") == v["training_time_is_average_of_joint_run"]
            assert float(row[4]) == pytest.approx(v["gpu_memory_gb"])
            assert [float(x) for x in row[5:9]] == pytest.approx(
                [v[k] for k in ("val_map_boxes", "val_map_masks", "test_map_boxes", "test_map_masks")],
                abs=5e-4,
            )


def test_best_value_per_set_is_bold():
    md = render(rows_from_thesis(), Format.MD)
    section = md.split("## Table 4.2")[1].split("## Table")[0]
    lines = [ln for ln in section.splitlines() if "| Val-S1 |" in ln]
    last = {ln.split("|")[1].strip(): ln.rstrip(" |").split("|")[-1].strip() for ln in lines}
    # Val-S1 "All" of grasp types: MAD-Net 0.994 is the best of the four models
    assert last["MAD-Net (thesis)"] == "**0.994**"
    assert not last["Mask R-CNN (thesis)"].startswith("**")


@pytest.fixture(scope="module")
def per_category_results(tiny_root, tmp_path_factory):
    """Three single-category results files of one model name (as three Mask R-CNNs would give)."""
    d = tmp_path_factory.mktemp("res")
    pred = d / "pred"
    write_oracle_predictions(pred, {s: load_split(tiny_root, s) for s in EVAL_SPLITS})
    paths = []
    for c in Category:
        doc = evaluate_dir(tiny_root, "Mask R-CNN", pred, categories=(c,))
        p = d / f"maskrcnn-{c.value}.json"
        write_results_file(p, doc)
        paths.append(p)
    return paths


def test_single_category_files_merge_into_one_row(per_category_results):
    rows = rows_from_results(per_category_results)
    assert len(rows) == 1 and rows[0].name == "Mask R-CNN"
    assert {c for _, c in rows[0].per_class} == set(Category)
    md = render(rows, Format.MD)
    assert md.count("| Mask R-CNN | Val-S1 |") == 6
    # no training metadata in prediction-file results: shown as n/a, never 0
    section = md.split("## Table 4.7")[1]
    line = next(ln for ln in section.splitlines() if ln.startswith("| Mask R-CNN |"))
    assert line.startswith("| Mask R-CNN | n/a | n/a | n/a | n/a |")  # epochs, batch, time, GPU memory


def test_tables_cli_formats_and_reference(per_category_results, tmp_path):
    out = tmp_path / "t.md"
    code, _, err = run_cli("tables", *per_category_results, "--reference", "thesis", "-o", out)
    assert code == 0, err
    text = out.read_text()
    assert "Mask R-CNN (thesis)" in text and "| Mask R-CNN | Test-I |" in text
    code, stdout, _ = run_cli("tables", *per_category_results, "--format", "json")
    assert code == 0 and json.loads(stdout)[0]["table"] == "4.1"
    code, stdout, _ = run_cli("tables", *per_category_results, "--format", "csv")
    assert code == 0 and stdout.startswith("Table 4.1,")
    a = run_cli("tables", *per_category_results, "--reference", "thesis")[1]
    b = run_cli("tables", *per_category_results, "--reference", "thesis")[1]
    assert a == b


def test_tables_bad_input(tmp_path, per_category_results):
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    code, _, err = run_cli("tables", bad)
    assert_one_line_error(code, err, 2, "bad.json", "not a momaviz results file")
    code, _, err = run_cli("tables", per_category_results[0], per_category_results[0])
    assert_one_line_error(code, err, 2, "two files")
    code, _, err = run_cli("tables")
    assert_one_line_error(code, err, 2, "results file")


def test_summary_cells_format_epochs_and_memory():
    from momaviz.report import ModelRow

    rows = [
        ModelRow("a", summary={Category.OBJECTS: {"epochs": 13.0, "batch_size": 4, "gpu_memory_gb": 2.0}}),
        ModelRow("b", summary={Category.OBJECTS: {"epochs": 2.5, "batch_size": 2}}),
    ]
    md = render(rows, Format.MD).split("## Table 4.7")[1]
    assert "| a | 13 | 4 | n/a | 2.00 |" in md and "| b | 2.50 | 2 | n/a | n/a |" in md


def test_the_thesis_slips_are_footnoted_next_to_their_rows_and_totals_compare_runs():
    from momaviz.report import build_tables

    md = build_tables([], reference="thesis")
    t43 = md.split("## Table 4.3")[1].split("## Table 4.4")[0]
    assert "| Mask R-CNN (thesis) | Test-S [a] |" in t43
    assert "the printed All 0.829 is not the mean of its classes (0.821)" in t43
    assert "below Mask R-CNN's 0.804" in t43  # task-region boxes: MAD-Net 0.797 on average
    assert "| YOLACT (thesis) | Test-I [" in t43 and "identical to Test-S in 5 of the six" in t43
    assert "12:20:47 in Sec. 4.2.5 and 12:20:48 in Sec. 4.3" in md.split("## Table 4.7")[1]
    totals = md.split("## Totals")[1]
    assert "| MAD-Net (thesis) | 12:20:48 | 8.50 | 0.505 |" in totals
    assert "| Mask R-CNN (thesis) | 24:26:10 |" in totals


def test_totals_of_a_users_joint_and_per_category_runs_with_the_ratio():
    from momaviz.data.taxonomy import CATEGORIES
    from momaviz.report.errata import totals_rows
    from momaviz.report.thesis import ModelRow

    joint = ModelRow("MAD-Net (mine)", joint=True)
    joint.summary = {
        c: {"training_time": "00:20:00", "gpu_memory_gb": 3.0} for c in CATEGORIES
    }  # a third each
    three = ModelRow("Mask R-CNN (mine)")
    three.summary = {c: {"training_time": t, "gpu_memory_gb": g}
                     for c, t, g in zip(CATEGORIES, ("00:30:00", "00:40:00", "00:50:00"), (2.0, 2.5, 2.2), strict=True)}  # fmt: skip
    rows = totals_rows([joint, three], {})
    assert rows == [
        ["MAD-Net (mine)", "01:00:00", "3.00", "0.500"],
        ["Mask R-CNN (mine)", "02:00:00", "2.50", "n/a"],
    ]


def test_eval_checkpoint_records_speed_apart_from_the_scores_and_the_tables_show_it(
    trained, tiny_root, tmp_path
):
    from tests.conftest import run_cli

    docs = []
    for name in ("a", "b"):
        code, _, err = run_cli("eval", tiny_root, "--checkpoint", trained, "--split", "val-s1", "--name", "speed",
                               "-o", tmp_path / f"{name}.json")  # fmt: skip
        assert code == 0, err
        docs.append(json.loads((tmp_path / f"{name}.json").read_text()))
    t = docs[0]["timing"]["predict"]
    assert t["images"] == len(load_split(tiny_root, EVAL_SPLITS[0]).images) and t["checkpoints"] == 1
    assert t["images_per_second"] > 0 and t["device"] == "cpu" and t["batch_size"] == 4
    assert (t["min_size"], t["max_size"]) == (64, 128)
    assert docs[0]["splits"] == docs[1]["splits"]  # same command, same scores; only the timing moves
    md = build_tables_for([tmp_path / "a.json"])
    t47 = md.split("## Table 4.7")[1].split("## Table 4.8")[0]
    assert "Inference (img/s)" in t47 and f"| {t['images_per_second']:.1f} |" in t47.replace("**", "")
    assert "~5 (paper)" in t47 and ">30 (paper)" in t47


def build_tables_for(paths):
    from momaviz.report import build_tables

    return build_tables(paths, reference="thesis")


def test_terminal_tables_keep_whole_class_names_and_fit_100_columns(tiny_root, oracle_dir, tmp_path):
    code, out, err = run_cli("eval", tiny_root, "--predictions", oracle_dir, "-o", tmp_path / "r.json")
    assert code == 0, err
    lines = out.splitlines()
    table = lines[: next(i for i, ln in enumerate(lines) if ln.startswith("results written"))]
    assert max(len(ln) for ln in table) <= 100, max(table, key=len)
    for names in CLASSES.values():
        for n in names:
            assert any(ln.startswith(n + " ") for ln in table), n  # a row of its own, the whole name
    assert "n/a: no ground truth" in out and "Average mAP" in table[3]


def test_device_auto_picks_the_cpu_here(tiny_root, tmp_path):
    import torch

    from momaviz.errors import UsageError
    from momaviz.models.config import resolve_device

    assert resolve_device("auto") == ("cuda" if torch.cuda.is_available() else "cpu")
    with pytest.raises(UsageError, match="not a device"):
        resolve_device("gpu")
    if not torch.cuda.is_available():
        with pytest.raises(UsageError, match="no CUDA device"):
            resolve_device("cuda")
        code, out, err = run_cli("train", tiny_root, "--backbone", "resnet18", "--min-size", "64", "--max-size",
                                 "96", "--workers", "0", "--max-iters", "1", "-o", tmp_path / "m.pt")  # fmt: skip
        assert code == 0, err
        assert "on cpu)" in out
