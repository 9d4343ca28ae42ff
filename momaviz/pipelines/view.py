"""The ``view`` job: a spot-check recording of a dataset, with ``check``'s findings when asked."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..data.check import check_dataset
from ..data.dataset import available_splits, load_split
from ..data.taxonomy import Split
from ..errors import DatasetError, UsageError
from ..progress import Stage, silent
from ..record.destination import Destination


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
    from ..record.view import record_view

    if limit is not None and limit < 1:
        raise UsageError(f"--limit must be at least 1, got {limit}")
    if not Path(root).is_dir():
        raise DatasetError(f"{root}: dataset folder not found")
    sp = splits or tuple(available_splits(root))
    if not sp:
        raise DatasetError(f"{root}: no MOMA split found")
    if with_check:  # the check's loaded splits (read leniently, to show their defects) are recorded
        report = check_dataset(root, list(sp))
        findings, datas = report.findings, [s.data for s in report.splits if s.data is not None]
    else:
        report, findings = None, None
        try:
            datas = [load_split(root, s) for s in sp]
        except DatasetError as e:
            raise DatasetError(f"{e}; add --check to record the split with its findings") from None
    n = record_view(output, datas, limit, findings, progress=stage("view", 0).update, tab=tab)
    if report is None:
        return ViewOutcome(n)
    return ViewOutcome(n, len(report.errors), len(report.warnings))
