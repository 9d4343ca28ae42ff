"""python -m momaviz.cli: the command line."""

from . import main

main()
