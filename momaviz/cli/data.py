"""Dataset commands: synth, foregrounds, check, view, export, import."""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

import click

from ..data.taxonomy import CATEGORIES, SPLITS, parse_category, parse_split
from ..io import write_json_atomic
from .app import main
from .options import (
    destination,
    import_options,
    import_opts,
    import_summary,
    link_option,
    open_tab_option,
    recorded,
    recording_options,
    splits_option,
)
from .terminal import (
    Bars,
    PathType,
    handle_errors,
    parse_splits,
)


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
    from ..data.check import check_dataset
    from ..report import check_text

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

    \b
    Examples:
      momaviz synth data --preset mini               # 320 images, seconds
      momaviz synth data --preset full --workers 2   # the thesis's 20K images
    """
    from ..synth.generate import Preset, SynthConfig, synthesize, total_images

    kw.update(preset=Preset(kw["preset"]), splits=parse_splits(splits, SPLITS))
    for k in ("foregrounds", "backgrounds"):
        kw[k] = str(kw[k]) if kw[k] else None
    cfg = SynthConfig(**kw)
    t0 = time.perf_counter()
    with Bars() as bars:
        stats = synthesize(out, cfg, overwrite=overwrite, progress=bars("synth", total_images(cfg)).update)
    dt = time.perf_counter() - t0
    n = sum(st.images for st in stats.values())
    click.echo(
        f"wrote {n} images in {len(stats)} splits to {out} ({dt:.1f} s, {n / max(dt, 1e-9):.1f} img/s)"
    )
    for s, st in stats.items():
        counts = "  ".join(f"{cat.value} {sum(st.per_class(cat).values())}" for cat in CATEGORIES)
        click.echo(f"  {s.display:<7} {st.images:>6} images  {counts}")


@main.command()
@click.argument("out", type=PathType)
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--resolution", type=float, default=1.0, show_default=True)
@handle_errors
def foregrounds(out: Path, seed: int, resolution: float) -> None:
    """Export the built-in objects as LabelMe files.

    RGBA PNG + three LabelMe files per image and a manifest: the --foregrounds layout.
    """
    from ..synth.sources import export_builtin

    n = export_builtin(out, seed, resolution)
    click.echo(f"wrote {n} foreground images and manifest.json to {out}")


@main.command()
@click.argument("root", type=PathType)
@click.option("--split", "splits", multiple=True, help="Splits to show (default: all present).")
@click.option("--limit", type=int, help="At most this many images per split.")
@click.option("--check", "with_check", is_flag=True, help="Also log the findings of momaviz check.")
@open_tab_option(name="tab")
@recording_options
@handle_errors
def view(
    root: Path, splits: tuple[str, ...], limit: int | None, with_check: bool, tab: str | None,
    output: Path | None, connect: str | None, spawn: bool,
) -> None:  # fmt: skip
    """Write a spot-check recording of a dataset.

    Open it with: rerun FILE.rrd. With --check, exit 1 when check finds errors (the recording is
    written all the same).

    \b
    Examples:
      momaviz view data --split val-s1 --limit 50 --check -o recordings/val-s1.rrd
      momaviz view data --connect                    # into a running viewer (rerun)
    """
    from ..pipelines import run_view

    t0 = time.perf_counter()
    dest = destination(output, connect, spawn)
    with Bars() as bars:
        r = run_view(root, parse_splits(splits, None), dest, limit, with_check, bars, tab)
    found = f", {r.errors} error(s) and {r.warnings} warning(s) found" if r.errors is not None else ""
    click.echo(f"logged {r.images} images in {time.perf_counter() - t0:.1f} s{found}")
    click.echo(recorded(dest))
    if r.errors:
        sys.exit(1)  # as check: problems found


@main.group()
def export() -> None:
    """Write a dataset in another tool's layout."""


@export.command("yolo")
@click.argument("root", type=PathType)
@click.argument("out", type=PathType)
@click.option("--category", required=True, help="objects, grasp_types or task_regions.")
@click.option("--split", "splits", multiple=True, help="Splits (default: all present).")
@link_option
@click.option("--overwrite", is_flag=True, help="Replace OUT if it exists.")
@handle_errors
def export_yolo_cmd(
    root: Path, out: Path, category: str, splits: tuple[str, ...], link: str, overwrite: bool
) -> None:
    """A YOLO-seg dataset (images/, labels/, data.yaml) for Ultralytics and YOLOv5.

    Train with: yolo segment train data=OUT/data.yaml; validate a split with data=OUT/<split>.yaml.
    """
    from ..importers.export import LinkMode, export_yolo

    sp = parse_splits(splits, None)
    with Bars() as bars:
        r = export_yolo(
            root, out, parse_category(category), sp, LinkMode(link), overwrite, bars("export", 0).update
        )
    for s, n in r.images.items():
        click.echo(f"  {s.display:<7} {n:>6} images  {r.instances[s]:>7} instances")
    how = ", ".join(f"{n} {k}" for k, n in r.links.items())
    click.echo(f"wrote a YOLO dataset of {r.category.value} to {out} (images: {how})")
    click.echo(f"train: yolo segment train data={out / 'data.yaml'}")


