"""``python -m adrswarm.cli``: the command line."""

from adrswarm.cli import main

main()
