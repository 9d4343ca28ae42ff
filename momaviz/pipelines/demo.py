"""The whole pipeline on a fresh machine: synth -> train -> predict -> eval -> recording -> tables."""

from __future__ import annotations

import functools
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from ..data.dataset import MANIFEST
from ..data.taxonomy import CATEGORIES, EVAL_SPLITS
from ..io import write_bytes_atomic
from ..models.config import ModelConfig, ModelKind
from ..predictions.store import GroundTruthHeads, Predictions
from ..progress import Stage, Tracker, silent
from ..record.destination import Destination
from ..report import build_tables
from ..scoring.evaluate import EvalRequest, evaluate
from ..scoring.protocol import THESIS_SCORE, Order
from ..scoring.results import ResultsDoc, write_results_file
from ..synth.generate import SynthConfig, synthesize, total_images
from ..training.loop import TrainObserver, train
from ..training.meta import TrainingMeta
from ..training.recipe import CPU_RECIPE, Recipe, TrainOptions
from . import ModelSource, predict, record_eval
from .train import record_training

log = logging.getLogger(__name__)

# The demo trains with --recipe cpu (training.recipe.CPU_RECIPE: a light MobileNetV3 MAD-Net at
# 180-320 px, AdamW lr 2e-3 with a cosine decay over the time budget, fast CPU steps); how it was
# chosen and what it measured is in docs/demo.md. The time budget is the demo's own (``minutes``).
DEMO_MODEL = dict(CPU_RECIPE["model"])
DEMO_TRAIN = {k: v for k, v in CPU_RECIPE["options"].items() if k != "minutes"}


@dataclass
class DemoConfig:
    out: Path = Path("demo-out")
    results_dir: Path = Path("results")
    recording: Path = Path("recordings/demo.rrd")
    tables: Path = Path("tables.md")
    minutes: float = 7.5  # MAD-Net training time (the demo stays under 10 minutes on 2 cores)
    baselines: bool = False  # also three per-category Mask R-CNNs, each for MAD-Net's iteration count
    seed: int = 0
    synth_scale: float = 1.0
    max_iters: int | None = None  # tests: a few iterations instead of minutes
    rrd_limit: int = 10
    model: dict = field(default_factory=lambda: dict(DEMO_MODEL))
    train: dict = field(default_factory=lambda: dict(DEMO_TRAIN))


@dataclass(frozen=True)
class DemoOutcome:
    """What the demo wrote (``dataset`` root, ``checkpoints``, ``result_files``, ``recording``,
    ``tables``), its wall seconds per stage (and ``"total"``), each model's results document by
    checkpoint stem, and MAD-Net's predictions."""

    dataset: Path
    checkpoints: list[Path]
    result_files: list[Path]
    recording: Path
    train_recording: Path
    tables: Path
    seconds: dict[str, float]
    results: dict[str, ResultsDoc]
    predictions: Predictions  # MAD-Net's on the evaluation splits (what the recording shows)


def _named_stage(stage: Stage, name: str, what: str, total: int) -> Tracker:
    """``stage`` with each bar's label followed by the model's ``name``."""
    return stage(f"{what} {name}", total)


