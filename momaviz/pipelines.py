"""The jobs the commands and the demo run: each checks its inputs before any work, then calls the
stages in order and returns what it made. Nothing here prints; progress goes to a ``Stage``."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

from .check import check_dataset
from .class_names import ModelClasses, read_class_names
from .dataset import available_splits, load_split
from .detections import CategoryIds, MatchBy
from .errors import DatasetError, UsageError
from .evaluate import Engine, EvalRequest, evaluate
from .io import all_or_none, dumps_json, write_files_atomic
from .matching import match_splits
from .predictions import GroundTruthHeads, Predictions, load_predictions, write_predictions
from .progress import Stage, silent
from .protocol import ANALYSIS_PREDICT_THRESHOLD, Order, Protocol
from .report import analysis_markdown, build_tables, results_markdown
from .results import ResultsDoc, write_results_file
from .taxonomy import CATEGORIES, EVAL_SPLITS, Category, Split


def _one_source(predictions: Path | None, checkpoints: tuple[Path, ...]) -> None:
    if (predictions is None) == (not checkpoints):
        raise UsageError("give exactly one of --predictions PRED_DIR or --checkpoint CKPT (repeatable)")


def _checkpoints(value: Path | tuple[Path, ...] | list[Path] | None) -> tuple[Path, ...]:
    if value is None:
        return ()
    return (Path(value),) if isinstance(value, str | Path) else tuple(Path(v) for v in value)


def _default_name(predictions: Path | None, checkpoints: tuple[Path, ...]) -> str:
    if predictions is not None:
        return predictions.name
    return "+".join(c.stem for c in checkpoints)


def _limit(value: int, option: str) -> None:
    if value < 0:
        raise UsageError(f"{option} must be >= 0, got {value}")


@dataclass(frozen=True)
class ModelSource:
    """Checkpoints to predict with: momaviz's or torchvision's, one per category or a MAD-Net.
    ``min_size``/``max_size`` replace the checkpoints' input sizes (torchvision's: 800/1344)."""

    checkpoints: tuple[Path, ...]
    categories: tuple[Category, ...] | None = None  # predict only these (and a torchvision one's)
    min_size: int | None = None
    max_size: int | None = None
    device: str = "cpu"
    batch_size: int = 4


def predict(
    root: Path,
    source: ModelSource,
    splits: tuple[Split, ...],
    score_threshold: float,
    workers: int = 0,
    stage: Stage = silent,
) -> tuple[Predictions, dict]:
    """The checkpoints' predictions on ``splits`` and the model block (see ``predict.predict_splits``)."""
    from .predict import predict_splits

    bar = stage("predict", 0)
    return predict_splits(
        root,
        source.checkpoints,
        splits,
        device=source.device,
        batch_size=source.batch_size,
        score_threshold=score_threshold,
        workers=workers,
        progress=bar.update,
        total=lambda n: setattr(bar, "total", n),
        categories=source.categories,
        min_size=source.min_size,
        max_size=source.max_size,
    )


def run_predict(
    root: Path,
    source: ModelSource,
    splits: tuple[Split, ...],
    output: Path,
    score_threshold: float,
    workers: int = 1,
    stage: Stage = silent,
) -> tuple[Predictions, list[Path]]:
    """Predict and write ``output/<split>/<category>.json``; returns the predictions and the files."""
    preds, _ = predict(root, source, splits, score_threshold, workers, stage)
    return preds, write_predictions(output, preds)


# ------------------------------------------------------------------------------------------ eval


def model_classes(path: Path | None, base: CategoryIds) -> ModelClasses | None:
    """A model's own class list (``--class-names``), read once; ``None`` without one."""
    return None if path is None else read_class_names(path, int(base))


