"""Everything Rerun: entity paths, blueprints, and logging functions that take computed data.

Recordings hold one sequence timeline ``image`` over the images shown (several splits follow each
other on it; each image's ``info`` document names its split). Entity tree::

    /image                          the JPEG bytes as on disk (EncodedImage)
    /info                           per-image markdown: split, file name, id, counts
    /<category>                     static AnnotationContext (class names, colours)
    /<category>/gt/outlines|boxes   ground truth (overlap-safe outlines + boxes)
    /<category>/gt/missed           evaluation: ground truth no prediction matched (FN)
    /<category>/pred/outlines|boxes evaluation: predictions, labelled "class score TP|FP"
    /<category>/check               view --check: annotations with findings
    /pr/<bbox|segm>/<category>/<split>  PR curves as x-y line plots (recall right, precision up)
    /tables, /findings              markdown documents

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
