"""The ``swmr`` command line; the only place where errors become messages and exit codes."""

from __future__ import annotations

import io
import json
import os
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from . import __version__
from .config import Config, load_config
from .errors import (
    ConfigError,
    OutputError,
    PluginError,
    ReferenceFileError,
    SwmrError,
    Terminated,
    one_line,
    quoted,
)
from .explain import binding_lines, sensitivity
from .model import Model, build_model
from .planio import (
    PlanWriter,
    atomic_write,
    atomic_write_all,
    is_stdout,
    predictions_csv,
    predictions_path,
    refuse_overwriting_inputs,
    writable_target,
)
from .reference import read_reference, resample, unwrap_psi
from .simulate import PlanRow, Rows, Simulation, blocks, closed_loop, collect, start_state
from .status import First, Status
from .summary import (
    BINDING_USE,
    DEFAULT_MAX_ERROR,
    LimitUse,
    PlanFigures,
    percent,
    plan_summary,
    summary_rows,
    violation_lines,
)

#: The options of ``plan`` and ``bench`` that choose the motion model (see motion.py).
PlantOption = Annotated[
    str,
    typer.Option(
        "--plant",
        help="How the simulated robot moves over a period: exact (the SE(2) exponential, an "
        "arc) or euler (forward Euler, the paper's setting).",
    ),
]
PredictionOption = Annotated[
    str | None,
    typer.Option(
        "--prediction",
        help="Override planner.prediction: exact (the plant's arcs along the plan's "
        "headings) or first_order (eq. 19, the paper's).",
    ),
]

#: The option of every command that writes files: replace a file whose mode has no write bit.
ReplaceReadOnlyOption = Annotated[
    bool,
    typer.Option(
        "--replace-read-only",
        help="Replace an output file even when its mode has no write bit (it keeps its mode).",
    ),
]

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Feasible real-time motion planning for steerable-wheeled mobile robots.",
)
out = Console()
err = Console(stderr=True)


@app.callback()
def _numbers_stay_quiet() -> None:
    """Every command: numpy's floating-point warnings (an overflow in a plan with 1e308 in
    it, a request's huge velocity) are not the user's business; the code checks finiteness
    where it matters, and what reaches the user is a message of its own."""
    np.seterr(all="ignore")


def _flags_take_no_value() -> None:
    """Show flags (--json, --quiet, --help, ...) in --help without a value type: recent typer
    labels them ``<bool>`` as if they took one."""
    from typer.core import TyperOption

    shown = getattr(TyperOption, "display_type_rich", None)
    if shown is None:  # an older typer, which shows no type for flags
        return

    def display_type_rich(self: TyperOption, ctx: Any) -> str | None:
        if self.is_flag and self.metavar is None:
            return None
        return shown(self, ctx)  # type: ignore[no-any-return]

    TyperOption.display_type_rich = display_type_rich  # type: ignore[method-assign]


_flags_take_no_value()


class Start(StrEnum):
    """Initial state of ``swmr plan``."""

    rest = "rest"
    reference = "reference"


class Format(StrEnum):
    """Plan file format."""

    csv = "csv"
    json = "json"
    traj = "traj"
    ros = "ros"


class Method(StrEnum):
    """Planner of ``swmr plan --method``."""

    proposed = "proposed"
    elmpc = "elmpc"


def _fail(error: SwmrError) -> typer.Exit:
    err.print(f"[bold red]error:[/] {escape(error.one_line())}", highlight=False, soft_wrap=True)
    return typer.Exit(code=2)


def _load(layout: Path) -> tuple[Config, Model]:
    config = load_config(layout)
    model = build_model(config, str(layout))
    for warning in model.warnings:  # one line each, before anything the command prints
        err.print(
            f"[bold yellow]warning:[/] {escape(one_line(warning))}", highlight=False, soft_wrap=True
        )
    return config, model


def summary(model: Model, sim: Simulation) -> list[tuple[str, str]]:
    """The figures of a finished plan, as (name, value) rows (see ``summary.plan_summary``)."""
    return summary_rows(plan_summary(model, sim))


def _header(
    config: Config, model: Model, start: str, ref: Path, figures: dict[str, Any]
) -> dict[str, Any]:
    return {
        "version": __version__,
        "robot": {
            "name": model.name,
            "wheels": [
                {"name": n, "position": [float(v) for v in model.positions[i]]}
                for i, n in enumerate(model.wheel_names)
            ],
        },
        "limits": config.limits.model_dump(),
        "planner": {
            "tau": model.tau,
            "horizon": model.K,
            "max_iterations": model.max_iterations,
            "rho": model.rho,
            "tolerance": model.tolerance,
            "time_budget_ms": model.time_budget_ms,
            "prediction": model.prediction,
        },
        "plant": model.plant,
        "cost": [
            c.model_dump()
            for c in (config.cost if isinstance(config.cost, list) else [config.cost])
        ],
        "constraints": [c.model_dump() for c in config.constraints],
        "start": start,
        "reference": str(ref),
        "summary": figures,
    }


#: Rows that ``swmr plan`` writes and summarises at a time (its memory does not grow with T).
PLAN_BLOCK = 256


def _closed_loop(
    model: Model,
    samples: np.ndarray,
    start: str,
    sources: tuple[str, str],
    progress: Any = None,
    make_planner: Any = None,
) -> Iterator[PlanRow]:
    """closed_loop(), naming the file an error is about: (layout, reference)."""
    try:
        rows = closed_loop(model, samples, start, progress, make_planner=make_planner)
    except SwmrError as e:
        e.source = e.source or (sources[1] if e.field == "--start" else sources[0])
        raise
    return _naming(rows, sources[0])