@main.group("import")
def import_group() -> None:
    """Bring a dataset from elsewhere into the MOMA layout."""


@import_group.command("coco")
@click.argument("out", type=PathType)
@click.option("--split", "splits", nargs=3, multiple=True, required=True, metavar="SPLIT FILES DIR",
              help="A split, its COCO file(s) (comma-separated: one per category, or one with all), its images.")  # fmt: skip
@import_options
@handle_errors
def import_coco_cmd(out: Path, splits: tuple, **kw: Any) -> None:
    """COCO instances files and image folders -> OUT (checked before it is written).

    Example, a labelme2coco.py output with VOC's 21 classes, keeping bottle:
    momaviz import coco mine --split test-i voc/annotations.json voc --other-classes drop
    """
    from ..importers.coco import SplitSource, import_coco

    sources = [
        SplitSource(parse_split(s), [Path(p) for p in files.split(",")], Path(d)) for s, files, d in splits
    ]
    with Bars() as bars:
        r = import_coco(out, sources, import_opts(**kw), bars("import", 0).update)
    import_summary(r)


@import_group.command("yolo")
@click.argument("out", type=PathType)
@click.option("--data", "data_yaml", type=PathType, required=True, help="The dataset's data.yaml.")
@click.option("--category", required=True, help="What its classes are: objects, grasp_types or task_regions.")
@click.option("--split-map", multiple=True, metavar="KEY=SPLIT",
              help="yaml folder -> split (default: train=train-s val=val-s1 test=test-s, where present).")  # fmt: skip
@import_options
@handle_errors
def import_yolo_cmd(out: Path, data_yaml: Path, category: str, split_map: tuple[str, ...], **kw: Any) -> None:
    """A YOLO segment dataset (data.yaml + TXT labels) -> OUT (checked before it is written)."""
    from ..importers.yolo import import_yolo, parse_split_map

    sm = parse_split_map(split_map)
    with Bars() as bars:
        r = import_yolo(
            out, data_yaml, parse_category(category), sm, import_opts(**kw), bars("import", 0).update
        )
    import_summary(r)


@import_group.command("labelme")
@click.argument("out", type=PathType)
@click.argument("folder", type=PathType)
@click.option(
    "--split", "split", required=True, help="The split the photos are (test-i: real, unseen objects)."
)
@click.option("--category", help="Only this category's classes (default: each label's class decides).")
@import_options
@handle_errors
def import_labelme_cmd(out: Path, folder: Path, split: str, category: str | None, **kw: Any) -> None:
    """A folder of LabelMe JSON files (your own photos, annotated) -> OUT with one split.

    Polygons and rectangles become instances (pieces with one group_id and label: one instance);
    points, lines and circles are skipped and counted. Example:
    momaviz import labelme mine my-photos/ --split test-i --other-classes drop
    """
    from ..importers.labelme import import_labelme

    cat = parse_category(category) if category else None
    with Bars() as bars:
        r = import_labelme(out, folder, parse_split(split), cat, import_opts(**kw), bars("import", 0).update)
    import_summary(r)


@main.command()
@click.argument("root", type=PathType)
@click.argument("out", type=PathType)
@click.option("--rate", type=float, default=0.05, show_default=True,
              help="Errors of each kind, as a share of each category's instances per split.")  # fmt: skip
@click.option("--seed", type=int, default=0, show_default=True)
@splits_option("Splits to plant errors in (default: the evaluation splits; the others are copied).")
@click.option("--overwrite", is_flag=True, help="Replace OUT if it exists.")
@handle_errors
def plant(root: Path, out: Path, rate: float, seed: int, splits: tuple[str, ...], overwrite: bool) -> None:
    """Copy a dataset with known annotation errors planted.

    Each kind (missing, wrong_class, bad_location, spurious) at --rate of each category's instances
    per split; OUT/planted.json says exactly which. What `momaviz audit` is measured against.

    \b
    Example:
      momaviz plant data planted --rate 0.05 --seed 1
    """
    from ..data.plant import plant_errors

    with Bars() as bars:
        doc = plant_errors(
            root, out, rate, seed, parse_splits(splits, None), overwrite, bars("copy", 0).update
        )
    per = {
        k: sum(e.kind == k for e in doc.errors)
        for k in ("missing", "wrong_class", "bad_location", "spurious")
    }
    click.echo(f"{out}: {len(doc.errors)} errors planted ({', '.join(f'{n} {k}' for k, n in per.items())}); "
               f"which: {out / 'planted.json'}")  # fmt: skip
