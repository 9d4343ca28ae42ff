"""The ``analyze`` job: error kinds, twins, confusion, grasp menus and slices, the report and its recording."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..analysis.document import AnalysisDoc, analysis_json
from ..data.taxonomy import CATEGORIES, EVAL_SPLITS, Split
from ..errors import UsageError
from ..io import all_or_none, write_files_atomic
from ..predictions.detections import CategoryIds, MatchBy
from ..predictions.store import GroundTruthHeads
from ..progress import Stage, silent
from ..record.destination import Destination
from ..report import analysis_markdown
from ..scoring.matching import match_splits
from ..scoring.protocol import ANALYSIS_PREDICT_THRESHOLD, Protocol
from .common import check_limit, default_name, model_source
from .predict import job_predictions


@dataclass
class AnalysisJob:
    root: Path
    output: Path  # the analysis JSON; the markdown report goes beside it (.md)
    predictions: Path | None = None
    checkpoint: tuple[Path, ...] = ()  # one or more (one per category)
    name: str = ""  # default: the folder's / checkpoints' names
    splits: tuple[Split, ...] = EVAL_SPLITS
    max_grasps: int = 8
    match_by: MatchBy = MatchBy.AUTO
    category_ids: CategoryIds = CategoryIds.ONE_BASED
    class_names: Path | None = None  # the model's own class list
    device: str = "auto"  # with a checkpoint: cuda where there is one
    rrd: Destination | None = None  # a Path: that file
    rrd_limit: int = 20
    rrd_tab: str | None = None  # the tab the viewer opens on
    bootstrap: int = 0  # resamples of the images for 95% intervals of AP by slice (0: none)
    rrd_slice: str | None = None  # KIND:NAME: the recording shows the images of this slice first
    seed: int = 0
    min_size: int | None = None
    max_size: int | None = None

    def __post_init__(self) -> None:
        self.checkpoint, self.device = model_source(self.predictions, self.checkpoint, self.device)
        self.category_ids = CategoryIds(int(self.category_ids))
        if self.max_grasps < 1:
            raise UsageError("--max-grasps must be at least 1")
        if self.bootstrap < 0 or self.bootstrap == 1:
            raise UsageError(f"--bootstrap must be 0 (none) or at least 2 resamples, got {self.bootstrap}")
        if self.rrd_slice is not None:
            from ..scoring.slices import find_slice

            find_slice(self.rrd_slice)  # a bad name fails before any work
        if self.rrd is not None:
            self.rrd = Destination.of(self.rrd)
            check_limit(self.rrd_limit, "--rrd-limit")
        self.name = self.name or default_name(self.predictions, self.checkpoint)


@dataclass
class AnalysisOutcome:
    doc: AnalysisDoc
    markdown: str
    outputs: list[Path | Destination] = field(default_factory=list)  # files, then the recording


def run_analysis(job: AnalysisJob, stage: Stage = silent) -> AnalysisOutcome:
    """Error breakdown, confusion, twins and grasp menus; writes the JSON, the markdown and, with
    ``job.rrd``, a recording of the grasp menus. A checkpoint predicts down to half the lowest
    analysis threshold (the twin analysis looks below the thesis's 0.5 too)."""
    root = Path(job.root)
    heads = GroundTruthHeads(root)
    for s in job.splits:  # eval's rules: a file eval refuses is not analysed either
        heads.validate(s)
    preds = job_predictions(job, heads, CATEGORIES, ANALYSIS_PREDICT_THRESHOLD, stage=stage)
    from ..analysis.analyze import analyze

    bar = stage("analyze", len(job.splits) * 3)
    keep = job.rrd_limit if job.rrd else 0
    datas = {s: heads.split_data(s) for s in job.splits}  # read once: predictions, analysis, recording
    first = None
    if job.rrd_slice is not None and keep:
        from ..scoring.slices import find_slice, slice_images

        sl = find_slice(job.rrd_slice)
        first = {s: slice_images(d, sl) for s, d in datas.items()}
    doc = analyze(
        root, preds, job.splits, job.max_grasps, lambda _m: bar.update(1), keep_menus=keep, name=job.name,
        datas=datas, bootstrap=job.bootstrap, seed=job.seed, first=first,
    )  # fmt: skip
    md = analysis_markdown(doc, job.name)
    out = AnalysisOutcome(doc, md)
    md_path = job.output.with_suffix(".md")
    with all_or_none() as written:  # the recording goes with the report it shows
        if job.rrd is not None:
            from ..record.analysis import record_analysis

            written.extend(job.rrd.files)
            # the objects coded as eval codes them, at its operating point (every image: the menus
            # kept are the first of each split's file)
            matches = match_splits(list(datas.values()), preds, Protocol.THESIS.operating_threshold, None)
            record_analysis(job.rrd, doc, md, matches, tab=job.rrd_tab, ranked=first is not None)
            out.outputs.append(job.rrd)
        write_files_atomic({job.output: analysis_json(doc), md_path: md.encode()})
    out.outputs[:0] = [job.output, md_path]
    return out
