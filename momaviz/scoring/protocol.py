"""The evaluation protocols and every threshold they own (one place).

``thesis`` (Sec. 3.5.2): keep detections with score >= 0.5, IoU 0.5, up to 100 detections per image,
AP = mean of COCO's 101-point interpolated precision. ``coco``: no score filter, AP@[.5:.95] too.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Literal

import numpy as np

IouType = Literal["bbox", "segm"]
IOU_TYPES: tuple[IouType, ...] = ("bbox", "segm")
RECALL_THRESHOLDS = np.linspace(0.0, 1.0, 101)
MATCH_IOU = 0.5  # the IoU at which a detection is a true positive (both protocols' operating point)
MAX_DETECTIONS = 100
THESIS_SCORE = 0.5  # the thesis keeps detections with score >= 0.5
# analyze: recall of twin instances at the thesis's threshold and below it
ANALYSIS_THRESHOLDS: tuple[float, ...] = (THESIS_SCORE, 0.3, 0.1)


class Engine(StrEnum):
    """The COCO engine that computes AP: hotcoco (Rust, the default) or pycocotools (the reference)."""

    HOTCOCO = "hotcoco"
    PYCOCOTOOLS = "pycocotools"


class Protocol(StrEnum):
    THESIS = "thesis"
    COCO = "coco"

    @property
    def score_threshold(self) -> float:
        """Detections scoring below this are not evaluated."""
        return THESIS_SCORE if self is Protocol.THESIS else 0.0

    @property
    def predict_threshold(self) -> float:
        """The score down to which a checkpoint predicts for this protocol (the COCO protocol ranks
        every detection: down to torchvision's default 0.05)."""
        return THESIS_SCORE if self is Protocol.THESIS else 0.05

    @property
    def iou_thresholds(self) -> np.ndarray:
        return np.array([MATCH_IOU]) if self is Protocol.THESIS else np.linspace(0.5, 0.95, 10)

    @property
    def operating_threshold(self) -> float:
        """The score threshold at which TP / FP / FN are shown in recordings (the thesis's for both:
        with ``coco`` every detection is ranked, but a picture of all of them says little)."""
        return THESIS_SCORE


# analyze predicts down to half the lowest analysis threshold
ANALYSIS_PREDICT_THRESHOLD = min(ANALYSIS_THRESHOLDS) / 2


class Order(StrEnum):
    """The order a recording shows images in: file order, most errors first, (comparing models)
    most disagreement first, or (the demo) file order after one image that shows the model at its
    best with a mistake still to see (``matching.showcase``)."""

    ID = "id"
    WORST = "worst"
    DISAGREE = "disagree"
    SHOWCASE = "showcase"
