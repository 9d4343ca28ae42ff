"""The ``momaviz`` command line: each command parses, builds one library job, calls it, prints,
and maps library errors to one line and an exit code (``terminal.handle_errors``)."""

from . import data, models, scoring  # noqa: F401  (each adds its commands to the group)
from .app import main

__all__ = ["main"]
