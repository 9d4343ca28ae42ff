"""The ``momaviz`` command line: parse, call one library function, print, map errors to exit codes."""

from __future__ import annotations

import functools
import logging
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click

from . import __version__
from .errors import MomavizError
from .taxonomy import CATEGORIES, CLASSES, EVAL_SPLITS, SPLITS, Split, parse_category, parse_split


class CommandError(click.ClickException):
    def __init__(self, message: str, exit_code: int) -> None:
        super().__init__(message)
        self.exit_code = exit_code


def handle_errors(fn: Callable) -> Callable:
    """Turn a ``MomavizError`` into one line on stderr and its exit code (no traceback)."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except MomavizError as e:
            raise CommandError(str(e), e.exit_code) from None
        except KeyboardInterrupt:
            raise CommandError("interrupted", 130) from None

    return wrapper


def _splits(values: tuple[str, ...], default: tuple[Split, ...] | None) -> tuple[Split, ...] | None:
    if not values:
        return default
    out: list[Split] = []
    for v in values:
        for part in v.split(","):
            if part.strip():
                s = parse_split(part)
                if s not in out:
                    out.append(s)
    return tuple(out)


def _bar(total: int, desc: str, unit: str = "it"):  # noqa: ANN202 - tqdm type
    from tqdm import tqdm

    return tqdm(
        total=total, desc=desc, unit=unit, file=sys.stderr, disable=None, dynamic_ncols=True, leave=False
    )


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="momaviz")
@click.option("-v", "--verbose", is_flag=True, help="Log progress details to stderr.")
def main(verbose: bool) -> None:
    """Make, check, evaluate and show multi-grasp affordance detection (MOMA / MAD-Net)."""
    logging.basicConfig(
        level=logging.INFO if verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s"
    )


# ------------------------------------------------------------------------------------------ check


def format_check_report(report: Any) -> str:
    lines = [f"dataset {report.root}"]
    for s in report.splits:
        c = s.counts
        lines.append(f"\n{s.split.display}: {c['images']} images")
        for cat in CATEGORIES:
            per = c[cat.value]
            lines.append(
                f"  {cat.value:<13} {sum(per.values()):>6}  " + "  ".join(f"{k} {v}" for k, v in per.items())
            )
        if s.findings:
            lines.append(f"  problems: {len(s.findings)}")
            for f in s.findings:
                lines.append(f"  - [{f.kind.value}] {f.file}: {f.message}")
    n = len(report.findings)
    lines.append("\nclean: no problems found" if n == 0 else f"\n{n} problem(s) found")
    return "\n".join(lines)


@main.command()
@click.argument("root", type=click.Path(path_type=Path))
@click.option(
    "--split",
    "splits",
    multiple=True,
    help="Split to check (repeat or comma-separate; default: all present).",
)
@click.option(
    "--json", "json_out", type=click.Path(path_type=Path), help="Also write the findings as JSON here."
)
@click.option("--no-images", is_flag=True, help="Skip opening image files (sizes, existence).")
@handle_errors
def check(root: Path, splits: tuple[str, ...], json_out: Path | None, no_images: bool) -> None:
    """Validate a MOMA dataset and report problems.

    Exit 0 when clean, 1 when problems were found, 2 for usage errors.
    """
    from .check import check_dataset
    from .io import write_json_atomic

    report = check_dataset(root, list(_splits(splits, None) or []) or None, check_images=not no_images)
    click.echo(format_check_report(report))
    if json_out:
        write_json_atomic(json_out, report.to_json(), indent=1)
        click.echo(f"findings written to {json_out}")
    sys.exit(0 if report.clean else 1)


# ------------------------------------------------------------------------------------------ synth


@main.command()
@click.argument("out", type=click.Path(path_type=Path))
@click.option(
    "--preset",
    type=click.Choice(["mini", "full"]),
    default="mini",
    show_default=True,
    help="mini: small, reduced resolution (tests, demo); full: the thesis's 20K images.",
)
@click.option("--scale", type=float, default=1.0, show_default=True, help="Multiply image counts.")
@click.option("--split", "splits", multiple=True, help="Only these splits (default: all five).")
@click.option("--seed", type=int, default=0, show_default=True)
@click.option(
    "--workers", type=int, default=1, show_default=True, help="Parallel processes (same bytes as 1)."
)
@click.option(
    "--min-visible",
    type=float,
    default=0.25,
    show_default=True,
    help="Drop annotations keeping less than this share of their area visible.",
)
@click.option("--jpeg-quality", type=int, default=90, show_default=True)
@click.option(
    "--resolution", type=float, help="Override the preset's resolution factor (1.0 = thesis sizes)."
)
@click.option(
    "--foregrounds", type=click.Path(path_type=Path), help="Folder of RGBA PNG + LabelMe foregrounds."
)
@click.option("--backgrounds", type=click.Path(path_type=Path), help="Folder of background images.")
@click.option("--overwrite", is_flag=True, help="Replace OUT if it exists.")
@handle_errors
def synth(
    out: Path,
    preset: str,
    scale: float,
    splits: tuple[str, ...],
    seed: int,
    workers: int,
    min_visible: float,
    jpeg_quality: int,
    resolution: float | None,
    foregrounds: Path | None,
    backgrounds: Path | None,
    overwrite: bool,
) -> None:
    """Generate a MOMA-format synthetic dataset.

    Five splits (Table 3.4), three annotation categories, COCO + YOLO + manifest.
    """
    from .synth.generate import Preset, SynthConfig, synthesize, total_images

    cfg = SynthConfig(
        preset=Preset(preset),
        scale=scale,
        seed=seed,
        splits=_splits(splits, SPLITS) or SPLITS,
        min_visible=min_visible,
        jpeg_quality=jpeg_quality,
        resolution=resolution,
        foregrounds=str(foregrounds) if foregrounds else None,
        backgrounds=str(backgrounds) if backgrounds else None,
        workers=workers,
    )
    t0 = time.perf_counter()
    with _bar(total_images(cfg), "synth", "img") as bar:
        manifest = synthesize(out, cfg, overwrite=overwrite, progress=bar.update)
    dt = time.perf_counter() - t0
    n = sum(v["images"] for v in manifest["splits"].values())
    click.echo(
        f"wrote {n} images in {len(manifest['splits'])} splits to {out} ({dt:.1f} s, {n / max(dt, 1e-9):.1f} img/s)"
    )
    for s, c in manifest["splits"].items():
        click.echo(
            f"  {parse_split(s).display:<7} {c['images']:>6} images  "
            + "  ".join(f"{cat.value} {sum(c[cat.value].values())}" for cat in CATEGORIES)
        )


@main.command()
@click.argument("out", type=click.Path(path_type=Path))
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


# ------------------------------------------------------------------------------------------- eval


def format_results(doc: dict) -> str:
    """Compact terminal tables: per category, rows = splits, columns = classes + all (box | mask)."""
    lines = [f"model {doc['model']['name']}  (protocol {doc['protocol']['name']}, AP at IoU 0.5)"]
    for c in CATEGORIES:
        names = CLASSES[c]
        rows = []
        for s, block in doc["splits"].items():
            cb = block.get(c.value)
            if not cb:
                continue
            rows.append((parse_split(s).display, cb))
        if not rows:
            continue
        head = " ".join(f"{n[:9]:>9}" for n in (*names, "all"))
        for t, label in (("bbox", "box"), ("segm", "mask")):
            lines.append(f"\n{c.value} ({label})\n{'split':<13}{head}")
            for s, cb in rows:
                r = cb.get(t)
                if r is None:
                    lines.append(f"{s:<13}" + " ".join(f"{'-':>9}" for _ in (*names, "all")))
                    continue
                vals = [r["ap"][n] for n in names] + [r["all"]]
                lines.append(f"{s:<13}" + " ".join(f"{'n/a' if v is None else f'{v:.3f}':>9}" for v in vals))
            avg = doc["summary"][c.value][t]["average"]
            if avg:
                lines.append(
                    f"{'Average mAP':<13}"
                    + " ".join(f"{'n/a' if avg[n] is None else f'{avg[n]:.3f}':>9}" for n in (*names, "all"))
                )
    for ne in doc.get("not_evaluated", []):
        lines.append(
            f"not evaluated: {parse_split(ne['split']).display} {ne['category']}"
            f"{' ' + ne['iou_type'] if ne['iou_type'] else ''} ({ne['reason']})"
        )
    return "\n".join(lines)


@main.command("eval")
@click.argument("root", type=click.Path(path_type=Path))
@click.option(
    "--predictions", type=click.Path(path_type=Path), help="PRED_DIR/<split>/<category>.json (COCO results)."
)
@click.option(
    "--checkpoint", type=click.Path(path_type=Path), help="Predict with this checkpoint, then evaluate."
)
@click.option("--name", help="Model name in the results file and tables (default: folder / checkpoint name).")
@click.option("--splits", "splits", multiple=True, help="Splits (default: Val-S1 Val-S2 Test-S Test-I).")
@click.option("--category", "categories", multiple=True, help="Categories (default: all three).")
@click.option("--protocol", type=click.Choice(["thesis", "coco"]), default="thesis", show_default=True)
@click.option("--engine", type=click.Choice(["hotcoco", "pycocotools"]), default="hotcoco", show_default=True)
@click.option(
    "--match-by", type=click.Choice(["image_id", "file_name"]), default="image_id", show_default=True
)
@click.option(
    "-o", "--output", type=click.Path(path_type=Path), help="Results file (default: results/NAME.json)."
)
@click.option("--rrd", type=click.Path(path_type=Path), help="Also write an evaluation recording (.rrd).")
@click.option(
    "--rrd-limit", type=int, default=20, show_default=True, help="Images per split in the recording."
)
@click.option("--device", default="cpu", show_default=True, help="With --checkpoint: cpu or cuda.")
@click.option(
    "--batch-size", type=int, default=4, show_default=True, help="With --checkpoint: images per forward."
)
@handle_errors
def eval_cmd(
    root: Path,
    predictions: Path | None,
    checkpoint: Path | None,
    name: str | None,
    splits: tuple[str, ...],
    categories: tuple[str, ...],
    protocol: str,
    engine: str,
    match_by: str,
    output: Path | None,
    rrd: Path | None,
    rrd_limit: int,
    device: str,
    batch_size: int,
) -> None:
    """Score predictions with the thesis protocol.

    From COCO results files (--predictions) or a checkpoint (--checkpoint); writes a results file.
    """
    from .detections import MatchBy
    from .errors import UsageError
    from .evaluate import Engine, EvalRequest, Protocol, evaluate, write_results_file

    if (predictions is None) == (checkpoint is None):
        raise CommandError("give exactly one of --predictions PRED_DIR or --checkpoint CKPT", 2)
    name = name or (predictions.name if predictions else checkpoint.stem)  # type: ignore[union-attr]
    output = output or Path("results") / f"{name}.json"
    sp = _splits(splits, EVAL_SPLITS) or EVAL_SPLITS
    cats = tuple(parse_category(c) for c in categories) or CATEGORIES
    req = EvalRequest(
        root=root,
        name=name,
        predictions=predictions,
        splits=sp,
        categories=cats,
        protocol=Protocol(protocol),
        engine=Engine(engine),
        match_by=MatchBy(match_by),
    )
    preds = None
    if checkpoint is not None:
        # the COCO protocol ranks every detection: predict down to torchvision's default 0.05
        thr = 0.5 if req.protocol is Protocol.THESIS else 0.05
        preds, req.model = _predict_for_eval(root, checkpoint, sp, device, batch_size, score_threshold=thr)
    if rrd is not None and rrd_limit < 0:
        raise UsageError(f"--rrd-limit must be >= 0, got {rrd_limit}")
    with _bar(len(sp) * len(cats) * 2, "eval", "set") as bar:
        doc = evaluate(req, preds, progress=lambda _msg: bar.update(1))
    write_results_file(output, doc)
    click.echo(format_results(doc))
    click.echo(f"\nresults written to {output}")
    if rrd is not None:
        from .record import record_evaluation
        from .report import build_tables

        thesis_md = "\n" + build_tables([output], reference="thesis")

        with _bar(len(sp) * rrd_limit, "recording", "img") as bar:
            record_evaluation(
                rrd,
                root,
                doc,
                predictions,
                preds,
                sp,
                cats,
                rrd_limit,
                req.match_by,
                extra_tables_md=thesis_md,
                progress=bar.update,
            )
        click.echo(f"recording written to {rrd}  (open it with: rerun {rrd})")


def _predict_for_eval(
    root: Path,
    checkpoint: Path,
    splits: tuple[Split, ...],
    device: str,
    batch_size: int,
    score_threshold: float = 0.5,
):  # noqa: ANN202
    from .predict import predict_splits

    with _bar(0, "predict", "img") as bar:
        return predict_splits(
            root,
            checkpoint,
            splits,
            device=device,
            batch_size=batch_size,
            score_threshold=score_threshold,
            progress=bar.update,
            total=lambda n: setattr(bar, "total", n),
        )


# ----------------------------------------------------------------------------------------- tables


@main.command()
@click.argument("results", nargs=-1, type=click.Path(path_type=Path))
@click.option(
    "--reference", type=click.Choice(["thesis"]), help="Add the thesis's published numbers as rows."
)
@click.option("--format", "fmt", type=click.Choice(["md", "csv", "json"]), default="md", show_default=True)
@click.option("-o", "--output", type=click.Path(path_type=Path), help="Write here (default: print).")
@handle_errors
def tables(results: tuple[Path, ...], reference: str | None, fmt: str, output: Path | None) -> None:
    """Build the thesis's Tables 4.1-4.9 from results files."""
    from .io import write_bytes_atomic
    from .report import build_tables

    text = build_tables(list(results), reference, fmt)
    if output:
        write_bytes_atomic(output, text.encode())
        click.echo(f"tables written to {output}")
    else:
        click.echo(text, nl=False)


