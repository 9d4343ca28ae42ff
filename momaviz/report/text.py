"""Terminal and markdown summaries: a results document's AP tables, ``check``'s report and
``analyze``'s report. Display only: every function takes computed data and returns text."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

from msgspec import UNSET

from ..analysis.audit import AuditDoc, Candidate, Kind
from ..analysis.document import AnalysisDoc, SliceKindBlock, read_analysis_file
from ..analysis.tide import ERROR_TYPES
from ..data.taxonomy import CATEGORIES, CLASSES, Category, Split
from ..errors import UsageError
from ..scoring.protocol import IOU_TYPES
from ..scoring.results import ResultsDoc
from ..scoring.slices import FEW
from ..training.meta import TrainingMeta
from .thesis import semantic_rows, thesis_reference


class DemoSummary(Protocol):
    """What ``demo_text`` reads of a demo's outcome (``demo.DemoOutcome``: the demo runs the
    report, so the report names the fields it reads rather than importing the demo)."""

    @property
    def dataset(self) -> Path: ...
    @property
    def checkpoints(self) -> list[Path]: ...
    @property
    def result_files(self) -> list[Path]: ...
    @property
    def recording(self) -> Path: ...
    @property
    def train_recording(self) -> Path: ...
    @property
    def tables(self) -> Path: ...
    @property
    def seconds(self) -> dict[str, float]: ...
    @property
    def results(self) -> dict[str, ResultsDoc]: ...


IOU_LABEL = {"bbox": "box", "segm": "mask"}
Row = tuple[str, list[float | None] | None]  # (set label, values per class + "all", or None)


def _f3(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.3f}"


def results_rows(doc: ResultsDoc, c: Category, iou_type: str) -> list[Row]:
    """One row per split that has ``c`` (values ``None`` when this IoU type was not evaluated),
    then the "Average mAP" row when all four sets were evaluated."""
    names = CLASSES[c]
    rows: list[Row] = []
    for s, sr in doc.splits.items():
        cr = sr.of(c)
        if cr is None:
            continue
        r = cr.get(iou_type)
        rows.append((Split(s).display, None if r is None else [r.ap[n] for n in names] + [r.all]))
    avg = doc.summary_of(c, iou_type).average
    if avg:
        rows.append(("Average mAP", [avg[n] for n in (*names, "all")]))
    return rows


def results_text(doc: ResultsDoc) -> str:
    """Terminal tables, one per category: a row per class (whole names) and "all", a column per
    split and "Average mAP", each cell box / mask AP at IoU 0.5 (``-``: not evaluated). Under 100
    columns for the four splits and the average (95)."""
    lines = [f"model {doc.model.name}  (protocol {doc.protocol.name}, AP at IoU 0.5, box / mask)"]
    for c in CATEGORIES:
        names = (*CLASSES[c], "all")
        rows = {t: dict(results_rows(doc, c, t)) for t in IOU_TYPES}
        sets = list(rows["bbox"])
        if not sets:
            continue
        width = max(len(n) for n in names) + 2
        lines.append(f"\n{c.value}\n{'class':<{width}}" + "".join(f"{s:>15}" for s in sets))
        for i, n in enumerate(names):
            cells = []
            for s in sets:
                b, m = rows["bbox"].get(s), rows["segm"].get(s)
                bv = "-" if b is None else _f3(b[i])
                mv = "-" if m is None else _f3(m[i])
                cells.append(f"{bv + ' / ' + mv:>15}")
            lines.append(f"{n:<{width}}" + "".join(cells))
    for ne in doc.not_evaluated:
        lines.append(
            f"not evaluated: {Split(ne.split).display} {ne.category}"
            f"{' ' + ne.iou_type if ne.iou_type else ''}"
            f"{' ' + ne.class_name if isinstance(ne.class_name, str) else ''} ({ne.reason})"
        )
    if len(lines) > 1:
        lines.append("\nn/a: no ground truth of that class there (not 0); -: not evaluated")
    lines += semantic_lines(doc)
    lines += warnings_lines(doc)
    return "\n".join(lines)


SEMANTIC_HEAD = ("mIoU 3.5", "+ bg", "present", "pres.+bg", "pixel acc")


def semantic_lines(doc: ResultsDoc) -> list[str]:
    rows = semantic_rows(doc)
    if not rows:
        return []
    out = ["\nper-image maps (Eq. 3.5, mean over images; instance masks at score >= the operating point)",
           f"{'split':<9}{'category':<14}" + " ".join(f"{h:>9}" for h in SEMANTIC_HEAD)]  # fmt: skip
    out += [f"{s:<9}{c:<14}" + " ".join(f"{v:>9.3f}" for v in vals) for s, c, vals in rows]
    return out


def warnings_lines(doc: ResultsDoc) -> list[str]:
    """The input warnings (scored anyway), one line per kind and file, with a count."""
    if doc.warnings is UNSET or not doc.warnings:
        return []
    return [f"warning: {w.file}: {w.message}" for w in doc.warnings]


def results_markdown(doc: ResultsDoc) -> str:
    """Per-split AP tables of one results document (box and mask), as markdown."""
    lines = [f"# {doc.model.name}: AP at IoU 0.5 ({doc.protocol.name} protocol)"]
    for c in CATEGORIES:
        names = CLASSES[c]
        for t in IOU_TYPES:
            lines += [
                f"\n## {c.value} ({IOU_LABEL[t]})\n",
                "| split | " + " | ".join(names) + " | all |",
                "|---" * (len(names) + 2) + "|",
            ]
            for label, vals in results_rows(doc, c, t):
                if vals is not None:
                    lines.append(f"| {label} | " + " | ".join(_f3(v) for v in vals) + " |")
    return "\n".join(lines) + "\n"


def check_text(report: Any) -> str:
    """``momaviz check``'s report: counts per split and category, then each finding."""
    lines = [f"dataset {report.root}"]
    for s in report.splits:
        c = s.counts
        lines.append(f"\n{s.split.display}: {c.images} images")
        for cat in CATEGORIES:
            per = c.per_class(cat)
            lines.append(
                f"  {cat.value:<13} {sum(per.values()):>6}  " + "  ".join(f"{k} {v}" for k, v in per.items())
            )
        tw = c.twins
        if tw.carry:
            lines.append(f"  twins: {tw.share:.0%} of carry regions have a use twin (mask IoU >= {tw.iou}: "
                         f"{tw.carry_with_use_twin} of {tw.carry})")  # fmt: skip
        for cat, sz in c.sizes.items():
            if sz.instances:
                lines.append(f"  sizes {cat:<13} median {sz.median_px2:.0f} px², under 64 px² "
                             f"{sz.share_under_64_px2:.0%}, under 256 px² {sz.share_under_256_px2:.0%}, "
                             f"under 32² {sz.share_under_1024_px2:.0%}")  # fmt: skip
        errors = [f for f in s.findings if f.severity.value == "error"]
        warnings = [f for f in s.findings if f.severity.value == "warning"]
        if errors:
            lines.append(f"  errors: {len(errors)} (eval refuses these files)")
            lines += [f"  - [{f.kind.value}] {f.file}: {f.message}" for f in errors]
        if warnings:
            lines.append(f"  warnings: {sum(f.count for f in warnings)} (scored as COCO scores them)")
            groups: dict[tuple[str, str], list] = {}
            for f in warnings:  # once per kind and file, with a count (--json lists every one)
                groups.setdefault((f.file, f.kind.value), []).append(f)
            for (file, kind), fs in groups.items():
                n = sum(f.count for f in fs)
                more = f" ({n - 1} more like it)" if n > 1 and len(fs) > 1 else ""
                lines.append(f"  - [{kind}] {file}: {fs[0].message}{more}")
    n, w = len(report.errors), sum(f.count for f in report.warnings)
    tail = f", {w} warning(s)" if w else ""
    lines.append(f"\nclean: no errors{tail}" if n == 0 else f"\n{n} error(s) found{tail}")
    return "\n".join(lines)


