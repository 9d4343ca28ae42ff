"""The ``audit`` job: likely annotation mistakes ranked with a model's help (``analysis.audit``),
written as the audit file and its markdown list (``--md``)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..analysis.audit import ANY_SCORE, AuditDoc, AuditSource, audit, audit_json
from ..data.dataset import MANIFEST
from ..data.taxonomy import CATEGORIES, EVAL_SPLITS, Category, Split
from ..errors import PredictionsError
from ..io import all_or_none, sha256_file, write_files_atomic
from ..predictions.detections import CategoryIds, MatchBy
from ..predictions.store import GroundTruthHeads, Predictions
from ..progress import Stage, silent
from ..record.destination import Destination
from ..report.text import audit_markdown
from .common import check_limit, default_name, model_source
from .predict import job_predictions


@dataclass
class AuditJob:
    root: Path
    output: Path  # the audit JSON
    predictions: Path | None = None
    checkpoint: tuple[Path, ...] = ()
    name: str = ""
    splits: tuple[Split, ...] = EVAL_SPLITS
    categories: tuple[Category, ...] = CATEGORIES
    md: Path | None = None  # the candidates as a markdown list a reviewer reads
    match_by: MatchBy = MatchBy.AUTO
    category_ids: CategoryIds = CategoryIds.ONE_BASED
    class_names: Path | None = None
    device: str = "auto"
    min_size: int | None = None
    max_size: int | None = None
    rrd: Destination | None = None  # the recording of the candidates (a file, a viewer or both)
    rrd_top: int = 200  # candidates recorded, in rank order
    rrd_tab: str | None = None

    def __post_init__(self) -> None:
        self.checkpoint, self.device = model_source(self.predictions, self.checkpoint, self.device)
        self.category_ids = CategoryIds(int(self.category_ids))
        self.name = self.name or default_name(self.predictions, self.checkpoint)
        if self.rrd is not None:
            self.rrd = Destination.of(self.rrd)
            check_limit(self.rrd_top, "--rrd-top")


@dataclass
class AuditOutcome:
    doc: AuditDoc
    markdown: str
    outputs: list[Path | Destination]


def _source(job: AuditJob, preds: Predictions) -> AuditSource:
    manifest = Path(job.root) / MANIFEST
    files = {str(f): sha256_file(f) for f in preds.files.values()}
    return AuditSource(str(job.root), sha256_file(manifest) if manifest.is_file() else None, job.name, files,
                       [str(c) for c in job.checkpoint])  # fmt: skip


def run_audit(job: AuditJob, stage: Stage = silent) -> AuditOutcome:
    """Validate the ground truth, predict (checkpoints, down to ``ANY_SCORE``) or load
    the predictions, rank the candidates; writes the audit file and, with ``job.md``, its list."""
    root = Path(job.root)
    heads = GroundTruthHeads(root)
    for s in job.splits:  # eval's rules: a file eval refuses is not audited either
        heads.validate(s)
    datas = heads.splits_data(job.splits)
    preds = job_predictions(job, heads, job.categories, ANY_SCORE, ANY_SCORE, stage)
    bar = stage("audit", len(job.splits))
    cats = tuple(c for c in job.categories if any((s, c) in preds for s in job.splits))
    if not cats:
        what = ", ".join(str(p) for p in job.checkpoint) or str(job.predictions)
        raise PredictionsError(
            f"{what}: no predictions of {', '.join(c.value for c in job.categories)} to audit with"
        )
    doc = audit([d for d in datas], preds, cats, _source(job, preds))
    bar.update(len(job.splits))
    md = audit_markdown(doc)
    files = {job.output: audit_json(doc)}
    if job.md is not None:
        files[job.md] = md.encode()
    outputs: list[Path | Destination] = list(files)
    with all_or_none() as written:  # the recording goes with the file it shows
        if job.rrd is not None:
            from ..record.audit import record_audit

            written.extend(job.rrd.files)
            bar = stage("recording", min(job.rrd_top, len(doc.candidates)))
            record_audit(job.rrd, doc, {d.split: d for d in datas}, preds, audit_markdown(doc, job.rrd_top),
                         job.rrd_top, bar.update, job.rrd_tab)  # fmt: skip
            outputs.append(job.rrd)
        write_files_atomic(files)
    return AuditOutcome(doc, md, outputs)
