"""The training recording (``momaviz curves``): loss per epoch of one or more runs."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import rerun as rr
import rerun.blueprint as rrb

from ..training.curves import LossCurve
from .frames import Frames
from .plots import MODEL_COLORS, log_grid, loss_grid
from .save import PANELS, Destination, new_recording, save


def record_curves(out: str | Path | Destination, curves: Sequence[LossCurve]) -> int:
    """Train and Val-S1 loss per epoch of ``curves``, one colour per run; returns the runs drawn."""
    rec = new_recording("curves", "|".join(c.name for c in curves))
    grid = loss_grid(curves, [MODEL_COLORS[k % len(MODEL_COLORS)] for k in range(len(curves))])

    def fill(rec: rr.RecordingStream, frames: Frames) -> None:
        log_grid(rec, grid)

    bp = rrb.Blueprint(grid.view("loss per epoch (Figs. 4.1-4.3)"), *PANELS)
    save(Destination.of(out), rec, bp, fill)
    return len(curves)