def _naming(rows: Iterator[PlanRow], layout: str) -> Iterator[PlanRow]:
    """The rows; an error while planning them names the layout."""
    try:
        yield from rows
    except SwmrError as e:
        e.source = e.source or layout
        raise


@contextmanager
def _progress(
    quiet: bool, total: int, label: str = "planning"
) -> Iterator[Callable[[int, int], None] | None]:
    """A progress bar on stderr (none with --quiet), as a (done, total) callback."""
    if quiet:
        yield None
        return
    with Progress(
        TextColumn(label),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=err,
        transient=True,
    ) as bar:
        task = bar.add_task("plan", total=total)
        yield lambda done, _t: bar.update(task, completed=done)


class _Stops:
    """Steps with no feasible command: how many, and the first."""

    def __init__(self) -> None:
        self.count = 0
        self.first: int | None = None
        self.periods = 0  # planned periods (row 0 is the start)
        self.failed = 0  # periods in which the solver failed or nothing was feasible
        self.limits: dict[str, int] = {}  # per limit named by an infeasible status, periods

    def add(self, rows: Rows) -> None:
        for k, s in zip(rows.k.tolist(), rows.status, strict=True):
            parsed = Status.parse(s)
            if parsed.first is First.START:
                continue
            self.periods += 1
            self.failed += parsed.failed
            if not parsed.feasible_command:
                self.count += 1
                self.first = k if self.first is None else self.first
                for name in parsed.limits:
                    self.limits[name] = self.limits.get(name, 0) + 1

    def named(self) -> str:
        """The limits that made periods infeasible, with their counts, most first."""
        ranked = sorted(self.limits.items(), key=lambda kv: (-kv[1], kv[0]))
        return ", ".join(f"{name} in {n}" for name, n in ranked)

    @property
    def mostly_failed(self) -> bool:
        """More than half the periods failed: the plan says little about the planner."""
        return 2 * self.failed > self.periods