# ------------------------------------------------------------------------------------------- view


@main.command()
@click.argument("root", type=click.Path(path_type=Path))
@click.option("--split", "splits", multiple=True, help="Splits to show (default: all present).")
@click.option("--limit", type=int, help="At most this many images per split.")
@click.option("--check", "with_check", is_flag=True, help="Also log the findings of momaviz check.")
@click.option(
    "-o", "--output", type=click.Path(path_type=Path), required=True, help="Recording (.rrd) to write."
)
@handle_errors
def view(root: Path, splits: tuple[str, ...], limit: int | None, with_check: bool, output: Path) -> None:
    """Write a spot-check recording of a dataset.

    Open it with: rerun FILE.rrd
    """
    from .dataset import available_splits
    from .errors import DatasetError, UsageError
    from .record import record_view

    if limit is not None and limit < 1:
        raise UsageError(f"--limit must be at least 1, got {limit}")
    if not Path(root).is_dir():
        raise DatasetError(f"{root}: dataset folder not found")
    sp = _splits(splits, None) or tuple(available_splits(root))
    if not sp:
        raise DatasetError(f"{root}: no MOMA split found")
    findings = None
    if with_check:
        from .check import check_dataset

        findings = check_dataset(root, list(sp)).findings
    t0 = time.perf_counter()
    with _bar(0, "view", "img") as bar:
        n = record_view(output, root, sp, limit, findings, progress=bar.update)
    dt = time.perf_counter() - t0
    click.echo(
        f"logged {n} images to {output} in {dt:.1f} s"
        + (f", {len(findings)} finding(s)" if findings is not None else "")
    )
    click.echo(f"open it with: rerun {output}")


