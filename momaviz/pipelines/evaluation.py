"""The ``eval`` job: predict or load, evaluate, write the results file and the recording; the FCN's semantic variant."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from ..data.dataset import SplitData
from ..data.taxonomy import CATEGORIES, EVAL_SPLITS, Category, Split
from ..io import all_or_none
from ..models.family import Produces, checkpoint_family
from ..predictions.detections import CategoryIds, MatchBy
from ..predictions.store import GroundTruthHeads, Predictions, ReadRules, load_predictions, write_predictions
from ..progress import Stage, silent
from ..record.destination import Destination
from ..report import build_tables, results_markdown
from ..scoring.evaluate import Engine, EvalRequest, evaluate
from ..scoring.matching import SHOWCASE_RULE, match_splits
from ..scoring.metric import MetricInputs
from ..scoring.protocol import Order, Protocol
from ..scoring.results import (
    ModelConfigInfo,
    ModelPart,
    PredictTiming,
    ResultsDoc,
    Timing,
    write_results_file,
)
from ..scoring.results import semantic_section as results_semantic
from ..scoring.semantic import SEMANTIC, SemanticScores, image_scores, instance_maps
from .common import check_limit, default_name, model_source, predictions_folder, read_rules
from .predict import ModelSource, predict


@dataclass
class EvalJob:
    """``momaviz eval``: predictions from files (``predictions``) or from a ``checkpoint``."""

    root: Path
    predictions: Path | None = None
    checkpoint: tuple[Path, ...] = ()  # one or more (one per category); a single Path is taken too
    name: str = ""  # default: the folder's / checkpoints' names
    splits: tuple[Split, ...] = EVAL_SPLITS
    categories: tuple[Category, ...] | None = None  # default: all three, or what the checkpoints cover
    protocol: Protocol = Protocol.THESIS
    engine: Engine = Engine.HOTCOCO
    match_by: MatchBy = MatchBy.AUTO
    category_ids: CategoryIds = CategoryIds.ONE_BASED
    class_names: Path | None = None  # the model's own class list (data.yaml, COCO JSON, classes.txt)
    output: Path = Path()  # default (Path()): results/NAME.json
    rrd: Destination | None = None  # a Path: that file
    rrd_limit: int = 20
    rrd_order: Order = Order.ID  # worst: most errors at the operating point first
    rrd_worst_by: tuple[Category, ...] = CATEGORIES  # the categories whose FP + FN make "worst"
    rrd_errors_only: bool = False  # only images with at least one such error
    rrd_tab: str | None = None  # the tab the viewer opens on
    device: str = "auto"  # with a checkpoint: cuda where there is one
    batch_size: int = 4
    min_size: int | None = None
    max_size: int | None = None
    keep_predictions: bool = True  # with checkpoints: write them to OUTPUT's .predictions folder
    bootstrap: int = 0  # resamples of the images for 95% AP intervals (0: none)
    seed: int = 0  # the bootstrap's
    semantic: bool = False  # also per-image mIoU of the masks turned into per-class maps (Eq. 3.5)

    def __post_init__(self) -> None:
        self.checkpoint, self.device = model_source(self.predictions, self.checkpoint, self.device)
        if self.rrd is not None:
            self.rrd = Destination.of(self.rrd)
            check_limit(self.rrd_limit, "--rrd-limit")
        self.protocol, self.engine, self.match_by, self.rrd_order = (
            Protocol(self.protocol),
            Engine(self.engine),
            MatchBy(self.match_by),
            Order(self.rrd_order),
        )
        self.category_ids = CategoryIds(int(self.category_ids))
        self.name = self.name or default_name(self.predictions, self.checkpoint)
        self.output = Path(self.output) if self.output != Path() else Path("results") / f"{self.name}.json"

    def source(self) -> ModelSource:
        return ModelSource(
            self.checkpoint, self.categories, self.min_size, self.max_size, self.device, self.batch_size
        )

    @property
    def predictions_dir(self) -> Path:
        """Where the predictions a checkpoint made are kept: ``OUTPUT`` with ``.predictions``."""
        return self.output.with_suffix(".predictions")


@dataclass
class EvalOutcome:
    doc: ResultsDoc
    output: Path
    predictions: Predictions
    recording: Destination | None = None
    predictions_dir: Path | None = None  # the kept predictions of a checkpoint run


def evaluate_dir(
    root: Path,
    name: str,
    pred_dir: Path,
    splits: tuple[Split, ...] = EVAL_SPLITS,
    categories: tuple[Category, ...] = CATEGORIES,
    protocol: Protocol = Protocol.THESIS,
    engine: Engine = Engine.HOTCOCO,
    match_by: MatchBy = MatchBy.AUTO,
    category_ids: CategoryIds = CategoryIds.ONE_BASED,
) -> ResultsDoc:
    """Load ``pred_dir``'s predictions and evaluate them (no file is written)."""
    heads = GroundTruthHeads(root)
    rules = ReadRules(match_by, category_ids)
    preds = load_predictions(
        root, pred_dir, splits, categories, rules, heads, Protocol(protocol).score_threshold
    )
    return evaluate(EvalRequest(root, name, splits, categories, protocol, engine), preds, heads=heads)


