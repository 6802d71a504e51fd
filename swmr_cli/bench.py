"""``swmr bench``: the planner and the paper's baselines on one closed loop, timed side by side."""

from __future__ import annotations

import importlib
import importlib.util
import json
import math
import os
import platform
import random
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from importlib import metadata
from typing import Any

import numpy as np

from . import __version__
from .audit import PlanData, audit
from .baselines import supported
from .costs.tracking import Tracking
from .errors import ConfigError
from .kinematics import STOP_SPEED, next_angles, steer_rotations
from .model import Model
from .simulate import Simulation, simulate
from .terms import Array

#: Every method, in the order of the reports.
METHODS: tuple[str, ...] = ("proposed", "cvxpy", "elmpc", "elmpc2", "ipopt", "slsqp")
#: Methods run at each ``--iterations`` value; the others have a fixed iteration count.
ITERATED: tuple[str, ...] = ("proposed", "cvxpy")
#: SQP steps of the e-LMPC variants (their ``iterations`` in the report's refinability test).
SQP_STEPS: dict[str, int] = {"elmpc": 1, "elmpc2": 2}
#: Package each method needs beyond the core, and the extra that installs it.
NEEDS: dict[str, tuple[str, str]] = {
    "cvxpy": ("cvxpy", "bench"),
    "ipopt": ("casadi", "bench"),
    "elmpc": ("piqp", "core"),
    "elmpc2": ("piqp", "core"),
}
#: Horizons and wheel counts of ``--scaling``.
SCALING_K: tuple[int, ...] = (6, 12, 25, 50)
SCALING_N: tuple[int, ...] = (3, 4, 6, 8)
#: Keys of every entry of ``results`` in the JSON report, with their JSON types.
RESULT_KEYS: dict[str, tuple[type, ...]] = {
    "method": (str,),
    "iterations": (int, type(None)),
    "median_ms": (float,),
    "p90_ms": (float,),
    "max_ms": (float,),
    "metric": (float, type(None)),
    "max_position_error": (float,),
    "violating_steps": (int,),
    "worst_violation": (float,),
    "predicted_violation": (float,),
    "feasible": (bool,),
    "refines": (bool, type(None)),
    "step_ms": (list,),
}


def planner_factory(method: str, iterations: int | None = None) -> Callable[..., Any] | None:
    """The ``make_planner`` of :func:`swmr_cli.simulate.simulate` for a method (None for
    ``proposed``, the default planner).

    Args:
        method: One of :data:`METHODS`.
        iterations: SQP steps for ``elmpc`` (default 1); ignored by the others (``proposed``
            and ``cvxpy`` read ``model.max_iterations``).
    """
    if method == "proposed":
        return None
    if method in ("elmpc", "elmpc2"):
        from .baselines.elmpc import ELMPC

        steps = SQP_STEPS[method] if iterations is None or method == "elmpc2" else iterations

        def make(model: Model, nu0: Array, angles: Array | None) -> Any:
            return ELMPC(model, nu0, angles, sqp_steps=steps)

        return make
    module, name = {
        "ipopt": ("ipopt", "IPOPT"),
        "slsqp": ("slsqp", "SLSQP"),
        "cvxpy": ("cvxpy_", "CVXPY"),
    }[method]
    cls: Callable[..., Any] = getattr(
        importlib.import_module(f".baselines.{module}", __package__), name
    )
    return cls


def missing_package(method: str) -> str | None:
    """A one-line note when the method's package is not installed, else None."""
    need = NEEDS.get(method)
    if need is None or importlib.util.find_spec(need[0]) is not None:
        return None
    package, extra = need
    how = 'pip install "swmr[bench]"' if extra == "bench" else f"pip install {package}"
    return f"{method}: skipped, {package} is not installed ({how})"


# --------------------------------------------------------------------------------------------
# Measures of one run
# --------------------------------------------------------------------------------------------