# ------------------------------------------------------------------------------------ train, predict


@main.command("train")
@click.argument("root", type=click.Path(path_type=Path))
@click.option(
    "--model", "kind", type=click.Choice(["madnet", "maskrcnn"]), default="madnet", show_default=True
)
@click.option("--category", help="With --model maskrcnn: objects, grasp_types or task_regions.")
@click.option(
    "--backbone",
    type=click.Choice(["resnet50", "resnet18", "mobilenet_v3_large"]),
    default="resnet50",
    show_default=True,
    help="resnet50: the thesis's; the other two train in minutes on a CPU.",
)
@click.option(
    "--task-head",
    type=click.Choice(["softmax", "multilabel"]),
    default="softmax",
    show_default=True,
    help="MAD-Net task-region classifier: multilabel lets one proposal carry carry and use.",
)
@click.option("--epochs", type=int, default=10, show_default=True)
@click.option("--batch-size", type=int, default=2, show_default=True)
@click.option("--lr", type=float, default=1e-3, show_default=True)
@click.option("--momentum", type=float, default=0.9, show_default=True)
@click.option("--weight-decay", type=float, default=1e-4, show_default=True)
@click.option(
    "--optimizer",
    type=click.Choice(["sgd", "adamw"]),
    default="sgd",
    show_default=True,
    help="sgd: the thesis's (with --momentum); adamw trains faster from random weights.",
)
@click.option(
    "--schedule",
    type=click.Choice(["constant", "cosine"]),
    default="constant",
    show_default=True,
    help="Learning rate after warm-up: constant (the thesis's) or cosine decay over the budget.",
)
@click.option(
    "--roi-sampling",
    type=click.Choice(["shared", "per-head"]),
    default="shared",
    show_default=True,
    help="MAD-Net: one ROI sample pooled once for all three heads, or torchvision's sample per head.",
)
@click.option("--flip", is_flag=True, help="Also flip images horizontally (p=0.5; not in the thesis).")
@click.option(
    "--zoom",
    type=float,
    default=0.0,
    show_default=True,
    help="Random crops of side 1-ZOOM..1 of the image, enlarged by the resize (not in the thesis).",
)
@click.option(
    "--color",
    type=float,
    default=0.0,
    show_default=True,
    help="Scale brightness, contrast and saturation by 1 +- COLOR at random (not in the thesis).",
)
@click.option("--min-size", type=int, default=800, show_default=True)
@click.option("--max-size", type=int, default=1344, show_default=True)
@click.option("--device", default="cpu", show_default=True)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--max-iters", type=int, help="Stop after this many iterations.")
@click.option("--minutes", type=float, help="Stop after this much training time.")
@click.option("--workers", type=int, default=1, show_default=True, help="Data-loading worker processes.")
@click.option("--weights", type=click.Path(path_type=Path), help="Local torchvision/COCO Mask R-CNN weights.")
@click.option("--resume", is_flag=True, help="Continue from the checkpoint at -o.")
@click.option("-o", "--output", type=click.Path(path_type=Path), required=True, help="Checkpoint to write.")
@handle_errors
def train_cmd(
    root: Path,
    kind: str,
    category: str | None,
    backbone: str,
    task_head: str,
    epochs: int,
    batch_size: int,
    lr: float,
    momentum: float,
    weight_decay: float,
    optimizer: str,
    schedule: str,
    roi_sampling: str,
    flip: bool,
    zoom: float,
    color: float,
    min_size: int,
    max_size: int,
    device: str,
    seed: int,
    max_iters: int | None,
    minutes: float | None,
    workers: int,
    weights: Path | None,
    resume: bool,
    output: Path,
) -> None:
    """Train MAD-Net or a per-category Mask R-CNN."""
    import os

    from .models.config import ModelConfig
    from .train import TrainOptions, train

    cfg = ModelConfig(
        kind=kind,
        backbone=backbone,
        category=parse_category(category) if category else None,
        min_size=min_size,
        max_size=max_size,
        norm="frozen" if weights else "group",
        task_head=task_head,
        roi_sampling=roi_sampling.replace("-", "_"),
    )
    opts = TrainOptions(
        epochs=epochs,
        batch_size=batch_size,
        lr=lr,
        momentum=momentum,
        weight_decay=weight_decay,
        optimizer=optimizer,
        schedule=schedule,
        flip=flip,
        zoom=zoom,
        color=color,
        device=device,
        seed=seed,
        max_iters=max_iters,
        minutes=minutes,
        workers=workers,
    )
    rank0 = os.environ.get("RANK", "0") == "0"
    bar = _bar(0, "train", "it") if rank0 else None

    def progress(it: int, total: int, losses: dict[str, float]) -> None:
        if bar is not None:
            bar.total = total
            bar.update(it - bar.n)
            bar.set_postfix(loss=f"{losses['loss']:.3f}")

    try:
        meta = train(root, cfg, opts, output, resume=resume, weights=weights, progress=progress)
    finally:
        if bar is not None:
            bar.close()
    if rank0:
        for h in meta["loss_history"]:
            val = f"  Val-S1 loss {h['val_s1_loss']:.4f}" if "val_s1_loss" in h else ""
            click.echo(
                f"epoch {h['epoch']}: {h['iterations']} iterations, train loss {h['train_loss']:.4f}{val}"
            )
        click.echo(
            f"checkpoint written to {output} ({meta['iterations']} iterations, {meta['train_seconds']:.0f} s)"
        )
        if minutes and meta["stopped_by"] == "epochs":
            click.echo(
                f"note: --epochs {epochs} ended the run before --minutes {minutes:g}; "
                "raise --epochs to train for the whole time budget",
                err=True,
            )


