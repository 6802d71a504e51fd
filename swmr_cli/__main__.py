"""``python -m swmr_cli``: the same as the ``swmr`` command."""

from .cli import main

main()