def plan_data(model: Model, sim: Simulation, name: str) -> PlanData:
    """A simulation as the columns ``swmr check`` reads from a plan file."""
    T = sim.t.size
    cols: dict[str, Array] = {
        "k": np.arange(T, dtype=float),
        "t": sim.t,
        "x": sim.poses[:, 0],
        "y": sim.poses[:, 1],
        "psi": sim.poses[:, 2],
        "vx": sim.nu[:, 0],
        "vy": sim.nu[:, 1],
        "omega": sim.nu[:, 2],
    }
    for n, wheel in enumerate(model.wheel_names):
        cols[f"{wheel}_angle"] = sim.angles[:, n]
        cols[f"{wheel}_speed"] = sim.speeds[:, n]
        cols[f"{wheel}_rate"] = sim.rates[:, n]
    return PlanData(path=name, columns=cols)


def audited(model: Model, plan: PlanData) -> tuple[int, float, list[str]]:
    """What ``swmr check`` finds in a plan: the number of steps at which any check is
    violated, the worst excess over a limit relative to that limit (absolute for a bound that
    is not positive; 0 when nothing is over), and the failing checks' names."""
    report = audit(model, plan)
    worst = 0.0
    failed: list[str] = []
    for check in report.failed:
        failed.append(check.check if check.wheel is None else f"{check.check}[{check.wheel}]")
        if check.kind == "consistency" or check.worst is None or check.limit is None:
            continue
        excess = check.worst - check.limit
        worst = max(worst, excess / check.limit if check.limit > 0 else excess)
    return len(report.flagged_k()), worst, list(dict.fromkeys(failed))


@dataclass(frozen=True)
class Predicted:
    """Violations inside the planned horizons of every step.

    Attributes:
        bilinear: Worst -(M_i a)' b / (|a| |b|) over successive planned wheel velocities a, b
            (eq. 12; 0 when every cone holds); about sin of the excess steering angle.
        steering: Worst planned steering change per period as a fraction of omega_max * tau
            (above 1 breaks the limit).
    """

    bilinear: float
    steering: float


def predicted(model: Model, sim: Simulation) -> Predicted:
    """:class:`Predicted` of a simulation's plans (nu^0 of step k is the executed nu^k)."""
    T, K = sim.predictions.shape[:2]
    if T == 0:
        return Predicted(0.0, 0.0)
    plans = np.concatenate([sim.nu[:T, None], sim.predictions], axis=1)  # (T, K+1, 3)
    z = (plans @ model.wheel_map).reshape(T, K + 1, model.N, 2)
    a, b = z[:, :-1], z[:, 1:]
    na, nb = np.hypot(a[..., 0], a[..., 1]), np.hypot(b[..., 0], b[..., 1])
    moving = (na > STOP_SPEED) & (nb > STOP_SPEED)  # a stopped wheel has no direction
    worst_bilinear = 0.0
    for M in steer_rotations(model.delta):
        value = np.einsum("pq,tknq,tknp->tkn", M, a, b)
        cos = np.where(moving, value / np.where(moving, na * nb, 1.0), 0.0)
        worst_bilinear = max(worst_bilinear, float(np.max(-cos, initial=0.0)))
    angles = sim.angles[:T].copy()
    worst_steer = 0.0
    for j in range(1, K + 1):
        new = next_angles(angles, z[:, j])
        worst_steer = max(worst_steer, float(np.max(np.abs(new - angles), initial=0.0)))
        angles = new
    return Predicted(max(worst_bilinear, 0.0), worst_steer / model.delta)


def tracking_weights(model: Model) -> tuple[Array, Array] | None:
    """Q and R diagonals of the layout's tracking cost, or None without one."""
    for cost in model.costs:
        if isinstance(cost, Tracking):
            return np.array(cost.options.q, dtype=float), np.array(cost.options.r, dtype=float)
    return None


# --------------------------------------------------------------------------------------------
# The bench
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Config:
    """One row of the bench: a method at an iteration count (None when it has none)."""

    method: str
    iterations: int | None

    @property
    def label(self) -> str:
        """``proposed x1``, ``elmpc``, ..."""
        return self.method if self.iterations is None else f"{self.method} x{self.iterations}"

    def report_iterations(self) -> int | None:
        """``iterations`` in the JSON: the count for iterated methods, SQP steps for e-LMPC."""
        return self.iterations if self.method in ITERATED else SQP_STEPS.get(self.method)


