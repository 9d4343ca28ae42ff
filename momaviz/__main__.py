"""``python -m momaviz`` (also what ``torchrun -m momaviz train ...`` runs)."""

from .cli import main

main()