def fcn_training_text(meta: TrainingMeta, cfg: object, checkpoint: object) -> str:
    """``momaviz train --model fcn``'s summary: iterations, epochs, the last train loss, where it went."""
    last = meta.loss_history[-1].train_loss if meta.loss_history else float("nan")
    return (
        f"trained a ResNet-34 FCN ({cfg.category.value}, {cfg.size}x{cfg.size}): {meta.iterations} "  # type: ignore[attr-defined]
        f"iterations, {meta.epochs} epochs, train loss {last:.4f}\n"
        f"checkpoint written to {checkpoint}"
    )


def training_text(meta: TrainingMeta, checkpoint: object) -> str:
    """``momaviz train``'s summary: loss per epoch, then where the checkpoint went."""
    lines = []
    for h in meta.loss_history:
        val = "" if h.val_s1_loss is None else f"  Val-S1 loss {h.val_s1_loss:.4f}"
        lines.append(f"epoch {h.epoch}: {h.iterations} iterations, train loss {h.train_loss:.4f}{val}")
    lines.append(
        f"checkpoint written to {checkpoint} ({meta.iterations} iterations, {meta.train_seconds or 0:.0f} s"
        f" on {meta.device or 'cpu'})"
    )
    return "\n".join(lines)


def demo_headline(doc: ResultsDoc) -> list[str]:
    """The demo's headline: per category, box AP "all" per split with its 95% interval (where the
    results hold one), and the thesis's MAD-Net beside (Tables 4.1-4.6, as printed)."""
    ref = {
        (t["category"], t["iou_type"]): t["models"].get("MAD-Net", {})
        for t in thesis_reference()["per_class"]
    }
    sets = list(doc.splits)
    lines = [f"{'box AP, all classes':<19}" + "".join(f"{Split(s).display:>20}" for s in sets)]
    for c in CATEGORIES:
        cells, thesis = [], []
        for s in sets:
            r = doc.block(Split(s), c, "bbox") if doc.splits[s].of(c) else None
            if r is None:
                cells.append(f"{'-':>20}")
            else:
                ci = r.all_ci95 if isinstance(r.all_ci95, list) else None
                cells.append(f"{_f3(r.all) + (f' [{ci[0]:.2f}, {ci[1]:.2f}]' if ci else ''):>20}")
            v = ref.get((c.value, "bbox"), {}).get(Split(s).display, {}).get("all")
            thesis.append(f"{_f3(v):>20}")
        lines.append(f"{c.value:<19}" + "".join(cells))
        lines.append(f"{'  thesis MAD-Net':<19}" + "".join(thesis))
    return lines


