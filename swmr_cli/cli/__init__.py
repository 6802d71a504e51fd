"""The ``swmr`` command line: one module per command, each importing the planner's stack only
when it runs; the only place where errors become messages and exit codes."""

# the commands, in the order --help lists them
from . import plan, check, plot, plugins, ref, init, bench, sweep, serve, version  # noqa: F401, I001
from .app import app, main

__all__ = ["app", "main"]
