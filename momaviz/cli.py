"""The ``momaviz`` command line: parse, call one library function, print, map errors to exit codes."""

from __future__ import annotations

import logging
import os
import sys
import time
from pathlib import Path
from typing import Any

import click

from . import __version__
from .detections import MatchBy
from .models.config import BACKBONES, ModelKind, RoiSampling, TaskHead
from .protocol import Engine, Order, Protocol
from .taxonomy import CATEGORIES, EVAL_SPLITS, SPLITS, parse_category, parse_split
from .terminal import (
    Bars,
    PathType,
    choice,
    handle_errors,
    option_rows,
    parse_categories,
    parse_splits,
)


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="momaviz")
@click.option("-v", "--verbose", is_flag=True, help="Log progress details to stderr.")
def main(verbose: bool) -> None:
    """Make, check, evaluate and show multi-grasp affordance detection (MOMA / MAD-Net)."""
    # rerun's Rust side logs its own failures (a file writer stopped on a full disk) on stderr; the
    # command says what went wrong in one line. RUST_LOG=warn (or any level) shows them again.
    os.environ.setdefault("RUST_LOG", "off")
    logging.basicConfig(
        level=logging.INFO if verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s"
    )


def splits_option(
    help: str = "Splits (repeat or comma-separate; default: Val-S1 Val-S2 Test-S Test-I).",
) -> Any:
    return click.option("--split", "--splits", "splits", multiple=True, help=help)


def rrd_limit_option() -> Any:
    return click.option(
        "--rrd-limit", type=int, default=20, show_default=True, help="Images per split shown."
    )


def checkpoint_options(f: Any) -> Any:
    """--checkpoint (repeatable: one per category) and the input sizes that replace a checkpoint's."""
    f = click.option("--max-size", type=int, help="Input max size (a torchvision checkpoint: 1344).")(f)
    f = click.option("--min-size", type=int, help="Input min size (a torchvision checkpoint: 800).")(f)
    return click.option("--checkpoint", type=PathType, multiple=True,
                        help="momaviz or torchvision Mask R-CNN checkpoint; repeat for one per category.")(f)  # fmt: skip


def match_by_options(f: Any) -> Any:
    """--match-by and --category-ids: how a foreign results file's entries find images and classes."""
    f = click.option("--category-ids", type=click.Choice(["0", "1"]), default="1", show_default=True,
                     help="The file's first class id: 0 for YOLOv5's 0-based files.")(f)  # fmt: skip
    return click.option("--match-by", type=choice(MatchBy), default="auto", show_default=True,
                        help="How entries find their image (see the README).")(f)  # fmt: skip


def class_names_option(multiple: bool = False) -> Any:
    """--class-names: a model's own class list, its result ids mapped to MOMA classes by name."""
    more = " Once for every model, or once per --predictions." if multiple else ""
    return click.option("--class-names", "class_names", type=PathType, multiple=multiple,
                        help="The model's class list (data.yaml, a COCO JSON's categories, or classes.txt): "
                        "its ids map to classes by name; other classes are dropped and counted." + more)  # fmt: skip


@main.command()
@click.argument("root", type=PathType)
@splits_option("Split to check (repeat or comma-separate; default: all present).")
@click.option("--json", "json_out", type=PathType, help="Also write the findings as JSON here.")
@click.option("--no-images", is_flag=True, help="Skip opening image files (sizes, existence).")
@handle_errors
def check(root: Path, splits: tuple[str, ...], json_out: Path | None, no_images: bool) -> None:
    """Validate a MOMA dataset and report problems.

    Exit 0 when clean (warnings may be printed), 1 when errors were found, 2 for usage errors.
    """
    from .check import check_dataset
    from .io import write_json_atomic
    from .report import check_text

    report = check_dataset(root, list(parse_splits(splits, ()) or ()) or None, check_images=not no_images)
    click.echo(check_text(report))
    if json_out:
        write_json_atomic(json_out, report.to_json(), indent=1)
        click.echo(f"findings written to {json_out}")
    sys.exit(0 if report.clean else 1)


