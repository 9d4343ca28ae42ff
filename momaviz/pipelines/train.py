"""The ``train`` job: MAD-Net, a per-category Mask R-CNN or the ResNet-34 FCN, with the thesis's
recipe where asked (an option given on the command line still wins)."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

from ..data.taxonomy import parse_category
from ..errors import Interrupted, OutputError, UsageError
from ..io import atomic_path
from ..models.config import WATCH_EVERY, WATCH_IMAGES, FCNConfig, ModelConfig, default_norm
from ..models.family import Family, family_of
from ..progress import Stage, silent
from ..record.destination import Destination
from ..training.meta import EpochRecord, TrainingMeta
from ..training.recipe import RANDOM_INIT_NOTE, Recipe, TrainOptions, apply_recipe

MODEL_KEYS = ("kind", "backbone", "min_size", "max_size", "task_head", "roi_sampling")
"""The command line's settings that make the ``ModelConfig``; the rest make the ``TrainOptions``."""


@dataclass
class TrainJob:
    """A training run: the ``model`` to train (an instance model's ``ModelConfig``, or the FCN's
    ``FCNConfig``), its ``options`` (the FCN takes epochs, batch size, lr, seed, max_iters and the
    device of them), the ``recipe`` they were made with (``from_settings``), ``weights`` to start
    from, ``resume`` and the recording."""

    root: Path
    output: Path
    model: ModelConfig | FCNConfig
    options: TrainOptions
    recipe: Recipe
    weights: Path | None = None
    resume: bool = False
    rrd: Destination | None = None  # the training recording (a file, a viewer or both)
    watch_images: int = WATCH_IMAGES
    watch_every: int = WATCH_EVERY
    rrd_tab: str | None = None  # the recording's tab the viewer opens on

    def __post_init__(self) -> None:
        if self.rrd is not None:
            self.rrd = Destination.of(self.rrd)
            if self.watch_every < 1:
                raise UsageError(f"--watch-every must be at least 1, got {self.watch_every}")
            if self.watch_images < 1:
                raise UsageError(f"--watch-images must be at least 1, got {self.watch_images}")

    @classmethod
    def from_settings(
        cls,
        root: Path,
        output: Path,
        settings: dict[str, Any],
        given: frozenset[str] = frozenset(),
        category: str | None = None,
        recipe: str = "default",
        fcn_size: int = 200,
        **rest: Any,
    ) -> TrainJob:
        """The job of the command line's ``settings`` (the model keys, ``MODEL_KEYS``, with ``kind``
        ``madnet``, ``maskrcnn`` or ``fcn``, and the ``TrainOptions`` fields by name): ``recipe``
        applied to what is not in ``given`` (the names set on the command line), ``category`` for a
        Mask R-CNN or the FCN, ``fcn_size`` the FCN's square input side; ``rest``: the other fields."""
        kw = dict(settings)
        model = {k: kw.pop(k) for k in MODEL_KEYS}
        cat = parse_category(category) if category else None
        r = Recipe(recipe)
        if model["kind"] == Family.FCN:
            if cat is None:
                raise UsageError("--model fcn needs --category (objects, grasp_types or task_regions)")
            return cls(root, output, FCNConfig(cat, fcn_size), TrainOptions(**kw), r, **rest)
        model["roi_sampling"] = str(model["roi_sampling"]).replace("-", "_")
        model, kw = apply_recipe(r, model, kw, set(given))
        cfg = ModelConfig(category=cat, norm=default_norm(rest.get("weights") is not None), **model)
        return cls(root, output, cfg, TrainOptions(**kw), r, **rest)

    @property
    def rank0(self) -> bool:
        """Whether this process reports (under torchrun only rank 0 does)."""
        return os.environ.get("RANK", "0") == "0"


@dataclass
class TrainOutcome:
    meta: TrainingMeta
    output: Path
    summary: str  # what the command prints (empty off rank 0)
    notes: list[str] = field(default_factory=list)  # warnings for the terminal's stderr


def _progress(stage: Stage, name: str, report: bool) -> Callable[[int, int, dict[str, float]], None]:
    """A ``train`` progress callback: the iteration bar with the running loss."""
    bar = stage(name, 0) if report else None

    def progress(it: int, total: int, losses: dict[str, float]) -> None:
        if bar is not None:
            bar.total = total
            bar.update(it - getattr(bar, "n", it))
            bar.set_postfix_str(f"loss={losses['loss']:.3f}")

    return progress


Run = Callable[[Any], TrainingMeta]  # train with the given observer (None: unrecorded)
Start = Callable[[Any], Any]  # the run's observer on a recording stream


class Trainer(Protocol):
    """How one model family is trained, recorded while it trains and summed up: the same steps
    for every family (``run_train``, the demo)."""

    def run(self, job: TrainJob, progress: Callable[[int, int, dict[str, float]], None]) -> Run: ...

    def recording(
        self, root: Path, model: Any, watch_images: int, watch_every: int, lr: float
    ) -> tuple[Any, Start]:
        """The recording's blueprint and its observer's maker: the curves and ``watch_images``
        Val-S1 images drawn every ``watch_every`` iterations."""
        ...

    def outcome(self, job: TrainJob, meta: TrainingMeta) -> TrainOutcome: ...