@dataclass
class EvalJob:
    """``momaviz eval``: predictions from files (``predictions``) or from a ``checkpoint``."""

    root: Path
    predictions: Path | None = None
    checkpoint: tuple[Path, ...] = ()  # one or more (one per category); a single Path is taken too
    name: str | None = None  # default: the folder's / checkpoints' names
    splits: tuple[Split, ...] = EVAL_SPLITS
    categories: tuple[Category, ...] | None = None  # default: all three, or what the checkpoints cover
    protocol: Protocol = Protocol.THESIS
    engine: Engine = Engine.HOTCOCO
    match_by: MatchBy = MatchBy.AUTO
    category_ids: CategoryIds = CategoryIds.ONE_BASED
    class_names: Path | None = None  # the model's own class list (data.yaml, COCO JSON, classes.txt)
    output: Path | None = None  # default: results/NAME.json
    rrd: Path | None = None
    rrd_limit: int = 20
    rrd_order: Order = Order.ID  # worst: most errors at the operating point first
    rrd_worst_by: tuple[Category, ...] = CATEGORIES  # the categories whose FP + FN make "worst"
    rrd_errors_only: bool = False  # only images with at least one such error
    rrd_tab: str | None = None  # the tab the viewer opens on
    device: str = "cpu"
    batch_size: int = 4
    min_size: int | None = None
    max_size: int | None = None
    keep_predictions: bool = True  # with checkpoints: write them to OUTPUT's .predictions folder
    bootstrap: int = 0  # resamples of the images for 95% AP intervals (0: none)
    seed: int = 0  # the bootstrap's
    semantic: bool = False  # also per-image mIoU of the masks turned into per-class maps (Eq. 3.5)

    def __post_init__(self) -> None:
        self.checkpoint = _checkpoints(self.checkpoint)
        _one_source(self.predictions, self.checkpoint)
        if self.rrd is not None:
            _limit(self.rrd_limit, "--rrd-limit")
        self.protocol, self.engine, self.match_by, self.rrd_order = (
            Protocol(self.protocol),
            Engine(self.engine),
            MatchBy(self.match_by),
            Order(self.rrd_order),
        )
        self.category_ids = CategoryIds(int(self.category_ids))
        self.name = self.name or _default_name(self.predictions, self.checkpoint)
        self.output = Path(self.output or Path("results") / f"{self.name}.json")

    def source(self) -> ModelSource:
        return ModelSource(
            self.checkpoint, self.categories, self.min_size, self.max_size, self.device, self.batch_size
        )

    @property
    def predictions_dir(self) -> Path:
        """Where the predictions a checkpoint made are kept: ``OUTPUT`` with ``.predictions``."""
        return self.output.with_suffix(".predictions")  # type: ignore[union-attr]


@dataclass
class EvalOutcome:
    doc: ResultsDoc
    output: Path
    predictions: Predictions
    recording: Path | None = None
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
    preds = load_predictions(
        root, pred_dir, splits, categories, match_by, heads, category_ids, Protocol(protocol).score_threshold
    )
    return evaluate(EvalRequest(root, name, splits, categories, protocol, engine), preds, heads=heads)


def record_eval(
    root: Path,
    doc: ResultsDoc,
    preds: Predictions,
    splits: tuple[Split, ...],
    out: Path,
    limit: int,
    tables_md: str,
    stage: Stage = silent,
    order: Order = Order.ID,
    worst_by: tuple[Category, ...] = CATEGORIES,
    errors_only: bool = False,
    tab: str | None = None,
) -> int:
    """The evaluation recording of ``doc``: matches at the protocol's operating point (images in
    ``order``, see ``matching.match_splits``), then logging."""
    from .record import record_evaluation

    datas = [load_split(root, s) for s in splits]
    thr = Protocol(doc.protocol.name).operating_threshold
    matches = match_splits(datas, preds, thr, limit, order, worst_by, errors_only)
    bar = stage("recording", sum(len(m.images) for m in matches))
    return record_evaluation(out, doc, matches, results_markdown(doc) + tables_md, limit, bar.update, tab,
                             ranked=order is not Order.ID)  # fmt: skip


def semantic_section(
    root: Path,
    preds: Predictions,
    splits: tuple[Split, ...],
    categories: tuple[Category, ...],
    threshold: float,
) -> dict[str, dict[str, dict[str, float]]]:
    """Per split and category with predictions: instance masks (score >= ``threshold``) as
    per-class maps against the ground truth's, Eq. 3.5 and its variants averaged over images."""
    from .semantic import split_scores

    out: dict[str, dict[str, dict[str, float]]] = {}
    for s in splits:
        data = load_split(root, s)
        for c in categories:
            res = preds.get(s, c)
            if res is not None and all(r.segmentation is not None for r in res):
                out.setdefault(s.value, {})[c.value] = split_scores(data.images, c, res, threshold).to_json()
    return out