@main.command()
@click.argument("out", type=PathType)
@click.option("--preset", type=click.Choice(["mini", "full"]), default="mini", show_default=True,
              help="mini: small, reduced resolution (tests, demo); full: the thesis's 20K images.")  # fmt: skip
@click.option("--scale", type=float, default=1.0, show_default=True, help="Multiply image counts.")
@click.option("--split", "splits", multiple=True, help="Only these splits (default: all five).")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--workers", type=int, default=1, show_default=True, help="Parallel processes (same bytes).")
@click.option("--min-visible", type=float, default=0.25, show_default=True,
              help="Drop annotations keeping less than this share of their area visible.")  # fmt: skip
@click.option("--jpeg-quality", type=int, default=90, show_default=True)
@click.option(
    "--resolution", type=float, help="Resolution factor of images and objects (1.0 = thesis sizes)."
)
@click.option("--object-resolution", type=float,
              help="Resolution factor of the objects alone (mini: 0.5 on 0.25 canvases).")  # fmt: skip
@click.option("--foregrounds", type=PathType, help="Folder of RGBA PNG + LabelMe foregrounds.")
@click.option("--backgrounds", type=PathType, help="Folder of background images.")
@click.option("--overwrite", is_flag=True, help="Replace OUT if it exists.")
@handle_errors
def synth(out: Path, splits: tuple[str, ...], overwrite: bool, **kw: Any) -> None:
    """Generate a MOMA-format synthetic dataset.

    Five splits (Table 3.4), three annotation categories, COCO + YOLO + manifest.
    """
    from .synth.generate import Preset, SynthConfig, synthesize, total_images

    kw.update(preset=Preset(kw["preset"]), splits=parse_splits(splits, SPLITS))
    for k in ("foregrounds", "backgrounds"):
        kw[k] = str(kw[k]) if kw[k] else None
    cfg = SynthConfig(**kw)
    t0 = time.perf_counter()
    with Bars() as bars:
        manifest = synthesize(out, cfg, overwrite=overwrite, progress=bars("synth", total_images(cfg)).update)
    dt = time.perf_counter() - t0
    n = sum(v["images"] for v in manifest["splits"].values())
    click.echo(
        f"wrote {n} images in {len(manifest['splits'])} splits to {out} ({dt:.1f} s, {n / max(dt, 1e-9):.1f} img/s)"
    )
    for s, c in manifest["splits"].items():
        counts = "  ".join(f"{cat.value} {sum(c[cat.value].values())}" for cat in CATEGORIES)
        click.echo(f"  {parse_split(s).display:<7} {c['images']:>6} images  {counts}")


@main.command()
@click.argument("out", type=PathType)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--resolution", type=float, default=1.0, show_default=True)
@handle_errors
def foregrounds(out: Path, seed: int, resolution: float) -> None:
    """Export the built-in objects as LabelMe files.

    RGBA PNG + three LabelMe files per image and a manifest: the --foregrounds layout.
    """
    from .synth.sources import export_builtin

    n = export_builtin(out, seed, resolution)
    click.echo(f"wrote {n} foreground images and manifest.json to {out}")


