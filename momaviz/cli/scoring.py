"""Scoring commands: eval, compare, analyze, tables, curves."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from ..data.taxonomy import CATEGORIES, EVAL_SPLITS
from ..errors import UsageError
from ..io import write_bytes_atomic
from ..scoring.protocol import Engine, Order, Protocol
from ..training.curves import curves_from_file
from .app import main
from .options import (
    bootstrap_options,
    checkpoint_options,
    class_names_option,
    destination,
    device_option,
    match_by_options,
    open_tab_option,
    recorded,
    recording_options,
    rrd_limit_option,
    rrd_options,
    splits_option,
)
from .terminal import (
    Bars,
    DefaultGroup,
    PathType,
    choice,
    handle_errors,
    parse_categories,
    parse_splits,
)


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
@bootstrap_options("each AP")
@click.option(
    "--semantic",
    is_flag=True,
    help="Also per-image mIoU (Eq. 3.5) of the masks as per-class maps, with and without background.",
)
@click.option("-o", "--output", type=PathType, help="Results file (default: results/NAME.json).")
@rrd_options("Also write an evaluation recording (.rrd).")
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
@open_tab_option()
@device_option("With --checkpoint: auto (cuda where there is one), cpu, cuda.")
@click.option(
    "--batch-size", type=int, default=4, show_default=True, help="With --checkpoint: images/forward."
)
@handle_errors
def eval_cmd(
    root: Path, splits: tuple[str, ...], categories: tuple[str, ...], rrd_worst_by: tuple[str, ...],
    rrd: Path | None, connect: str | None, spawn: bool, **kw: Any,
) -> None:  # fmt: skip
    """Score predictions with the thesis protocol.

    From COCO results files (--predictions) or a checkpoint (--checkpoint); writes a results file.

    \b
    Examples:
      momaviz eval data --checkpoint madnet.pt --name MAD-Net --rrd recordings/madnet.rrd
      momaviz eval data --predictions preds/yolact --name YOLACT --bootstrap 1000
      momaviz eval data --predictions runs/ --class-names data.yaml --rrd-order worst --rrd w.rrd
    """
    from ..pipelines import EvalJob, run_eval
    from ..report import results_text

    job = EvalJob(
        root,
        splits=parse_splits(splits, EVAL_SPLITS),
        categories=parse_categories(categories, None),
        rrd_worst_by=parse_categories(rrd_worst_by, CATEGORIES),
        rrd=destination(rrd, connect, spawn, needed=False),
        **kw,
    )
    with Bars() as bars:
        r = run_eval(job, bars)
    click.echo(results_text(r.doc))
    if job.checkpoint:
        click.echo(f"\npredicted on {job.device} (--device auto: cuda where there is one)")
    click.echo(f"\nresults written to {r.output}")
    if r.predictions_dir is not None:
        click.echo(f"predictions kept in {r.predictions_dir}  (for analyze --predictions)")
    if r.recording is not None:
        click.echo(recorded(r.recording))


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
@open_tab_option(name="tab")
@recording_options
@handle_errors
def compare(
    root: Path, splits: tuple[str, ...], order_by: tuple[str, ...], output: Path | None, connect: str | None,
    spawn: bool, **kw: Any,
) -> None:  # fmt: skip
    """Show two or more models side by side on the same images.

    Ground truth and each model's detections per category, PR curves of every model per class on
    one plot, and the tables with every model's row. Open it with: rerun FILE.rrd.
    """
    from ..pipelines import CompareJob, run_compare
    from ..report import results_text

    job = CompareJob(
        root, splits=parse_splits(splits, EVAL_SPLITS), order_by=parse_categories(order_by, CATEGORIES),
        output=destination(output, connect, spawn), **kw,
    )  # fmt: skip
    with Bars() as bars:
        r = run_compare(job, bars)
    click.echo("\n\n".join(results_text(doc) for doc in r.docs))
    click.echo(f"\nlogged {r.images} images; {recorded(r.recording)}")


@main.command()
@click.argument("files", nargs=-1, required=True, type=PathType)
@recording_options
@handle_errors
def curves(files: tuple[Path, ...], output: Path | None, connect: str | None, spawn: bool) -> None:
    """Loss curves (train and Val-S1 per epoch) of checkpoints or results files.

    One line per training run, as in Figs. 4.1-4.3. Open it with: rerun FILE.rrd.
    """
    from ..record.curves import record_curves

    dest = destination(output, connect, spawn)
    runs = [c for f in files for c in curves_from_file(f)]
    record_curves(dest, runs)
    for c in runs:
        last_val = next((v for v in reversed(c.val) if v is not None), None)
        click.echo(f"{c.name}: {len(c.epochs)} epochs, train loss {c.train[0]:.3f} -> {c.train[-1]:.3f}"
                   + (f", Val-S1 {last_val:.3f}" if last_val is not None else ""))  # fmt: skip
    click.echo(recorded(dest))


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
    from ..report import build_tables
    from ..report.thesis import Format

    if slices:
        from ..report.text import slices_tables

        if reference is not None or fmt != "md":
            raise click.UsageError(
                "--slices writes markdown tables of analysis files: no --reference or --format"
            )
        text = slices_tables(list(results)) + "\n"
    else:
        text = build_tables(list(results), reference, Format(fmt))
    if output:
        write_bytes_atomic(output, text.encode())
        click.echo(f"tables written to {output}")
    else:
        click.echo(text, nl=False)


@main.command("analyze")
@click.argument("root", type=PathType)
@click.option("--predictions", type=PathType, help="PRED_DIR/<split>/<category>.json.")
@checkpoint_options
@click.option("--name", help="Model name in the report.")
@splits_option()
@click.option("--max-grasps", type=int, default=8, show_default=True, help="Grasps a hand holds.")
@match_by_options
@class_names_option()
@device_option()
@click.option("-o", "--output", type=PathType, required=True, help="Analysis JSON (a .md goes beside).")
@rrd_options("Also write a recording: grasp menus, report.")
@rrd_limit_option()
@open_tab_option()
@bootstrap_options("AP by slice")
@click.option("--rrd-slice", metavar="KIND:NAME",
              help="The recording shows this slice's images first, e.g. part_area:'< 16', parent:hammer.")  # fmt: skip
@handle_errors
def analyze_cmd(
    root: Path, splits: tuple[str, ...], rrd: Path | None, connect: str | None, spawn: bool, **kw: Any
) -> None:
    """Why a model fails, where, and its grasp menu.

    Error breakdown (TIDE), twin instances, confusion matrices, AP by slice and the grasp menu.

    \b
    Examples:
      momaviz analyze data --predictions preds/madnet -o analysis.json --rrd recordings/a.rrd
      momaviz analyze data --checkpoint madnet.pt -o a.json --bootstrap 200 --rrd a.rrd --rrd-slice part_area:"< 16"
    """
    from ..pipelines import AnalysisJob, run_analysis

    job = AnalysisJob(
        root,
        splits=parse_splits(splits, EVAL_SPLITS),
        rrd=destination(rrd, connect, spawn, needed=False),
        **kw,
    )
    with Bars() as bars:
        r = run_analysis(job, bars)
    click.echo(r.markdown)
    click.echo(f"analysis written to {job.output} and {job.output.with_suffix('.md')}")
    if job.rrd is not None:
        click.echo(recorded(job.rrd))


@main.group("audit", cls=DefaultGroup, default="run")
def audit_group() -> None:
    """Likely annotation mistakes, ranked with a model's help; apply the reviewed fixes.

    \b
    momaviz audit ROOT ...          rank the candidates (audit run)
    momaviz audit apply ROOT FILE   write a corrected copy with the accepted ones
    """


@audit_group.command("run")
@click.argument("root", type=PathType)
@click.option("--predictions", type=PathType, help="PRED_DIR/<split>/<category>.json (COCO results).")
@checkpoint_options
@click.option("--name", help="Model name in the audit file (default: folder / checkpoint name).")
@splits_option()
@click.option("--category", "categories", multiple=True, help="Categories (default: all three).")
@match_by_options
@class_names_option()
@device_option()
@click.option("-o", "--output", type=PathType, required=True, help="The audit file (JSON).")
@click.option("--md", type=PathType, help="Also the candidates as a markdown list, for a reviewer.")
@rrd_options("Also a recording: one frame per candidate in rank order, opening on rank 1.")
@click.option("--rrd-top", type=int, default=200, show_default=True, help="Candidates recorded.")
@open_tab_option()
@handle_errors
def audit_cmd(root: Path, splits: tuple[str, ...], categories: tuple[str, ...], rrd: Path | None,
              connect: str | None, spawn: bool, **kw: Any) -> None:  # fmt: skip
    """Likely annotation mistakes, ranked with a model's help.

    Where a confident model and the ground truth disagree as a labelling error would explain it
    (missing, wrong_class, bad_location, spurious), and where MOMA's structure is broken (a region
    on no object, an object with no grasp-type region); each with a score in [0, 1], most likely
    first (docs/audit.md).

    \b
    Examples:
      momaviz audit data --predictions preds/madnet -o audit.json --md audit.md --rrd audit.rrd
      momaviz audit data --checkpoint madnet.pt --split val-s1 -o audit.json
    """
    from ..pipelines.audit import AuditJob, run_audit
    from ..report.text import audit_markdown

    job = AuditJob(root, splits=parse_splits(splits, EVAL_SPLITS), categories=parse_categories(categories),
                   rrd=destination(rrd, connect, spawn, needed=False), **kw)  # fmt: skip
    with Bars() as bars:
        r = run_audit(job, bars)
    click.echo(audit_markdown(r.doc, top=10), nl=False)
    click.echo(f"audit written to {', '.join(str(p) for p in r.outputs if isinstance(p, Path))}")
    if job.rrd is not None:
        click.echo(recorded(job.rrd))


@audit_group.command("apply")
@click.argument("root", type=PathType)
@click.argument("audit_file", type=PathType)
@click.option("--accept", help="Ranks to apply: 1,3,7-12.")
@click.option("--decisions", type=PathType, help="A rank,accept CSV a reviewer filled in from the --md list.")
@click.option("-o", "--output", type=PathType, required=True, help="The corrected copy (never ROOT itself).")
@click.option("--overwrite", is_flag=True, help="Replace OUTPUT if it exists.")
@handle_errors
def audit_apply_cmd(root: Path, audit_file: Path, accept: str | None, decisions: Path | None, output: Path,
                    overwrite: bool) -> None:  # fmt: skip
    """Write a corrected copy of ROOT with the audit candidates a reviewer accepts.

    missing adds the model's mask as an annotation, wrong_class relabels, bad_location takes the
    model's geometry, spurious removes; the copy's dataset.json records every change.

    \b
    Example:
      momaviz audit apply data audit.json --accept 1,3,7-12 -o data-fixed
    """
    from ..analysis.audit import read_audit_file
    from ..analysis.review import apply_audit, parse_ranks, read_decisions

    if (accept is None) == (decisions is None):
        raise UsageError("give one of --accept RANKS or --decisions FILE")
    if output.resolve() == root.resolve():
        raise UsageError("-o must not be ROOT: the corrected dataset is a copy")
    doc = read_audit_file(audit_file)
    n = len(doc.candidates)
    ranks = parse_ranks(accept, n) if accept is not None else read_decisions(Path(str(decisions)), n)
    with Bars() as bars:
        changes = apply_audit(root, audit_file, doc, ranks, output, overwrite, bars("copy", 0).update)
    kinds = {k: sum(c["kind"] == k for c in changes) for k in dict.fromkeys(str(c["kind"]) for c in changes)}
    click.echo(f"{output}: {len(changes)} changes ({', '.join(f'{n} {k}' for k, n in kinds.items())}); "
               f"recorded in {output / 'dataset.json'}")  # fmt: skip
