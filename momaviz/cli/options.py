"""The options several commands share, and what the commands print about recordings and imports."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal, overload

import click

from ..predictions.detections import MatchBy
from ..record.destination import DEFAULT_VIEWER, Destination, viewer_url
from .terminal import (
    PathType,
    choice,
)


def splits_option(
    help: str = "Splits (repeat or comma-separate; default: Val-S1 Val-S2 Test-S Test-I).",
) -> Any:
    return click.option("--split", "--splits", "splits", multiple=True, help=help)


def rrd_limit_option() -> Any:
    return click.option(
        "--rrd-limit", type=int, default=20, show_default=True, help="Images per split shown."
    )


def stream_options(f: Any) -> Any:
    """--connect [URL] and --spawn: stream the recording into a Rerun viewer (with or without a file)."""
    f = click.option("--spawn", is_flag=True, help="Start a Rerun viewer and stream the recording into it.")(
        f
    )
    return click.option("--connect", is_flag=False, flag_value=DEFAULT_VIEWER, metavar="[URL]",
                        help=f"Stream the recording into a running viewer (default {DEFAULT_VIEWER}; "
                        "a port will do).")(f)  # fmt: skip


def recording_options(f: Any) -> Any:
    """-o FILE, --connect [URL], --spawn: where a recording command's recording goes (one or a file and a viewer)."""
    f = stream_options(f)
    return click.option("-o", "--output", type=PathType,
                        help="Recording (.rrd) to write (and/or stream it: --connect, --spawn).")(f)  # fmt: skip


def rrd_options(help: str) -> Any:
    """--rrd FILE, --connect [URL], --spawn: a command's recording beside its main output (``help``:
    what --rrd records)."""

    def deco(f: Any) -> Any:
        return click.option("--rrd", type=PathType, help=help)(stream_options(f))

    return deco


def open_tab_option(default: str = "the first; OUTER/INNER: a tab in a tab", name: str = "rrd_tab") -> Any:
    return click.option(
        "--open-tab", name, help=f"The recording's tab the viewer opens on (default: {default})."
    )


def device_option(help: str = "auto: cuda where there is one, else cpu.") -> Any:
    return click.option("--device", default="auto", show_default=True, help=help)


def bootstrap_options(of: str) -> Any:
    """--bootstrap N and --seed: 95% intervals of ``of`` over N resamples of the images."""

    def deco(f: Any) -> Any:
        f = click.option("--seed", type=int, default=0, show_default=True, help="The bootstrap's seed.")(f)
        return click.option("--bootstrap", type=int, default=0, show_default=True,
                            help=f"Resample the images N times for 95% intervals of {of} (0: none; 1000 is usual).")(f)  # fmt: skip

    return deco


def recorded(dest: Destination) -> str:
    """The line that says where a recording went."""
    said = []
    if dest.path is not None:
        said.append(f"written to {dest.path}  (open it with: rerun {dest.path})")
    if dest.streams:
        said.append(f"streamed to {'a new viewer' if dest.spawn else 'the viewer at ' + str(dest.connect)}")
    return "recording " + "; ".join(said)


@overload
def destination(
    path: Path | None, connect: str | None, spawn: bool, needed: Literal[True] = True
) -> Destination: ...
@overload
def destination(path: Path | None, connect: str | None, spawn: bool, needed: bool) -> Destination | None: ...
def destination(
    path: Path | None, connect: str | None, spawn: bool, needed: bool = True
) -> Destination | None:
    """Where a command's recording goes; None when there is none to make (``needed`` False)."""
    if path is None and connect is None and not spawn and not needed:
        return None
    dest = Destination(path, viewer_url(connect) if connect is not None else None, spawn)
    dest.check_viewer()
    return dest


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
                        help="How entries find their image (see docs/evaluation.md).")(f)  # fmt: skip


def class_names_option(multiple: bool = False) -> Any:
    """--class-names: a model's own class list, its result ids mapped to MOMA classes by name."""
    more = " Once for every model, or once per --predictions." if multiple else ""
    return click.option("--class-names", "class_names", type=PathType, multiple=multiple,
                        help="The model's class list (data.yaml, a COCO JSON's categories, or classes.txt): "
                        "its ids map to classes by name; other classes are dropped and counted." + more)  # fmt: skip


def link_option(f: Any) -> Any:
    return click.option("--link", type=click.Choice(["auto", "hardlink", "symlink", "copy"]), default="auto",
                        show_default=True, help="How images are placed: auto tries a hard link, a symlink, a copy.")(f)  # fmt: skip


def import_options(f: Any) -> Any:
    """The options every importer takes: class names, what to leave out, how images are placed."""
    f = click.option("--overwrite", is_flag=True, help="Replace OUT if it exists.")(f)
    f = link_option(f)
    f = click.option("--drop-empty-images", is_flag=True,
                     help="Leave out images without annotations (default: kept, scored as COCO scores them).")(f)  # fmt: skip
    f = click.option("--other-classes", type=click.Choice(["refuse", "drop"]), default="refuse", show_default=True,
                     help="A class that is not MOMA's: refuse the file, or drop its annotations (counted).")(f)  # fmt: skip
    return click.option("--class-map", type=PathType,
                        help='JSON {"their name": "our name"}; null leaves that class out.')(f)  # fmt: skip


def import_opts(
    class_map: Path | None, other_classes: str, drop_empty_images: bool, link: str, overwrite: bool
) -> Any:
    from ..importers.common import ImportOptions, OtherClasses, read_class_map
    from ..importers.export import LinkMode

    return ImportOptions(read_class_map(class_map), OtherClasses(other_classes), drop_empty_images,
                         LinkMode(link), overwrite)  # fmt: skip


def import_summary(r: Any) -> None:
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
            click.echo(
                "          image ids renumbered from 1 (the old ids are in dataset.json; eval maps predictions "
                "keyed by them)"
            )
        if r.duplicates_dropped.get(s):
            n = sum(r.duplicates_dropped[s].values())
            click.echo(f"          left out {n} label rows that repeat another row (as Ultralytics does)")
        if r.turned_upright.get(s):
            click.echo(
                f"          stored {r.turned_upright[s]} photos upright (their EXIF orientation applied)"
            )
    for theirs, ours in r.normalised.items():
        click.echo(f"  class {theirs!r} read as {ours!r}")
    warn = f", {r.warnings} warning(s) (see momaviz check)" if r.warnings else ""
    click.echo(f"wrote a MOMA dataset to {r.out}{warn}")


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
    ("--device", str, "auto", "auto: cuda where there is one, else cpu."),
    ("--seed", int, 0, None),
    ("--max-iters", int, None, "Stop after this many iterations."),
    ("--minutes", float, None, "Stop after this much training time."),
    ("--workers", int, 1, "Data-loading worker processes."),
]
