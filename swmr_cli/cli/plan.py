"""``swmr plan``: a closed-loop run of a layout along a reference, written as a plan file."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer
from rich.table import Table

from ..errors import ReferenceFileError, SwmrError
from ..outputs import is_stdout
from ..planformat import PlanFormat
from .app import app, err, fail, notes, out, warn
from .options import (
    NoUnwrapOption,
    PlantOption,
    PredictionOption,
    ReplaceReadOnlyOption,
    StartMode,
    load,
    progress,
    with_motion,
)

if TYPE_CHECKING:
    from collections.abc import Callable, Iterator

    from ..closed_loop import PlanRow
    from ..model.build import Model


#: ``--max-error``'s default: the worst position error that passes silently [m].
DEFAULT_MAX_ERROR = 0.25


class Method(StrEnum):
    """Planner of ``swmr plan --method``."""

    proposed = "proposed"
    elmpc = "elmpc"


@app.command("plan")
def plan_command(
    layout: Annotated[Path, typer.Argument(help="Robot layout TOML file.")],
    ref: Annotated[
        Path,
        typer.Option(
            "--ref", help="Reference CSV with t,x,y,psi, a Choreo .traj or a PathPlanner .path."
        ),
    ],
    output: Annotated[
        Path, typer.Option("-o", "--output", help="Plan file to write (.csv, .json, .traj).")
    ] = Path("plan.csv"),
    fmt: Annotated[
        PlanFormat | None,
        typer.Option("--format", help="Plan format (ros writes .json); default: the extension."),
    ] = None,
    choreo_config: Annotated[
        Path | None,
        typer.Option(
            "--choreo-config", help="A .traj or .chor whose robot config a .traj plan carries."
        ),
    ] = None,
    pathplanner_settings: Annotated[
        Path | None,
        typer.Option(
            "--pathplanner-settings",
            help="--ref .path: the robot's settings.json (default: the path's project's).",
        ),
    ] = None,
    start: Annotated[
        StartMode, typer.Option(help="Start at rest or on the reference.")
    ] = StartMode.rest,
    iterations: Annotated[
        int | None, typer.Option(min=1, help="Override planner.max_iterations.")
    ] = None,
    horizon: Annotated[
        int | None, typer.Option(min=2, max=500, help="Override planner.horizon.")
    ] = None,
    method: Annotated[
        Method,
        typer.Option(
            help="proposed (this planner) or elmpc (the paper's e-LMPC baseline; "
            "--iterations = SQP steps, default 1)."
        ),
    ] = Method.proposed,
    predictions: Annotated[
        bool, typer.Option("--predictions", help="Also write every step's planned horizon.")
    ] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress or table.")] = False,
    max_error: Annotated[
        float,
        typer.Option(
            "--max-error", min=0.0, help="Warn when the robot gets further off the path \\[m]."
        ),
    ] = DEFAULT_MAX_ERROR,
    strict: Annotated[
        bool, typer.Option("--strict", help="Exit 1 when the --max-error warning is printed.")
    ] = False,
    no_unwrap: NoUnwrapOption = False,
    explain: Annotated[
        bool,
        typer.Option(
            "--explain",
            help="Re-plan once per binding limit with it relaxed 10 % and report what that "
            "buys (one extra closed-loop run per binding limit; no extra files).",
        ),
    ] = False,
    plant: PlantOption = "exact",
    prediction: PredictionOption = None,
    replace_read_only: ReplaceReadOnlyOption = False,
) -> None:
    """Plan a closed-loop run of LAYOUT along a reference and write the plan.

    -o - writes the plan (CSV or JSON) to standard output; the summary, warnings and progress
    then go to standard error. Exit code 0 on success, 1 when a step had no feasible command
    or a limit was broken (or, with --strict, when the robot got further than --max-error off
    the path), 2 for unusable input.
    """
    from ..baselines.factory import method_planner
    from ..figures.explain import binding_lines
    from ..figures.summary import summary_rows
    from ..figures.verdict import plan_verdict
    from ..plans.formats import check_outputs, interop_inputs, plan_format
    from ..plans.formats import pathplanner_settings as settings_of
    from ..plans.run import write_plan
    from ..references.samples import heading_in_degrees, load_samples

    shown = err if is_stdout(output) else out  # the summary table's console
    unwrapped: list[str] = []
    periods, done = 0, [0]  # the periods, and the last one planned (for what Ctrl-C says)
    try:
        config, model = load(layout)
        model = with_motion(model, plant, prediction)
        if iterations is not None:
            model = model.with_settings(max_iterations=iterations)
        if horizon is not None:
            model = model.with_settings(K=horizon)
        make_planner = method_planner(method.value, model, iterations, str(layout))
        kind = plan_format(fmt, output)
        inputs: list[tuple[str | Path, str]] = [
            (layout, "the layout"),
            (ref, "the reference (--ref)"),
        ]
        if choreo_config is not None:
            inputs.append((choreo_config, "the --choreo-config file"))
        settings = settings_of(ref, pathplanner_settings, ReferenceFileError)
        if settings is not None:
            inputs.append((settings, "the PathPlanner settings"))
        check_outputs(output, kind, predictions, inputs, replace_read_only)
        samples = load_samples(ref, model.tau, not no_unwrap, unwrapped, settings)
        if samples.shape[0] < 2:
            raise ReferenceFileError(
                "shorter than one planner.tau; give a longer reference", source=str(ref)
            )
        degrees = heading_in_degrees(samples, model.spin_ceiling())
        interop = interop_inputs(kind, config, layout, choreo_config)
        periods = samples.shape[0] - 1
        with progress(quiet, periods) as bar:

            def tick(k: int, total: int) -> None:
                done[0] = k
                if bar is not None:
                    bar(k, total)

            run = write_plan(
                config,
                model,
                samples,
                start.value,
                (layout, ref),
                output,
                kind,
                predictions=predictions,
                method=method.value,
                interop=interop,
                progress=tick,
                make_planner=make_planner,
                explain=_explainer(model, quiet) if explain else None,
                replace_read_only=replace_read_only,
                notice=warn,
            )
    except SwmrError as e:
        raise fail(e) from None
    except KeyboardInterrupt:
        warn(
            f"interrupted at k = {done[0]} of {periods}: nothing was written ({output} is as "
            "it was)"
        )
        raise typer.Exit(code=130) from None
    notes(unwrapped)
    if degrees:
        warn(f"{ref}: {degrees}")
    figures = run.figures
    if not quiet:
        table = Table(title=f"{model.name}: {output}")
        table.add_column("figure")
        table.add_column("value", justify="right")
        for name, value in summary_rows(figures):
            table.add_row(name, value)
        shown.print(table)
        for line in binding_lines(figures):
            shown.print(line, highlight=False, soft_wrap=True, markup=False)
    verdict = plan_verdict(
        figures, run.stops, run.accumulated.binding(), max_error, strict, (layout, output)
    )
    for text, severe in verdict.lines:
        warn(text, severe)
    if verdict.code:
        raise typer.Exit(code=verdict.code)


def _explainer(
    model: Model, quiet: bool
) -> Callable[[dict[str, Any], Callable[[Model], Iterator[PlanRow]]], None]:
    """``--explain``: the sensitivity runs (with their own progress bar), filling the binding
    table of the plan's figures."""
    from ..figures.explain import sensitivity

    def explain(figures: dict[str, Any], rows: Callable[[Model], Iterator[PlanRow]]) -> None:
        runs = sum(1 for t in figures["binding"]["terms"] if t["active"])
        with progress(quiet or not runs, runs, "explaining") as tick:
            sensitivity(model, figures, rows, progress=tick)

    return explain
