"""The whole pipeline on a fresh machine: synth -> train -> predict -> eval -> recording -> tables."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from .dataset import MANIFEST
from .destination import Destination
from .evaluate import EvalRequest, evaluate
from .io import write_bytes_atomic
from .models.config import ModelConfig
from .pipelines import ModelSource, predict, record_eval
from .pipelines.train import record_training
from .predictions import GroundTruthHeads
from .progress import Stage, silent
from .protocol import THESIS_SCORE, Order
from .report import build_tables
from .results import ResultsDoc, write_results_file
from .synth.generate import SynthConfig, synthesize, total_images
from .taxonomy import CATEGORIES, EVAL_SPLITS
from .train import TrainObserver, TrainOptions, train
from .training_meta import TrainingMeta

log = logging.getLogger(__name__)

# The light CPU configuration the demo trains (measured on a 2-core machine, see docs/demo.md).
DEMO_BACKBONE = "mobilenet_v3_large"
DEMO_MODEL = dict(backbone=DEMO_BACKBONE, min_size=180, max_size=320)
# AdamW with a cosine decay over the time budget. Measured on the mini set (object box AP50 on Val-S1,
# 600 iterations, about 7.5 min): lr 3e-3 0.471 vs 1e-3 0.385 (2e-3 0.440, 4e-3 0.455, 6e-3 0.337);
# SGD lr 0.02 at a constant rate gave 0.266 in 7.5 min (docs/demo.md).
DEMO_TRAIN = dict(
    batch_size=4, lr=3e-3, optimizer="adamw", schedule="cosine", weight_decay=0.05, epochs=1000, workers=1
)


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
    ``tables``), its wall seconds per stage (and ``"total"``), and each model's results document
    by checkpoint stem."""

    dataset: Path
    checkpoints: list[Path]
    result_files: list[Path]
    recording: Path
    train_recording: Path
    tables: Path
    seconds: dict[str, float]
    results: dict[str, ResultsDoc]


def run_demo(cfg: DemoConfig, stage: Stage = silent) -> DemoOutcome:
    """Run the pipeline: synth, train, predict and evaluate with 95% intervals, tables, recording."""

    def bar(name: str, total: int) -> Callable[[int], object]:
        return stage(name, total).update

    t0 = time.perf_counter()
    secs: dict[str, float] = {}
    data = cfg.out / "data"
    train_recording = cfg.recording.with_name(f"{cfg.recording.stem}-train.rrd")  # recordings/demo-train.rrd
    scfg = SynthConfig(scale=cfg.synth_scale, seed=cfg.seed)
    if not (data / MANIFEST).is_file():
        synthesize(data, scfg, overwrite=True, progress=bar("synth", total_images(scfg)))
    secs["synth"] = time.perf_counter() - t0

    def fit(
        name: str, mcfg: ModelConfig, minutes: float | None, iters: int | None, recorded: bool = False
    ) -> tuple[Path, TrainingMeta]:
        t = time.perf_counter()
        ck = cfg.out / f"{name}.pt"
        opts = TrainOptions(seed=cfg.seed, minutes=minutes, max_iters=iters, **cfg.train)
        advance = bar(f"train {name}", iters or 0)
        last = [0]

        def progress(it: int, total: int, losses: dict[str, float]) -> None:
            advance(it - last[0])
            last[0] = it

        def run(observer: TrainObserver | None = None) -> TrainingMeta:
            return train(data, mcfg, opts, ck, progress=progress, observer=observer)

        # MAD-Net's run is recorded as train --rrd records one: its curves and 4 watched Val-S1 images
        meta = record_training(Destination.of(train_recording), data, ck, mcfg, run) if recorded else run()
        secs[f"train {name}"] = time.perf_counter() - t
        return ck, meta

    models: list[tuple[str, Path]] = []
    ck, meta = fit(
        "madnet",
        ModelConfig(kind="madnet", **cfg.model),
        None if cfg.max_iters else cfg.minutes,
        cfg.max_iters,
        recorded=True,
    )
    models.append(("MAD-Net (demo)", ck))
    if cfg.baselines:
        for c in CATEGORIES:
            ckc, _ = fit(
                f"maskrcnn-{c.value}",
                ModelConfig(kind="maskrcnn", category=c, **cfg.model),
                None,
                meta.iterations,
            )
            models.append(("Mask R-CNN (demo)", ckc))
    results: dict[str, ResultsDoc] = {}
    paths: list[Path] = []
    first_preds = None
    heads = GroundTruthHeads(data)  # each split validated and loaded once, for every model
    datas = heads.splits_data(EVAL_SPLITS)
    for name, ckp in models:
        t = time.perf_counter()
        preds, block = predict(
            datas,
            ModelSource((ckp,)).load(),
            THESIS_SCORE,
            stage=lambda n, k, c=ckp: stage(f"{n} {c.stem}", k),
        )
        req = EvalRequest(data, name, EVAL_SPLITS, preds.categories(), model=block, bootstrap=1000)
        doc = evaluate(req, preds, heads=heads)  # with 95% intervals over images: the tables mark noise
        out = cfg.results_dir / f"{ckp.stem}.json"
        write_results_file(out, doc)
        paths.append(out)
        results[ckp.stem] = doc
        if first_preds is None:
            first_preds = (doc, preds)
        secs[f"evaluate {ckp.stem}"] = time.perf_counter() - t
    t = time.perf_counter()
    table_md = build_tables(paths, reference="thesis")
    write_bytes_atomic(cfg.tables, table_md.encode())
    doc, preds = first_preds  # type: ignore[misc]
    record_eval(  # opens on Val-S1's first image: how the model does, before its worst images
        datas, doc, preds, cfg.recording, cfg.rrd_limit, "\n" + table_md, stage, Order.ID,
        opens_on_first=True,
    )  # fmt: skip
    secs["tables and recording"] = time.perf_counter() - t
    secs["total"] = time.perf_counter() - t0
    log.info("demo stages: %s", ", ".join(f"{k} {v:.0f} s" for k, v in secs.items()))
    return DemoOutcome(
        data, [p for _, p in models], paths, cfg.recording, train_recording, cfg.tables, secs, results
    )