@app.command()
def plan(
    layout: Annotated[Path, typer.Argument(help="Robot layout TOML file.")],
    ref: Annotated[
        Path, typer.Option("--ref", help="Reference CSV with t,x,y,psi, or a Choreo .traj.")
    ],
    output: Annotated[
        Path, typer.Option("-o", "--output", help="Plan file to write (.csv, .json, .traj).")
    ] = Path("plan.csv"),
    fmt: Annotated[
        Format | None,
        typer.Option("--format", help="Plan format (ros writes .json); default: the extension."),
    ] = None,
    choreo_config: Annotated[
        Path | None,
        typer.Option(
            "--choreo-config", help="A .traj or .chor whose robot config a .traj plan carries."
        ),
    ] = None,
    start: Annotated[Start, typer.Option(help="Start at rest or on the reference.")] = Start.rest,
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
    no_unwrap: Annotated[bool, typer.Option("--no-unwrap", help=_NO_UNWRAP_HELP)] = False,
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
    (or, with --strict, when the robot got further than --max-error off the path), 2 for
    unusable input.
    """
    shown = err if is_stdout(output) else out  # the summary table's console
    unwrapped: list[str] = []
    try:
        config, model = _load(layout)
        model = _motion(model, plant, prediction)
        if iterations is not None:
            model = model.with_settings(max_iterations=iterations)
        if horizon is not None:
            model = model.with_settings(K=horizon)
        make_planner = _method_planner(method.value, model, iterations, layout)
        kind = _plan_format(fmt, output)
        _plan_outputs(output, kind, predictions, layout, ref, choreo_config, replace_read_only)
        try:
            samples = _reference(ref, model.tau, not no_unwrap, unwrapped)
        except ReferenceFileError as e:
            e.source = e.source or str(ref)
            raise
        if samples.shape[0] < 2:
            raise ReferenceFileError(
                "shorter than one planner.tau; give a longer reference", source=str(ref)
            )
        interop = _interop_inputs(kind, config, layout, choreo_config)
        if not output.parent.exists():
            raise ConfigError(
                "folder does not exist; create it or choose another -o",
                source=str(output.parent),
                field="--output",
            )
        acc, stops = PlanFigures(model), _Stops()
        sources = (str(layout), str(ref))
        with _progress(quiet, samples.shape[0] - 1) as progress:
            rows = _closed_loop(model, samples, start.value, sources, progress, make_planner)
            if kind in (Format.csv, Format.json):
                # streamed: rows go to the file block by block and into the summary; the
                # JSON header (with the summary) comes last
                json_format = kind is Format.json
                with PlanWriter(
                    output, model.wheel_names, json_format, predictions, replace_read_only
                ) as w:
                    for block in blocks(rows, PLAN_BLOCK, model.K):
                        w.write(block)
                        acc.add(block)
                        stops.add(block)
                    figures = acc.result()
                    if explain:
                        _explain(model, figures, samples, start.value, sources, make_planner, quiet)
                    header = _header(config, model, start.value, ref, figures)
                    header["method"] = method.value
                    w.commit(header)
            else:  # .traj and ROS documents are built from the whole run
                sim = collect(rows, model.K)
                acc.add(sim.rows())
                stops.add(sim.rows())
                figures = acc.result()
                if explain:
                    _explain(model, figures, samples, start.value, sources, make_planner, quiet)
                files = [(output, _interop_text(kind, config, model, sim, output, interop))]
                if predictions:
                    files.append((predictions_path(output), predictions_csv(sim)))
                atomic_write_all(files, replace_read_only)
    except SwmrError as e:
        raise _fail(e) from None
    _notes(unwrapped)
    if not quiet:
        table = Table(title=f"{model.name}: {output}")
        table.add_column("figure")
        table.add_column("value", justify="right")
        for name, value in summary_rows(figures):
            table.add_row(name, value)
        shown.print(table)
        for line in binding_lines(figures):
            shown.print(line, highlight=False, soft_wrap=True, markup=False)
    off = _tracking_warning(figures, acc.binding(), max_error)
    if off:
        err.print(
            f"[bold yellow]warning:[/] {escape(one_line(off))}", highlight=False, soft_wrap=True
        )
    broken = violation_lines(figures)
    if broken and not stops.count:
        # every row the planner commands passes its exact check: a broken limit is a bug, or
        # a baseline's (--method elmpc plans may break limits by design)
        err.print(
            f"[bold red]error:[/] the plan breaks {len(broken)} limit(s): "
            f"{escape('; '.join(broken))}; run swmr check {escape(quoted(layout))} "
            f"{escape(quoted(output))}",
            highlight=False,
            soft_wrap=True,
        )
        raise typer.Exit(code=1)
    if stops.count:
        why = f"; made infeasible by {escape(stops.named())}" if stops.limits else ""
        err.print(
            f"[bold red]warning:[/] {stops.count} step(s) had no feasible command (first: "
            f"k = {stops.first}{why}); the planner commanded a stop there and the plan breaks "
            f"a limit: run swmr check {escape(quoted(layout))} {escape(quoted(output))}",
            highlight=False,
            soft_wrap=True,
        )
        raise typer.Exit(code=1)
    if stops.mostly_failed:
        err.print(
            f"[bold red]warning:[/] the solver failed in {stops.failed} of {stops.periods} "
            "periods (status solver_failed); every command is feasible, but the plan is not "
            "the planner's: check the layout's limits and the reference",
            highlight=False,
            soft_wrap=True,
        )
        raise typer.Exit(code=1)
    if off and strict:
        raise typer.Exit(code=1)


def _explain(
    model: Model,
    figures: dict[str, Any],
    samples: np.ndarray,
    start: str,
    sources: tuple[str, str],
    make_planner: Any,
    quiet: bool,
) -> None:
    """``--explain``: the sensitivity runs, filling the binding table of ``figures``."""
    runs = sum(1 for t in figures["binding"]["terms"] if t["active"])

    def rows(relaxed: Model) -> Iterator[PlanRow]:
        return _closed_loop(relaxed, samples, start, sources, make_planner=make_planner)

    with _progress(quiet or not runs, runs, "explaining") as progress:
        sensitivity(model, figures, rows, progress=progress)


def _motion(model: Model, plant: str, prediction: str | None) -> Model:
    """The model with the --plant and --prediction values, checked (a bad one is a one-line
    error naming the option, exit 2)."""
    from .motion import PLANTS, PREDICTIONS

    for option, value, allowed in (
        ("--plant", plant, PLANTS),
        ("--prediction", prediction, PREDICTIONS),
    ):
        if value is not None and value not in allowed:
            what = option.lstrip("-")
            raise ConfigError(
                f"{value!r} is not a {what}; use {' or '.join(allowed)}", field=option
            )
    model = model.with_settings(plant=plant)
    return model if prediction is None else model.with_settings(prediction=prediction)


_NO_UNWRAP_HELP = "Keep the reference's psi as written (a jump above pi is then a fast turn)."


def _reference(ref: Path, tau: float, unwrap: bool, notes: list[str]) -> Any:
    """A reference CSV resampled to tau, or a Choreo .traj sampled every tau.

    A CSV's heading is unwrapped unless ``unwrap`` is False; where it wrapped is appended to
    ``notes`` (printed once the command gets past its input checks, so that unusable input
    still ends in one line).
    """
    if ref.suffix.lower() == ".traj":
        from .interop.choreo import reference_samples

        return reference_samples(ref, tau)
    data = read_reference(ref, unwrap=False)
    if unwrap:
        data, wraps = unwrap_psi(data)
        if wraps:
            notes.append(
                f"{ref}: psi jumps by more than pi between samples at {len(wraps)} line(s) "
                f"(first: line {wraps[0] + 2}); read as a wrapped yaw and unwrapped "
                "(--no-unwrap keeps it as written)"
            )
    return resample(data, tau)


def _notes(notes: list[str]) -> None:
    """Print ``note:`` lines on stderr."""
    for note in notes:
        err.print(f"note: {one_line(note)}", highlight=False, soft_wrap=True, markup=False)


def _plan_outputs(
    output: Path,
    kind: Format,
    predictions: bool,
    layout: Path,
    ref: Path,
    choreo_config: Path | None,
    replace_read_only: bool = False,
) -> None:
    """Refuse outputs of ``swmr plan`` that would replace an input or cannot be written."""
    if is_stdout(output):
        if kind not in (Format.csv, Format.json):
            raise ConfigError(
                "-o - (standard output) takes CSV or JSON plans; use --format csv or json",
                field="--format",
            )
        if predictions:
            raise ConfigError(
                "cannot go with -o - (standard output holds one file); write to -o PLAN.csv",
                field="--predictions",
            )
        return
    outputs: list[tuple[str | Path, str]] = [(output, "--output")]
    if predictions and kind is not Format.json:
        outputs.append((predictions_path(output), "--predictions"))
    inputs: list[tuple[str | Path, str]] = [
        (layout, "the layout"),
        (ref, "the reference (--ref)"),
    ]
    if choreo_config is not None:
        inputs.append((choreo_config, "the --choreo-config file"))
    refuse_overwriting_inputs(outputs, inputs)
    for path, _ in outputs:
        # a device, FIFO, socket or read-only file is refused before planning
        writable_target(path, replace_read_only)


_EXTENSIONS = {".csv": Format.csv, ".json": Format.json, ".traj": Format.traj}


def _plan_format(fmt: Format | None, output: Path) -> Format:
    """The plan format from --format and the extension, which must agree (ros writes .json)."""
    suffix = output.suffix.lower()
    if suffix not in (*_EXTENSIONS, ""):
        raise ConfigError(
            "unknown plan extension; use .csv, .json or .traj (or --format)",
            source=str(output),
            field="--output",
        )
    kind = fmt or _EXTENSIONS.get(suffix, Format.csv)
    wanted = ".json" if kind is Format.ros else f".{kind.value}"
    if suffix and suffix != wanted:
        raise ConfigError(
            f"--format {kind.value} disagrees with the extension; use -o NAME{wanted}",
            source=str(output),
            field="--format",
        )
    return kind


def _interop_inputs(
    kind: Format, config: Config, layout: Path, choreo_config: Path | None
) -> dict[str, Any] | None:
    """What a .traj or ros plan needs besides the plan, checked before planning."""
    if choreo_config is not None and kind is not Format.traj:
        raise ConfigError("applies to .traj plans only; drop it", field="--choreo-config")
    if kind is Format.ros and config.robot.wheel_radius is None:
        raise ConfigError(
            "--format ros needs the drive wheel radius: add wheel_radius = R (m) under [robot]",
            source=str(layout),
            field="robot.wheel_radius",
        )
    if kind is Format.traj and choreo_config is not None:
        from .interop.choreo import read_robot

        return read_robot(choreo_config).as_traj_config()
    return None


def _interop_text(
    kind: Format,
    config: Config,
    model: Model,
    sim: Simulation,
    output: Path,
    choreo_config: dict[str, Any] | None,
) -> str:
    """The plan as a Choreo .traj or as ROS 2 message-shaped JSON."""
    if kind is Format.ros:
        from .interop.ros import ros_text

        radius = config.robot.wheel_radius
        assert radius is not None  # checked by _interop_inputs before planning
        return ros_text(sim.t, sim.poses, sim.angles, sim.speeds, model.wheel_names, radius)
    from .interop.choreo import config_from_layout, traj_text

    if choreo_config is None:
        speed = [c.options.get("max") for c in config.constraints if c.type == "wheel_speed"]
        top = min((float(v) for v in speed if isinstance(v, int | float)), default=None)
        choreo_config = config_from_layout(model.positions, top, config.robot.wheel_radius)
    return traj_text(output.stem, sim.t, sim.poses, sim.nu, choreo_config)


def _tracking_warning(figures: dict[str, Any], bind: LimitUse, max_error: float) -> str | None:
    """The --max-error warning of ``swmr plan`` (None when the robot stayed close enough).

    Args:
        figures: The plan's summary.
        bind: The limit most used before the worst position error (``PlanFigures.binding``).
        max_error: --max-error [m].
    """
    pos = figures["position_error"]
    if not pos["max"] > max_error:
        return None
    k = int(pos["max_k"])
    use = bind.use
    if bind.margin < 0.0:  # over its limit: a violation, never "binding"
        amount = f"{percent(use)} of its limit" if use is not None else f"by {-bind.margin:.6g}"
        why = f"{bind.where} was BROKEN there ({amount} at k = {bind.k})"
    elif use is not None and use < BINDING_USE:
        why = f"no limit was binding there (most used: {bind.where} at {percent(use)})"
    elif use is not None:
        why = f"{bind.where} was binding there ({percent(use)} of its limit at k = {bind.k})"
    else:
        why = f"{bind.where} was binding there (margin {bind.margin:.6g} at k = {bind.k})"
    return (
        f"the robot was up to {pos['max']:.3f} m off the reference (more than --max-error "
        f"{max_error:g} m) at t = {pos['max_t']:.3f} s (k = {k}); {why}; ends "
        f"{pos['final']:.3f} m off. Slow the reference or raise the limit"
    )


def _load_plan(path: Path, model: Model, initial_angles: str | None) -> Any:
    """A plan file for ``swmr check``; a Choreo .traj is read as the layout's robot runs it."""
    from .audit import load_plan

    if path.suffix.lower() != ".traj":
        if initial_angles is not None:
            raise ConfigError("applies to .traj plans only; drop it", field="--initial-angles")
        return load_plan(path)
    from .interop.choreo import load_traj_plan, parse_angles

    angles = None if initial_angles is None else parse_angles(initial_angles, model.N)
    return load_traj_plan(path, model, angles)


@app.command()
def check(
    layout: Annotated[Path, typer.Argument(help="Robot layout TOML file.")],
    plan_file: Annotated[
        Path, typer.Argument(metavar="PLAN", help="Plan CSV or JSON, or a Choreo .traj.")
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
            help='.traj: wheel angles at t = 0, "a,b,..." \\[rad] in layout order.',
        ),
    ] = None,
) -> None:
    """Audit a plan against LAYOUT's limits, independently of the solver.

    Prints one summary line (OK: ... or FAIL: ...), then the failing checks. Exit code 0 when
    every check holds, 1 when something is violated, 2 for unusable input.
    """
    from .audit import TABLE_COLUMNS, audit, check_layout

    try:
        if not (0.0 <= tolerance <= 1.0):
            raise ConfigError(
                f"{tolerance!r} is not in [0, 1]; give a relative slack such as 1e-6",
                field="--tolerance",
            )
        _, model = _load(layout)
        plan = _load_plan(plan_file, model, initial_angles)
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
        raise _fail(e) from None
    if as_json:
        sys.stdout.write(json.dumps(report.to_dict(), indent=1) + "\n")
    elif plain or not sys.stdout.isatty():
        sys.stdout.write(report.plain(every))
    else:
        style = "green" if report.ok else "bold red"
        out.print(f"[{style}]{escape(report.summary())}[/]", highlight=False, soft_wrap=True)
        pairs = zip(report.rows(), report.checks, strict=True)
        rows = [(r, c) for r, c in pairs if every or not c.ok]
        if rows:
            table = Table(title=f"{plan_file} against {layout}")
            for col in TABLE_COLUMNS:
                table.add_column(col, overflow="fold")
            for row, res in rows:
                table.add_row(*(escape(c) for c in row), style=None if res.ok else "bold red")
            out.print(table)
        for note in report.notes:
            out.print(f"note: {escape(one_line(note))}", highlight=False, soft_wrap=True)
    if not report.ok:
        raise typer.Exit(code=1)