@main.command("predict")
@click.argument("root", type=click.Path(path_type=Path))
@click.option("--checkpoint", type=click.Path(path_type=Path), required=True)
@click.option("--split", "splits", multiple=True, help="Splits (default: Val-S1 Val-S2 Test-S Test-I).")
@click.option("--device", default="cpu", show_default=True)
@click.option("--batch-size", type=int, default=4, show_default=True)
@click.option("--score-threshold", type=float, default=0.5, show_default=True)
@click.option("--workers", type=int, default=1, show_default=True)
@click.option("-o", "--output", type=click.Path(path_type=Path), required=True, help="PRED_DIR to write.")
@handle_errors
def predict_cmd(
    root: Path,
    checkpoint: Path,
    splits: tuple[str, ...],
    device: str,
    batch_size: int,
    score_threshold: float,
    workers: int,
    output: Path,
) -> None:
    """Predict with a checkpoint; write COCO results.

    Layout: PRED_DIR/<split>/<category>.json.
    """
    from .predict import predict_splits, write_predictions

    sp = _splits(splits, EVAL_SPLITS) or EVAL_SPLITS
    with _bar(0, "predict", "img") as bar:
        preds, _ = predict_splits(
            root,
            checkpoint,
            sp,
            device=device,
            batch_size=batch_size,
            score_threshold=score_threshold,
            workers=workers,
            progress=bar.update,
            total=lambda n: setattr(bar, "total", n),
        )
    paths = write_predictions(output, preds)
    n = sum(len(v) for v in preds.values())
    click.echo(f"wrote {n} detections in {len(paths)} files under {output}")


