"""The thesis's comparison tables (4.1-4.9) from results files, with the published numbers beside."""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from enum import StrEnum
from importlib import resources
from pathlib import Path
from typing import Any

from msgspec import UNSET

from ..data.taxonomy import CATEGORIES, CLASSES, EVAL_SPLITS, Category, Split, parse_split
from ..errors import ResultsError, UsageError
from ..scoring.results import ResultsDoc, load_results_file
from .errata import TOTALS_HEADER, hms, thesis_notes, totals_rows

SETS = (*(s.display for s in EVAL_SPLITS), "Average mAP")
PER_CLASS_TABLES = {
    ("bbox", Category.OBJECTS): "4.1",
    ("bbox", Category.GRASP_TYPES): "4.2",
    ("bbox", Category.TASK_REGIONS): "4.3",
    ("segm", Category.OBJECTS): "4.4",
    ("segm", Category.GRASP_TYPES): "4.5",
    ("segm", Category.TASK_REGIONS): "4.6",
}
SUMMARY_TABLES = {Category.OBJECTS: "4.7", Category.GRASP_TYPES: "4.8", Category.TASK_REGIONS: "4.9"}
SUMMARY_COLUMNS = (
    "epochs",
    "batch_size",
    "training_time",
    "gpu_memory_gb",
    "val_map_boxes",
    "val_map_masks",
    "test_map_boxes",
    "test_map_masks",
    "inference_ips",
)
SUMMARY_HEADERS = (
    "Epochs",
    "Batch size",
    "Training time",
    "GPU memory (GB)",
    "Val. mAP (box)",
    "Val. mAP (mask)",
    "Test mAP (box)",
    "Test mAP (mask)",
    "Inference (img/s)",
)
# Sec. 5.1 quotes these frame rates from the models' own papers (not measured on MOMA)
PAPER_FPS = {"Mask R-CNN": "~5 (paper)", "YOLACT": ">30 (paper)", "YOLOv5s-Seg": ">30 (paper)"}


def semantic_rows(doc: ResultsDoc) -> list[tuple[str, str, list[float]]]:
    """(split, category, [Eq. 3.5, with background, present classes, present + background, pixel
    accuracy]) of ``doc``'s semantic section (``eval --semantic``)."""
    if doc.semantic is UNSET or not doc.semantic:
        return []
    return [(Split(s).display, c, v.values()) for s, per in doc.semantic.items() for c, v in per.items()]


class Format(StrEnum):
    MD = "md"
    CSV = "csv"
    JSON = "json"


@dataclass
class ModelRow:
    """One model's numbers: ``per_class[(iou_type, category)][set][class or 'all']`` and
    ``summary[category]`` (the Table 4.7-4.9 columns; None where unknown)."""

    name: str
    reference: bool = False
    per_class: dict[tuple[str, Category], dict[str, dict[str, float | None]]] = field(default_factory=dict)
    summary: dict[Category, dict[str, Any]] = field(default_factory=dict)
    joint: bool = False  # MAD-Net: one run for all categories
    semantic: list[tuple[str, str, list[float]]] = field(default_factory=list)  # eval --semantic / FCN


def rows_from_results(paths: list[Path]) -> list[ModelRow]:
    """One row per model name; per-category files of one model (three Mask R-CNNs) merge."""
    return rows_from_docs([(str(p), load_results_file(p)) for p in paths])