@app.command("plot")
def plot_cmd(
    plan_file: Annotated[
        Path,
        typer.Argument(metavar="PLAN", help="Plan CSV, JSON or Choreo .traj, or a bench JSON."),
    ],
    output: Annotated[
        Path, typer.Option("-o", "--output", help="Figure to write (.png, .svg or .pdf).")
    ],
    layout: Annotated[
        Path | None,
        typer.Option(help="The plan's layout TOML; required for CSV and .traj plans."),
    ] = None,
    replace_read_only: ReplaceReadOnlyOption = False,
) -> None:
    """Draw a plan (path, steering, wheel speeds, tracking error) or a bench comparison.

    Needs matplotlib: pip install "swmr[plot]". Steps that swmr check flags are marked red.
    """
    from .plot import plot

    try:
        inputs: list[tuple[str | Path, str]] = [(plan_file, "the plan")]
        if layout is not None:
            inputs.append((layout, "the layout (--layout)"))
        refuse_overwriting_inputs([(output, "--output")], inputs)
        # a symlink's target; a device, FIFO or read-only file is refused
        target = writable_target(output, replace_read_only)
        if target.suffix.lower() != output.suffix.lower():
            raise ConfigError(
                f"links to {target}, whose extension differs; give the figure's own path",
                source=str(output),
                field="--output",
            )
        model = None if layout is None else _load(layout)[1]
        what = plot(plan_file, target, model, replace_read_only)
    except SwmrError as e:
        raise _fail(e) from None
    out.print(f"wrote {escape(quoted(output))} ({what})", highlight=False, soft_wrap=True)