@dataclass
class Outcome:
    """Everything measured for one :class:`Config`."""

    config: Config
    sim: Simulation
    step_ms: list[float]
    violating_steps: int
    worst_violation: float
    failed_checks: list[str]
    predicted: Predicted
    metric: float | None
    max_position_error: float
    feasible: bool
    refines: bool | None = None

    def to_dict(self) -> dict[str, Any]:
        """The JSON entry (the schema of issue 9 plus ``step_ms``)."""
        ms = np.array(self.step_ms) if self.step_ms else np.array([math.nan])
        return {
            "method": self.config.method,
            "iterations": self.config.report_iterations(),
            "median_ms": float(np.median(ms)),
            "p90_ms": float(np.percentile(ms, 90)),
            "max_ms": float(np.max(ms)),
            "metric": self.metric,
            "max_position_error": self.max_position_error,
            "violating_steps": self.violating_steps,
            "worst_violation": self.worst_violation,
            "predicted_violation": self.predicted.bilinear,
            "feasible": self.feasible,
            "refines": self.refines,
            "step_ms": [float(v) for v in self.step_ms],
        }


def configs(methods: Sequence[str], iterations: Sequence[int]) -> list[Config]:
    """The bench's rows in report order."""
    out: list[Config] = []
    for method in methods:
        if method in ITERATED:
            out.extend(Config(method, it) for it in iterations)
        else:
            out.append(Config(method, None))
    return out


def select_methods(model: Model, methods: Sequence[str] | None) -> tuple[list[str], list[str]]:
    """The methods to run and one-line notes on those skipped.

    Methods whose package is missing are skipped with a note. A method that cannot honour the
    layout's terms is refused when asked for by name and skipped with a note otherwise.

    Raises:
        ConfigError: an unknown method, or a named method that cannot honour the layout.
    """
    explicit = methods is not None
    chosen = list(METHODS if methods is None else methods)
    if not chosen:
        raise ConfigError(f"no method given; choose from {', '.join(METHODS)}", field="--methods")
    for method in chosen:
        if method not in METHODS:
            raise ConfigError(
                f"unknown method {method!r}; choose from {', '.join(METHODS)}", field="--methods"
            )
    run: list[str] = []
    notes: list[str] = []
    for method in dict.fromkeys(chosen):
        missing = missing_package(method)
        if missing:
            notes.append(missing)
            continue
        if method != "proposed":
            try:
                supported(model, method)
            except ConfigError as e:
                if explicit:
                    raise
                notes.append(f"{method}: skipped, {e.one_line()}")
                continue
        run.append(method)
    return run, notes


def _model_for(model: Model, config: Config) -> Model:
    if config.method in ITERATED and config.iterations is not None:
        return model.with_settings(max_iterations=config.iterations)
    return model


def measure(
    runs: dict[Config, Callable[[], Simulation]],
    repeat: int,
    progress: Callable[[str], None] | None = None,
    seed: int = 0,
) -> tuple[dict[Config, Simulation], dict[Config, list[float]]]:
    """Run each configuration once untimed, then ``repeat`` rounds in a shuffled order per
    round (so drift in the machine's speed hits all alike), as ``benchmarks/bench_step.py``.

    Returns:
        The untimed run of each configuration, and its step times pooled over the rounds
        (the first period of every run, which builds the solver, left out) [ms].
    """
    first: dict[Config, Simulation] = {}
    for config, run in runs.items():
        if progress is not None:
            progress(f"warm-up {config.label}")
        first[config] = run()
    times: dict[Config, list[float]] = {c: [] for c in runs}
    order = list(runs)
    rng = random.Random(seed)
    for r in range(repeat):
        rng.shuffle(order)
        for config in order:
            if progress is not None:
                progress(f"round {r + 1}/{repeat} {config.label}")
            ms = runs[config]().solve_ms
            times[config].extend(float(v) for v in (ms[2:] if ms.size > 2 else ms[1:]))
    return first, times


def evaluate(model: Model, config: Config, sim: Simulation, step_ms: list[float]) -> Outcome:
    """Every figure of one configuration's run."""
    plan = plan_data(model, sim, config.label)
    steps, worst, failed = audited(model, plan)
    weights = tracking_weights(model)
    metric = None if weights is None else sim.metric(*weights)
    err = sim.poses[:, :2] - sim.reference[:, :2]
    parts = [s.split(":") for s in sim.status[1:]]
    feasible = not any(p[0] == "infeasible" or p[1:2] == ["solver_failed"] for p in parts)
    return Outcome(
        config=config,
        sim=sim,
        step_ms=step_ms,
        violating_steps=steps,
        worst_violation=float(worst),
        failed_checks=failed,
        predicted=predicted(model, sim),
        metric=metric,
        max_position_error=float(np.max(np.hypot(err[:, 0], err[:, 1]))),
        feasible=bool(feasible),
    )


