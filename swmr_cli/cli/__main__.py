"""``python -m swmr_cli.cli``: the same as the ``swmr`` command."""

from . import main

# guarded: a process that re-imports the main module (multiprocessing's spawn, as the local
# Dask cluster of swmr sweep starts its workers) must not run the command again
if __name__ == "__main__":
    main()