@app.command()
def plugins(
    as_json: Annotated[
        bool, typer.Option("--json", help="Print every plugin as JSON, with its options.")
    ] = False,
    plain: Annotated[
        bool, typer.Option("--plain", help="Plain text, one plugin per line (also when piped).")
    ] = False,
) -> None:
    """List every discovered plugin: group, name, distribution, version, doc, options.

    With SWMR_PLUGINS set (comma-separated distribution names), only those distributions'
    plugins and the built-ins load; the others are listed as skipped.
    """
    from .registry import describe_all

    infos = describe_all()
    if as_json:
        doc = [
            {
                "group": i.found.group,
                "name": i.found.name,
                "distribution": i.found.distribution,
                "version": i.found.version,
                "description": i.doc,
                "error": i.error,
                "skipped": i.skipped,
                "options": [
                    {
                        "name": o.name,
                        "type": o.type,
                        "required": o.required,
                        "default": o.value,
                        "unit": o.unit,
                        "description": o.description,
                    }
                    for o in i.options
                ],
            }
            for i in infos
        ]
        sys.stdout.write(json.dumps(doc, indent=1) + "\n")
        return
    if plain or not sys.stdout.isatty():
        # One line per plugin (never wrapped, so grep finds it), its options indented below.
        for info in infos:
            f = info.found
            about = f"broken: {info.error}" if info.error else info.doc
            about = f"skipped: {info.skipped}" if info.skipped else about
            group = f.group.removeprefix("swmr.")
            sys.stdout.write(f"{group}\t{f.name}\t{f.distribution} {f.version}\t{about}\n")
            for o in info.options:
                unit = f" [{o.unit}]" if o.unit else ""
                sys.stdout.write(f"\t{o.name}: {o.type} = {o.default}{unit}\n")
        return
    table = Table(title="swmr plugins", show_lines=True)
    widest = max((len(i.found.name) for i in infos), default=4)
    table.add_column("group", no_wrap=True)
    table.add_column("name", no_wrap=True, min_width=widest)
    table.add_column("from", overflow="fold")
    table.add_column("description", overflow="fold")
    table.add_column("options", overflow="fold")
    for info in infos:
        f = info.found
        source = f"{f.distribution} {f.version}"
        group = f.group.removeprefix("swmr.")
        if info.error:
            table.add_row(group, f.name, source, f"[red]broken: {escape(info.error)}[/]", "")
            continue
        if info.skipped:
            table.add_row(group, f.name, source, f"[yellow]skipped: {escape(info.skipped)}[/]", "")
            continue
        opts = "\n".join(
            f"{o.name}: {o.type} = {o.default}" + (f" [{o.unit}]" if o.unit else "")
            for o in info.options
        )
        table.add_row(group, f.name, source, escape(info.doc), escape(opts))
    out.print(table)