def demo_text(r: DemoSummary) -> str:
    """``momaviz demo``'s summary: where everything went and how long it took, the headline AP
    (``demo_headline``: the first model's, the thesis's beside), then what to do next."""
    docs = list(r.results.values())
    parts = [
        f"recording:   {r.recording}  (open it with: .venv/bin/rerun {r.recording})",
        f"training:    {r.train_recording}  (MAD-Net's run: losses, and 4 Val-S1 images as it learnt)",
        f"tables:      {r.tables}  (Tables 4.1-4.9, every class, the thesis's rows beside)",
        "results:     " + ", ".join(str(p) for p in r.result_files),
        "checkpoints: " + ", ".join(str(p) for p in r.checkpoints),
        f"dataset:     {r.dataset}",
        "time:        " + ", ".join(f"{k} {v:.0f} s" for k, v in r.seconds.items()),
        "",
    ]
    if docs:
        parts.append(f"{docs[0].model.name} (95% intervals over images; the thesis trained 12 h on a GPU):")
        parts += demo_headline(docs[0])
    ck = r.checkpoints[0] if r.checkpoints else "CKPT"
    parts += [
        "",
        "next:",
        f"  momaviz analyze {r.dataset} --checkpoint {ck} -o analysis.json --rrd recordings/analysis.rrd",
        "  your own data:   momaviz import coco mine --split test-i annotations.json images/",
        f"                   momaviz eval mine --checkpoint {ck} --split test-i --rrd recordings/mine.rrd",
        "  your own model:  momaviz eval DATA --predictions PRED_DIR --name NAME  (see the README)",
    ]
    return "\n".join(parts)


def slices_markdown(slices: dict[str, SliceKindBlock], category: Category) -> list[str]:
    """AP at IoU 0.5 by slice (boxes / masks), a table per slice kind: a row per slice, a column per
    class with its instances in the slice; ``*``: fewer than ``slices.FEW`` instances."""
    out: list[str] = []
    names = CLASSES[category]
    for kind, block in slices.items():
        title = _KIND_TITLES.get(kind, kind)
        if not isinstance(block, dict):
            out += ["", f"AP by {title}: {block} (the files have no such key)."]
            continue
        out += [
            "",
            f"AP by {title} (IoU 0.5, box / mask; n: instances in the slice; * fewer than {FEW}):",
            "",
            "| slice | all | " + " | ".join(names) + " |",
            "|---" * (len(names) + 2) + "|",
        ]
        for name, per in block.items():
            b, m = per["bbox"], per["segm"]
            f = _f
            cells = [
                f"{f(b.ap[n])} / {f(m.ap[n])} (n {b.instances[n]}{'*' if n in b.few else ''})" for n in names
            ]
            out.append(
                f"| {name} | {f(b.all)}{_ci(b.all_ci95)} / {f(m.all)}{_ci(m.all_ci95)} | "
                + " | ".join(cells)
                + " |"
            )
    return out