@main.command("eval")
@click.argument("root", type=PathType)
@click.option("--predictions", type=PathType, help="PRED_DIR/<split>/<category>.json (COCO results).")
@checkpoint_options
@click.option("--name", help="Model name in the results file and tables (default: folder / checkpoint name).")
@splits_option()
@click.option("--category", "categories", multiple=True, help="Categories (default: all three).")
@click.option("--protocol", type=choice(Protocol), default="thesis", show_default=True)
@click.option("--engine", type=choice(Engine), default="hotcoco", show_default=True)
@match_by_options
@class_names_option()
@click.option(
    "--bootstrap",
    type=int,
    default=0,
    show_default=True,
    help="Resample the images N times for 95% intervals of each AP (1000 is usual).",
)
@click.option("--seed", type=int, default=0, show_default=True, help="The bootstrap's seed.")
@click.option(
    "--semantic",
    is_flag=True,
    help="Also per-image mIoU (Eq. 3.5) of the masks as per-class maps, with and without background.",
)
@click.option("-o", "--output", type=PathType, help="Results file (default: results/NAME.json).")
@click.option("--rrd", type=PathType, help="Also write an evaluation recording (.rrd).")
@rrd_limit_option()
@click.option(
    "--rrd-order",
    type=choice((Order.ID, Order.WORST)),  # disagree: momaviz compare (two or more models)
    default="id",
    show_default=True,
    help="worst: the images with the most FP + FN (box IoU 0.5, operating point) first; id: file order.",
)
@click.option(
    "--rrd-worst-by",
    "rrd_worst_by",
    multiple=True,
    help="Count the errors of these categories only (default: all three summed).",
)
@click.option("--rrd-errors-only", is_flag=True, help="Record only images with at least one such error.")
@click.option(
    "--open-tab",
    "rrd_tab",
    help="The recording's tab the viewer opens on (default: the first; OUTER/INNER: a tab in a tab).",
)
@click.option("--device", default="cpu", show_default=True, help="With --checkpoint: cpu or cuda.")
@click.option(
    "--batch-size", type=int, default=4, show_default=True, help="With --checkpoint: images/forward."
)
@handle_errors
def eval_cmd(
    root: Path, splits: tuple[str, ...], categories: tuple[str, ...], rrd_worst_by: tuple[str, ...], **kw: Any
) -> None:
    """Score predictions with the thesis protocol.

    From COCO results files (--predictions) or a checkpoint (--checkpoint); writes a results file.
    """
    from .pipelines import EvalJob, run_eval
    from .report import results_text

    job = EvalJob(
        root,
        splits=parse_splits(splits, EVAL_SPLITS),
        categories=parse_categories(categories, None),
        rrd_worst_by=parse_categories(rrd_worst_by, CATEGORIES),
        **kw,
    )
    with Bars() as bars:
        r = run_eval(job, bars)
    click.echo(results_text(r.doc))
    click.echo(f"\nresults written to {r.output}")
    if r.predictions_dir is not None:
        click.echo(f"predictions kept in {r.predictions_dir}  (for analyze --predictions)")
    if r.recording is not None:
        click.echo(f"recording written to {r.recording}  (open it with: rerun {r.recording})")


@main.command()
@click.argument("root", type=PathType)
@click.option(
    "--predictions",
    multiple=True,
    type=PathType,
    required=True,
    help="A model's PRED_DIR/<split>/<category>.json; repeat for each model (two or more).",
)
@click.option("--name", "names", multiple=True, help="Each model's name, in --predictions order.")
@splits_option()
@click.option("--protocol", type=choice(Protocol), default="thesis", show_default=True)
@click.option("--engine", type=choice(Engine), default="hotcoco", show_default=True)
@match_by_options
@class_names_option(multiple=True)
@click.option("--limit", type=int, default=20, show_default=True, help="Images per split shown.")
@click.option(
    "--order",
    type=choice(Order),
    default="disagree",
    show_default=True,
    help="disagree: images where one model finds an instance another misses first; "
    "worst: most FP + FN over all models first; id: file order.",
)
@click.option(
    "--order-by", "order_by", multiple=True, help="Count these categories only (default: all three)."
)
@click.option(
    "--only-differences",
    "errors_only",
    is_flag=True,
    help="Record only images with a disagreement (or, with --order worst, an error).",
)
@click.option(
    "--open-tab", "tab", help="The tab the viewer opens on (default: the first; OUTER/INNER: a tab in a tab)."
)
@click.option("-o", "--output", type=PathType, required=True, help="Recording (.rrd) to write.")
@handle_errors
def compare(root: Path, splits: tuple[str, ...], order_by: tuple[str, ...], **kw: Any) -> None:
    """Show two or more models side by side on the same images.

    Ground truth and each model's detections per category, PR curves of every model per class on
    one plot, and the tables with every model's row. Open it with: rerun FILE.rrd.
    """
    from .pipelines import CompareJob, run_compare
    from .report import results_text

    job = CompareJob(
        root, splits=parse_splits(splits, EVAL_SPLITS), order_by=parse_categories(order_by, CATEGORIES), **kw
    )
    with Bars() as bars:
        r = run_compare(job, bars)
    for doc in r.docs:
        click.echo(results_text(doc))
    click.echo(f"\nlogged {r.images} images to {r.recording}  (open it with: rerun {r.recording})")


