"""Everything Rerun: entity paths, blueprints, and logging functions that take computed data.

Recordings hold one sequence timeline ``image`` over the images shown (several splits follow each
other on it; each image's ``info`` document names its split). Entity tree::

    /image                              the JPEG bytes as on disk (EncodedImage)
    /info                               per-image markdown: split, file, counts, what went wrong
    /<category>                         static AnnotationContext (class names, colours)
    /<category>/gt/boxes|errors         ground truth: quiet boxes (hover) and labelled ones (FN, findings)
    /<category>/pred/boxes|errors       evaluation: predictions (TP quiet, FP labelled with the score)
    /model<k>/<category>/pred/...       compare: model k's layer
    /fill                               static Transform3D: fill canvas -> image pixels
    /fill/<layer path>                  the layer's fill PNG (translucent class fills, coded outlines)
    /legend                             static: the TP / FP / FN code and the class colours
    /pr/<bbox|segm>, /counts, /loss     static grids of plots (curves, bars), frames under .../axes
    /tables, /findings                  markdown documents

Rerun stamps every row with a time-based unique id, so two recordings of the same data differ in
those ids only: the recording id, the timeline and every logged value are fixed.
"""

from .analysis import menu_label, record_analysis
from .common import new_recording
from .compare import record_comparison
from .detections import record_detections
from .evaluation import record_evaluation
from .training import record_curves
from .view import record_view

__all__ = [
    "menu_label",
    "new_recording",
    "record_analysis",
    "record_comparison",
    "record_curves",
    "record_detections",
    "record_evaluation",
    "record_view",
]