def _refinability(outcomes: list[Outcome]) -> None:
    """``refines`` of each method with two or more iteration counts: the metric falls from the
    fewest to the most iterations with no new violation (executed or predicted)."""
    by_family: dict[str, list[Outcome]] = {}
    for o in outcomes:
        family = "elmpc" if o.config.method in SQP_STEPS else o.config.method
        if o.config.report_iterations() is not None:
            by_family.setdefault(family, []).append(o)
    for group in by_family.values():
        if len({o.config.report_iterations() for o in group}) < 2:
            continue
        group.sort(key=lambda o: o.config.report_iterations() or 0)
        lo, hi = group[0], group[-1]
        better = lo.metric is not None and hi.metric is not None and hi.metric < lo.metric
        no_new = (
            hi.violating_steps <= lo.violating_steps
            and hi.worst_violation <= lo.worst_violation
            and hi.predicted.bilinear <= lo.predicted.bilinear + 1e-12
            and hi.feasible >= lo.feasible
        )
        for o in group:
            o.refines = bool(better and no_new)


def run_bench(
    model: Model,
    samples: Array,
    start: str,
    methods: Sequence[str],
    iterations: Sequence[int],
    repeat: int,
    progress: Callable[[str], None] | None = None,
) -> list[Outcome]:
    """Run the bench on one scenario (methods already selected, see :func:`select_methods`)."""
    rows = configs(methods, iterations)
    runs: dict[Config, Callable[[], Simulation]] = {}
    for config in rows:
        make = planner_factory(config.method)
        m = _model_for(model, config)
        runs[config] = partial(simulate, m, samples, start, make_planner=make)
    first, times = measure(runs, repeat, progress)
    outcomes = [evaluate(model, c, first[c], times[c]) for c in rows]
    _refinability(outcomes)
    return outcomes


# --------------------------------------------------------------------------------------------
# Scaling
# --------------------------------------------------------------------------------------------


def polygon_model(model: Model, count: int, radius: float) -> Model:
    """``model``'s limits, cost, planner settings and wheel_speed terms on ``count`` wheels
    spaced evenly on a circle of ``radius`` [m]."""
    from dataclasses import replace

    from .constraints.wheel_speed import WheelSpeed
    from .kinematics import characteristic_matrices

    phase = math.pi / count
    angles = phase + 2 * math.pi * np.arange(count) / count
    positions = radius * np.column_stack([np.cos(angles), np.sin(angles)])
    names = tuple(f"w{i}" for i in range(count))
    terms = tuple(
        WheelSpeed(t.options, positions, names)
        for t in model.constraints
        if isinstance(t, WheelSpeed)
    )
    return replace(
        model,
        name=f"{model.name}-{count}",
        wheel_names=names,
        positions=positions,
        H=characteristic_matrices(positions),
        constraints=terms,
        initial_angles=None,
        constraint_refs=(),
    )


def growth_exponent(sizes: Sequence[int], ms: Sequence[float]) -> float:
    """Least-squares slope of log(ms) against log(size): time ~ size^slope."""
    slope = np.polyfit(np.log(np.asarray(sizes, float)), np.log(np.asarray(ms, float)), 1)[0]
    return float(slope)