@main.command()
@click.argument("files", nargs=-1, required=True, type=PathType)
@click.option("-o", "--output", type=PathType, required=True, help="Recording (.rrd) to write.")
@handle_errors
def curves(files: tuple[Path, ...], output: Path) -> None:
    """Loss curves (train and Val-S1 per epoch) of checkpoints or results files.

    One line per training run, as in Figs. 4.1-4.3. Open it with: rerun FILE.rrd.
    """
    from .curves import curves_from_file
    from .record import record_curves

    runs = [c for f in files for c in curves_from_file(f)]
    record_curves(output, runs)
    for c in runs:
        last_val = next((v for v in reversed(c.val) if v is not None), None)
        click.echo(f"{c.name}: {len(c.epochs)} epochs, train loss {c.train[0]:.3f} -> {c.train[-1]:.3f}"
                   + (f", Val-S1 {last_val:.3f}" if last_val is not None else ""))  # fmt: skip
    click.echo(f"recording written to {output}  (open it with: rerun {output})")


@main.command()
@click.argument("sources", nargs=-1, required=True, type=PathType)
@checkpoint_options
@click.option(
    "--score", type=float, default=0.5, show_default=True, help="Keep detections at or above this score."
)
@click.option("--every", type=int, default=1, show_default=True, help="Video: every N-th frame.")
@click.option("--device", default="cpu", show_default=True, help="cpu or cuda.")
@click.option("-o", "--output", type=PathType, required=True, help="Recording (.rrd) to write.")
@handle_errors
def detect(sources: tuple[Path, ...], checkpoint: tuple[Path, ...], output: Path, **kw: Any) -> None:
    """Detect on your own images or videos and show each object's grasp menu.

    SOURCES are image files, videos or folders of them; no ground truth is needed. Open the
    recording with: rerun FILE.rrd.
    """
    from .detect import detect as run_detect
    from .record import record_detections

    if not checkpoint:
        raise click.UsageError("give --checkpoint (a MAD-Net, or one per category)")
    frames = run_detect(
        sources, checkpoint, kw["score"], kw["device"], kw["every"], kw["min_size"], kw["max_size"]
    )
    key = "|".join(str(Path(s).resolve()) for s in sources) + "|" + "|".join(map(str, checkpoint))
    with Bars() as bars:
        bar = bars("detect", 0)
        n = record_detections(output, frames, key, bar.update)
    click.echo(f"logged {n} frames to {output}  (open it with: rerun {output})")


@main.command()
@click.argument("results", nargs=-1, type=PathType)
@click.option("--reference", type=click.Choice(["thesis"]), help="Add the thesis's rows.")
@click.option("--format", "fmt", type=click.Choice(["md", "csv", "json"]), default="md", show_default=True)
@click.option("-o", "--output", type=PathType, help="Write here (default: print).")
@click.option(
    "--slices", is_flag=True, help="AP by slice from analysis files (momaviz analyze -o), a row per model."
)
@handle_errors
def tables(
    results: tuple[Path, ...], reference: str | None, fmt: str, output: Path | None, slices: bool
) -> None:
    """Build the thesis's Tables 4.1-4.9 from results files (with --slices: AP by slice from analysis files)."""
    from .io import write_bytes_atomic
    from .report import build_tables

    if slices:
        from .report.text import slices_tables

        if reference is not None or fmt != "md":
            raise click.UsageError(
                "--slices writes markdown tables of analysis files: no --reference or --format"
            )
        text = slices_tables(list(results)) + "\n"
    else:
        text = build_tables(list(results), reference, fmt)
    if output:
        write_bytes_atomic(output, text.encode())
        click.echo(f"tables written to {output}")
    else:
        click.echo(text, nl=False)