class _InstanceTrainer:
    """MAD-Net and the per-category Mask R-CNN: the training loop of ``training.loop`` (DDP-aware),
    the watched images' detections matched to their ground truth."""

    def run(self, job: TrainJob, progress: Callable[[int, int, dict[str, float]], None]) -> Run:
        from ..training.loop import train

        cfg = job.model
        assert isinstance(cfg, ModelConfig)
        return lambda observer: train(job.root, cfg, job.options, job.output, resume=job.resume, weights=job.weights,
                                      progress=progress, recipe=job.recipe, observer=observer,
                                      val_s1=_loaded_val_s1(observer))  # fmt: skip

    def recording(
        self, root: Path, model: Any, watch_images: int, watch_every: int, lr: float
    ) -> tuple[Any, Start]:
        from ..record.train import TrainingRecording, training_blueprint
        from ..training.watch import watch_set

        ws = watch_set(root, watch_images, model.categories)
        bp = training_blueprint(model.categories, [(i.width, i.height) for i in ws.images])
        return bp, lambda rec: _Watcher(TrainingRecording(rec, ws), ws, model, watch_every)

    def outcome(self, job: TrainJob, meta: TrainingMeta) -> TrainOutcome:
        from ..report.text import training_text

        opts = job.options
        notes = (
            [f"warning: {RANDOM_INIT_NOTE}"] if job.recipe is Recipe.THESIS and job.weights is None else []
        )
        if job.recipe is Recipe.CPU:
            notes.append(f"note: --recipe cpu departs from the thesis's setting in {len(meta.departures)} ways, "
                         "each in the checkpoint's departures (docs/models.md, \"--recipe cpu\")")  # fmt: skip
        if opts.minutes and meta.stopped_by == "epochs":
            notes.append(f"note: --epochs {opts.epochs} ended the run before --minutes {opts.minutes:g}; "
                         "raise --epochs to train for the whole time budget")  # fmt: skip
        return TrainOutcome(meta, job.output, training_text(meta, job.output), notes)


class _FcnTrainer:
    """The ResNet-34 FCN: ``training.fcn_loop``, the watched images' maps scored against theirs."""

    def run(self, job: TrainJob, progress: Callable[[int, int, dict[str, float]], None]) -> Run:
        from ..training.fcn_loop import train_fcn

        cfg = job.model
        assert isinstance(cfg, FCNConfig)
        return lambda observer: train_fcn(job.root, cfg, job.output, job.options, job.weights, progress, observer,
                                          _loaded_val_s1(observer))  # fmt: skip

    def recording(
        self, root: Path, model: Any, watch_images: int, watch_every: int, lr: float
    ) -> tuple[Any, Start]:
        from ..record.train import FcnTrainingRecording, fcn_training_blueprint
        from ..training.watch import fcn_ground_truth, watch_set

        ws = watch_set(root, watch_images, (model.category,))
        gt = fcn_ground_truth(ws, model.category)
        bp = fcn_training_blueprint(model.category, [(i.width, i.height) for i in ws.images], lr)
        return bp, lambda rec: _FcnWatcher(
            FcnTrainingRecording(rec, ws, model.category, gt), ws, model, watch_every, gt
        )

    def outcome(self, job: TrainJob, meta: TrainingMeta) -> TrainOutcome:
        from ..report.text import fcn_training_text

        notes = [f"note: {d}" for d in meta.departures]
        return TrainOutcome(meta, job.output, fcn_training_text(meta, job.model, job.output), notes)


TRAINERS: dict[Family, Trainer] = {Family.INSTANCE: _InstanceTrainer(), Family.FCN: _FcnTrainer()}


def run_train(job: TrainJob, stage: Stage = silent) -> TrainOutcome:
    """Train and write the checkpoint ``job.output`` through its family's trainer; returns its
    metadata and the summary."""
    family = family_of(job.model)
    trainer = TRAINERS[family]
    run = trainer.run(
        job, _progress(stage, "train" if family is Family.INSTANCE else f"train {family}", job.rank0)
    )
    if job.rrd is None or not job.rank0:
        meta = run(None)
    else:
        meta = record_training(job.rrd, job.root, job.output, job.model, run, job.watch_images, job.watch_every,
                               job.resume, job.rrd_tab, job.options.lr)  # fmt: skip
    if not job.rank0:
        return TrainOutcome(meta, job.output, "")
    return trainer.outcome(job, meta)


def _loaded_val_s1(observer: Any) -> Any:
    """The Val-S1 a recorded run's watch set loaded (the training loop's validation loss takes it
    rather than reading the split again); ``None`` for an unrecorded run."""
    return observer.ws.data if isinstance(observer, _Watcher) else None