def run_scaling(
    model: Model,
    samples: Array,
    start: str,
    iterations: int,
    repeat: int,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Median step time of ``proposed`` over :data:`SCALING_K` (this layout) and
    :data:`SCALING_N` (wheels on a circle, see :func:`polygon_model`), with the fitted
    growth exponents."""
    base = model.with_settings(max_iterations=iterations)
    radius = float(np.mean(np.hypot(model.positions[:, 0], model.positions[:, 1])))
    runs: dict[Config, Callable[[], Simulation]] = {}
    sized: dict[Config, tuple[str, int]] = {}
    for K in SCALING_K:
        c = Config(f"K={K}", None)
        mk = base.with_settings(K=K)
        runs[c] = partial(simulate, mk, samples, start)
        sized[c] = ("K", K)
    for N in SCALING_N:
        c = Config(f"N={N}", None)
        mn = polygon_model(base, N, radius)
        runs[c] = partial(simulate, mn, samples, start)
        sized[c] = ("N", N)
    _, times = measure(runs, repeat, progress)
    out: dict[str, Any] = {"iterations": iterations, "wheel_radius": radius}
    for axis, fixed in (("K", f"N = {model.N}"), ("N", f"K = {model.K}")):
        points = [(size, float(np.median(times[c]))) for c, (a, size) in sized.items() if a == axis]
        out[axis] = {
            "fixed": fixed,
            "sizes": [p[0] for p in points],
            "median_ms": [p[1] for p in points],
            "exponent": growth_exponent([p[0] for p in points], [p[1] for p in points]),
        }
    return out


# --------------------------------------------------------------------------------------------
# Reports
# --------------------------------------------------------------------------------------------


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def machine() -> dict[str, Any]:
    """The machine the bench ran on."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    load = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    return {
        "cpu": cpu,
        "arch": platform.machine(),
        "cores": os.cpu_count(),
        "system": platform.platform(),
        "python": platform.python_version(),
        "load_average": load,
    }


def versions() -> dict[str, str | None]:
    """Versions of swmr and of every solver and modelling package the bench may use."""
    out: dict[str, str | None] = {"swmr": __version__}
    for dist in ("numpy", "scipy", "clarabel", "qpsolvers", "piqp", "casadi", "cvxpy"):
        out[dist] = _version(dist)
    return out