@main.command()
@click.argument("root", type=PathType)
@click.option("--split", "splits", multiple=True, help="Splits to show (default: all present).")
@click.option("--limit", type=int, help="At most this many images per split.")
@click.option("--check", "with_check", is_flag=True, help="Also log the findings of momaviz check.")
@click.option(
    "--open-tab", "tab", help="The tab the viewer opens on (default: the first; OUTER/INNER: a tab in a tab)."
)
@click.option("-o", "--output", type=PathType, required=True, help="Recording (.rrd) to write.")
@handle_errors
def view(
    root: Path, splits: tuple[str, ...], limit: int | None, with_check: bool, tab: str | None, output: Path
) -> None:
    """Write a spot-check recording of a dataset.

    Open it with: rerun FILE.rrd. With --check, exit 1 when check finds errors (the recording is
    written all the same).
    """
    from .pipelines import run_view

    t0 = time.perf_counter()
    with Bars() as bars:
        r = run_view(root, parse_splits(splits, None), output, limit, with_check, bars, tab)
    found = f", {r.errors} error(s) and {r.warnings} warning(s) found" if r.errors is not None else ""
    click.echo(f"logged {r.images} images to {output} in {time.perf_counter() - t0:.1f} s{found}")
    click.echo(f"open it with: rerun {output}")
    if r.errors:
        sys.exit(1)  # as check: problems found


_MODEL_KEYS = ("kind", "backbone", "min_size", "max_size", "task_head", "roi_sampling")


# (flag, type or choices, default, help): the training options, one row each
_TRAIN_OPTIONS: list[tuple[str, Any, Any, str | None]] = [
    ("--epochs", int, 10, None),
    ("--batch-size", int, 2, None),
    ("--lr", float, 1e-3, None),
    ("--momentum", float, 0.9, None),
    ("--weight-decay", float, 1e-4, None),
    (
        "--optimizer",
        ("sgd", "adamw"),
        "sgd",
        "sgd: the thesis's (with --momentum); adamw trains faster from scratch.",
    ),
    (
        "--schedule",
        ("constant", "cosine"),
        "constant",
        "After warm-up: constant (the thesis's) or cosine decay.",
    ),
    (
        "--zoom",
        float,
        0.0,
        "Random crops of side 1-ZOOM..1 of the image, enlarged by the resize (not in the thesis).",
    ),
    (
        "--color",
        float,
        0.0,
        "Scale brightness, contrast, saturation by 1 +- COLOR at random (not in the thesis).",
    ),
    ("--min-size", int, 800, None),
    ("--max-size", int, 1344, None),
    ("--device", str, "cpu", None),
    ("--seed", int, 0, None),
    ("--max-iters", int, None, "Stop after this many iterations."),
    ("--minutes", float, None, "Stop after this much training time."),
    ("--workers", int, 1, "Data-loading worker processes."),
]


@main.command("train")
@click.argument("root", type=PathType)
@click.option(
    "--model",
    "kind",
    type=click.Choice([*(k.value for k in ModelKind), "fcn"]),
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
    type=click.Choice(["default", "thesis"]),
    default="default",
    show_default=True,
    help="thesis: Sec. 3.4's settings (R50, 800-1344 px, per-head proposals, SGD 1e-3 / 0.9, "
    "no warm-up, clipping or weight decay, 10 epochs, batch 2); options given still win.",
)
@click.option("--resume", is_flag=True, help="Continue from the checkpoint at -o.")
@click.option("-o", "--output", type=PathType, required=True, help="Checkpoint to write.")
@handle_errors
def train_cmd(
    root: Path, category: str | None, weights: Path | None, recipe: str, resume: bool, output: Path, **kw: Any
) -> None:
    """Train MAD-Net or a per-category Mask R-CNN."""
    from .models.config import ModelConfig, default_norm
    from .train import RANDOM_INIT_NOTE, Recipe, TrainOptions, apply_recipe, train

    ctx = click.get_current_context()
    given = {k for k in ctx.params if ctx.get_parameter_source(k) is click.core.ParameterSource.COMMANDLINE}
    fcn_size = kw.pop("fcn_size")
    if kw["kind"] == "fcn":
        return _train_fcn(root, category, weights, output, fcn_size, kw)
    model = {k: kw.pop(k) for k in _MODEL_KEYS}
    model["roi_sampling"] = model["roi_sampling"].replace("-", "_")
    model, kw = apply_recipe(Recipe(recipe), model, kw, given)
    if recipe == "thesis" and weights is None and os.environ.get("RANK", "0") == "0":
        click.echo(f"warning: {RANDOM_INIT_NOTE}", err=True)
    cat = parse_category(category) if category else None
    cfg = ModelConfig(category=cat, norm=default_norm(weights is not None), **model)
    rank0 = os.environ.get("RANK", "0") == "0"
    with Bars() as bars:
        bar = bars("train", 0) if rank0 else None

        def progress(it: int, total: int, losses: dict[str, float]) -> None:
            if bar is not None:
                bar.total = total
                bar.update(it - bar.n)
                bar.set_postfix(loss=f"{losses['loss']:.3f}")

        meta = train(
            root, cfg, TrainOptions(**kw), output, resume=resume, weights=weights, progress=progress,
            recipe=Recipe(recipe),
        )  # fmt: skip
    if rank0:
        from .report.text import training_text

        click.echo(training_text(meta, output))
        if kw["minutes"] and meta["stopped_by"] == "epochs":
            click.echo(f"note: --epochs {kw['epochs']} ended the run before --minutes {kw['minutes']:g}; "
                       "raise --epochs to train for the whole time budget", err=True)  # fmt: skip