def analysis_markdown(doc: AnalysisDoc, name: str) -> str:
    """``momaviz analyze``'s report: error breakdown, confusion, twins and grasp menu per split."""
    lines = [f"# Analysis: {name}\n"]
    for s, sb in doc.splits.items():
        lines.append(f"## {Split(s).display}\n")
        for c in CATEGORIES:
            b = sb.of(c)
            if not b:
                continue
            e = b.errors["segm"]
            lines += [
                f"### {c.value}\n",
                f"Errors (masks, IoU 0.5): AP {e.ap:.3f}\n",
                "| error | count | AP gained if fixed |",
                "|---|---:|---:|",
            ]
            lines += [f"| {k} | {e.counts[k]} | {e.delta_ap[k]:.3f} |" for k in ERROR_TYPES]
            cm = b.confusion
            lines += [
                "",
                "Confusion (rows ground truth, columns predicted, boxes at IoU 0.5):",
                "",
                "| | " + " | ".join(cm.labels) + " |",
                "|---" * (len(cm.labels) + 1) + "|",
            ]
            lines += [
                f"| {cm.labels[i]} | " + " | ".join(str(v) for v in row) + " |"
                for i, row in enumerate(cm.matrix)
            ]
            lines += slices_markdown(b.slices, c)
            tw = b.twins
            if tw:
                lines += [
                    "",
                    f"Twin instances (mask IoU >= {doc.twin_iou}): {tw.pairs} pairs. {tw.verdict}.",
                    "",
                    "| score >= | recall on twins | recall on the rest | pairs: none / one / both |",
                    "|---|---:|---:|---|",
                ]
                for t, r in tw.per_threshold.items():
                    f = r.pairs_found
                    fmt = lambda v: "n/a" if v is None else f"{v:.3f}"  # noqa: E731
                    lines.append(
                        f"| {t} | {fmt(r.twin.all)} | {fmt(r.rest.all)} | {f.none} / {f.one} / {f.both} |"
                    )
            lines.append("")
        m = sb.grasp_menu
        if m:
            fmt = lambda v: "n/a" if v is None else f"{v:.3f}"  # noqa: E731
            lines.append(
                f"Grasp menu (at most {m.max_grasps} grasps per object), against the ground-truth menu over "
                f"{m.objects_gt} objects: precision {fmt(m.precision)}, recall {fmt(m.recall)} of "
                "(task, grasp type) pairs.\n"
            )
    return "\n".join(lines) + "\n"