# ---------------------------------------------------------------------------------------- analyze


@main.command("analyze")
@click.argument("root", type=click.Path(path_type=Path))
@click.option("--predictions", type=click.Path(path_type=Path), help="PRED_DIR/<split>/<category>.json.")
@click.option("--checkpoint", type=click.Path(path_type=Path), help="Predict with this checkpoint first.")
@click.option("--name", help="Model name in the report.")
@click.option("--splits", "splits", multiple=True, help="Splits (default: Val-S1 Val-S2 Test-S Test-I).")
@click.option(
    "--max-grasps", type=int, default=8, show_default=True, help="Pre-programmed grasps a hand holds."
)
@click.option(
    "--match-by", type=click.Choice(["image_id", "file_name"]), default="image_id", show_default=True
)
@click.option("--device", default="cpu", show_default=True)
@click.option(
    "-o",
    "--output",
    type=click.Path(path_type=Path),
    required=True,
    help="Analysis JSON (a .md goes beside).",
)
@click.option("--rrd", type=click.Path(path_type=Path), help="Also write a recording: grasp menus, report.")
@click.option(
    "--rrd-limit", type=int, default=20, show_default=True, help="Images per split in the recording."
)
@handle_errors
def analyze_cmd(
    root: Path,
    predictions: Path | None,
    checkpoint: Path | None,
    name: str | None,
    splits: tuple[str, ...],
    max_grasps: int,
    match_by: str,
    device: str,
    output: Path,
    rrd: Path | None,
    rrd_limit: int,
) -> None:
    """Why a model fails, and its grasp menu.

    Error breakdown (TIDE), twin instances, confusion matrices and the grasp menu.
    """
    from .analyze import THRESHOLDS, analyze, report_markdown
    from .dataset import annotation_path, read_ground_truth_head
    from .detections import MatchBy, read_results
    from .errors import PredictionsError, UsageError
    from .evaluate import predictions_file
    from .io import write_bytes_atomic, write_json_atomic

    if (predictions is None) == (checkpoint is None):
        raise CommandError("give exactly one of --predictions PRED_DIR or --checkpoint CKPT", 2)
    if max_grasps < 1:
        raise UsageError("--max-grasps must be at least 1")
    sp = _splits(splits, EVAL_SPLITS) or EVAL_SPLITS
    name = name or (predictions.name if predictions else checkpoint.stem)  # type: ignore[union-attr]
    if checkpoint is not None:
        # low threshold: the twin analysis looks at recall below the thesis's 0.5 too
        preds, _ = _predict_for_eval(root, checkpoint, sp, device, 4, score_threshold=min(THRESHOLDS) / 2)
    else:
        if not Path(predictions).is_dir():  # type: ignore[arg-type]
            raise PredictionsError(f"{predictions}: predictions folder not found")
        preds = {}
        for s in sp:
            for c in CATEGORIES:
                f = predictions_file(predictions, s, c)  # type: ignore[arg-type]
                if f:
                    head = read_ground_truth_head(annotation_path(root, s, c), c)
                    preds[(s, c)] = read_results(f, head, s, c, MatchBy(match_by))
    with _bar(len(sp) * 3, "analyze", "set") as bar:
        doc = analyze(
            root, preds, sp, max_grasps, progress=lambda _m: bar.update(1), keep_menus=rrd_limit if rrd else 0
        )
    doc["model"] = name
    md = report_markdown(doc, name)
    if rrd is not None:
        from .record import record_analysis

        record_analysis(rrd, root, doc, md, sp)
        for sb in doc["splits"].values():
            sb.get("grasp_menu", {}).pop("menus", None)
    write_json_atomic(output, doc, indent=1)
    write_bytes_atomic(output.with_suffix(".md"), md.encode())
    click.echo(md)
    click.echo(f"analysis written to {output} and {output.with_suffix('.md')}")
    if rrd is not None:
        click.echo(f"recording written to {rrd}  (open it with: rerun {rrd})")


