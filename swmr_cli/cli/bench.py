"""``swmr bench``: the planner and the paper's baselines on one closed loop, timed side by side."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich import box
from rich.markup import escape
from rich.table import Table

from ..errors import ConfigError, ReferenceFileError, SwmrError
from ..outputs import is_stdout
from .app import app, err, fail, notes, out
from .options import (
    NoUnwrapOption,
    PlantOption,
    PredictionOption,
    ReplaceReadOnlyOption,
    StartMode,
    int_list,
    load,
    with_motion,
)

if TYPE_CHECKING:
    from rich.console import Console


@app.command("bench")
def bench_command(
    layout: Annotated[Path, typer.Argument(help="Robot layout TOML file.")],
    ref: Annotated[Path, typer.Option("--ref", help="Reference CSV with t,x,y,psi.")],
    start: Annotated[
        StartMode, typer.Option(help="Start on the reference (the paper's setting) or at rest.")
    ] = StartMode.reference,
    methods: Annotated[
        str | None,
        typer.Option(
            help="Comma-separated: proposed, cvxpy, elmpc, elmpc2, ipopt, slsqp (default: all)."
        ),
    ] = None,
    iterations: Annotated[
        str, typer.Option(help="Iteration counts of proposed and cvxpy, e.g. 1,3.")
    ] = "1,3",
    repeat: Annotated[int, typer.Option(min=1, help="Timed rounds per method.")] = 3,
    output: Annotated[
        Path | None, typer.Option("-o", "--output", help="Bench JSON file to write.")
    ] = None,
    markdown_path: Annotated[
        Path | None, typer.Option("--markdown", help="Markdown report to write.")
    ] = None,
    scaling: Annotated[
        bool, typer.Option("--scaling", help="Also time proposed over K and N; fit the growth.")
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress or table.")] = False,
    no_unwrap: NoUnwrapOption = False,
    plant: PlantOption = "exact",
    prediction: PredictionOption = None,
    replace_read_only: ReplaceReadOnlyOption = False,
) -> None:
    """Run the planner and the paper's baselines on one closed loop, timed side by side.

    Every method starts from the same state on the same reference; rounds are interleaved in a
    shuffled order. Executed violations come from the audit of swmr check. Exit code 0, or 2
    for unusable input.
    """
    from .. import bench
    from ..bench.report import report as bench_report
    from ..closed_loop import start_state
    from ..outputs import atomic_write_all, check_targets
    from ..references.samples import load_samples

    piped = any(p is not None and is_stdout(p) for p in (output, markdown_path))
    shown = err if piped else out  # with -o - the table goes to stderr
    try:
        config, model = load(layout)
        model = with_motion(model, plant, prediction)
        counts = int_list(iterations, "--iterations")
        chosen = None if methods is None else [m.strip() for m in methods.split(",") if m.strip()]
        try:
            run, said = bench.select_methods(model, chosen)
        except ConfigError as e:
            if e.field != "--methods":
                e.source = e.source or str(layout)
            raise
        samples = load_samples(ref, model.tau, not no_unwrap, said)
        if samples.shape[0] < 3:
            raise ReferenceFileError(
                "shorter than two planner.tau; give a longer reference", source=str(ref)
            )
        written: list[tuple[str | Path, str]] = [
            (path, field)
            for path, field in ((output, "--output"), (markdown_path, "--markdown"))
            if path is not None
        ]
        check_targets(written, [(layout, "the layout"), (ref, "the reference")], replace_read_only)
        try:  # a start state that breaks a limit is refused before any note is printed
            start_state(model, samples, start.value)
        except SwmrError as e:
            e.source = e.source or (str(ref) if e.field == "--start" else str(layout))
            raise
        notes(said)
        try:
            outcomes, grown = _runs(
                model, samples, start.value, run, counts, repeat, scaling, quiet
            )
        except SwmrError as e:
            e.source = e.source or (str(ref) if e.field == "--start" else str(layout))
            raise
        scenario = bench.report_scenario(
            config, model, layout, ref, samples, start.value, counts, run, repeat
        )
        doc = bench_report(outcomes, scenario, said, grown)
        files = []
        if output is not None:
            files.append((output, bench.json_text(doc)))
        if markdown_path is not None:
            files.append((markdown_path, bench.markdown(doc, outcomes)))
        atomic_write_all(files, replace_read_only)
    except SwmrError as e:
        raise fail(e) from None
    if not quiet:
        _show(shown, model.name, ref, outcomes, grown)


def _runs(
    model: Any,
    samples: Any,
    start: str,
    run: list[str],
    counts: list[int],
    repeat: int,
    scaling: bool,
    quiet: bool,
) -> tuple[list[Any], dict[str, Any] | None]:
    """The timed runs (and the growth runs with ``--scaling``) under a status line on stderr."""
    from rich.progress import Progress, TextColumn, TimeElapsedColumn

    from .. import bench

    with Progress(
        TextColumn("{task.description}"),
        TimeElapsedColumn(),
        console=err,
        transient=True,
        disable=quiet,
    ) as bar:
        task = bar.add_task("bench", total=None)

        def tick(what: str) -> None:
            bar.update(task, description=what)

        outcomes = bench.run_bench(model, samples, start, run, counts, repeat, tick)
        grown = (
            bench.run_scaling(model, samples, start, counts[0], repeat, tick) if scaling else None
        )
    return outcomes, grown


def _show(
    shown: Console, robot: str, ref: Path, outcomes: list[Any], grown: dict[str, Any] | None
) -> None:
    """The bench table (plain text when piped), what each method breaks, the growth fits."""
    from .. import bench

    if shown.is_terminal:
        rows = bench.table_rows(outcomes)
        for title, cols in bench.TABLES:
            table = Table(title=f"swmr bench: {robot} on {ref}: {title}", box=box.SIMPLE_HEAD)
            picks = [bench.COLUMNS.index(c) for c in cols]
            for col in cols:
                table.add_column(escape(col), justify="left" if col == "method" else "right")
            for row in rows:
                table.add_row(*(row[j] for j in picks))
            shown.print(table)
    else:
        shown.print(bench.plain_table(outcomes), highlight=False, soft_wrap=True, markup=False)
    for o in outcomes:
        if o.failed_checks:
            shown.print(
                f"{o.config.label} breaks: {', '.join(o.failed_checks)}",
                highlight=False,
                soft_wrap=True,
                markup=False,
            )
    if grown is not None:
        for axis in ("K", "N"):
            s = grown[axis]
            pts = ", ".join(
                f"{axis}={n}: {v:.3f} ms" for n, v in zip(s["sizes"], s["median_ms"], strict=True)
            )
            shown.print(
                f"growth in {axis} ({s['fixed']}): {pts}; time ~ {axis}^{s['exponent']:.2f}",
                highlight=False,
                soft_wrap=True,
            )
