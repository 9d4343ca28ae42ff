"""The ``momaviz`` console script (and ``python -m momaviz``): the CLI, with Ctrl+C at any moment,
the imports before the first command included, ending in one line and exit status 130."""

from __future__ import annotations

import sys

INTERRUPTED = 130  # 128 + SIGINT, what a shell reports for a job ended by Ctrl+C


def run() -> None:
    try:
        from .cli import main  # torch, rerun and click load here: a long moment to press Ctrl+C in

        main()
    except KeyboardInterrupt:  # outside a command (a command says it itself, through handle_errors)
        sys.stderr.write("Error: interrupted\n")
        sys.exit(INTERRUPTED)
