"""Closed loop over a reference: one planner step per control period, poses by the plant."""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import ConfigError
from .kinematics import signed_speeds, wheel_velocities
from .model.build import Model
from .motion import integrate, to_body
from .planner.budget import BudgetWarning
from .planner.stateful import Planner
from .references.samples import window
from .status import START
from .terms import Array, Trajectory


@dataclass(frozen=True)
class Simulation:
    """An executed plan, one row per step k = 0..T (row 0 is the start).

    Attributes:
        t: Times t_k [s].
        poses: World poses (x, y, psi) at t_k [m, m, rad].
        nu: Chassis velocity nu^k, held over [t_k, t_k+1) [m/s, m/s, rad/s].
        angles: Steering angle per wheel [rad], shape (T+1, N).
        speeds: Signed ground speed per wheel along its heading [m/s].
        rates: (angle_k - angle_(k-1)) / tau [rad/s] (0 in row 0).
        reference: Reference poses at t_k.
        iterations, solve_ms, cost, status: Per row, from the step that planned nu^k.
        solver_ms, solver_iterations: Per row, the solver's wall time [ms] and interior-point
            iterations in that step.
        over_budget: Per row, the step took longer than the layout's ``time_budget_ms``
            (False in row 0 and without a budget).
        predictions: Planned nu^1..nu^K of each step, shape (T, K, 3).
    """

    t: Array
    poses: Array
    nu: Array
    angles: Array
    speeds: Array
    rates: Array
    reference: Array
    iterations: np.ndarray
    solve_ms: Array
    solver_ms: Array
    solver_iterations: np.ndarray
    cost: Array
    status: list[str]
    over_budget: np.ndarray
    predictions: Array

    def rows(self) -> Rows:
        """The whole plan as one block of rows (what plan writers consume)."""
        K = self.predictions.shape[1]
        return Rows(
            k0=0,
            previous_nu=self.nu[0],
            t=self.t,
            poses=self.poses,
            nu=self.nu,
            angles=self.angles,
            speeds=self.speeds,
            rates=self.rates,
            reference=self.reference,
            iterations=self.iterations,
            solve_ms=self.solve_ms,
            solver_ms=self.solver_ms,
            solver_iterations=self.solver_iterations,
            cost=self.cost,
            status=self.status,
            over_budget=self.over_budget,
            predictions=np.concatenate([np.full((1, K, 3), np.nan), self.predictions]),
        )

    def metric(self, q: Array, r: Array) -> float:
        """Metric (21): sum over k = 1..T of e_k' Q e_k + u_k' R u_k."""
        e = self.poses[1:] - self.reference[1:]
        u = np.diff(self.nu, axis=0)
        return float(np.sum(e * e * q) + np.sum(u * u * r))


def start_state(model: Model, samples: Array, start: str) -> tuple[Array, Array, Array | None]:
    """Initial (pose, nu0, angles) for ``start`` = ``rest`` (config's [initial]) or ``reference``.

    ``reference`` starts on the reference's first pose at its first finite-difference velocity
    with the wheels aligned to it (the paper's setting).
    """
    pose = samples[0, 1:4].copy()
    if start == "reference":
        nu0 = to_body(pose[2], (samples[1, 1:4] - samples[0, 1:4]) / model.tau)
        _check_start(
            model,
            pose,
            nu0,
            None,
            "the reference's first velocity",
            "slow the reference's start or use --start rest",
            "--start",
        )
        return pose, nu0, None
    nu0 = model.initial_velocity.copy()
    _check_start(
        model,
        pose,
        nu0,
        model.initial_angles,
        "initial.velocity",
        "lower [initial] velocity",
        "initial.velocity",
    )
    return pose, nu0, model.initial_angles


def _check_start(
    model: Model, pose: Array, nu0: Array, angles: Array | None, what: str, fix: str, field: str
) -> None:
    """A start state must itself be feasible: within every limit, wheels aligned."""
    z = wheel_velocities(nu0, model.positions)
    if angles is not None:
        speed = np.hypot(z[:, 0], z[:, 1])
        across = np.abs(-np.sin(angles) * z[:, 0] + np.cos(angles) * z[:, 1])
        bad = np.flatnonzero(across > 1e-9 + 1e-9 * speed)
        if bad.size:
            name = model.wheel_names[int(bad[0])]
            raise ConfigError(
                f"wheel {name!r} does not point along its velocity at the start; give angles "
                "aligned with initial.velocity, or omit initial.angles",
                field="initial.angles",
            )
    traj = Trajectory(nu0[None], np.zeros((1, 3)), pose[None], model.positions, model.tau)
    for index in range(len(model.constraints)):
        for ev in model.evaluate(index, traj):
            if np.any(ev.used > ev.limit):
                raise ConfigError(
                    f"{what} breaks {ev.name} ({float(np.max(ev.used)):.6g} > {ev.limit:.6g} "
                    f"{ev.unit}); {fix}",
                    field=field,
                )