def _ref_help(text: str, option: str) -> str:
    """Help of a ``swmr ref`` option, ending with each generator's default (read from the
    generators' signatures, so the help cannot disagree with them)."""
    import inspect

    from .generators import GENERATORS

    unset = {  # what a generator does with a default of None
        "heading_value": "0",
        "spin_rate": "pi/2",
        "dt": "101 samples over the duration",
        "turns": "1",
    }
    shown: list[tuple[str, str]] = []
    for gen, fn in GENERATORS.items():
        param = inspect.signature(fn).parameters.get(option)
        if param is None:
            continue
        d = param.default
        if d is None:
            value = unset.get(option, "none")
        elif isinstance(d, tuple):
            value = ";".join(",".join(f"{c:g}" for c in p) for p in d)
        elif isinstance(d, float):
            value = f"{d:g}"
        else:
            value = str(d)
        shown.append((gen, value))
    values = {v for _, v in shown}
    if len(values) == 1:
        return f"{text} Default: {values.pop()}."
    return f"{text} Default: {', '.join(f'{g} {v}' for g, v in shown)}."


@app.command("ref")
def ref_cmd(
    name: Annotated[
        str,
        typer.Argument(help="Generator: paper-bezier, line, circle, lemniscate, polyline, sweep."),
    ],
    output: Annotated[Path, typer.Option("-o", "--output", help="CSV file to write.")],
    duration: Annotated[
        float | None, typer.Option(help=_ref_help("Duration \\[s].", "duration"))
    ] = None,
    dt: Annotated[float | None, typer.Option(help=_ref_help("Sample spacing \\[s].", "dt"))] = None,
    length: Annotated[
        float | None, typer.Option(help=_ref_help("line: length \\[m].", "length"))
    ] = None,
    heading_angle: Annotated[
        float | None,
        typer.Option(help=_ref_help("line: direction of travel \\[rad].", "heading_angle")),
    ] = None,
    radius: Annotated[
        float | None, typer.Option(help=_ref_help("circle: radius \\[m].", "radius"))
    ] = None,
    turns: Annotated[
        float | None, typer.Option(help=_ref_help("circle / paper-bezier: turns.", "turns"))
    ] = None,
    size: Annotated[
        float | None, typer.Option(help=_ref_help("lemniscate: half-width \\[m].", "size"))
    ] = None,
    waypoints: Annotated[
        str | None,
        typer.Option(
            help=_ref_help(
                'polyline: "x0,y0;x1,y1;..."; sweep: the ICR\'s start and end in the '
                "chassis frame \\[m].",
                "waypoints",
            )
        ),
    ] = None,
    speed: Annotated[
        float | None, typer.Option(help=_ref_help("polyline: speed \\[m/s].", "speed"))
    ] = None,
    heading: Annotated[
        str | None,
        typer.Option(
            help=_ref_help("Heading profile: fixed, tangent, spinning (paper).", "heading")
        ),
    ] = None,
    heading_value: Annotated[
        float | None,
        typer.Option(
            help=_ref_help("fixed: heading; spinning: start heading \\[rad].", "heading_value")
        ),
    ] = None,
    spin_rate: Annotated[
        float | None,
        typer.Option(help=_ref_help("spinning: rate; sweep: omega \\[rad/s].", "spin_rate")),
    ] = None,
    replace_read_only: ReplaceReadOnlyOption = False,
) -> None:
    """Write a reference trajectory CSV (t,x,y,psi) that swmr plan --ref reads.

    The defaults of line, circle, lemniscate and polyline are slow enough for every shipped
    layout to follow from rest within 0.25 m; paper-bezier is the paper's reference, at the
    speed of the paper's robot (layouts/imoro.toml).
    """
    from .generators import generate, to_csv_text

    given = {
        "duration": duration,
        "dt": dt,
        "length": length,
        "heading_angle": heading_angle,
        "radius": radius,
        "turns": turns,
        "size": size,
        "waypoints": waypoints,
        "speed": speed,
        "heading": heading,
        "heading_value": heading_value,
        "spin_rate": spin_rate,
    }
    options = {k: v for k, v in given.items() if v is not None}
    try:
        data = generate(name, **options)
        if not output.parent.exists():
            raise ConfigError(
                "folder does not exist; create it or choose another -o",
                source=str(output.parent),
                field="--output",
            )
        atomic_write(output, to_csv_text(data), replace_read_only)
    except SwmrError as e:
        if e.field and e.field not in ("NAME", "--output") and not e.field.startswith("--"):
            e.field = "--" + e.field.replace("_", "-")
        raise _fail(e) from None


class LayoutKind(StrEnum):
    """Starter layouts of ``swmr init``."""

    explicit = "explicit"
    rectangle = "rectangle"
    regular_polygon = "regular_polygon"


def _layout_from_choreo(path: Path, source: Path | None, steer_rate: float | None) -> str:
    """``swmr init --from-choreo``: the layout text for a Choreo robot config."""
    from .interop.choreo import layout_from_robot, read_robot

    if source is None:
        raise ConfigError("needs --from-choreo PATH.traj|PATH.chor", field="--steer-rate")
    if steer_rate is None or not steer_rate > 0:
        raise ConfigError(
            "required with --from-choreo (Choreo does not know it): a swerve module typically "
            "turns at 10-30 rad/s",
            field="--steer-rate",
        )
    return layout_from_robot(path.stem, read_robot(source), steer_rate)


