"""The ``momaviz`` group: logging, version; the commands are added by the other modules."""

from __future__ import annotations

import logging
import os

import click

from .. import __version__


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="momaviz")
@click.option("-v", "--verbose", is_flag=True, help="Log progress details to stderr.")
def main(verbose: bool) -> None:
    """Make, check, evaluate and show multi-grasp affordance detection (MOMA / MAD-Net)."""
    # rerun's Rust side logs its own failures (a file writer stopped on a full disk) on stderr; the
    # command says what went wrong in one line. RUST_LOG=warn (or any level) shows them again.
    os.environ.setdefault("RUST_LOG", "off")
    logging.basicConfig(
        level=logging.INFO if verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s"
    )