def rows_from_docs(docs: list[tuple[str, ResultsDoc]]) -> list[ModelRow]:
    """``rows_from_results`` for documents in memory, each with where it came from (for errors)."""
    rows: dict[str, ModelRow] = {}
    for p, doc in docs:
        name = doc.model.name
        rows.setdefault(name, ModelRow(name)).semantic += semantic_rows(doc)
        row = rows.setdefault(name, ModelRow(name))
        for c in CATEGORIES:
            if not any(c is cat for _, cat in doc.evaluated()):
                continue
            training = doc.model.training_info(c)
            joint = doc.model.kind_of(c) == "madnet"
            row.joint = row.joint or joint
            if any((t, c) in row.per_class for t in ("bbox", "segm")):
                raise ResultsError(f"{p}: model {name!r} has {c.value} results in two files")
            for t in ("bbox", "segm"):
                table: dict[str, dict[str, float | None]] = {}
                for s in EVAL_SPLITS:
                    block = doc.block(s, c, t)
                    if block is not None:
                        ci = block.all_ci95 if isinstance(block.all_ci95, list) else None
                        all_ = WithCI(block.all, *ci) if ci and block.all is not None else block.all
                        table[s.display] = {**block.ap, "all": all_}
                avg = doc.summary_of(c, t).average
                if avg is not None:
                    table["Average mAP"] = avg
                if table:
                    row.per_class[(t, c)] = table
            secs, gpu = training.train_seconds, training.peak_gpu_memory_bytes
            box, mask = doc.summary_of(c, "bbox"), doc.summary_of(c, "segm")
            row.summary[c] = {
                "epochs": training.epochs,
                "batch_size": training.batch_size,
                "training_time": hms(secs / 3 if (secs is not None and joint) else secs),
                "gpu_memory_gb": round(gpu / 1e9, 2) if gpu else None,
                "val_map_boxes": (box.validation or {}).get("all"),
                "val_map_masks": (mask.validation or {}).get("all"),
                "test_map_boxes": (box.test or {}).get("all"),
                "test_map_masks": (mask.test or {}).get("all"),
                "inference_ips": _inference_ips(doc),
            }
    return list(rows.values())


def _inference_ips(doc: Any) -> float | None:
    """Images/s of the run's ``eval --checkpoint`` (its timing block), if it predicted."""
    predict = UNSET if doc.timing is UNSET else doc.timing.predict
    ips = None if predict is UNSET else predict.images_per_second
    return round(float(ips), 1) if ips is not None else None


def thesis_reference(path: Path | None = None) -> dict:
    if path is not None:
        return json.loads(Path(path).read_text())
    return json.loads(resources.files("momaviz.report").joinpath("thesis_results.json").read_text())


def rows_from_thesis(ref: dict | None = None, suffix: str = " (thesis)") -> list[ModelRow]:
    """The published numbers as printed (the thesis's "All" and averages are not recomputed)."""
    ref = ref or thesis_reference()
    rows: dict[str, ModelRow] = {}
    for t in ref["per_class"]:
        c = Category(t["category"])
        for model, sets in t["models"].items():
            row = rows.setdefault(model, ModelRow(model + suffix, reference=True))
            row.per_class[(t["iou_type"], c)] = {
                ("Average mAP" if k == "average" else parse_split(k).display): dict(v)
                for k, v in sets.items()
            }
    for t in ref["summary"]:
        c = Category(t["category"])
        for model, v in t["models"].items():
            row = rows.setdefault(model, ModelRow(model + suffix, reference=True))
            row.summary[c] = {k: v.get(k) for k in SUMMARY_COLUMNS}
            row.summary[c]["inference_ips"] = PAPER_FPS.get(model)
            row.joint = row.joint or bool(v.get("training_time_is_average_of_joint_run"))
    return list(rows.values())


class WithCI(float):
    """An AP with its 95% bootstrap interval (``lo``, ``hi``): a float everywhere a number is read."""

    lo: float
    hi: float

    def __new__(cls, value: float, lo: float, hi: float) -> WithCI:
        out = super().__new__(cls, value)
        out.lo, out.hi = lo, hi
        return out


def within_noise(a: Any, best: Any) -> bool:
    """Whether ``a`` lies inside ``best``'s interval or ``best`` inside ``a``'s (both with one)."""
    return (
        isinstance(a, WithCI)
        and isinstance(best, WithCI)
        and (best.lo <= a <= best.hi or a.lo <= best <= a.hi)
    )


def _fmt(v: Any) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, WithCI):
        return f"{v:.3f} [{v.lo:.3f}, {v.hi:.3f}]"
    if isinstance(v, float):
        return f"{v:.3f}"
    return str(v)


def per_class_table(rows: list[ModelRow], iou_type: str, c: Category) -> tuple[list[str], list[list[Any]]]:
    header = ["Model", "Set", *CLASSES[c], "All"]
    body = []
    for r in rows:
        t = r.per_class.get((iou_type, c))
        if not t:
            continue
        for s in SETS:
            if s in t:
                body.append([r.name, s, *[t[s].get(n) for n in CLASSES[c]], t[s].get("all")])
    return header, body