@app.command()
def init(
    path: Annotated[Path, typer.Argument(help="Layout TOML file to create.")],
    layout: Annotated[LayoutKind, typer.Option(help="Wheel layout.")] = LayoutKind.rectangle,
    length: Annotated[float, typer.Option(min=0.0, help="rectangle: wheelbase \\[m].")] = 0.6,
    width: Annotated[float, typer.Option(min=0.0, help="rectangle: track \\[m].")] = 0.4,
    count: Annotated[int, typer.Option(min=2, help="regular_polygon: wheels.")] = 3,
    radius: Annotated[float, typer.Option(min=0.0, help="regular_polygon: radius \\[m].")] = 0.3,
    phase: Annotated[float, typer.Option(help="regular_polygon: first wheel \\[rad].")] = 0.0,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing file.")] = False,
    from_choreo: Annotated[
        Path | None,
        typer.Option("--from-choreo", help="Take the robot from a Choreo .traj or .chor file."),
    ] = None,
    steer_rate: Annotated[
        float | None,
        typer.Option("--steer-rate", min=0.0, help="--from-choreo: steering-rate limit \\[rad/s]."),
    ] = None,
    replace_read_only: ReplaceReadOnlyOption = False,
) -> None:
    """Write a commented starter layout TOML."""
    from .starter import starter_layout

    try:
        if path.is_dir():
            raise ConfigError("is a folder; give a file name", source=str(path))
        if path.exists() and not force:
            raise ConfigError("exists; choose another name or pass --force", source=str(path))
        if not path.parent.exists():
            raise ConfigError("folder does not exist; create it first", source=str(path.parent))
        if from_choreo is not None:
            refuse_overwriting_inputs([(path, "PATH")], [(from_choreo, "the --from-choreo file")])
        if from_choreo is not None or steer_rate is not None:
            text = _layout_from_choreo(path, from_choreo, steer_rate)
            atomic_write(path, text, replace_read_only)
            out.print(
                f"wrote {escape(quoted(path))}; try: swmr plan {escape(quoted(path))} "
                "--ref PATH.traj",
                highlight=False,
            )
            return
        try:
            text = starter_layout(
                path.stem,
                layout.value,
                length=length,
                width=width,
                count=count,
                radius=radius,
                phase=phase,
            )
        except SwmrError as e:  # an option the layout refuses: name the option
            leaf = (e.field or "").rsplit(".", 1)[-1]
            e.source, e.field = None, f"--{leaf}" if leaf else None
            raise
        atomic_write(path, text, replace_read_only)
    except SwmrError as e:
        raise _fail(e) from None
    out.print(
        f"wrote {escape(quoted(path))}; try: swmr plan {escape(quoted(path))} --ref REF.csv",
        highlight=False,
    )


def _method_planner(method: str, model: Model, iterations: int | None, layout: Path) -> Any:
    """``make_planner`` for ``swmr plan --method`` (None for the proposed planner)."""
    if method == "proposed":
        return None
    from .baselines import supported
    from .bench import planner_factory

    try:
        supported(model, method)
    except ConfigError as e:
        e.source = e.source or str(layout)
        raise
    return planner_factory(method, iterations)


def _int_list(text: str, field: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        values = []
    if not values or min(values) < 1:
        raise ConfigError(f"{text!r} is not a list like 1,3 of counts >= 1", field=field)
    return sorted(set(values))


@app.command("bench")
def bench_cmd(
    layout: Annotated[Path, typer.Argument(help="Robot layout TOML file.")],
    ref: Annotated[Path, typer.Option("--ref", help="Reference CSV with t,x,y,psi.")],
    start: Annotated[
        Start, typer.Option(help="Start on the reference (the paper's setting) or at rest.")
    ] = Start.reference,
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
    no_unwrap: Annotated[bool, typer.Option("--no-unwrap", help=_NO_UNWRAP_HELP)] = False,
    plant: PlantOption = "exact",
    prediction: PredictionOption = None,
    replace_read_only: ReplaceReadOnlyOption = False,
) -> None:
    """Run the planner and the paper's baselines on one closed loop, timed side by side.

    Every method starts from the same state on the same reference; rounds are interleaved in a
    shuffled order. Executed violations come from the audit of swmr check. Exit code 0, or 2
    for unusable input.
    """
    from . import bench

    piped = any(p is not None and is_stdout(p) for p in (output, markdown_path))
    shown = err if piped else out  # with -o - the table goes to stderr
    try:
        config, model = _load(layout)
        model = _motion(model, plant, prediction)
        counts = _int_list(iterations, "--iterations")
        chosen = None if methods is None else [m.strip() for m in methods.split(",") if m.strip()]
        try:
            run, notes = bench.select_methods(model, chosen)
        except ConfigError as e:
            if e.field != "--methods":
                e.source = e.source or str(layout)
            raise
        try:
            samples = _reference(ref, model.tau, not no_unwrap, notes)
        except ReferenceFileError as e:
            e.source = e.source or str(ref)
            raise
        if samples.shape[0] < 3:
            raise ReferenceFileError(
                "shorter than two planner.tau; give a longer reference", source=str(ref)
            )
        for path, field in ((output, "--output"), (markdown_path, "--markdown")):
            if path is not None and not path.parent.exists():
                raise ConfigError(
                    "folder does not exist; create it or choose another path",
                    source=str(path.parent),
                    field=field,
                )
        written: list[tuple[str | Path, str]] = [
            (path, field)
            for path, field in ((output, "--output"), (markdown_path, "--markdown"))
            if path is not None
        ]
        inputs: list[tuple[str | Path, str]] = [(layout, "the layout"), (ref, "the reference")]
        refuse_overwriting_inputs(written, inputs)
        for target, _ in written:
            if not is_stdout(target):
                # a device, FIFO, socket or read-only file is refused before the runs
                writable_target(target, replace_read_only)
        try:  # a start state that breaks a limit is refused before any note is printed
            start_state(model, samples, start.value)
        except SwmrError as e:
            e.source = e.source or (str(ref) if e.field == "--start" else str(layout))
            raise
        for note in notes:
            err.print(f"note: {escape(one_line(note))}", highlight=False, soft_wrap=True)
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

            try:
                outcomes = bench.run_bench(model, samples, start.value, run, counts, repeat, tick)
                grown = (
                    bench.run_scaling(model, samples, start.value, counts[0], repeat, tick)
                    if scaling
                    else None
                )
            except SwmrError as e:
                e.source = e.source or (str(ref) if e.field == "--start" else str(layout))
                raise
        scenario = {
            "layout": str(layout),
            "robot": model.name,
            "wheels": list(model.wheel_names),
            "reference": str(ref),
            "steps": int(samples.shape[0] - 1),
            "start": start.value,
            "plant": model.plant,
            "prediction": model.prediction,
            "tau": model.tau,
            "horizon": model.K,
            "rho": model.rho,
            "steer_rate": model.steer_rate,
            "cost": [
                c.model_dump()
                for c in (config.cost if isinstance(config.cost, list) else [config.cost])
            ],
            "constraints": [c.model_dump() for c in config.constraints],
            "iterations": counts,
            "methods": run,
            "repeat": repeat,
            "timed_steps": "every period but the first (which builds the solver), every round",
        }
        doc = bench.report(outcomes, scenario, notes, grown)
        files = []
        if output is not None:
            files.append((output, bench.json_text(doc)))
        if markdown_path is not None:
            files.append((markdown_path, bench.markdown(doc, outcomes)))
        atomic_write_all(files, replace_read_only)
    except SwmrError as e:
        raise _fail(e) from None
    if not quiet and shown.is_terminal:
        table = Table(title=f"swmr bench: {model.name} on {ref}")
        for col in bench.COLUMNS:
            table.add_column(col, justify="left" if col == "method" else "right", overflow="fold")
        for row in bench.table_rows(outcomes):
            table.add_row(*row)
        shown.print(table)
    elif not quiet:
        shown.print(bench.plain_table(outcomes), highlight=False, soft_wrap=True, markup=False)
    if not quiet:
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
                    f"{axis}={n}: {v:.3f} ms"
                    for n, v in zip(s["sizes"], s["median_ms"], strict=True)
                )
                shown.print(
                    f"growth in {axis} ({s['fixed']}): {pts}; time ~ {axis}^{s['exponent']:.2f}",
                    highlight=False,
                    soft_wrap=True,
                )