SHOWCASE_NOTE = (
    f"**Opens here:** {SHOWCASE_RULE}. Back in time: the split in file order, then the next splits.\n\n"
)


def record_eval(
    datas: Sequence[SplitData],
    doc: ResultsDoc,
    preds: Predictions,
    out: Path | Destination,
    limit: int,
    tables_md: str,
    stage: Stage = silent,
    order: Order = Order.ID,
    worst_by: tuple[Category, ...] = CATEGORIES,
    errors_only: bool = False,
    tab: str | None = None,
    opens_on_first: bool = False,
) -> int:
    """The evaluation recording of ``doc`` on the loaded splits: matches at the protocol's operating point (images in
    ``order``, see ``matching.match_splits``), then logging. A ranked order opens the viewer on its
    first image; ``opens_on_first`` does so for the file order too; ``Order.SHOWCASE`` (the demo)
    opens on each split's showcase image (``matching.SHOWCASE_RULE``, said in its info panel)."""
    from ..record.evaluation import record_evaluation

    thr = Protocol(doc.protocol.name).operating_threshold
    matches = match_splits(datas, preds, thr, limit, order, worst_by, errors_only)
    bar = stage("recording", sum(len(m.images) for m in matches))
    showcase = order is Order.SHOWCASE
    return record_evaluation(out, doc, matches, results_markdown(doc) + tables_md, limit, bar.update, tab,
                             ranked=order in (Order.WORST, Order.DISAGREE),
                             opens_on_first=opens_on_first or showcase,
                             first_note=SHOWCASE_NOTE if showcase else "")  # fmt: skip


def semantic_section(
    datas: Sequence[SplitData],
    preds: Predictions,
    categories: tuple[Category, ...],
    threshold: float,
) -> dict[str, dict[str, dict[str, float]]]:
    """Per split and category with masks: the ``semantic.SEMANTIC`` metric (instance masks at score
    >= ``threshold`` as per-class maps against the ground truth's)."""
    out: dict[str, dict[str, dict[str, float]]] = {}
    for data in datas:
        s = data.split
        data = data.without_classes(preds.not_evaluated())  # classes a class list lacks: not evaluated
        for c in categories:
            res = preds.get(s, c)
            if res is not None and all(r.segmentation is not None for r in res):
                x = MetricInputs(data, c, res, score_threshold=threshold)
                out.setdefault(s.value, {})[c.value] = SEMANTIC.compute(x).to_json()
    return out


def run_map_eval(job: EvalJob, data: dict, heads: GroundTruthHeads, stage: Stage = silent) -> EvalOutcome:
    """A model that produces maps (``Produces.MAPS``: the FCN) has no instances, so no AP: its
    results file holds the per-image mIoU of its maps (Eq. 3.5 and the variants of ``semantic.py``) per split, beside an empty AP section."""
    from ..models.fcn import fcn_from, fcn_maps

    root = Path(job.root)
    model, cfg, meta = fcn_from(data, job.checkpoint[0])
    model.to(job.device)
    info = ModelPart("fcn", "resnet34", [cfg.category.value], str(job.checkpoint[0]),
                     ModelConfigInfo(category=cfg.category.value, size=cfg.size), meta)  # fmt: skip
    doc = evaluate(
        EvalRequest(root, job.name, job.splits, (), job.protocol, job.engine, (info,)),
        Predictions(),
        heads=heads,
    )
    section: dict[str, dict[str, dict[str, float]]] = {}
    frames = []  # the first --rrd-limit images of each split, for the recording
    for s in job.splits:
        split = heads.split_data(s)
        bar = stage(f"maps {s.display}", len(split.images))
        rows = []
        for k, img in enumerate(split.images):
            pred = fcn_maps(model, cfg, split.read_rgb(img), job.device)
            gt = instance_maps(img.of(cfg.category), cfg.category, img.height, img.width)
            rows.append(image_scores(pred, gt))
            if job.rrd is not None and k < job.rrd_limit:
                frames.append((s, split, img, gt, pred, rows[-1]))
            bar.update(1)
        section[s.value] = {cfg.category.value: SemanticScores.of(rows).to_json()}
    doc.semantic = results_semantic(section)
    write_results_file(job.output, doc)
    out = EvalOutcome(doc, job.output, Predictions())
    if job.rrd is not None:
        from ..record.maps import MapFrame, record_semantic

        bar = stage("recording", len(frames))
        tables_md = build_tables([job.output])
        record_semantic(
            job.rrd, job.name, cfg.category, [MapFrame(*f) for f in frames], tables_md, bar.update
        )
        out.recording = job.rrd
    return out


