"""``swmr sweep``: many closed-loop plans over a grid of layout parameters, on Dask."""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.markup import escape
from rich.table import Table

from ..errors import ConfigError, SwmrError, quoted
from ..outputs import is_stdout
from .app import app, err, fail, notes, out, warn
from .options import ReplaceReadOnlyOption

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator

    from ..sweep.spec import Parameter, Sweep
    from ..sweep.store import Store
    from ..sweep.target import Answer, Target


@app.command("sweep")
def sweep_command(
    sweep_file: Annotated[
        Path, typer.Argument(metavar="SWEEP", help="Sweep TOML file (see docs/sweep.md).")
    ],
    output: Annotated[
        Path,
        typer.Option(
            "-o", "--output", help="Results to write (.csv or .json); a rerun resumes from it."
        ),
    ],
    target: Annotated[
        str | None,
        typer.Option(
            help='A condition on each row, e.g. "max_position_error <= 0.02": report the least '
            "value of --along meeting it on every reference, per combination of the others."
        ),
    ] = None,
    along: Annotated[
        str | None,
        typer.Option(help="The parameter --target answers for; default the first in \\[vary]."),
    ] = None,
    refine: Annotated[
        str | None,
        typer.Option(
            help="Bisect this parameter's values (assumed monotone: every value above the "
            "least meets the target too) instead of planning them all; needs --target."
        ),
    ] = None,
    workers: Annotated[
        int | None,
        typer.Option(
            min=0,
            help="Worker processes of the local Dask cluster (default: one per core); 0 plans "
            "in this process, without Dask.",
        ),
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option(help="Run on an existing Dask cluster: its scheduler, tcp://HOST:PORT."),
    ] = None,
    fresh: Annotated[
        bool,
        typer.Option("--fresh", help="Plan every row again (ignore an earlier run's rows)."),
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress or table.")] = False,
    replace_read_only: ReplaceReadOnlyOption = False,
) -> None:
    """Plan the closed loop of every point of SWEEP (a base layout with parameters varied)
    along every reference, and write one row per point and reference.

    Rows are written to RESULTS.journal as they finish; Ctrl-C writes the rows so far to the
    results file, and the same command then plans only the rows missing. Exit code 0, 1 when a
    point failed or was lost or a plan broke a limit, 2 for unusable input, 130 on Ctrl-C.
    """
    from ..sweep.spec import load_sweep

    try:
        sweep = load_sweep(sweep_file)
        for line in sweep.model.warnings:
            warn(line)
        _check_output(output, sweep, replace_read_only)
        if scheduler is not None and workers is not None:
            raise ConfigError(
                "sets the local cluster's size; an existing cluster (--scheduler) has its own "
                "workers: drop one of them",
                field="--workers",
            )
        goal, axis = _goal(sweep, target, along, refine)
        search = _search(sweep, goal, axis, refine is not None)
        from ..sweep.store import Store

        store = Store(output, fresh)
        notes([*sweep.notes, *_timed(sweep)])
        interrupted = _run(sweep, search, store, workers, scheduler, quiet)
        found = _write(output, sweep, store, goal, axis, replace_read_only, interrupted)
    except SwmrError as e:
        raise fail(e) from None
    _report(output, sweep, store, goal, axis, found, interrupted, quiet)


def _check_output(output: Path, sweep: Sweep, replace_read_only: bool) -> None:
    """A results file swmr can write and resume from, replacing no input."""
    from ..outputs import check_targets
    from ..sweep.results import FORMATS
    from ..sweep.store import journal_path

    if is_stdout(output) or output.suffix.lower() not in FORMATS:
        raise ConfigError(
            "give a .csv or .json file (a rerun resumes from it)",
            source=str(output),
            field="--output",
        )
    inputs: list[tuple[str | Path, str]] = [
        (sweep.source, "the sweep file"),
        (sweep.layout_path, "the layout"),
    ]
    journal = journal_path(output)
    check_targets([(output, "--output"), (journal, "--output")], inputs, replace_read_only)


def _timed(sweep: Sweep) -> list[str]:
    """A note when rows depend on the machine's speed (a time budget, swept or not)."""
    if not sweep.depends_on_timing:
        return []
    return [
        "planner.time_budget_ms is set: rows depend on the speed of the machine that plans "
        "them (their depends_on_timing column is true)"
    ]


def _goal(
    sweep: Sweep, target: str | None, along: str | None, refine: str | None
) -> tuple[Target | None, Parameter | None]:
    """The target and the parameter it is answered along (checked together)."""
    from ..sweep.target import find_parameter, parse_target

    if target is None:
        if refine is not None or along is not None:
            option = "--refine" if refine is not None else "--along"
            raise ConfigError(f"needs --target (the condition to {option[2:]} for)", field=option)
        return None, None
    goal = parse_target(target)
    axis = find_parameter(
        refine or along or sweep.parameters[0].name,
        sweep.parameters,
        "--refine" if refine else "--along",
    )
    if refine is not None and along is not None:
        other = find_parameter(along, sweep.parameters, "--along")
        if other is not axis:
            raise ConfigError(
                "--refine names the parameter answered along; drop --along", field="--along"
            )
    return goal, axis


def _search(sweep: Sweep, goal: Target | None, axis: Parameter | None, refine: bool) -> Any:
    from ..sweep.target import GridSearch, RefineSearch

    if refine and goal is not None and axis is not None:
        return RefineSearch(sweep, axis, goal)
    return GridSearch(sweep)


def _run(
    sweep: Sweep,
    search: Any,
    store: Store,
    workers: int | None,
    scheduler: str | None,
    quiet: bool,
) -> bool:
    """Plan the rows under a progress bar; True when Ctrl-C stopped it."""
    from .. import __version__
    from ..sweep.run import DaskPool, open_pool, run_sweep

    pool = open_pool(workers, scheduler)
    try:
        if isinstance(pool, DaskPool):
            notes(pool.worker_notes(__version__, os.environ.get("SWMR_PLUGINS")))
        with _bar(quiet, search.expected) as report:
            run_sweep(search, pool, store, report)
    except KeyboardInterrupt:
        return True
    finally:
        pool.close()
        store.close(False)
    return False


def _bar(quiet: bool, total: int) -> Any:
    """A progress bar on stderr (rows done, failed, time left), as a row callback."""
    from contextlib import contextmanager

    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeRemainingColumn,
    )

    @contextmanager
    def bar() -> Iterator[Callable[[dict[str, Any], bool], None]]:
        with Progress(
            TextColumn("sweeping"),
            BarColumn(),
            MofNCompleteColumn(),
            TextColumn("{task.fields[failed]} failed"),
            TimeRemainingColumn(),
            console=err,
            transient=True,
            disable=quiet,
        ) as progress:
            task = progress.add_task("sweep", total=total, failed=0)
            failed = [0]

            def report(row: dict[str, Any], reused: bool) -> None:
                failed[0] += row.get("status") in ("failed", "lost")
                progress.update(task, advance=1, failed=failed[0])

            yield report

    return bar()