@app.command("serve")
def serve_cmd(
    layout: Annotated[Path, typer.Argument(help="Robot layout TOML file.")],
    ref: Annotated[
        Path | None,
        typer.Option("--ref", help="Reference CSV (t,x,y,psi); a request's t picks its window."),
    ] = None,
    no_unwrap: Annotated[bool, typer.Option("--no-unwrap", help=_NO_UNWRAP_HELP)] = False,
    budget_ms: Annotated[
        float | None,
        typer.Option(
            "--budget-ms",
            min=0.0,
            help="Time budget per request \\[ms] (default: the layout's time_budget_ms, else "
            "half of tau); 0 plans without one (and without the plugin watchdog).",
        ),
    ] = None,
) -> None:
    """Run the planner as a process: JSON requests on stdin, one JSON answer per line on stdout.

    Each request line gets one answer line, flushed at once; a malformed request gets
    {"error": ...} and the process keeps serving; end of input ends it with exit code 0.
    """
    from .serve import serve

    unwrapped: list[str] = []
    try:
        _, model = _load(layout)
        if budget_ms is not None:  # 0: no budget at all
            model = model.with_settings(time_budget_ms=budget_ms or None)
        samples = None
        if ref is not None:
            try:
                samples = _reference(ref, model.tau, not no_unwrap, unwrapped)
            except ReferenceFileError as e:
                e.source = e.source or str(ref)
                raise
    except SwmrError as e:
        raise _fail(e) from None
    _notes(unwrapped)
    if sys.stdout is None or sys.stdin is None:  # started with >&- or <&-
        which = "output" if sys.stdout is None else "input"
        raise _fail(
            OutputError(
                f"standard {which} is closed; start swmr serve with both connected",
                source="-",
            )
        )
    # a byte that is not UTF-8 is a malformed request (answered), not the end of the server
    if isinstance(sys.stdin, io.TextIOWrapper):
        sys.stdin.reconfigure(errors="replace")
    try:
        serve(model, samples, sys.stdin, sys.stdout, budget=budget_ms != 0)
    except BrokenPipeError:  # the client closed our stdout: it is gone, as at end of input
        _stdout_gone()
    except OSError as e:  # a full device, a lost terminal: say so once, on stderr
        _stdout_gone()
        raise _fail(
            OutputError(f"cannot write to standard output: {e.strerror or e}", source="-")
        ) from None
    except KeyboardInterrupt:
        raise typer.Exit(code=130) from None


def _stdout_gone() -> None:
    """Point standard output at /dev/null, so that Python's flush at exit raises no second
    error about the same lost output."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())


@app.command()
def version() -> None:
    """Print the version."""
    out.print(__version__)


def _terminated(signum: int, _frame: object) -> None:
    """SIGTERM as an exit that unwinds: writers remove their temporary files on the way (and
    plugin wrappers let it through, see ``errors.STOPPING``)."""
    raise Terminated(128 + signum)


def main() -> None:
    """Console-script entry point."""
    import signal

    signal.signal(signal.SIGTERM, _terminated)
    sys.exit(app())


__all__ = ["app", "main"]


if __name__ == "__main__":
    main()