def slices_tables(paths: Sequence[Path]) -> str:
    """``momaviz tables --slices``: from ``analyze``'s JSON files, a table per split, category and
    slice kind, a row per model and a column per slice ("all" AP at IoU 0.5, box / mask), so that
    models compare slice by slice. A file that is not an analysis file is a ``UsageError``."""
    docs = []
    for p in paths:
        doc = read_analysis_file(Path(p))
        docs.append((doc.model or Path(p).stem, doc))
    if not docs:
        raise UsageError("give at least one analysis file (momaviz analyze -o FILE)")
    lines = ["# AP by slice (IoU 0.5, box / mask; `all`: the mean over the classes with instances there)", ""]
    found = False
    for s in Split:
        for c in CATEGORIES:
            kinds: dict[str, list[str]] = {}
            for _, doc in docs:
                ca = doc.of(s.value, c)
                for kind, block in (ca.slices if ca is not None else {}).items():
                    if isinstance(block, dict):
                        kinds.setdefault(kind, list(block))
            for kind, names in kinds.items():
                found = True
                lines += [f"## {s.display} {c.value}: by {_KIND_TITLES.get(kind, kind)}", ""]
                lines += ["| model | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
                for model, doc in docs:
                    ca = doc.of(s.value, c)
                    block = ca.slices.get(kind) if ca is not None else None
                    if not isinstance(block, dict):
                        lines.append(f"| {model} | " + " | ".join(["not available"] * len(names)) + " |")
                        continue
                    cells = []
                    for n in names:
                        per = block.get(n)
                        if per is None:
                            cells.append("-")
                            continue
                        b, m = per["bbox"], per["segm"]
                        total = sum(b.instances.values())
                        cells.append(
                            f"{_f(b.all)}{_ci(b.all_ci95)} / {_f(m.all)}{_ci(m.all_ci95)} (n {total})"
                        )
                    lines.append(f"| {model} | " + " | ".join(cells) + " |")
                lines.append("")
    if not found:
        raise UsageError("no slices in these files (analysis files of an older momaviz: run analyze again)")
    return "\n".join(lines)


def _ci(ci: list[float] | None) -> str:
    """A bootstrap interval after its AP: `` [0.71, 0.84]`` (nothing without one)."""
    return f" [{ci[0]:.2f}, {ci[1]:.2f}]" if ci else ""


def _f(v: float | None) -> str:
    return "-" if v is None else f"{v:.3f}"


_KIND_TITLES = {
    "area": "instance area (px)",
    "part_area": "part area (px)",
    "visible": "visible share",
    "crowding": "objects in the image",
    "parent": "the object it lies on",
}


def audit_markdown(doc: AuditDoc, top: int | None = None) -> str:
    """The audit as a reviewer reads it: counts per kind, then every candidate (or the ``top``
    first) by rank, with the suggested fix and why (``momaviz audit``'s ``--md``)."""
    counts = ", ".join(f"{n} {k}" for k, n in doc.counts.items() if n) or "no candidates"
    lines = [f"# Audit of {doc.source.dataset} with {doc.source.model}", "",
             f"{len(doc.candidates)} candidates ({counts}), most likely first. Splits: {', '.join(doc.splits)}.", "",
             "| rank | score | kind | split | category | image | annotation | class | suggested | why |",
             "|---:|---:|---|---|---|---|---:|---|---|---|"]  # fmt: skip
    for c in doc.candidates[:top]:
        fix = (f"add a {c.suggested_class} twin" if c.kind == Kind.MISSING_TWIN else c.suggested_class) or (
            "the model's geometry" if c.suggested_segmentation is not None else ""
        )
        ann = "" if c.annotation_id is None else str(c.annotation_id)
        lines.append(f"| {c.rank} | {c.score:.3f} | {c.kind} | {c.split} | {c.category} | {c.file_name} | {ann} | "
                     f"{c.class_name} | {fix} | {why(c)} |")  # fmt: skip
    if top is not None and len(doc.candidates) > top:
        lines.append(f"\n... and {len(doc.candidates) - top} more in the audit file.")
    return "\n".join(lines) + "\n"


def why(c: Candidate) -> str:
    """A candidate in words, with its evidence."""
    e = c.evidence
    masks = f", mask IoU {e.mask_iou:.2f}" if e.mask_iou is not None else ""
    if c.kind == Kind.MISSING:
        return f"a {c.class_name} detection at {e.detection_score:.2f} on no annotated {c.class_name} (IoU {e.iou:.2f})"
    if c.kind == Kind.WRONG_CLASS:
        return (f"labelled {c.class_name}; the model sees {c.suggested_class} there at {e.detection_score:.2f} "
                f"(box IoU {e.iou:.2f}{masks}) and no {c.class_name}")  # fmt: skip
    if c.kind == Kind.BAD_LOCATION:
        return f"the model's {c.class_name} at {e.detection_score:.2f} overlaps it only partly (box IoU {e.iou:.2f}{masks})"
    if c.kind == Kind.SPURIOUS:
        return (f"nothing the model sees overlaps it (IoU {e.iou:.2f}), while it finds {e.reliability:.0%} of "
                "the image's other instances")  # fmt: skip
    if c.kind == Kind.REGION_OUTSIDE_OBJECTS:
        return f"at most {e.inside_share:.0%} of it lies inside an annotated object"
    if c.kind == Kind.MISSING_TWIN:
        return (f"no {e.twin_class} region over it (IoU {e.iou:.2f}), where {e.twin_share:.0%} of the split's "
                f"{c.class_name} regions on a {e.on_object} have one")  # fmt: skip
    if c.kind == Kind.TWINS_DISAGREE:
        return (f"its {e.twin_class} twin overlaps it at IoU {e.iou:.2f}, where the split's {c.class_name} and "
                f"{e.twin_class} regions on a {e.on_object} overlap at {e.twin_iou:.2f} (median)")  # fmt: skip
    return "an object with no grasp-type region on it"
