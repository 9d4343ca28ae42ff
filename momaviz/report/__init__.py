"""Every table momaviz prints or writes: the thesis's Tables 4.1-4.9 (``thesis``) and the terminal /
markdown summaries of results, check and analysis reports (``text``)."""

from .text import analysis_markdown, check_text, results_markdown, results_text
from .thesis import (
    Format,
    ModelRow,
    build_tables,
    render,
    rows_from_results,
    rows_from_thesis,
    thesis_reference,
)

__all__ = [
    "Format",
    "ModelRow",
    "analysis_markdown",
    "build_tables",
    "check_text",
    "render",
    "results_markdown",
    "results_text",
    "rows_from_results",
    "rows_from_thesis",
    "thesis_reference",
]