@dataclass(frozen=True)
class PlanRow:
    """One row of an executed plan, as the closed loop produces it (the plan file's columns).

    Attributes:
        k: Step index (0 is the start).
        t: Time t_k [s].
        pose: World pose (x, y, psi) at t_k [m, m, rad].
        nu: Chassis velocity nu^k, held over [t_k, t_k+1) [m/s, m/s, rad/s].
        angles, speeds, rates: Per wheel: steering angle [rad], signed speed [m/s],
            (angle_k - angle_(k-1)) / tau [rad/s] (0 in row 0).
        reference: Reference pose at t_k.
        iterations, solve_ms, solver_ms, solver_iterations, cost, status, over_budget: From
            the step that planned nu^k (0, ``start`` and False in row 0).
        prediction: That step's planned nu^1..nu^K, shape (K, 3); None in row 0.
    """

    k: int
    t: float
    pose: Array
    nu: Array
    angles: Array
    speeds: Array
    rates: Array
    reference: Array
    iterations: int
    solve_ms: float
    solver_ms: float
    solver_iterations: int
    cost: float
    status: str
    over_budget: bool
    prediction: Array | None


@dataclass(frozen=True)
class Rows:
    """Consecutive plan rows k0..k0+n-1 as column arrays (what writers and summaries consume).

    Attributes:
        k0: Step index of the first row.
        previous_nu: nu of row k0 - 1 (row 0's own nu when k0 = 0, so that u_0 = 0) [m/s,
            m/s, rad/s].
        predictions: Per row the planned nu^1..nu^K, shape (n, K, 3); NaN in row 0.
        The other attributes are as in :class:`Simulation`, one entry per row.
    """

    k0: int
    previous_nu: Array
    t: Array
    poses: Array
    nu: Array
    angles: Array
    speeds: Array
    rates: Array
    reference: Array
    iterations: np.ndarray
    solve_ms: Array
    solver_ms: Array
    solver_iterations: np.ndarray
    cost: Array
    status: list[str]
    over_budget: np.ndarray
    predictions: Array

    @property
    def n(self) -> int:
        """Number of rows."""
        return int(self.t.size)

    @property
    def k(self) -> np.ndarray:
        """Step index of every row."""
        return np.arange(self.k0, self.k0 + self.n)

    def increments(self) -> Array:
        """u_k = nu^k - nu^(k-1) of every row (u_0 = 0), shape (n, 3)."""
        return np.diff(self.nu, axis=0, prepend=self.previous_nu[None])

    @staticmethod
    def stack(rows: Sequence[PlanRow], previous_nu: Array, K: int) -> Rows:
        """Rows from per-step records (at least one; consecutive)."""

        def col(name: str) -> Array:
            return np.array([getattr(r, name) for r in rows])

        pred = np.full((len(rows), K, 3), np.nan)
        for i, r in enumerate(rows):
            if r.prediction is not None:
                pred[i] = r.prediction
        return Rows(
            k0=rows[0].k,
            previous_nu=np.asarray(previous_nu, dtype=float),
            t=col("t"),
            poses=col("pose"),
            nu=col("nu"),
            angles=col("angles"),
            speeds=col("speeds"),
            rates=col("rates"),
            reference=col("reference"),
            iterations=col("iterations"),
            solve_ms=col("solve_ms"),
            solver_ms=col("solver_ms"),
            solver_iterations=col("solver_iterations"),
            cost=col("cost"),
            status=[r.status for r in rows],
            over_budget=col("over_budget"),
            predictions=pred,
        )


def closed_loop(
    model: Model,
    samples: Array,
    start: str = "rest",
    progress: Callable[[int, int], None] | None = None,
    trace: list[object] | None = None,
    make_planner: Callable[[Model, Array, Array | None], Any] | None = None,
    notice: Callable[[str], None] | None = None,
) -> Iterator[PlanRow]:
    """The closed loop as a stream of rows 0..T; nothing is kept from one row to the next.

    The start state is checked (and the planner built) when this is called, so a refused
    start raises here, before any row; see :func:`simulate` for the arguments. Under a time
    budget the planner is warmed up first (:meth:`Planner.warm_up`: the first steps then cost
    what later ones do, and a budget below this machine's floor is told once): to ``notice``
    when given, else as a :class:`~swmr_cli.planner.budget.BudgetWarning`.
    """
    pose, nu0, angles0 = start_state(model, samples, start)
    planner = (make_planner or Planner)(model, nu0, angles0)
    if model.time_budget_ms is not None and hasattr(planner, "warm_up"):
        if notice is None:
            planner.warm_up()
        else:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", BudgetWarning)
                told = planner.warm_up()
            if told is not None and told.warning is not None:
                notice(told.warning)
    return _rows(model, samples, planner, pose, progress, trace)