def _train_fcn(
    root: Path, category: str | None, weights: Path | None, output: Path, size: int, kw: dict
) -> None:
    from .models.fcn import FCNConfig
    from .train_fcn import train_fcn

    if category is None:
        from .errors import UsageError

        raise UsageError("--model fcn needs --category (objects, grasp_types or task_regions)")
    cfg = FCNConfig(parse_category(category), size)
    with Bars() as bars:
        bar = bars("train fcn", 0)

        def progress(it: int, total: int, losses: dict[str, float]) -> None:
            bar.total = total
            bar.update(it - bar.n)
            bar.set_postfix(loss=f"{losses['loss']:.3f}")

        meta = train_fcn(root, cfg, output, kw["epochs"], kw["batch_size"], kw["lr"], kw["seed"], kw["max_iters"],
                         weights, kw["device"], progress)  # fmt: skip
    last = meta["loss_history"][-1] if meta["loss_history"] else {}
    click.echo(f"trained a ResNet-34 FCN ({cfg.category.value}, {cfg.size}x{cfg.size}): {meta['iterations']} "
               f"iterations, {meta['epochs']} epochs, train loss {last.get('train_loss', float('nan')):.4f}")  # fmt: skip
    for d in meta["departures"]:
        click.echo(f"note: {d}", err=True)
    click.echo(f"checkpoint written to {output}")


@main.command("predict")
@click.argument("root", type=PathType)
@checkpoint_options
@click.option("--category", "categories", multiple=True,
              help="Only these categories (a torchvision checkpoint's, where its class count is not enough).")  # fmt: skip
@splits_option()
@click.option("--device", default="cpu", show_default=True)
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
    from .pipelines import ModelSource, run_predict

    source = ModelSource(
        checkpoint, parse_categories(categories, None), min_size, max_size, device, batch_size
    )
    with Bars() as bars:
        preds, paths = run_predict(root, source, parse_splits(splits, EVAL_SPLITS), output, stage=bars, **kw)
    n = sum(len(v) for v in preds.entries.values())
    click.echo(f"wrote {n} detections in {len(paths)} files under {output}")


@main.command("analyze")
@click.argument("root", type=PathType)
@click.option("--predictions", type=PathType, help="PRED_DIR/<split>/<category>.json.")
@checkpoint_options
@click.option("--name", help="Model name in the report.")
@splits_option()
@click.option("--max-grasps", type=int, default=8, show_default=True, help="Grasps a hand holds.")
@match_by_options
@class_names_option()
@click.option("--device", default="cpu", show_default=True)
@click.option("-o", "--output", type=PathType, required=True, help="Analysis JSON (a .md goes beside).")
@click.option("--rrd", type=PathType, help="Also write a recording: grasp menus, report.")
@rrd_limit_option()
@click.option("--open-tab", "rrd_tab", help="The recording's tab the viewer opens on (default: the first).")
@handle_errors
def analyze_cmd(root: Path, splits: tuple[str, ...], **kw: Any) -> None:
    """Why a model fails, and its grasp menu.

    Error breakdown (TIDE), twin instances, confusion matrices and the grasp menu.
    """
    from .pipelines import AnalysisJob, run_analysis

    job = AnalysisJob(root, splits=parse_splits(splits, EVAL_SPLITS), **kw)  # type: ignore[arg-type]
    with Bars() as bars:
        r = run_analysis(job, bars)
    click.echo(r.markdown)
    click.echo(f"analysis written to {job.output} and {job.output.with_suffix('.md')}")
    if job.rrd is not None:
        click.echo(f"recording written to {job.rrd}  (open it with: rerun {job.rrd})")


