"""The ``compare`` job: every model evaluated as ``eval`` does, matched on the same images, one recording."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from ..data.taxonomy import CATEGORIES, EVAL_SPLITS, Category, Split
from ..errors import UsageError
from ..predictions.detections import CategoryIds, MatchBy
from ..predictions.store import GroundTruthHeads, load_predictions
from ..progress import Stage, Tracker, silent
from ..record.destination import Destination
from ..report import build_tables
from ..scoring.evaluate import Engine, EvalRequest, evaluate
from ..scoring.protocol import Order, Protocol
from ..scoring.results import ResultsDoc
from .common import check_limit, read_rules


@dataclass
class CompareJob:
    """``momaviz compare``: two or more models' predictions (``PRED_DIR``s, momaviz's or other
    tools' files) on the same dataset, evaluated alike and recorded side by side."""

    root: Path
    predictions: tuple[Path, ...]
    output: Destination  # the recording (a Path: that file)
    names: tuple[str, ...] = ()  # default: the folders' names
    splits: tuple[Split, ...] = EVAL_SPLITS
    protocol: Protocol = Protocol.THESIS
    engine: Engine = Engine.HOTCOCO
    match_by: MatchBy = MatchBy.AUTO
    category_ids: CategoryIds = CategoryIds.ONE_BASED
    class_names: tuple[Path, ...] = ()  # none, one for every model, or one per model
    limit: int = 20  # images per split
    order: Order = Order.DISAGREE
    order_by: tuple[Category, ...] = CATEGORIES
    errors_only: bool = False  # with DISAGREE: only images where the models disagree
    tab: str | None = None  # the tab the viewer opens on

    def __post_init__(self) -> None:
        self.predictions = tuple(Path(p) for p in self.predictions)
        self.output = Destination.of(self.output)
        if len(self.predictions) < 2:
            raise UsageError("compare needs two or more --predictions PRED_DIR")
        check_limit(self.limit, "--limit")
        if self.names and len(self.names) != len(self.predictions):
            raise UsageError(
                f"give one --name per --predictions: {len(self.names)} names, {len(self.predictions)} models"
            )
        self.names = tuple(self.names) or tuple(p.name for p in self.predictions)
        self.class_names = tuple(Path(p) for p in self.class_names)
        if len(self.class_names) > 1 and len(self.class_names) != len(self.predictions):
            raise UsageError(
                f"give one --class-names for every model or one per --predictions: "
                f"{len(self.class_names)} lists, {len(self.predictions)} models"
            )
        dup = sorted({n for n in self.names if self.names.count(n) > 1})
        if dup:
            raise UsageError(f"two models named {dup[0]!r}: give each a --name")
        self.protocol, self.engine, self.match_by, self.order = (
            Protocol(self.protocol),
            Engine(self.engine),
            MatchBy(self.match_by),
            Order(self.order),
        )
        self.category_ids = CategoryIds(int(self.category_ids))


@dataclass
class CompareOutcome:
    docs: list[ResultsDoc]
    recording: Destination
    images: int


def _counting(bar: Tracker) -> Callable[[str], object]:
    """A progress callback that counts each step on ``bar`` (one per scored file and IoU type)."""
    return lambda _msg: bar.update(1)


def run_compare(job: CompareJob, stage: Stage = silent) -> CompareOutcome:
    """Evaluate each model as ``eval`` does (nothing written but the recording), match them all at
    the operating point on the same images, and record them side by side."""
    from ..record.compare import record_comparison
    from ..scoring.matching import match_models

    root = Path(job.root)
    heads = GroundTruthHeads(root)
    for s in job.splits:
        heads.validate(s)
    docs, preds = [], []
    lists = job.class_names * len(job.predictions) if len(job.class_names) == 1 else job.class_names
    for i, (name, d) in enumerate(zip(job.names, job.predictions, strict=True)):
        rules = read_rules(job.match_by, job.category_ids, lists[i] if lists else None)
        p = load_predictions(root, d, job.splits, CATEGORIES, rules, heads, job.protocol.score_threshold)
        bar = stage(f"eval {name}", len(job.splits) * len(CATEGORIES) * 2)
        req = EvalRequest(root, name, job.splits, CATEGORIES, job.protocol, job.engine)
        docs.append(evaluate(req, p, progress=_counting(bar), heads=heads))
        preds.append(p)
    datas = heads.splits_data(job.splits)  # loaded once, after the validation the scoring did
    compared = match_models(
        datas, preds, job.protocol.operating_threshold, job.limit, job.order, job.order_by, job.errors_only
    )
    tables_md = build_tables([], "thesis", docs=docs)
    bar = stage("recording", sum(len(cs.images) for cs in compared))
    n = record_comparison(
        job.output, docs, compared, tables_md, bar.update, job.tab, ranked=job.order is not Order.ID
    )
    return CompareOutcome(docs, job.output, n)