@dataclass
class _Run:
    """One demo run as it goes: its settings, the dataset, the progress and the seconds per stage."""

    cfg: DemoConfig
    data: Path
    stage: Stage
    train_recording: Path
    secs: dict[str, float] = field(default_factory=dict)

    def bar(self, name: str, total: int) -> Callable[[int], object]:
        return self.stage(name, total).update

    def fit(self, name: str, mcfg: ModelConfig, minutes: float | None, iters: int | None,
            recorded: bool = False) -> tuple[Path, TrainingMeta]:  # fmt: skip
        """Train one model into ``<out>/<name>.pt``; MAD-Net's run (``recorded``) is recorded as
        ``train --rrd`` records one: its curves and 4 watched Val-S1 images."""
        t = time.perf_counter()
        ck = self.cfg.out / f"{name}.pt"
        opts = TrainOptions(seed=self.cfg.seed, minutes=minutes, max_iters=iters, **self.cfg.train)
        advance = self.bar(f"train {name}", iters or 0)
        last = [0]

        def progress(it: int, total: int, losses: dict[str, float]) -> None:
            advance(it - last[0])
            last[0] = it

        def run(observer: TrainObserver | None = None) -> TrainingMeta:
            return train(self.data, mcfg, opts, ck, progress=progress, observer=observer, recipe=Recipe.CPU)

        dest = Destination.of(self.train_recording)
        meta = record_training(dest, self.data, ck, mcfg, run) if recorded else run()
        self.secs[f"train {name}"] = time.perf_counter() - t
        return ck, meta

    def score(
        self, models: list[tuple[str, Path]], heads: GroundTruthHeads
    ) -> tuple[list[Path], dict[str, ResultsDoc], Predictions]:
        """Predict and evaluate each model (with 95% intervals over images: the tables mark noise);
        the results files, the documents by checkpoint stem, and the first model's predictions."""
        results: dict[str, ResultsDoc] = {}
        paths: list[Path] = []
        first: Predictions | None = None
        datas = heads.splits_data(EVAL_SPLITS)
        for name, ckp in models:
            t = time.perf_counter()
            preds, block = predict(datas, ModelSource((ckp,)).load(), THESIS_SCORE,
                                   stage=functools.partial(_named_stage, self.stage, ckp.stem))  # fmt: skip
            req = EvalRequest(self.data, name, EVAL_SPLITS, preds.categories(), model=block, bootstrap=1000)
            doc = evaluate(req, preds, heads=heads)
            out = self.cfg.results_dir / f"{ckp.stem}.json"
            write_results_file(out, doc)
            paths.append(out)
            results[ckp.stem] = doc
            if first is None:
                first = preds
            self.secs[f"evaluate {ckp.stem}"] = time.perf_counter() - t
        assert first is not None  # the demo always scores MAD-Net
        return paths, results, first


def run_demo(cfg: DemoConfig, stage: Stage = silent) -> DemoOutcome:
    """Run the pipeline: synth, train, predict and evaluate with 95% intervals, tables, recording."""
    t0 = time.perf_counter()
    data = cfg.out / "data"
    train_recording = cfg.recording.with_name(f"{cfg.recording.stem}-train.rrd")  # recordings/demo-train.rrd
    run = _Run(cfg, data, stage, train_recording)
    scfg = SynthConfig(scale=cfg.synth_scale, seed=cfg.seed)
    if not (data / MANIFEST).is_file():
        synthesize(data, scfg, overwrite=True, progress=run.bar("synth", total_images(scfg)))
    run.secs["synth"] = time.perf_counter() - t0
    minutes = None if cfg.max_iters else cfg.minutes
    ck, meta = run.fit(
        "madnet", ModelConfig(kind=ModelKind.MADNET, **cfg.model), minutes, cfg.max_iters, recorded=True
    )
    models = [("MAD-Net (demo)", ck)]
    for c in CATEGORIES if cfg.baselines else ():
        mcfg = ModelConfig(kind=ModelKind.MASKRCNN, category=c, **cfg.model)
        models.append(("Mask R-CNN (demo)", run.fit(f"maskrcnn-{c.value}", mcfg, None, meta.iterations)[0]))
    heads = GroundTruthHeads(data)  # each split validated and loaded once, for every model
    paths, results, preds = run.score(models, heads)
    t = time.perf_counter()
    table_md = build_tables(paths, reference="thesis")
    write_bytes_atomic(cfg.tables, table_md.encode())
    record_eval(  # opens on Val-S1's showcase image: the model mostly right, a mistake still to see
        heads.splits_data(EVAL_SPLITS), results[ck.stem], preds, cfg.recording, cfg.rrd_limit, "\n" + table_md,
        stage, Order.SHOWCASE,
    )  # fmt: skip
    run.secs["tables and recording"] = time.perf_counter() - t
    run.secs["total"] = time.perf_counter() - t0
    log.info("demo stages: %s", ", ".join(f"{k} {v:.0f} s" for k, v in run.secs.items()))
    return DemoOutcome(
        data,
        [p for _, p in models],
        paths,
        cfg.recording,
        train_recording,
        cfg.tables,
        run.secs,
        results,
        preds,
    )