def summary_table(rows: list[ModelRow], c: Category) -> tuple[list[str], list[list[Any]]]:
    header = ["Model", *SUMMARY_HEADERS]
    body = []
    for r in rows:
        sm = r.summary.get(c)
        if sm is None:
            continue
        time = sm.get("training_time")
        if time is not None and r.joint:
            time = f"{time} †"
        body.append([r.name, *[time if k == "training_time" else sm.get(k) for k in SUMMARY_COLUMNS]])
    return header, body


def _cell(column: str, v: Any) -> str:
    if v is None:
        return "n/a"
    if column == "GPU memory (GB)":
        return f"{v:.2f}"
    if column == "Inference (img/s)" and isinstance(v, float):
        return f"{v:.1f}"
    if column == "Epochs" and isinstance(v, float):
        return str(int(v)) if v == int(v) else f"{v:.2f}"
    return _fmt(v)


def _bold_best(
    header: list[str], body: list[list[Any]], first: int, group_col: int | None
) -> list[list[str]]:
    """Cells as text, the largest number per column (per evaluation set, when ``group_col``) in bold."""
    out = [[_cell(header[j], v) for j, v in enumerate(row)] for row in body]
    groups: dict[Any, list[int]] = {}
    for i, row in enumerate(body):
        groups.setdefault(row[group_col] if group_col is not None else None, []).append(i)
    for idx in groups.values():
        for j in range(first, len(header)):
            vals = [body[i][j] for i in idx if isinstance(body[i][j], float)]
            if len(vals) < 2:
                continue
            best = max(vals)
            top = next(body[i][j] for i in idx if isinstance(body[i][j], float) and body[i][j] == best)
            for i in idx:
                if isinstance(body[i][j], float) and body[i][j] == best:
                    out[i][j] = f"**{out[i][j]}**"
                elif within_noise(body[i][j], top):
                    out[i][j] += " ≈"
    return out


def _md(header: list[str], cells: list[list[str]]) -> str:
    lines = [
        "| " + " | ".join(header) + " |",
        "|" + "|".join("---" if i < 2 else "---:" for i in range(len(header))) + "|",
    ]
    lines += ["| " + " | ".join(r) + " |" for r in cells]
    return "\n".join(lines)


def all_tables(rows: list[ModelRow]) -> list[tuple[str, str, list[str], list[list[Any]]]]:
    """(table number, title, header, rows) for Tables 4.1-4.9."""
    out = []
    for (t, c), num in PER_CLASS_TABLES.items():
        kind = "box" if t == "bbox" else "mask"
        out.append((num, f"{kind} AP at IoU 0.5, {c.value}", *per_class_table(rows, t, c)))
    for c, num in SUMMARY_TABLES.items():
        out.append((num, f"training and average mAP, {c.value}", *summary_table(rows, c)))
    return out


def _render_data(tables: list, fmt: Format) -> str:
    """The tables as JSON (one object per table) or CSV (a title row, the header, the rows, a blank)."""
    if fmt is Format.JSON:
        return (
            json.dumps(
                [{"table": n, "title": ti, "header": h, "rows": b} for n, ti, h, b in tables], indent=1
            )
            + "\n"
        )
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    for n, ti, h, b in tables:
        w.writerow([f"Table {n}", ti])
        w.writerow(h)
        for r in b:
            w.writerow(["" if v is None else (f"{v:.3f}" if isinstance(v, float) else v) for v in r])
        w.writerow([])
    return buf.getvalue()


_CI_NOTE = (
    "All: `value [lo, hi]`, the 95% bootstrap interval over the split's images (`eval "
    "--bootstrap`); ≈: within the 95% bootstrap interval of the best row of that set (or "
    "the best within its own): a difference the image sample cannot tell from noise.\n"
)
_JOINT_NOTE = "† MAD-Net trains all three categories in one run; its time is that run divided by three.\n"
_SUMMARY_NOTE = (
    "GPU memory: peak allocated by tensors (`max_memory_allocated`; the checkpoint also keeps "
    "the reserved peak). Inference: images/s of the results' `eval --checkpoint` run (all of "
    "its checkpoints; device, batch and sizes in the results file's timing block); the "
    "thesis's rows give the frame rates its Sec. 5.1 quotes from the models' papers, not "
    "measured on MOMA.\n"
)