class _Watcher:  # (TrainObserver)
    """The ``TrainObserver`` of a recorded run: every step's losses, and the watched images every
    ``every`` iterations and at each epoch's end."""

    def __init__(self, recording: Any, ws: Any, cfg: Any, every: int) -> None:
        self.recording, self.ws, self.cfg, self.every = recording, ws, cfg, every
        self.last = -1  # the iteration last drawn (an epoch's end can fall on a --watch-every one)

    def _watch(self, iteration: int, epoch: int, model: Any) -> None:
        if iteration == self.last:
            return
        self.last = iteration
        import torch

        device = next(model.parameters()).device
        # the drawing runs in eval mode under no_grad and leaves torch's random state as it found it:
        # the same seed trains the same weights with and without the recording (tested)
        with torch.random.fork_rng(devices=[device] if device.type == "cuda" else []):
            self.draw(iteration, epoch, model, device)

    def draw(self, iteration: int, epoch: int, model: Any, device: Any) -> None:
        """The watched images at ``iteration``: the instance models' detections, matched."""
        from ..training.watch import watch_point

        self.recording.watch(watch_point(model, self.cfg, self.ws, iteration, device), epoch)

    def step(self, iteration: int, epoch: int, losses: dict[str, float], lr: float, model: Any) -> None:
        self.recording.step(iteration, epoch, losses, lr)
        if iteration % self.every == 0:
            self._watch(iteration, epoch, model)

    def epoch_end(self, entry: EpochRecord, model: Any) -> None:
        # a live run always counts its iterations; a record without them stays at the last drawn
        it = entry.iterations if entry.iterations is not None else max(self.last, 0)
        epoch = entry.epoch
        self.recording.epoch_end(it, epoch, entry.val_s1_loss)
        self._watch(it, epoch, model)


class _FcnWatcher(_Watcher):
    """The FCN's observer: its maps of the watched images, scored against their ground truth."""

    def __init__(self, recording: Any, ws: Any, cfg: Any, every: int, gt: Any) -> None:
        super().__init__(recording, ws, cfg, every)
        self.gt = gt

    def draw(self, iteration: int, epoch: int, model: Any, device: Any) -> None:
        from ..training.watch import fcn_watch_point

        self.recording.watch_maps(
            fcn_watch_point(model, self.cfg, self.ws, self.gt, iteration, str(device)), epoch
        )


def record_training(
    dest: Destination,
    root: Path,
    output: Path,
    model: ModelConfig | FCNConfig,
    run: Run,
    watch_images: int = WATCH_IMAGES,
    watch_every: int = WATCH_EVERY,
    resume: bool = False,
    tab: str | None = None,
    lr: float = 0.0,
) -> TrainingMeta:
    """A training (``run(observer)``, ``model`` its configuration) recorded into ``dest`` by its
    family's trainer: the curves, and ``watch_images`` Val-S1 images of ``root`` drawn every
    ``watch_every`` iterations (``train --rrd``, and the demo's training recording; ``lr``: the
    FCN's constant learning rate, drawn as a note). With ``resume`` into an existing file the new
    part is recorded beside it and merged into it: the timeline goes on from the iteration the run
    stopped at. A file is compacted at the end (``compact_recording``). Ctrl+C keeps what was
    recorded."""
    from ..record.save import new_recording, save

    bp, start = TRAINERS[family_of(model)].recording(Path(root), model, watch_images, watch_every, lr)
    rec = new_recording("training", f"{Path(root).resolve()}|{Path(output).resolve()}")
    merge_into = dest.path if resume and dest.path is not None and dest.path.is_file() else None
    if merge_into is not None:
        dest = Destination(merge_into.with_name(merge_into.name + ".part"), dest.connect, dest.spawn)
    meta = TrainingMeta()
    stopped: BaseException | None = None

    def fill(rec: Any, _frames: Any) -> None:
        nonlocal meta, stopped
        try:
            meta = run(start(rec))
        except (Interrupted, OutputError, UsageError) as e:  # the recording keeps what it has
            stopped = e

    save(dest, rec, bp, fill, tab)
    if merge_into is not None and dest.path is not None:
        compact_recording(merge_into, dest.path)
    elif dest.path is not None:
        compact_recording(dest.path)
    if stopped is not None:
        raise stopped
    return meta


def compact_recording(into: Path, part: Path | None = None) -> None:
    """``into`` (+ ``part``, a resumed run's, then removed) rewritten with its chunks merged
    (``rerun rrd optimize``; written beside and renamed). A run logs its rows as they come, a watch
    point's each in its own chunk for a viewer watching live: 780 chunks for the demo's run, which
    the web viewer took 63 s to draw the curves of, 21 s once merged into 249 (docs/recordings.md)."""
    exe = Path(sys.executable).with_name("rerun")
    srcs = [str(into)] + ([str(part)] if part is not None else [])
    with atomic_path(into, "the recording") as tmp:
        r = subprocess.run([str(exe), "rrd", "optimize", *srcs, "-o", str(tmp)],
                           capture_output=True, text=True, timeout=600)  # fmt: skip
        if r.returncode != 0:
            what = "add the resumed run's recording" if part is not None else "merge the recording's chunks"
            raise OutputError(f"{into}: cannot {what} ({r.stderr.strip()[-200:]})")
    if part is not None:
        part.unlink()