def _link_option(f: Any) -> Any:
    return click.option("--link", type=click.Choice(["auto", "hardlink", "symlink", "copy"]), default="auto",
                        show_default=True, help="How images are placed: auto tries a hard link, a symlink, a copy.")(f)  # fmt: skip


@main.group()
def export() -> None:
    """Write a dataset in another tool's layout."""


@export.command("yolo")
@click.argument("root", type=PathType)
@click.argument("out", type=PathType)
@click.option("--category", required=True, help="objects, grasp_types or task_regions.")
@click.option("--split", "splits", multiple=True, help="Splits (default: all present).")
@_link_option
@click.option("--overwrite", is_flag=True, help="Replace OUT if it exists.")
@handle_errors
def export_yolo_cmd(
    root: Path, out: Path, category: str, splits: tuple[str, ...], link: str, overwrite: bool
) -> None:
    """A YOLO-seg dataset (images/, labels/, data.yaml) for Ultralytics and YOLOv5.

    Train with: yolo segment train data=OUT/data.yaml; validate a split with data=OUT/<split>.yaml.
    """
    from .export import export_yolo

    sp = parse_splits(splits, None)
    with Bars() as bars:
        r = export_yolo(root, out, parse_category(category), sp, link, overwrite, bars("export", 0).update)  # type: ignore[arg-type]
    for s, n in r.images.items():
        click.echo(f"  {s.display:<7} {n:>6} images  {r.instances[s]:>7} instances")
    how = ", ".join(f"{n} {k}" for k, n in r.links.items())
    click.echo(f"wrote a YOLO dataset of {r.category.value} to {out} (images: {how})")
    click.echo(f"train: yolo segment train data={out / 'data.yaml'}")


@main.group("import")
def import_group() -> None:
    """Bring a dataset from elsewhere into the MOMA layout."""


def _import_options(f: Any) -> Any:
    """The options every importer takes: class names, what to leave out, how images are placed."""
    f = click.option("--overwrite", is_flag=True, help="Replace OUT if it exists.")(f)
    f = _link_option(f)
    f = click.option("--drop-empty-images", is_flag=True,
                     help="Leave out images without annotations (default: kept, scored as COCO scores them).")(f)  # fmt: skip
    f = click.option("--other-classes", type=click.Choice(["refuse", "drop"]), default="refuse", show_default=True,
                     help="A class that is not MOMA's: refuse the file, or drop its annotations (counted).")(f)  # fmt: skip
    return click.option("--class-map", type=PathType,
                        help='JSON {"their name": "our name"}; null leaves that class out.')(f)  # fmt: skip


def _opts(
    class_map: Path | None, other_classes: str, drop_empty_images: bool, link: str, overwrite: bool
) -> Any:
    from .export import LinkMode
    from .importer import ImportOptions, OtherClasses, read_class_map

    return ImportOptions(read_class_map(class_map), OtherClasses(other_classes), drop_empty_images,
                         LinkMode(link), overwrite)  # fmt: skip


@import_group.command("coco")
@click.argument("out", type=PathType)
@click.option("--split", "splits", nargs=3, multiple=True, required=True, metavar="SPLIT FILES DIR",
              help="A split, its COCO file(s) (comma-separated: one per category, or one with all), its images.")  # fmt: skip