def _table_md(table: tuple, rows: list[ModelRow], notes: list) -> list[str]:
    """One table as markdown: best values bold, the errata marks and notes, what its columns mean."""
    n, ti, h, b = table
    is_summary = n in SUMMARY_TABLES.values()
    cells = _bold_best(h, b, first=5 if is_summary else 2, group_col=None if is_summary else 1)
    mine = [x for x in notes if x.table == n]
    for k, note in enumerate(mine):
        for row, cell in zip(b, cells, strict=True):
            if row[0] == note.model and (is_summary or row[1] == note.set):
                cell[0 if is_summary else 1] += f" [{chr(97 + k)}]"
    parts = [f"## Table {n}: {ti}\n\n{_md(h, cells)}\n"]
    if not is_summary and any(isinstance(row[-1], WithCI) for row in b):
        parts.append(_CI_NOTE)
    if mine:
        parts.append("\n".join(f"[{chr(97 + k)}] {note.model}, {note.set or 'all sets'}: {note.text}."
                                for k, note in enumerate(mine)) + "\n")  # fmt: skip
    if is_summary and any(r.joint for r in rows if any(row[0] == r.name for row in b)):
        parts.append(_JOINT_NOTE)
    if is_summary:
        parts.append(_SUMMARY_NOTE)
    return parts


def _semantic_md(rows: list[ModelRow]) -> list[str]:
    sem = [[r.name, s_, c, *vals] for r in rows for s_, c, vals in r.semantic]
    if not sem:
        return []
    head = ["Model", "Set", "Category", "mIoU (Eq. 3.5)", "+ background", "present classes",
            "present + background", "pixel accuracy"]  # fmt: skip
    return [
        "## Per-pixel maps (in the style of Sec. 3.1.3; MOMA, not IIT-AFF)\n\n"
        + _md(head, [[_fmt(v) for v in row] for row in sem])
        + "\n\nPer-image mIoU averaged over the set's images: Eq. 3.5 over all C classes (a class absent "
        "from both counted as 1), over the classes present in prediction or truth, each with and "
        "without background; maps: one binary map per class (instance masks at score >= 0.5, or an "
        "FCN's sigmoid >= 0.5).\n"
    ]


def render(rows: list[ModelRow], fmt: Format = Format.MD) -> str:
    tables = all_tables(rows)
    if fmt is not Format.MD:
        return _render_data(tables, fmt)
    parts = [
        "# MOMA comparison tables\n",
        "AP at IoU 0.5 per class (thesis protocol); rows marked (thesis) are the "
        "published numbers as printed. Best value per column (per evaluation set) in bold.\n",
    ]
    ref = thesis_reference()
    notes = thesis_notes(rows, PER_CLASS_TABLES, SUMMARY_TABLES, ref.get("totals", {}))
    for table in tables:
        if table[3]:
            parts += _table_md(table, rows, notes)
    parts += _semantic_md(rows)
    tot = totals_rows(rows, ref.get("totals", {}))
    if tot:
        parts.append(
            "## Totals: one joint run vs three per-category runs\n\n" + _md(TOTALS_HEADER, tot) + "\n"
        )
        parts.append("A joint run's time is its whole run; per-category models' times are summed and their "
                     "GPU memory is the largest of the three runs. The thesis prints no totals table: its "
                     "totals come from Sec. 4.3 (GPU memory per run is in Tables 4.7-4.9).\n")  # fmt: skip
    return "\n".join(parts)


def build_tables(
    results: list[Path],
    reference: str | None = None,
    fmt: Format = Format.MD,
    docs: Sequence[ResultsDoc] = (),
) -> str:
    """Tables from results files and documents in memory (and ``reference='thesis'`` rows)."""
    if not results and not docs and reference is None:
        raise UsageError("give at least one results file (or --reference thesis)")
    rows = rows_from_docs(
        [(str(p), load_results_file(p)) for p in results] + [(d.model.name, d) for d in docs]
    )
    if reference == "thesis":
        rows += rows_from_thesis()
    elif reference is not None:
        raise UsageError(f"unknown reference {reference!r}: only 'thesis'")
    return render(rows, Format(fmt))
