"""Why a model fails, and what it would offer a prosthesis: the analysis document of one model's
predictions. Each number comes from a metric of its own module (``scoring.metric``): TIDE errors
(``tide``), confusion (``confusion``), twins (``twin_recall``), AP by slice (``scoring.slices``),
and per split the grasp menus (``menus``). All return data (the typed ``analysis.document``
structs); the report and the recording display them."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

from ..data.dataset import SplitData, load_split
from ..data.taxonomy import CATEGORIES, CLASSES, Category, Split
from ..data.twins import TWIN_IOU
from ..predictions.store import Predictions
from ..scoring.metric import Metric, MetricInputs
from ..scoring.slices import AP_BY_SLICE
from .confusion import CONFUSION
from .document import AnalysisDoc, CategoryAnalysis, ClassNamesInfo, SplitAnalysis
from .menus import menu_scores
from .tide import TIDE
from .twin_recall import TWINS

CATEGORY_METRICS: tuple[Metric[Any], ...] = (TIDE, CONFUSION, TWINS, AP_BY_SLICE)
"""What ``CategoryAnalysis`` holds, one metric a field (``Metric.key``)."""


def analyze(
    root: str | Path,
    preds: Predictions,
    splits: Sequence[Split],
    max_grasps: int = 8,
    progress: Callable[[str], object] | None = None,
    keep_menus: int = 0,
    name: str | None = None,
    datas: Mapping[Split, SplitData] | None = None,
    bootstrap: int = 0,
    seed: int = 0,
    first: Mapping[Split, Sequence[int]] | None = None,
) -> AnalysisDoc:
    """The whole analysis document for one model's predictions (``keep_menus``: also keep the
    predicted menus of that many images per split, for a recording; ``name``: the model's; ``datas``:
    the splits already loaded, else read here; ``bootstrap``, ``seed``: intervals of AP by slice;
    ``first``: per split the images whose menus are kept first)."""
    root = Path(root)
    doc = AnalysisDoc(TWIN_IOU, {}, model=name)
    for s in splits:
        data = datas[s] if datas is not None and s in datas else load_split(root, s)
        sb = SplitAnalysis()
        decoded: dict[Category, dict] = {}  # each file decoded once, from the bytes loaded with the records
        for c in CATEGORIES:
            entries = preds.get(s, c)
            if entries is None:
                continue
            if progress:
                progress(f"{s.display} {c.value}")
            x = MetricInputs(
                data, c, entries, preds.not_evaluated_classes(c), bootstrap, seed, decoded=decoded
            )
            setattr(sb, c.value, CategoryAnalysis(**{m.key: m.compute(x) for m in CATEGORY_METRICS}))
        if all((s, c) in preds for c in CATEGORIES):
            evaluated = data.without_classes(preds.not_evaluated())
            sb.grasp_menu = menu_scores(
                evaluated, {c: preds.get(s, c) or [] for c in CATEGORIES}, max_grasps, keep_menus=keep_menus,
                first=(first or {}).get(s, ()),
            )  # fmt: skip
        doc.splits[s.value] = sb
    if preds.class_names is not None:  # the model's own class list: what was left out
        doc.class_names = ClassNamesInfo(
            str(preds.class_names.path),
            {
                c.value: [CLASSES[c][i] for i in t.missing]
                for c, t in preds.tables.items()
                if t.missing and any((s, c) in preds for s in splits)
            },
            {f"{s.value}/{c.value}": d for (s, c), d in preds.dropped.items()},
        )
    return doc
