"""One home per metric: every number of the results and analysis documents that is computed per
split and category comes from a ``Metric``, one module each (``analysis.tide``,
``analysis.confusion``, ``analysis.twin_recall``, ``scoring.slices``, ``scoring.semantic``).

A metric takes the same inputs (``MetricInputs``: the split's loaded records, one category's
checked predictions, the classes not evaluated, the bootstrap's settings and the score threshold)
and returns a typed block of its document; ``key`` names the block's field. The drivers
(``analysis.analyze.analyze``, ``pipelines.evaluation``) call each metric of their list; ``report``
and ``record`` read the blocks by attribute and compute nothing. Adding a metric: its module (a
``Metric``) and its test, the block's field in ``analysis/document.py`` or ``scoring/results.py``,
one entry in the driver's list, one line in ``report`` and in ``record`` to show it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Protocol, TypeVar

from ..data.dataset import SplitData
from ..data.taxonomy import Category
from ..predictions.detections import Result
from .protocol import THESIS_SCORE

B_co = TypeVar("B_co", covariant=True)


@dataclass(frozen=True)
class MetricInputs:
    """What a metric of one split and category is computed from.

    ``data``: the split's records (``SplitData``, loaded once per command); ``entries``: the
    category's checked predictions (``Result``, boxes xywh, 1-based class ids); ``drop``: 0-based
    classes the model's class list lacks (not evaluated); ``bootstrap`` resamples of the images with
    ``seed`` (0: no intervals); ``score_threshold``: the operating point; ``decoded``: the split's
    files as COCO dicts (``SplitData.coco``), shared by the inputs of one split so each file is
    decoded once for every metric and category."""

    data: SplitData
    category: Category
    entries: Sequence[Result]
    drop: tuple[int, ...] = ()
    bootstrap: int = 0
    seed: int = 0
    score_threshold: float = THESIS_SCORE
    decoded: dict[Category, dict] = field(default_factory=dict)

    def coco(self, category: Category) -> dict:
        """``category``'s ground-truth file as a COCO dict with the taxonomy's ids."""
        if category not in self.decoded:
            self.decoded[category] = self.data.coco(category)
        return self.decoded[category]

    @property
    def gt(self) -> dict:
        return self.coco(self.category)

    @property
    def objects_gt(self) -> dict:
        """The objects file: every category's slices by parent object read it."""
        return self.coco(Category.OBJECTS)


class Metric(Protocol[B_co]):
    """A metric: ``key``, the field of its document block it fills, and ``compute``."""

    @property
    def key(self) -> str: ...

    def compute(self, x: MetricInputs) -> B_co: ...
