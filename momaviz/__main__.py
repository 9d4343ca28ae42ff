"""``python -m momaviz`` (also what ``torchrun -m momaviz train ...`` runs)."""

from .entry import run

run()