def _rows(
    model: Model,
    samples: Array,
    planner: Any,
    pose: Array,
    progress: Callable[[int, int], None] | None,
    trace: list[object] | None,
) -> Iterator[PlanRow]:
    T = samples.shape[0] - 1
    nu = np.array(planner.nu0, dtype=float)
    angles = np.array(planner.angles, dtype=float)
    zeros = np.zeros(model.N)
    yield _row(model, 0, samples[0], pose, nu, angles, zeros, None, START)
    for k in range(T):
        res = planner.step(pose, window(samples, k, model.K), trace=trace)
        pose = integrate(pose, nu, model.tau, model.plant)
        nu = np.array(res.nu[1], dtype=float)
        rates = (res.angles - angles) / model.tau
        angles = np.array(res.angles, dtype=float)
        yield _row(model, k + 1, samples[k + 1], pose, nu, angles, rates, res, res.status)
        if progress is not None:
            progress(k + 1, T)


def _row(
    model: Model,
    k: int,
    sample: Array,
    pose: Array,
    nu: Array,
    angles: Array,
    rates: Array,
    res: Any,
    status: str,
) -> PlanRow:
    z = wheel_velocities(nu, model.positions)
    return PlanRow(
        k=k,
        t=float(sample[0]),
        pose=pose,
        nu=nu,
        angles=angles,
        speeds=signed_speeds(z, angles),
        rates=np.asarray(rates, dtype=float),
        reference=np.array(sample[1:4], dtype=float),
        iterations=0 if res is None else int(res.iterations),
        solve_ms=0.0 if res is None else float(res.solve_ms),
        solver_ms=0.0 if res is None else float(res.solver_ms),
        solver_iterations=0 if res is None else int(res.solver_iterations),
        cost=0.0 if res is None else float(res.cost),
        status=status,
        over_budget=bool(getattr(res, "over_budget", False)),  # a baseline has no budget
        prediction=None if res is None else np.array(res.nu[1:], dtype=float),
    )


def blocks(rows: Iterable[PlanRow], size: int, K: int) -> Iterator[Rows]:
    """Group a stream of rows into :class:`Rows` blocks of at most ``size`` rows."""
    previous: Array | None = None
    buf: list[PlanRow] = []
    for row in rows:
        if previous is None:
            previous = row.nu
        buf.append(row)
        if len(buf) == size:
            yield Rows.stack(buf, previous, K)
            previous = buf[-1].nu
            buf = []
    if buf:
        assert previous is not None
        yield Rows.stack(buf, previous, K)


def simulate(
    model: Model,
    samples: Array,
    start: str = "rest",
    progress: Callable[[int, int], None] | None = None,
    trace: list[object] | None = None,
    make_planner: Callable[[Model, Array, Array | None], Any] | None = None,
) -> Simulation:
    """Follow a resampled reference (rows t, x, y, psi on the tau grid) in closed loop.

    The whole run in memory (for the library and tests); ``swmr plan`` streams the rows of
    :func:`closed_loop` to its file instead.

    Args:
        model: The planner model.
        samples: Reference on the planner's grid, shape (T+1, 4).
        start: ``rest`` or ``reference``, see :func:`start_state`.
        progress: Called with (done, total) after every step.
        trace: Optional list receiving every iteration record of every step.
        make_planner: Builds the planner from (model, nu0, angles) instead of
            :class:`Planner` (e.g. a baseline of :mod:`swmr_cli.baselines` with the same
            ``step``, ``nu0`` and ``angles``).
    """
    return collect(closed_loop(model, samples, start, progress, trace, make_planner), model.K)


def collect(rows: Iterable[PlanRow], K: int) -> Simulation:
    """A whole stream of rows 0..T (e.g. from :func:`closed_loop`) as one Simulation.

    Args:
        rows: The rows, in order, starting with row 0.
        K: The horizon of the planner that made them.
    """
    got = list(rows)
    b = Rows.stack(got, got[0].nu, K)
    return Simulation(
        t=b.t,
        poses=b.poses,
        nu=b.nu,
        angles=b.angles,
        speeds=b.speeds,
        rates=b.rates,
        reference=b.reference,
        iterations=b.iterations,
        solve_ms=b.solve_ms,
        solver_ms=b.solver_ms,
        solver_iterations=b.solver_iterations,
        cost=b.cost,
        status=b.status,
        over_budget=b.over_budget,
        predictions=b.predictions[1:],
    )
