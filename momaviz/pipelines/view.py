"""The ``view`` job: a spot-check recording of a dataset, with ``check``'s findings when asked."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..check import check_dataset
from ..dataset import available_splits
from ..destination import Destination
from ..errors import DatasetError, UsageError
from ..progress import Stage, silent
from ..taxonomy import Split


@dataclass
class ViewOutcome:
    images: int
    errors: int | None = None  # with the check: its errors and warnings
    warnings: int | None = None


def run_view(
    root: Path,
    splits: tuple[Split, ...] | None,
    output: Destination | Path,
    limit: int | None = None,
    with_check: bool = False,
    stage: Stage = silent,
    tab: str | None = None,
) -> ViewOutcome:
    """The spot-check recording. With ``with_check`` the findings of ``check`` are drawn (a split
    with defects is still recorded); without it a split ``load_split`` refuses is a one-line error
    that says to add ``--check``."""
    from ..record import record_view

    if limit is not None and limit < 1:
        raise UsageError(f"--limit must be at least 1, got {limit}")
    if not Path(root).is_dir():
        raise DatasetError(f"{root}: dataset folder not found")
    sp = splits or tuple(available_splits(root))
    if not sp:
        raise DatasetError(f"{root}: no MOMA split found")
    report = check_dataset(root, list(sp)) if with_check else None
    findings = report.findings if report is not None else None
    try:
        n = record_view(output, root, sp, limit, findings, progress=stage("view", 0).update, tab=tab)
    except DatasetError as e:
        if with_check:
            raise
        raise DatasetError(f"{e}; add --check to record the split with its findings") from None
    if report is None:
        return ViewOutcome(n)
    return ViewOutcome(n, len(report.errors), len(report.warnings))
