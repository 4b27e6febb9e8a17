"""``python -m adrswarm``: the command line."""

from adrswarm.cli import main

main()