def report(
    outcomes: list[Outcome],
    scenario: dict[str, Any],
    notes: list[str],
    scaling: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The JSON document ``swmr bench -o`` writes."""
    doc: dict[str, Any] = {
        "swmr_bench": 1,
        "machine": machine(),
        "versions": versions(),
        "scenario": scenario,
        "results": [o.to_dict() for o in outcomes],
        "notes": list(notes),
    }
    if scaling is not None:
        doc["scaling"] = scaling
    return doc


def json_text(doc: dict[str, Any]) -> str:
    """The document as JSON text with every non-finite number written as null (JSON has no
    NaN or infinity: a method that diverged has no metric, rather than an invalid file)."""

    def clean(value: Any) -> Any:
        if isinstance(value, float) and not math.isfinite(value):
            return None
        if isinstance(value, dict):
            return {k: clean(v) for k, v in value.items()}
        if isinstance(value, list | tuple):
            return [clean(v) for v in value]
        return value

    return json.dumps(clean(doc), indent=1, allow_nan=False) + "\n"


def _is(value: object, types: tuple[type, ...]) -> bool:
    """A JSON value of one of ``types`` (an integer counts as a float; a bool as nothing else)."""
    if isinstance(value, bool):
        return bool in types
    if value is None:
        return type(None) in types
    if isinstance(value, float):
        return float in types and math.isfinite(value)
    if isinstance(value, int):
        return int in types or float in types
    return isinstance(value, tuple(t for t in types if t not in (bool, type(None))))


def validate(doc: object) -> list[str]:
    """Problems of a bench JSON document against its schema (empty when it conforms)."""
    problems: list[str] = []
    if not isinstance(doc, dict):
        return ["the top level must be an object"]
    if doc.get("swmr_bench") != 1:
        problems.append("swmr_bench must be 1")
    for key in ("machine", "versions", "scenario"):
        if not isinstance(doc.get(key), dict):
            problems.append(f"{key} must be an object")
    results = doc.get("results")
    if not isinstance(results, list):
        return [*problems, "results must be a list"]
    for i, entry in enumerate(results):
        if not isinstance(entry, dict):
            problems.append(f"results[{i}] must be an object")
            continue
        if set(entry) != set(RESULT_KEYS):
            problems.append(f"results[{i}] keys {sorted(entry)} differ from {sorted(RESULT_KEYS)}")
            continue
        for key, types in RESULT_KEYS.items():
            if not _is(entry[key], types):
                problems.append(f"results[{i}].{key} is {type(entry[key]).__name__}")
        if isinstance(entry.get("step_ms"), list) and not all(
            _is(v, (float,)) for v in entry["step_ms"]
        ):
            problems.append(f"results[{i}].step_ms must hold numbers")
    return problems


#: Columns of the table and the Markdown report.
COLUMNS: tuple[str, ...] = (
    "method",
    "feasible",
    "median ms",
    "p90 ms",
    "max ms",
    "x proposed",
    "violating steps",
    "worst violation",
    "predicted cone miss",
    "predicted steer / limit",
    "metric (21)",
    "max pos. error [m]",
    "refines",
)


def table_rows(outcomes: list[Outcome]) -> list[list[str]]:
    """Cells under :data:`COLUMNS`; "x proposed" divides each median by the median of
    ``proposed`` at the same iteration count (1 iteration for methods without one)."""
    medians = {
        o.config.iterations or 0: float(np.median(o.step_ms))
        for o in outcomes
        if o.config.method == "proposed" and o.step_ms
    }
    base1 = medians.get(1, medians[min(medians)] if medians else None)
    rows = []
    for o in outcomes:
        d = o.to_dict()
        ref = medians.get(o.config.iterations, base1) if o.config.iterations else base1
        ratio = "-" if not ref or not o.step_ms else f"{d['median_ms'] / ref:.2f}"
        metric = "-" if d["metric"] is None else f"{d['metric']:.4f}"
        refines = "-" if d["refines"] is None else ("yes" if d["refines"] else "no")
        rows.append(
            [
                o.config.label,
                "yes" if d["feasible"] else "no",
                f"{d['median_ms']:.3f}",
                f"{d['p90_ms']:.3f}",
                f"{d['max_ms']:.3f}",
                ratio,
                str(d["violating_steps"]),
                f"{d['worst_violation']:.3g}",
                f"{d['predicted_violation']:.3g}",
                f"{o.predicted.steering:.4f}",
                metric,
                f"{d['max_position_error']:.4f}",
                refines,
            ]
        )
    return rows


def plain_table(outcomes: list[Outcome]) -> str:
    """The table as plain aligned text with every number in full (for pipes and files)."""
    rows = [list(COLUMNS), *table_rows(outcomes)]
    widths = [max(len(r[j]) for r in rows) for j in range(len(COLUMNS))]
    lines = [
        "  ".join(
            c.ljust(w) if j == 0 else c.rjust(w)
            for j, (c, w) in enumerate(zip(r, widths, strict=True))
        )
        for r in rows
    ]
    return "\n".join(line.rstrip() for line in lines)


def markdown(doc: dict[str, Any], outcomes: list[Outcome]) -> str:
    """The Markdown report: scenario, machine, versions, the table, notes, scaling."""
    sc, mc = doc["scenario"], doc["machine"]
    lines = [
        f"# swmr bench: {sc['robot']} on {sc['reference']}",
        "",
        f"- scenario: {sc['layout']}, {sc['steps']} steps, start {sc['start']}, "
        f"K = {sc['horizon']}, tau = {sc['tau']} s, {sc['repeat']} timed round(s) per method",
        f"- machine: {mc['cpu']}, {mc['cores']} cores, {mc['system']}, python {mc['python']}",
        "- versions: " + ", ".join(f"{k} {v}" for k, v in doc["versions"].items() if v is not None),
        "",
        "| " + " | ".join(COLUMNS) + " |",
        "|" + "---|" * len(COLUMNS),
    ]
    lines += ["| " + " | ".join(r) + " |" for r in table_rows(outcomes)]
    extra = [
        f"- {o.config.label} breaks (swmr check): {', '.join(o.failed_checks)}"
        for o in outcomes
        if o.failed_checks
    ]
    extra += [f"- note: {note}" for note in doc.get("notes", [])]
    if extra:
        lines += ["", *extra]
    scaling = doc.get("scaling")
    if scaling:
        lines += ["", f"## Scaling of proposed ({scaling['iterations']} iteration(s))", ""]
        for axis in ("K", "N"):
            s = scaling[axis]
            pts = ", ".join(
                f"{axis} = {n}: {v:.3f} ms" for n, v in zip(s["sizes"], s["median_ms"], strict=True)
            )
            lines.append(f"- {axis} ({s['fixed']}): {pts}; exponent {s['exponent']:.2f}")
    return "\n".join(lines) + "\n"
