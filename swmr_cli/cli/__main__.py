"""``python -m swmr_cli.cli``: the same as the ``swmr`` command."""

from . import main

main()
