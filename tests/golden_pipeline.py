"""The golden pipeline: synth -> a few training iterations -> predict -> eval -> tables -> analyze ->
recordings (view, eval, analyze, compare, detect, curves) -> export and import, through the CLI, on
a tiny set with fixed seeds.

``run(tmp)`` returns {name: text} for every output (JSON and markdown with wall times and temporary
paths masked; recordings as a digest of their content without Rerun's time-based row ids). The
golden values live in ``tests/golden/``; ``python -m tests.golden_pipeline`` rewrites them (only do
that when a change of output is intended, and say so in the commit).
"""

from __future__ import annotations

import hashlib
import json
import re
import sys
import tempfile
from pathlib import Path

GOLDEN = Path(__file__).parent / "golden"
_TIME_KEYS = re.compile(r"seconds|wall|_time$|images_per_second|elapsed")


def _mask(obj: object, tmp: str) -> object:
    if isinstance(obj, dict):
        return {k: ("<masked>" if _TIME_KEYS.search(k) else _mask(v, tmp)) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_mask(v, tmp) for v in obj]
    if isinstance(obj, str):
        return obj.replace(tmp, "<TMP>")
    return obj


def _json_text(path: Path, tmp: str) -> str:
    return json.dumps(_mask(json.loads(path.read_text()), tmp), indent=1, sort_keys=False) + "\n"


def recording_digest(path: Path) -> str:
    """sha256 of every chunk's data without Rerun's time-based row ids, chunks in a stable order."""
    import pyarrow as pa
    from rerun.chunk import RrdReader

    out = []
    for ch in RrdReader(path).store().stream().to_chunks():
        rb = ch.to_record_batch()
        keep = [n for n in rb.schema.names if n != "rerun.controls.RowId"]
        out.append((ch.entity_path, repr(pa.Table.from_batches([rb]).select(keep).to_pylist())))
    h = hashlib.sha256()
    for e, t in sorted(out):
        h.update(e.encode())
        h.update(t.encode())
    return h.hexdigest() + "\n"


def recording_shape(path: Path) -> str:
    """Every entity of a recording with its rows and columns: what a model's floating point cannot
    change (``detect`` and ``curves`` draw what a trained model computed; their values are not
    compared, their layout is)."""
    from rerun.chunk import RrdReader

    rows: dict[str, int] = {}
    cols: dict[str, set[str]] = {}
    for ch in RrdReader(path).store().stream().to_chunks():
        e = str(ch.entity_path)
        rows[e] = rows.get(e, 0) + ch.num_rows
        cols.setdefault(e, set()).update(n for n in ch.to_record_batch().schema.names if "RowId" not in n)
    return "".join(f"{e} rows={rows[e]} columns={sorted(cols[e])}\n" for e in sorted(rows))