def fcn_checkpoint(paths: tuple[Path, ...]) -> dict | None:
    """The loaded file when ``paths`` is one ResNet-34 FCN checkpoint (``train --model fcn``)."""
    if len(paths) != 1 or not Path(paths[0]).is_file():
        return None
    from .models.checkpoint import read_raw
    from .models.fcn import is_fcn_file

    data = read_raw(Path(paths[0]))
    return data if is_fcn_file(data) else None


def run_fcn_eval(job: EvalJob, data: dict, stage: Stage = silent) -> EvalOutcome:
    """A semantic model has no instances, so no AP: its results file holds the per-image mIoU of
    its maps (Eq. 3.5 and the variants of ``semantic.py``) per split, beside an empty AP section."""
    from .models.fcn import fcn_from
    from .semantic import SemanticScores, image_scores, instance_maps
    from .train_fcn import fcn_maps

    root = Path(job.root)
    model, cfg, meta = fcn_from(data, job.checkpoint[0])
    model.to(job.device)
    info = {"kind": "fcn", "backbone": "resnet34", "categories": [cfg.category.value],
            "checkpoint": str(job.checkpoint[0]), "config": {"category": cfg.category.value, "size": cfg.size},
            "training": meta}  # fmt: skip
    doc = evaluate(EvalRequest(root, job.name, job.splits, (), job.protocol, job.engine, info), Predictions())  # type: ignore[arg-type]
    section: dict[str, dict[str, dict[str, float]]] = {}
    frames = []  # the first --rrd-limit images of each split, for the recording
    for s in job.splits:
        split = load_split(root, s)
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
    doc.semantic = section
    write_results_file(job.output, doc)  # type: ignore[arg-type]
    out = EvalOutcome(doc, job.output, Predictions())  # type: ignore[arg-type]
    if job.rrd is not None:
        from .record.semantic import MapFrame, record_semantic

        bar = stage("recording", len(frames))
        tables_md = build_tables([job.output])  # type: ignore[list-item]
        record_semantic(
            job.rrd, job.name, cfg.category, [MapFrame(*f) for f in frames], tables_md, bar.update
        )  # type: ignore[arg-type]
        out.recording = job.rrd
    return out


def run_eval(job: EvalJob, stage: Stage = silent) -> EvalOutcome:
    """Predict (with a checkpoint) or load predictions, evaluate, write the results file and, with
    ``job.rrd``, the recording (its Tables tab holds the thesis's tables with this row). A ResNet-34
    FCN checkpoint is scored by its maps only (``run_fcn_eval``)."""
    root = Path(job.root)
    heads = GroundTruthHeads(root)
    for s in job.splits:  # the ground truth first: a refused file costs no prediction time
        heads.validate(s)
    fcn = fcn_checkpoint(job.checkpoint)
    if fcn is not None:
        return run_fcn_eval(job, fcn, stage)
    model: dict = {}
    timing: dict | None = None
    if job.checkpoint:
        t0 = time.perf_counter()
        preds, model = predict(root, job.source(), job.splits, job.protocol.predict_threshold, 0, stage)
        secs = time.perf_counter() - t0
        first = preds.categories()[0] if preds.categories() else CATEGORIES[0]
        n = sum(len(heads.get(s, first).image_ids) for s in job.splits)
        cfg = (model.get("parts") or [model])[0].get("config", {})
        timing = {"predict": {"images": n, "checkpoints": len(job.checkpoint), "seconds": round(secs, 3),
                              "images_per_second": round(n / secs, 3) if secs > 0 else None,
                              "device": job.device, "batch_size": job.batch_size,
                              "min_size": cfg.get("min_size"), "max_size": cfg.get("max_size")}}  # fmt: skip
        categories = job.categories or preds.categories() or CATEGORIES
    else:
        categories = job.categories or CATEGORIES
        preds = load_predictions(
            root,
            job.predictions,
            job.splits,
            categories,
            job.match_by,
            heads,
            job.category_ids,  # type: ignore[arg-type]
            job.protocol.score_threshold,  # RLE counts decoded on the entries the protocol scores
            model_classes(job.class_names, job.category_ids),
        )
    req = EvalRequest(
        root,
        job.name,
        job.splits,
        categories,
        job.protocol,
        job.engine,
        model,
        job.bootstrap,
        job.seed,  # type: ignore[arg-type]
    )
    bar = stage("eval", len(job.splits) * len(categories) * 2)
    doc = evaluate(req, preds, progress=lambda _msg: bar.update(1), heads=heads)
    if timing is not None:  # wall times apart from the scores: the same command writes the same scores
        doc.timing = timing
    if job.semantic:
        doc.semantic = semantic_section(root, preds, job.splits, categories, job.protocol.operating_threshold)
    out = EvalOutcome(doc, job.output, preds)  # type: ignore[arg-type]
    with all_or_none() as written:  # a failed later output takes the earlier ones with it
        write_results_file(job.output, doc)  # type: ignore[arg-type]
        written.append(job.output)  # type: ignore[arg-type]
        if job.checkpoint and job.keep_predictions:
            existed = job.predictions_dir.exists()
            if not existed:
                written.append(job.predictions_dir)
            paths = write_predictions(job.predictions_dir, preds)
            written += paths if existed else []
            out.predictions_dir = job.predictions_dir
        if job.rrd is not None:
            thesis_md = "\n" + build_tables([job.output], reference="thesis")  # type: ignore[list-item]
            written.append(job.rrd)
            record_eval(
                root, doc, preds, job.splits, job.rrd, job.rrd_limit, thesis_md, stage,
                job.rrd_order, job.rrd_worst_by, job.rrd_errors_only, job.rrd_tab,
            )  # fmt: skip
            out.recording = job.rrd
    return out