# ------------------------------------------------------------------------------------------- demo


@main.command()
@click.option("--minutes", type=float, default=7.5, show_default=True, help="MAD-Net training time.")
@click.option(
    "--baselines", is_flag=True, help="Also train three per-category Mask R-CNNs (same iterations)."
)
@click.option(
    "--out",
    type=click.Path(path_type=Path),
    default=Path("demo-out"),
    show_default=True,
    help="Dataset and checkpoints.",
)
@click.option("--seed", type=int, default=0, show_default=True)
@handle_errors
def demo(minutes: float, baselines: bool, out: Path, seed: int) -> None:
    """Run the whole pipeline on synthesized data.

    Synthesize, train, evaluate, record and tabulate; no data or network needed.
    """
    from .demo import DemoConfig, run_demo

    bars: list = []

    def stage(name: str, total: int) -> Callable[[int], None]:
        for b in bars:
            b.close()
        bars.clear()
        click.echo(f"- {name}", err=True)
        b = _bar(total, name)
        bars.append(b)
        return b.update

    try:
        r = run_demo(DemoConfig(out=out, minutes=minutes, baselines=baselines, seed=seed), stage)
    finally:
        for b in bars:
            b.close()
    for doc in r["results"].values():
        click.echo(format_results(doc) + "\n")
    o = r["outputs"]
    click.echo(f"dataset:     {o['dataset']}  (momaviz check {o['dataset']})")
    click.echo("checkpoints: " + ", ".join(str(p) for p in o["checkpoints"]))
    click.echo("results:     " + ", ".join(str(p) for p in o["results"]))
    click.echo(f"tables:      {o['tables']}")
    click.echo(f"recording:   {o['recording']}  (open it with: .venv/bin/rerun {o['recording']})")
    click.echo("time:        " + ", ".join(f"{k} {v:.0f} s" for k, v in r["seconds"].items()))


if __name__ == "__main__":  # pragma: no cover
    main()
