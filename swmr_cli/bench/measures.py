"""What is measured of each method's run: its plan, the audit of its executed rows, and its
predictions."""

from __future__ import annotations

import math
import random
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..audit.checks import audit
from ..audit.planfile import PlanData
from ..baselines.factory import SQP_STEPS
from ..closed_loop import Simulation
from ..costs.tracking import Tracking
from ..kinematics import STOP_SPEED, next_angles, steer_rotations
from ..model.build import Model
from ..planformat import POSE, VELOCITY, WHEEL_PARTS, wheel_column
from ..terms import Array
from .methods import Config


def plan_data(model: Model, sim: Simulation, name: str) -> PlanData:
    """A simulation as the columns ``swmr check`` reads from a plan file."""
    T = sim.t.size
    cols: dict[str, Array] = {"k": np.arange(T, dtype=float), "t": sim.t}
    cols.update(zip(POSE, sim.poses.T, strict=True))
    cols.update(zip(VELOCITY, sim.nu.T, strict=True))
    for n, wheel in enumerate(model.wheel_names):
        for part, values in zip(WHEEL_PARTS, (sim.angles, sim.speeds, sim.rates), strict=True):
            cols[wheel_column(wheel, part)] = values[:, n]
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


def evaluate(model: Model, config: Config, sim: Simulation, step_ms: list[float]) -> MethodResult:
    """Every figure of one configuration's run."""
    plan = plan_data(model, sim, config.label)
    steps, worst, failed = audited(model, plan)
    weights = tracking_weights(model)
    metric = None if weights is None else sim.metric(*weights)
    err = sim.poses[:, :2] - sim.reference[:, :2]
    parts = [s.split(":") for s in sim.status[1:]]
    feasible = not any(p[0] == "infeasible" or p[1:2] == ["solver_failed"] for p in parts)
    return MethodResult(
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


def _refinability(outcomes: list[MethodResult]) -> None:
    """``refines`` of each method with two or more iteration counts: the metric falls from the
    fewest to the most iterations with no new violation (executed or predicted)."""
    by_family: dict[str, list[MethodResult]] = {}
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


@dataclass
class MethodResult:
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