# ---------------------------------------------------------------------------------------- compare


@dataclass
class CompareJob:
    """``momaviz compare``: two or more models' predictions (``PRED_DIR``s, momaviz's or other
    tools' files) on the same dataset, evaluated alike and recorded side by side."""

    root: Path
    predictions: tuple[Path, ...]
    output: Path  # the recording (.rrd)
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
        if len(self.predictions) < 2:
            raise UsageError("compare needs two or more --predictions PRED_DIR")
        _limit(self.limit, "--limit")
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
    recording: Path
    images: int


def run_compare(job: CompareJob, stage: Stage = silent) -> CompareOutcome:
    """Evaluate each model as ``eval`` does (nothing written but the recording), match them all at
    the operating point on the same images, and record them side by side."""
    from .matching import match_models
    from .record import record_comparison

    root = Path(job.root)
    heads = GroundTruthHeads(root)
    for s in job.splits:
        heads.validate(s)
    docs, preds = [], []
    lists = job.class_names * len(job.predictions) if len(job.class_names) == 1 else job.class_names
    for i, (name, d) in enumerate(zip(job.names, job.predictions, strict=True)):
        p = load_predictions(
            root,
            d,
            job.splits,
            CATEGORIES,
            job.match_by,
            heads,
            job.category_ids,
            job.protocol.score_threshold,  # type: ignore[arg-type]
            model_classes(lists[i] if lists else None, job.category_ids),
        )
        bar = stage(f"eval {name}", len(job.splits) * len(CATEGORIES) * 2)
        req = EvalRequest(root, name, job.splits, CATEGORIES, job.protocol, job.engine)
        docs.append(evaluate(req, p, progress=lambda _msg, bar=bar: bar.update(1), heads=heads))
        preds.append(p)
    datas = [load_split(root, s) for s in job.splits]
    compared = match_models(
        datas, preds, job.protocol.operating_threshold, job.limit, job.order, job.order_by, job.errors_only
    )
    tables_md = build_tables([], "thesis", docs=docs)
    bar = stage("recording", sum(len(cs.images) for cs in compared))
    n = record_comparison(
        job.output, docs, compared, tables_md, bar.update, job.tab, ranked=job.order is not Order.ID
    )
    return CompareOutcome(docs, job.output, n)


# ---------------------------------------------------------------------------------------- analyze


@dataclass
class AnalysisJob:
    root: Path
    output: Path  # the analysis JSON; the markdown report goes beside it (.md)
    predictions: Path | None = None
    checkpoint: tuple[Path, ...] = ()  # one or more (one per category)
    name: str | None = None
    splits: tuple[Split, ...] = EVAL_SPLITS
    max_grasps: int = 8
    match_by: MatchBy = MatchBy.AUTO
    category_ids: CategoryIds = CategoryIds.ONE_BASED
    class_names: Path | None = None  # the model's own class list
    device: str = "cpu"
    rrd: Path | None = None
    rrd_limit: int = 20
    rrd_tab: str | None = None  # the tab the viewer opens on
    min_size: int | None = None
    max_size: int | None = None

    def __post_init__(self) -> None:
        self.checkpoint = _checkpoints(self.checkpoint)
        _one_source(self.predictions, self.checkpoint)
        self.category_ids = CategoryIds(int(self.category_ids))
        if self.max_grasps < 1:
            raise UsageError("--max-grasps must be at least 1")
        if self.rrd is not None:
            _limit(self.rrd_limit, "--rrd-limit")
        self.name = self.name or _default_name(self.predictions, self.checkpoint)