def _predicted(
    job: EvalJob, heads: GroundTruthHeads, stage: Stage
) -> tuple[Predictions, tuple[ModelPart, ...], PredictTiming, tuple[Category, ...]]:
    """The checkpoints' predictions on the splits, their model blocks, the prediction's timing and
    the categories to score."""
    t0 = time.perf_counter()
    models = job.source().load()  # before the splits are read: a bad checkpoint is named first
    preds, model = predict(heads.splits_data(job.splits), models, job.protocol.predict_threshold, 0, stage)
    secs = time.perf_counter() - t0
    first = preds.categories()[0] if preds.categories() else CATEGORIES[0]
    n = sum(len(heads.get(s, first).image_ids) for s in job.splits)
    timing = PredictTiming(n, len(job.checkpoint), round(secs, 3), round(n / secs, 3) if secs > 0 else None,
                           job.device, job.batch_size)  # fmt: skip
    return preds, model, timing, job.categories or preds.categories() or CATEGORIES


def _write_eval(
    job: EvalJob, doc: ResultsDoc, preds: Predictions, heads: GroundTruthHeads, stage: Stage
) -> EvalOutcome:
    """The results file, the kept predictions and the recording: all written, or none."""
    out = EvalOutcome(doc, job.output, preds)
    with all_or_none() as written:  # a failed later output takes the earlier ones with it
        write_results_file(job.output, doc)
        written.append(job.output)
        if job.checkpoint and job.keep_predictions:
            existed = job.predictions_dir.exists()
            if not existed:
                written.append(job.predictions_dir)
            paths = write_predictions(job.predictions_dir, preds)
            written += paths if existed else []
            out.predictions_dir = job.predictions_dir
        if job.rrd is not None:
            thesis_md = "\n" + build_tables([job.output], reference="thesis")
            written.extend(job.rrd.files)
            record_eval(
                heads.splits_data(job.splits), doc, preds, job.rrd, job.rrd_limit, thesis_md, stage,
                job.rrd_order, job.rrd_worst_by, job.rrd_errors_only, job.rrd_tab,
            )  # fmt: skip
            out.recording = job.rrd
    return out


def run_eval(job: EvalJob, stage: Stage = silent) -> EvalOutcome:
    """Predict (with a checkpoint) or load predictions, evaluate, write the results file and, with
    ``job.rrd``, the recording (its Tables tab holds the thesis's tables with this row). A ResNet-34
    FCN checkpoint is scored by its maps only (``run_map_eval``)."""
    root = Path(job.root)
    heads = GroundTruthHeads(root)
    for s in job.splits:  # the ground truth first: a refused file costs no prediction time
        heads.validate(s)
    family, loaded = checkpoint_family(job.checkpoint)
    if family.produces is Produces.MAPS:  # no instances, so no AP: its maps' mIoU
        assert loaded is not None
        return run_map_eval(job, loaded, heads, stage)
    model: tuple[ModelPart, ...] = ()
    timing: PredictTiming | None = None
    if job.checkpoint:
        preds, model, timing, categories = _predicted(job, heads, stage)
    else:
        categories = job.categories or CATEGORIES
        rules = read_rules(job.match_by, job.category_ids, job.class_names)
        # RLE counts decoded on the entries the protocol scores
        preds = load_predictions(root, predictions_folder(job.predictions), job.splits, categories, rules, heads,
                                 job.protocol.score_threshold)  # fmt: skip
    req = EvalRequest(
        root, job.name, job.splits, categories, job.protocol, job.engine, model, job.bootstrap, job.seed
    )
    bar = stage("eval", len(job.splits) * len(categories) * 2)
    doc = evaluate(req, preds, progress=lambda _msg: bar.update(1), heads=heads)
    if timing is not None:  # wall times apart from the scores: the same command writes the same scores
        timing.min_size, timing.max_size = doc.model.first_config().sizes()
        doc.timing = Timing(timing)
    if job.semantic:
        doc.semantic = results_semantic(
            semantic_section(
                heads.splits_data(job.splits), preds, categories, job.protocol.operating_threshold
            )
        )
    return _write_eval(job, doc, preds, heads, stage)