def _mask_yaml_digests(obj: object) -> object:
    """A provenance entry of a YAML file holds the file's sha256, and a data.yaml holds its absolute
    (temporary) path: that digest is masked, the path already is."""
    if isinstance(obj, dict):
        if str(obj.get("path", obj.get("data_yaml", ""))).endswith(".yaml") and "sha256" in obj:
            obj = {**obj, "sha256": "<masked>"}
        return {k: _mask_yaml_digests(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_mask_yaml_digests(v) for v in obj]
    return obj


def files_digest(root: Path, tmp: str) -> str:
    """Every file under ``root`` (path and sha256; JSON with temporary paths and times masked)."""
    lines = []
    for p in sorted(q for q in root.rglob("*") if q.is_file()):
        data = p.read_bytes()
        if p.suffix in (".json", ".yaml"):
            text = data.decode().replace(tmp, "<TMP>")
            if p.suffix == ".json":
                text = json.dumps(_mask_yaml_digests(_mask(json.loads(text), tmp)), sort_keys=False)
            data = text.encode()
        lines.append(f"{p.relative_to(root)} {hashlib.sha256(data).hexdigest()}\n")
    return "".join(lines)


def run(tmp: Path) -> dict[str, str]:
    from click.testing import CliRunner

    from momaviz.cli import main
    from momaviz.data.dataset import load_split
    from momaviz.data.taxonomy import EVAL_SPLITS
    from momaviz.predictions.oracle import write_oracle_predictions

    tmp = Path(tmp)

    def cli(*args: object) -> str:
        r = CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)
        assert r.exit_code == 0, (args, r.stdout, r.stderr)
        return r.stdout

    d = tmp / "ds"
    cli("synth", d, "--preset", "mini", "--scale", "0.1", "--seed", "5")
    ck = tmp / "m.pt"
    cli(
        "train", d, "--backbone", "mobilenet_v3_large", "--min-size", "64", "--max-size", "96",
        "--batch-size", "2", "--max-iters", "2", "--optimizer", "adamw", "--lr", "3e-3", "-o", ck,
    )  # fmt: skip
    cli("predict", d, "--checkpoint", ck, "--score-threshold", "0.0", "-o", tmp / "pred")
    oracle = tmp / "oracle"
    write_oracle_predictions(oracle, {s: load_split(d, s) for s in EVAL_SPLITS}, seed=1)
    out: dict[str, str] = {}
    cli("eval", d, "--predictions", tmp / "pred", "--name", "trained", "--protocol", "coco",
        "-o", tmp / "r_trained.json")  # fmt: skip
    cli("eval", d, "--checkpoint", ck, "--name", "ckpt", "--protocol", "coco", "--splits", "val-s1",
        "-o", tmp / "r_ckpt.json")  # fmt: skip
    stdout = cli("eval", d, "--predictions", oracle, "--name", "oracle", "-o", tmp / "r_oracle.json",
                 "--rrd", tmp / "e.rrd", "--rrd-limit", "3")  # fmt: skip
    out["eval_oracle_stdout.txt"] = stdout.replace(str(tmp), "<TMP>")
    cli("tables", tmp / "r_trained.json", tmp / "r_oracle.json", "--reference", "thesis",
        "-o", tmp / "tables.md")  # fmt: skip
    cli("analyze", d, "--predictions", oracle, "--name", "oracle", "-o", tmp / "a.json",
        "--rrd", tmp / "a.rrd", "--rrd-limit", "3")  # fmt: skip
    cli("view", d, "--split", "val-s1", "--limit", "3", "--check", "-o", tmp / "v.rrd")
    oracle2 = tmp / "oracle2"
    write_oracle_predictions(oracle2, {s: load_split(d, s) for s in EVAL_SPLITS}, seed=2)
    stdout = cli("compare", d, "--predictions", oracle, "--predictions", oracle2, "--name", "oracle",
                 "--name", "oracle2", "--splits", "val-s1", "--limit", "3", "-o", tmp / "c.rrd")  # fmt: skip
    out["compare_stdout.txt"] = stdout.replace(str(tmp), "<TMP>")
    stdout = cli("detect", d / "val-s1" / "images", "--checkpoint", ck, "--min-size", "64", "--max-size", "96",
                 "-o", tmp / "d.rrd")  # fmt: skip
    out["detect_stdout.txt"] = stdout.replace(str(tmp), "<TMP>")
    cli("curves", ck, "-o", tmp / "k.rrd")
    for n in ("d", "k"):
        out[f"{n}.rrd.shape"] = recording_shape(tmp / f"{n}.rrd")
    cli("export", "yolo", d, tmp / "yolo", "--category", "grasp_types", "--split", "val-s1", "--link", "copy")
    out["export_yolo.files"] = files_digest(tmp / "yolo", str(tmp))
    ann = d / "val-s1" / "annotations"
    cli("import", "coco", tmp / "from_coco", "--split", "val-s1",
        ",".join(str(ann / f"{c}.json") for c in ("objects", "grasp_types", "task_regions")),
        d / "val-s1" / "images", "--link", "copy")  # fmt: skip
    out["import_coco.files"] = files_digest(tmp / "from_coco", str(tmp))
    cli("import", "yolo", tmp / "from_yolo", "--data", tmp / "yolo" / "data.yaml", "--category", "grasp_types",
        "--link", "copy")  # fmt: skip
    out["import_yolo.files"] = files_digest(tmp / "from_yolo", str(tmp))
    for n in ("r_trained", "r_ckpt", "r_oracle", "a"):
        out[f"{n}.json"] = _json_text(tmp / f"{n}.json", str(tmp))
    out["tables.md"] = (tmp / "tables.md").read_text().replace(str(tmp), "<TMP>")
    out["a.md"] = (tmp / "a.md").read_text()
    for n in ("e", "a", "v", "c"):
        out[f"{n}.rrd.sha256"] = recording_digest(tmp / f"{n}.rrd")
    return out


def main() -> None:
    with tempfile.TemporaryDirectory() as t:
        outs = run(Path(t))
    GOLDEN.mkdir(exist_ok=True)
    for name, text in outs.items():
        (GOLDEN / name).write_text(text)
    print(f"wrote {len(outs)} golden files to {GOLDEN}", file=sys.stderr)


if __name__ == "__main__":
    main()
