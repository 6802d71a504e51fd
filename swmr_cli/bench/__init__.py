"""`swmr bench`: the planner and the paper's baselines on one closed loop, timed side by side."""

from .methods import METHODS, select_methods
from .report import (
    COLUMNS,
    TABLES,
    json_text,
    markdown,
    plain_table,
    report_scenario,
    table_rows,
)
from .run import run_bench
from .scaling import run_scaling

__all__ = [
    "COLUMNS",
    "METHODS",
    "TABLES",
    "json_text",
    "markdown",
    "plain_table",
    "report_scenario",
    "run_bench",
    "run_scaling",
    "select_methods",
    "table_rows",
]
