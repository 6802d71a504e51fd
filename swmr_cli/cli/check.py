"""``swmr check``: audit a plan against a layout's limits, independently of the solver."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich import box
from rich.markup import escape
from rich.table import Table

from ..errors import ConfigError, PlanError, PluginError, SwmrError, one_line
from .app import app, fail, out
from .options import (
    load,
)


@app.command()
def check(
    layout: Annotated[Path, typer.Argument(help="Robot layout TOML file.")],
    plan_file: Annotated[
        Path,
        typer.Argument(
            metavar="PLAN", help="Plan CSV or JSON, a Choreo .traj, or a PathPlanner .path."
        ),
    ],
    as_json: Annotated[
        bool,
        typer.Option("--json", help="Print a JSON report (also for unusable input)."),
    ] = False,
    tolerance: Annotated[
        float, typer.Option(help="Relative slack on every limit, 0 to 1 (0 = exact).")
    ] = 0.0,
    every: Annotated[
        bool, typer.Option("--all", help="List every check, not only the failing ones.")
    ] = False,
    plain: Annotated[
        bool,
        typer.Option("--plain", help="Plain aligned text with full numbers (also when piped)."),
    ] = False,
    force: Annotated[
        bool, typer.Option("--force", help="Audit even when the layout is not the plan's.")
    ] = False,
    initial_angles: Annotated[
        str | None,
        typer.Option(
            "--initial-angles",
            help='.traj, .path: wheel angles at t = 0, "a,b,..." \\[rad] in layout order.',
        ),
    ] = None,
    pathplanner_settings: Annotated[
        Path | None,
        typer.Option(
            "--pathplanner-settings",
            help=".path: the robot's settings.json (default: the path's project's).",
        ),
    ] = None,
) -> None:
    """Audit a plan against LAYOUT's limits, independently of the solver.

    Prints one summary line (OK: ... or FAIL: ...), then the failing checks. Exit code 0 when
    every check holds, 1 when something is violated, 2 for unusable input.
    """
    from ..audit.checks import audit
    from ..audit.layout_match import check_layout
    from ..audit.report import COMPACT_COLUMNS
    from ..plans.formats import pathplanner_settings as settings_of
    from ..plans.formats import read_plan_file

    try:
        if not (0.0 <= tolerance <= 1.0):
            raise ConfigError(
                f"{tolerance!r} is not in [0, 1]; give a relative slack such as 1e-6",
                field="--tolerance",
            )
        _, model = load(layout)
        settings = settings_of(plan_file, pathplanner_settings, PlanError)
        plan = read_plan_file(plan_file, model, initial_angles, settings)
        if not force:
            check_layout(model, plan)
        try:
            report = audit(model, plan, tolerance)
        except PluginError as e:  # a term of the layout broke its contract on this plan
            e.source = e.source or str(layout)
            raise
    except SwmrError as e:
        if as_json:
            sys.stdout.write(json.dumps({"ok": False, "error": e.one_line()}, indent=1) + "\n")
            raise typer.Exit(code=2) from None
        raise fail(e) from None
    if as_json:
        sys.stdout.write(json.dumps(report.to_dict(), indent=1) + "\n")
    elif plain or not sys.stdout.isatty():
        sys.stdout.write(report.plain(every))
    else:
        style = "green" if report.ok else "bold red"
        out.print(f"[{style}]{escape(report.summary())}[/]", highlight=False, soft_wrap=True)
        pairs = zip(report.rows(), report.checks, strict=True)
        rows = [c for _, c in pairs if every or not c.ok]
        if rows:
            cells = [c.compact_row() for c in rows]
            table = Table(
                title=f"{plan_file} against {layout}", box=box.SIMPLE_HEAD, pad_edge=False
            )
            for j, col in enumerate(COMPACT_COLUMNS):  # one line per check, 80 columns
                table.add_column(col, no_wrap=True, justify="left" if j == 0 else "right")
            for res, row in zip(rows, cells, strict=True):
                table.add_row(*(escape(c) for c in row), style=None if res.ok else "bold red")
            out.print(table)
            if any(c.derived for c in rows):
                out.print("*: on angles derived from the velocities (no angle column)")
        for note in report.notes:
            out.print(f"note: {escape(one_line(note))}", highlight=False, soft_wrap=True)
    if not report.ok:
        raise typer.Exit(code=1)
