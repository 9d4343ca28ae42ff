"""The skeleton of a recording of matched images (``eval --rrd``, ``compare``): the class contexts
and the code legend, the static plot grids and the tables, then one frame per image in the order
given (fills painted in worker processes), saved or streamed to its destination."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TypeVar

import rerun as rr
import rerun.blueprint as rrb

from . import painters
from .frames import Frame, Frames, log_frames
from .legend import log_legend
from .plots import Grid, log_grid
from .save import Destination, save
from .style import TABLES, Code, log_contexts

J = TypeVar("J")


def save_matched(
    out: str | Path | Destination,
    rec: rr.RecordingStream,
    bp: rrb.Blueprint,
    codes: Sequence[Code],
    grids: Sequence[Grid],
    tables_md: str,
    jobs: Sequence[J],
    frame: Callable[[tuple[int, J]], Frame],
    progress: Callable[[int], object] | None = None,
    tab: str | None = None,
    opens_on_first: bool = False,
) -> int:
    """Record ``jobs`` (``frame((k, job))`` draws the k-th) with the static part into ``out``, laid
    out by ``bp``; returns the images logged. ``opens_on_first``: the viewer opens on the first job
    (a ranking, or an order whose first image is the one to see), not the last."""
    n = 0

    def fill(rec: rr.RecordingStream, frames: Frames) -> None:
        nonlocal n
        log_contexts(rec)
        log_legend(rec, codes)
        for g in grids:
            log_grid(rec, g)
        rec.log(TABLES, rr.TextDocument(tables_md, media_type=rr.MediaType.MARKDOWN), static=True)
        n = log_frames(frames, map(frame, enumerate(jobs)), painters.workers_for(len(jobs)), progress,
                       len(jobs) if opens_on_first else None)  # fmt: skip

    save(Destination.of(out), rec, bp, fill, tab)
    return n
