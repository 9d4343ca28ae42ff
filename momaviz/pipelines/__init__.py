"""The jobs the commands and the demo run: each checks its inputs before any work, then calls the
stages in order and returns what it made. Nothing here prints; progress goes to a ``Stage``.

One module per job (``evaluation``, ``compare``, ``analysis``, ``view``, ``train``, ``detect``),
``predict`` for the prediction stage they share and ``common`` for the checks they share."""

from .analysis import AnalysisJob, AnalysisOutcome, run_analysis
from .compare import CompareJob, CompareOutcome, run_compare
from .evaluation import (
    EvalJob,
    EvalOutcome,
    evaluate_dir,
    record_eval,
    run_eval,
    run_map_eval,
    semantic_section,
)
from .predict import ModelSource, predict, run_predict
from .view import ViewOutcome, run_view

__all__ = [
    "AnalysisJob",
    "AnalysisOutcome",
    "CompareJob",
    "CompareOutcome",
    "EvalJob",
    "EvalOutcome",
    "ModelSource",
    "ViewOutcome",
    "evaluate_dir",
    "predict",
    "record_eval",
    "run_analysis",
    "run_compare",
    "run_eval",
    "run_map_eval",
    "run_predict",
    "run_view",
    "semantic_section",
]