@_import_options
@handle_errors
def import_coco_cmd(out: Path, splits: tuple, **kw: Any) -> None:
    """COCO instances files and image folders -> OUT (checked before it is written).

    Example, a labelme2coco.py output with VOC's 21 classes, keeping bottle:
    momaviz import coco mine --split test-i voc/annotations.json voc --other-classes drop
    """
    from .importer import SplitSource, import_coco

    sources = [
        SplitSource(parse_split(s), [Path(p) for p in files.split(",")], Path(d)) for s, files, d in splits
    ]
    with Bars() as bars:
        r = import_coco(out, sources, _opts(**kw), bars("import", 0).update)
    _import_summary(r)


@import_group.command("yolo")
@click.argument("out", type=PathType)
@click.option("--data", "data_yaml", type=PathType, required=True, help="The dataset's data.yaml.")
@click.option("--category", required=True, help="What its classes are: objects, grasp_types or task_regions.")
@click.option("--split-map", multiple=True, metavar="KEY=SPLIT",
              help="yaml folder -> split (default: train=train-s val=val-s1 test=test-s, where present).")  # fmt: skip
@_import_options
@handle_errors
def import_yolo_cmd(out: Path, data_yaml: Path, category: str, split_map: tuple[str, ...], **kw: Any) -> None:
    """A YOLO segment dataset (data.yaml + TXT labels) -> OUT (checked before it is written)."""
    from .importer import import_yolo, parse_split_map

    sm = parse_split_map(split_map, None) if split_map else None  # type: ignore[arg-type]
    with Bars() as bars:
        r = import_yolo(out, data_yaml, parse_category(category), sm, _opts(**kw), bars("import", 0).update)
    _import_summary(r)


@import_group.command("labelme")
@click.argument("out", type=PathType)
@click.argument("folder", type=PathType)
@click.option(
    "--split", "split", required=True, help="The split the photos are (test-i: real, unseen objects)."
)
@click.option("--category", help="Only this category's classes (default: each label's class decides).")
@_import_options
@handle_errors
def import_labelme_cmd(out: Path, folder: Path, split: str, category: str | None, **kw: Any) -> None:
    """A folder of LabelMe JSON files (your own photos, annotated) -> OUT with one split.

    Polygons and rectangles become instances (pieces with one group_id and label: one instance);
    points, lines and circles are skipped and counted. Example:
    momaviz import labelme mine my-photos/ --split test-i --other-classes drop
    """
    from .importer import import_labelme

    cat = parse_category(category) if category else None
    with Bars() as bars:
        r = import_labelme(out, folder, parse_split(split), cat, _opts(**kw), bars("import", 0).update)
    _import_summary(r)


def _import_summary(r: Any) -> None:
    for s, n in r.images.items():
        inst = "  ".join(f"{k} {v}" for k, v in r.instances[s].items())
        click.echo(f"  {s.display:<7} {n:>6} images  {inst}")
        left = r.left_out.get(s) or {}
        if left:
            per = ", ".join(f"{k} {v}" for k, v in sorted(left.items(), key=lambda x: (-x[1], x[0])))
            click.echo(f"          left out {sum(left.values())} annotations of other classes: {per}")
        if r.empty_images_dropped.get(s):
            click.echo(f"          left out {r.empty_images_dropped[s]} images without annotations")
        if r.shapes_skipped.get(s):
            per = ", ".join(f"{v} {k}" for k, v in sorted(r.shapes_skipped[s].items()))
            click.echo(f"          skipped shapes with no polygon: {per}")
        if r.renumbered_images.get(s):
            click.echo("          image ids renumbered from 1 (the old ids are in dataset.json)")
    for theirs, ours in r.normalised.items():
        click.echo(f"  class {theirs!r} read as {ours!r}")
    warn = f", {r.warnings} warning(s) (see momaviz check)" if r.warnings else ""
    click.echo(f"wrote a MOMA dataset to {r.out}{warn}")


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
    from .demo import DemoConfig, run_demo
    from .report.text import demo_text

    with Bars(announce=True) as bars:
        r = run_demo(DemoConfig(out=out, minutes=minutes, baselines=baselines, seed=seed), bars)
    click.echo(demo_text(r))


if __name__ == "__main__":  # pragma: no cover
    main()
