"""Predictions on disk: the one loader (and its writer) for ``PRED_DIR/<split>/<category>.json``.

Every stage that scores, records or analyses predictions takes a loaded ``Predictions``; none reads
prediction files itself. Entries are checked against the split's images and the taxonomy when they
are read (``detections.read_results``), so a stage never sees an entry that does not fit.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import msgspec

from .dataset import GroundTruthHead, annotation_path, read_ground_truth_head
from .detections import CategoryIds, MatchBy, Result, gc_paused, read_results
from .errors import PredictionsError
from .io import sha256_file, write_json_atomic
from .taxonomy import Category, Split

Key = tuple[Split, Category]


class GroundTruthHeads:
    """The ground-truth heads of one dataset, each file read once per run."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self._heads: dict[Key, GroundTruthHead] = {}

    def get(self, split: Split, category: Category) -> GroundTruthHead:
        key = (split, category)
        if key not in self._heads:
            self._heads[key] = read_ground_truth_head(annotation_path(self.root, split, category), category)
        return self._heads[key]


@dataclass
class Predictions:
    """Checked COCO results per (split, category); ``files`` the file each came from (provenance),
    empty for predictions made in this run. A missing key means "no predictions", never "none found"."""

    entries: dict[Key, list[Result]] = field(default_factory=dict)
    files: dict[Key, Path] = field(default_factory=dict)
    from_files: bool = False
    match_by: MatchBy = MatchBy.AUTO  # how the files' entries were matched to images
    category_ids: CategoryIds = CategoryIds.ONE_BASED  # the files' first class id

    def get(self, split: Split, category: Category) -> list[Result] | None:
        return self.entries.get((split, category))

    def __contains__(self, key: Key) -> bool:
        return key in self.entries

    def __iter__(self) -> Iterator[Key]:
        return iter(self.entries)

    def categories(self) -> tuple[Category, ...]:
        """The categories present, in taxonomy order."""
        return tuple(c for c in Category if any(k[1] is c for k in self.entries))


def predictions_file(pred_dir: Path, split: Split, category: Category) -> Path | None:
    """``PRED_DIR/<split>/<category>.json``; the split folder may use either spelling."""
    for name in (split.value, split.display):
        p = Path(pred_dir) / name / f"{category.value}.json"
        if p.is_file():
            return p
    return None


def load_predictions(
    root: str | Path,
    pred_dir: str | Path,
    splits: Iterable[Split],
    categories: Iterable[Category],
    match_by: MatchBy = MatchBy.AUTO,
    heads: GroundTruthHeads | None = None,
    category_ids: CategoryIds = CategoryIds.ONE_BASED,
) -> Predictions:
    """Read and check the predictions files of ``pred_dir`` that exist for ``splits`` x ``categories``
    (``match_by``: how entries find their image; ``category_ids``: 0 for 0-based files)."""
    pred_dir = Path(pred_dir)
    if not pred_dir.is_dir():
        raise PredictionsError(f"{pred_dir}: predictions folder not found")
    heads = heads or GroundTruthHeads(root)
    out = Predictions(from_files=True, match_by=MatchBy(match_by), category_ids=CategoryIds(category_ids))
    cats = tuple(categories)
    for s in splits:
        for c in cats:
            f = predictions_file(pred_dir, s, c)
            if f is None:
                continue
            with gc_paused():
                out.entries[(s, c)] = read_results(f, heads.get(s, c), s, c, out.match_by, out.category_ids)
            out.files[(s, c)] = f
    return out


def file_refs(preds: Predictions) -> dict[str, dict[str, dict[str, object]]]:
    """split -> category -> {path, sha256 (and match_by / category_ids where not the default)} of the
    files the predictions came from."""
    out: dict[str, dict[str, dict[str, object]]] = {}
    extra: dict[str, object] = {}
    if preds.match_by is not MatchBy.AUTO:
        extra["match_by"] = preds.match_by.value
    if preds.category_ids is not CategoryIds.ONE_BASED:
        extra["category_ids"] = int(preds.category_ids)
    for (s, c), f in preds.files.items():
        out.setdefault(s.value, {})[c.value] = {"path": str(f), "sha256": sha256_file(f), **extra}
    return out


def write_predictions(pred_dir: str | Path, preds: Predictions) -> list[Path]:
    """``PRED_DIR/<split>/<category>.json`` (COCO results), one file per (split, category)."""
    paths = []
    for (s, c), res in preds.entries.items():
        p = Path(pred_dir) / s.value / f"{c.value}.json"
        write_json_atomic(p, msgspec.to_builtins(res))
        paths.append(p)
    return paths