@dataclass
class AnalysisOutcome:
    doc: dict
    markdown: str
    outputs: list[Path] = field(default_factory=list)


def run_analysis(job: AnalysisJob, stage: Stage = silent) -> AnalysisOutcome:
    """Error breakdown, confusion, twins and grasp menus; writes the JSON, the markdown and, with
    ``job.rrd``, a recording of the grasp menus. A checkpoint predicts down to half the lowest
    analysis threshold (the twin analysis looks below the thesis's 0.5 too)."""
    root = Path(job.root)
    heads = GroundTruthHeads(root)
    for s in job.splits:  # eval's rules: a file eval refuses is not analysed either
        heads.validate(s)
    if job.checkpoint:
        source = ModelSource(job.checkpoint, None, job.min_size, job.max_size, job.device)
        preds, _ = predict(root, source, job.splits, ANALYSIS_PREDICT_THRESHOLD, stage=stage)
    else:
        preds = load_predictions(
            root,
            job.predictions,
            job.splits,
            CATEGORIES,
            job.match_by,
            heads,
            job.category_ids,  # type: ignore[arg-type]
            class_names=model_classes(job.class_names, job.category_ids),
        )
    from .analyze import analyze

    bar = stage("analyze", len(job.splits) * 3)
    keep = job.rrd_limit if job.rrd else 0
    doc = analyze(
        root, preds, job.splits, job.max_grasps, lambda _m: bar.update(1), keep_menus=keep, name=job.name
    )
    md = analysis_markdown(doc, job.name)  # type: ignore[arg-type]
    out = AnalysisOutcome(doc, md)
    md_path = job.output.with_suffix(".md")
    with all_or_none() as written:  # the recording goes with the report it shows
        if job.rrd is not None:
            from .record import record_analysis

            written.append(job.rrd)
            # the objects coded as eval codes them, at its operating point (every image: the menus
            # kept are the first of each split's file)
            datas = [load_split(root, s) for s in job.splits]
            matches = match_splits(datas, preds, Protocol.THESIS.operating_threshold, None)
            record_analysis(job.rrd, root, doc, md, job.splits, matches, tab=job.rrd_tab)
            for sb in doc["splits"].values():
                sb.get("grasp_menu", {}).pop("menus", None)
            out.outputs.append(job.rrd)
        write_files_atomic({job.output: (dumps_json(doc, 1) + "\n").encode(), md_path: md.encode()})
    out.outputs[:0] = [job.output, md_path]
    return out


# ------------------------------------------------------------------------------------------- view


@dataclass
class ViewOutcome:
    images: int
    errors: int | None = None  # with the check: its errors and warnings
    warnings: int | None = None


def run_view(
    root: Path,
    splits: tuple[Split, ...] | None,
    output: Path,
    limit: int | None = None,
    with_check: bool = False,
    stage: Stage = silent,
    tab: str | None = None,
) -> ViewOutcome:
    """The spot-check recording. With ``with_check`` the findings of ``check`` are drawn (a split
    with defects is still recorded); without it a split ``load_split`` refuses is a one-line error
    that says to add ``--check``."""
    from .record import record_view

    if limit is not None and limit < 1:
        raise UsageError(f"--limit must be at least 1, got {limit}")
    if not Path(root).is_dir():
        raise DatasetError(f"{root}: dataset folder not found")
    sp = splits or tuple(available_splits(root))
    if not sp:
        raise DatasetError(f"{root}: no MOMA split found")
    report = check_dataset(root, list(sp)) if with_check else None
    findings = report.findings if report is not None else None
    try:
        n = record_view(output, root, sp, limit, findings, progress=stage("view", 0).update, tab=tab)
    except DatasetError as e:
        if with_check:
            raise
        raise DatasetError(f"{e}; add --check to record the split with its findings") from None
    if report is None:
        return ViewOutcome(n)
    return ViewOutcome(n, len(report.errors), len(report.warnings))
