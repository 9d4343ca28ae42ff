"""Model commands: train, predict, detect, and the demo."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from ..data.taxonomy import EVAL_SPLITS
from ..models.config import BACKBONES, WATCH_EVERY, WATCH_IMAGES, ModelKind, RoiSampling, TaskHead
from ..models.family import Family
from ..training.recipe import Recipe
from .app import main
from .options import (
    _TRAIN_OPTIONS,
    checkpoint_options,
    destination,
    device_option,
    open_tab_option,
    recorded,
    recording_options,
    rrd_options,
    splits_option,
)
from .terminal import (
    Bars,
    PathType,
    choice,
    handle_errors,
    option_rows,
    parse_categories,
    parse_splits,
)


@main.command("train")
@click.argument("root", type=PathType)
@click.option(
    "--model",
    "kind",
    type=click.Choice([*(k.value for k in ModelKind), Family.FCN.value]),
    default="madnet",
    show_default=True,
    help="fcn: the Sec. 3.1 ResNet-34 FCN semantic baseline (one category).",
)
@click.option(
    "--fcn-size", type=int, default=200, show_default=True, help="With --model fcn: the square input side."
)
@click.option("--category", help="With --model maskrcnn: objects, grasp_types or task_regions.")
@click.option("--backbone", type=choice(BACKBONES), default="resnet50", show_default=True,
              help="resnet50: the thesis's; the other two train in minutes on a CPU.")  # fmt: skip
@click.option("--task-head", type=choice(TaskHead), default="softmax", show_default=True,
              help="MAD-Net task-region classifier: multilabel lets one proposal carry carry and use.")  # fmt: skip
@click.option("--roi-sampling", type=click.Choice([r.value.replace("_", "-") for r in RoiSampling]),
              default="shared", show_default=True,
              help="MAD-Net: one ROI sample pooled once for all three heads, or torchvision's per head.")  # fmt: skip
@click.option("--flip", is_flag=True, help="Also flip images horizontally (p=0.5; not in the thesis).")
@option_rows(_TRAIN_OPTIONS)
@click.option("--weights", type=PathType, help="Local torchvision/COCO Mask R-CNN weights.")
@click.option(
    "--recipe",
    type=click.Choice([r.value for r in Recipe]),
    default="default",
    show_default=True,
    help="thesis: Sec. 3.4's settings (R50, 800-1344 px, per-head proposals, SGD 1e-3 / 0.9, "
    "no warm-up, clipping or weight decay, 10 epochs, batch 2); cpu: the demo's light MAD-Net, "
    "fast steps on a CPU, 10 minutes (--minutes N); options given still win.",
)
@click.option("--resume", is_flag=True, help="Continue from the checkpoint at -o (and its --rrd recording).")
@click.option("-o", "--output", type=PathType, required=True, help="Checkpoint to write.")
@rrd_options("Also record the run: losses, and the watched images' detections (the FCN: maps).")
@click.option("--watch-images", type=int, default=WATCH_IMAGES, show_default=True,
              help="With --rrd / --connect: Val-S1 images drawn as the model learns.")  # fmt: skip
@click.option("--watch-every", type=int, default=WATCH_EVERY, show_default=True,
              help="With --rrd / --connect: iterations between two drawings (and each epoch's end).")  # fmt: skip
@open_tab_option("Curves")
@handle_errors
def train_cmd(root: Path, output: Path, category: str | None, weights: Path | None, recipe: str,
              resume: bool, fcn_size: int, rrd: Path | None, connect: str | None, spawn: bool,
              watch_images: int, watch_every: int, rrd_tab: str | None, **settings: Any) -> None:  # fmt: skip
    """Train MAD-Net or a per-category Mask R-CNN (with --rrd / --connect: a live recording).

    \b
    Examples:
      momaviz train data -o madnet.pt --rrd recordings/train.rrd
      momaviz train data --recipe thesis --weights coco.pth -o thesis.pt
      momaviz train data --model maskrcnn --category grasp_types -o mrcnn-gt.pt
      torchrun --nproc_per_node 2 -m momaviz train data -o madnet.pt
    """
    from ..pipelines.train import TrainJob, run_train

    ctx = click.get_current_context()
    given = {k for k in ctx.params if ctx.get_parameter_source(k) is click.core.ParameterSource.COMMANDLINE}
    job = TrainJob.from_settings(
        root, output, settings, frozenset(given), category, recipe, fcn_size, weights=weights, resume=resume,
        rrd=destination(rrd, connect, spawn, needed=False), watch_images=watch_images,
        watch_every=watch_every, rrd_tab=rrd_tab,
    )  # fmt: skip
    with Bars() as bars:
        r = run_train(job, bars)
    if r.summary:
        click.echo(r.summary)
    if job.rrd is not None and job.rank0:
        click.echo(recorded(job.rrd))
    for note in r.notes:
        click.echo(note, err=True)


@main.command("predict")
@click.argument("root", type=PathType)
@checkpoint_options
@click.option("--category", "categories", multiple=True,
              help="Only these categories (a torchvision checkpoint's, where its class count is not enough).")  # fmt: skip
@splits_option()
@device_option()
@click.option("--batch-size", type=int, default=4, show_default=True)
@click.option("--score-threshold", type=float, default=0.5, show_default=True)
@click.option("--workers", type=int, default=1, show_default=True)
@click.option("-o", "--output", type=PathType, required=True, help="PRED_DIR to write.")
@handle_errors
def predict_cmd(
    root: Path,
    checkpoint: tuple[Path, ...],
    categories: tuple[str, ...],
    splits: tuple[str, ...],
    output: Path,
    min_size: int | None,
    max_size: int | None,
    device: str,
    batch_size: int,
    **kw: Any,
) -> None:
    """Predict with checkpoints; write COCO results.

    Layout: PRED_DIR/<split>/<category>.json.
    """
    from ..pipelines import ModelSource, run_predict

    source = ModelSource(
        checkpoint, parse_categories(categories, None), min_size, max_size, device, batch_size
    )
    with Bars() as bars:
        preds, paths = run_predict(root, source, parse_splits(splits, EVAL_SPLITS), output, stage=bars, **kw)
    n = sum(len(v) for v in preds.entries.values())
    click.echo(f"wrote {n} detections in {len(paths)} files under {output}")


@main.command()
@click.argument("sources", nargs=-1, required=True, type=PathType)
@checkpoint_options
@click.option(
    "--score", type=float, default=0.5, show_default=True, help="Keep detections at or above this score."
)
@click.option("--every", type=int, default=1, show_default=True, help="Video: every N-th frame.")
@device_option()
@recording_options
@handle_errors
def detect(sources: tuple[Path, ...], checkpoint: tuple[Path, ...], output: Path | None, connect: str | None,
           spawn: bool, **kw: Any) -> None:  # fmt: skip
    """Detect on your own images or videos and show each object's grasp menu.

    SOURCES are image files, videos or folders of them; no ground truth is needed. Open the
    recording with: rerun FILE.rrd.
    """
    from ..pipelines.detect import DetectJob, run_detect

    job = DetectJob(sources, checkpoint, destination(output, connect, spawn), **kw)
    with Bars() as bars:
        n = run_detect(job, bars)
    click.echo(f"logged {n} frames; {recorded(job.output)}")


@main.command()
@click.option("--minutes", type=float, default=7.5, show_default=True, help="MAD-Net training time.")
@click.option("--baselines", is_flag=True, help="Also train three Mask R-CNNs.")
@click.option("--out", type=PathType, default=Path("demo-out"), show_default=True, help="Data, checkpoints.")
@click.option("--seed", type=int, default=0, show_default=True)
@handle_errors
def demo(minutes: float, baselines: bool, out: Path, seed: int) -> None:
    """Run the whole pipeline on synthesized data.

    Synthesize, train, evaluate, record and tabulate; no data or network needed.
    """
    from ..pipelines.demo import DemoConfig, run_demo
    from ..report.text import demo_text

    with Bars(announce=True) as bars:
        r = run_demo(DemoConfig(out=out, minutes=minutes, baselines=baselines, seed=seed), bars)
    click.echo(demo_text(r))
