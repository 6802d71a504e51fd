"""The ``swmr`` command line; the only place where errors become messages and exit codes."""

from __future__ import annotations

import sys
from enum import StrEnum
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from . import __version__
from .config import load_config
from .errors import ConfigError, ReferenceFileError, SwmrError
from .model import Model, build_model
from .planio import write_plan_csv
from .reference import paper_bezier, read_reference, resample
from .simulate import Simulation, simulate
from .terms import Trajectory

app = typer.Typer(add_completion=False, no_args_is_help=True, help=__doc__)
out = Console()
err = Console(stderr=True)


class Start(StrEnum):
    """Initial state of ``swmr plan``."""

    rest = "rest"
    reference = "reference"


def _fail(error: SwmrError) -> typer.Exit:
    err.print(f"[bold red]error:[/] {error.one_line()}", highlight=False, soft_wrap=True)
    return typer.Exit(code=2)


def summary(model: Model, sim: Simulation) -> list[tuple[str, str]]:
    """The figures of a finished plan, as (name, value) rows."""
    rows = [("steps", str(sim.t.size - 1))]
    opts = model.cost.options
    q, r = getattr(opts, "q", None), getattr(opts, "r", None)
    if q is not None and r is not None:
        rows.append(("metric (21)", f"{sim.metric(np.array(q), np.array(r)):.4f}"))
    rate = np.abs(sim.rates).max() / model.steer_rate
    rows.append(("worst steering rate", f"{100 * rate:.4f} % of limit"))
    traj = Trajectory(
        sim.nu[1:], np.diff(sim.nu, axis=0), sim.poses[1:], model.positions, model.tau
    )
    worst: dict[str, float] = {}
    for term in model.constraints:
        for ev in term.evaluate(traj):
            key = ev.name.split("[")[0]
            use = float(np.max(ev.used)) / ev.limit if ev.limit else float(np.max(ev.used))
            worst[key] = max(worst.get(key, -np.inf), use)
    for key, use in worst.items():
        rows.append((f"worst {key}", f"{100 * use:.4f} % of limit"))
    ms = sim.solve_ms[1:]
    if ms.size:
        rows.append(("solve ms median / p90", f"{np.median(ms):.3f} / {np.percentile(ms, 90):.3f}"))
        rows.append(("iterations mean", f"{sim.iterations[1:].mean():.2f}"))
    return rows


@app.command()
def plan(
    layout: Annotated[Path, typer.Argument(help="Robot layout TOML file.")],
    ref: Annotated[Path, typer.Option("--ref", help="Reference CSV with t,x,y,psi.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="Plan file to write.")] = Path(
        "plan.csv"
    ),
    start: Annotated[Start, typer.Option(help="Start at rest or on the reference.")] = Start.rest,
    iterations: Annotated[
        int | None, typer.Option(min=1, help="Override planner.max_iterations.")
    ] = None,
    horizon: Annotated[int | None, typer.Option(min=1, help="Override planner.horizon.")] = None,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress or table.")] = False,
) -> None:
    """Plan a closed-loop run of LAYOUT along a reference and write the plan CSV."""
    try:
        model = build_model(load_config(layout), str(layout))
        if iterations is not None:
            model = model.with_settings(max_iterations=iterations)
        if horizon is not None:
            model = model.with_settings(K=horizon)
        samples = resample(read_reference(ref), model.tau)
        if samples.shape[0] < 2:
            raise ReferenceFileError(
                "shorter than one planner.tau; give a longer reference", source=str(ref)
            )
        if output.suffix.lower() not in (".csv", ""):
            raise ConfigError(
                "only .csv plans are written by this version; use -o NAME.csv",
                source=str(output),
                field="--output",
            )
        if not output.parent.exists():
            raise ConfigError(
                "folder does not exist; create it or choose another -o",
                source=str(output.parent),
                field="--output",
            )
        if quiet:
            sim = simulate(model, samples, start.value)
        else:
            with Progress(
                TextColumn("planning"),
                BarColumn(),
                MofNCompleteColumn(),
                TimeElapsedColumn(),
                console=err,
                transient=True,
            ) as bar:
                task = bar.add_task("plan", total=samples.shape[0] - 1)
                sim = simulate(
                    model,
                    samples,
                    start.value,
                    progress=lambda done, _t: bar.update(task, completed=done),
                )
        write_plan_csv(output, sim, model.wheel_names)
    except SwmrError as e:
        raise _fail(e) from None
    if not quiet:
        table = Table(title=f"{model.name}: {output}")
        table.add_column("figure")
        table.add_column("value", justify="right")
        for name, value in summary(model, sim):
            table.add_row(name, value)
        out.print(table)


@app.command("ref")
def ref_cmd(
    name: Annotated[str, typer.Argument(help="Generator: paper-bezier.")],
    output: Annotated[Path, typer.Option("-o", "--output", help="CSV file to write.")],
) -> None:
    """Write a reference trajectory CSV (t,x,y,psi)."""
    from .planio import atomic_write

    if name != "paper-bezier":
        raise _fail(SwmrError(f"unknown generator {name!r}; use paper-bezier", field="NAME"))
    data = paper_bezier()
    lines = ["t,x,y,psi"] + [",".join(f"{v:.9f}" for v in row) for row in data]
    atomic_write(output, "\n".join(lines) + "\n")


@app.command()
def version() -> None:
    """Print the version."""
    out.print(__version__)


def main() -> None:
    """Console-script entry point."""
    sys.exit(app())