def _write(
    output: Path,
    sweep: Sweep,
    store: Store,
    goal: Target | None,
    axis: Parameter | None,
    replace_read_only: bool,
    interrupted: bool,
) -> list[Answer] | None:
    """Write the results file (atomically) from every row so far; the answer to --target."""
    from ..outputs import atomic_write
    from ..sweep.results import ordered, results_text, tally
    from ..sweep.target import answers

    rows = ordered(store.rows, sweep)
    found = None if goal is None or axis is None else answers(rows, sweep, axis, goal)
    atomic_write(output, results_text(output, sweep, rows, goal, axis, found), replace_read_only)
    counts = tally(rows)
    store.close(not interrupted and counts["failed"] == counts["lost"] == 0)
    return found


def _report(
    output: Path,
    sweep: Sweep,
    store: Store,
    goal: Target | None,
    axis: Parameter | None,
    found: list[Answer] | None,
    interrupted: bool,
    quiet: bool,
) -> None:
    """What the sweep did, the answer, and the exit code."""
    from ..sweep.results import ordered, tally

    rows = ordered(store.rows, sweep)
    counts = tally(rows)
    reused = sum(1 for r in store.rows.values() if r["key"] in store.previous)
    said = ", ".join(f"{counts[s]} {s}" for s in ("ok", "invalid", "failed", "lost"))
    done = f"{len(rows)} rows ({said}; {reused} from an earlier run)"
    if interrupted:
        warn(f"interrupted: {done} written to {output}; run the same command to plan the rest")
        raise typer.Exit(code=130)
    if not quiet:
        out.print(
            f"wrote {escape(quoted(output))}: {escape(done)}", highlight=False, soft_wrap=True
        )
        if found is not None and goal is not None and axis is not None:
            _answer_table(found, goal, axis)
    if counts["violating"]:
        warn(
            f"{counts['violating']} plan(s) broke a limit by the audit of swmr check "
            "(violating_steps > 0): a planner fault, please report it",
            severe=True,
        )
    if counts["failed"] or counts["lost"]:
        warn(
            f"{counts['failed'] + counts['lost']} row(s) failed or were lost (see their error "
            "column); run the same command to plan them again"
        )
    if counts["violating"] or counts["failed"] or counts["lost"]:
        raise typer.Exit(code=1)


def _answer_table(found: list[Answer], goal: Target, axis: Parameter) -> None:
    """The least value of ``axis`` per combination of the other parameters."""
    from rich import box

    others = list(found[0].combination) if found else []
    table = Table(
        title=f"least {escape(axis.name)} with {escape(goal.text)} on every reference",
        box=box.SIMPLE_HEAD,
    )
    for name in others:
        table.add_column(escape(name), justify="right")
    table.add_column("least", justify="right")
    table.add_column("planned", justify="right")
    table.add_column("note")
    for a in found:
        note = "" if a.above is None else f"fails again at {a.above:g}: not monotone"
        if a.least is None:
            note = "no planned value meets it"
        least = "-" if a.least is None else f"{a.least:g}"
        table.add_row(*(f"{a.combination[n]:g}" for n in others), least, str(a.planned), note)
    out.print(table)
