"""First iterates of a period (warm, hold, brake, steer, start from rest, turn) and stop pricing."""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import cached_property, lru_cache

import numpy as np

from .backends import Backend, SolverOptions, SolveStatus, primal_violation, solve_once
from .compile import (
    StepData,
    Structure,
    build_step,
    cost_value,
    redirect,
    small_program_data,
)
from .expressions import Horizon
from .kinematics import STOP_SPEED, stacked_rotations, wrap_half_pi
from .model import Model
from .solve import (
    CHECK_TIGHTEN,
    Solution,
    SubproblemSolver,
    algorithm1,
    broken_limits,
    is_feasible,
    terms_satisfied,
    unusable_reason,
)
from .status import First, Outcome
from .terms import Array

#: At rest, drive off along the best motion the held angles allow when it gains at least this
#: fraction of the cost reduction the best unconstrained-angle motion gains; otherwise turn the
#: wheels in place toward that motion first.
DRIVE_FIT = 0.5
#: Margin by which the small problems keep strictly inside every constraint term, so that the
#: exact check (1e-9 relative) passes.
SMALL_MARGIN = 1e-7
#: Relative margin by which the unconstrained best held velocity must meet every term to be
#: taken without solving the small problem.
FREE_MARGIN = 1e-6
#: Largest cone violation, relative to 1 + max |b|, of a small problem's answer that is used.
SMALL_ANSWER_TOLERANCE = 1e-4
#: A reversible wheel's speed "passes near zero" in a plan when it falls to this fraction of its
#: fastest (nu^0 included); a plan with it reversed from its first such step on is priced for
#: each fraction (the reversal's timing matters: the better plan of the two is taken).
REVERSE_NEAR = (0.3, 0.5)
#: Statuses of a small problem whose answer is worth checking.
_ANSWERED = (SolveStatus.SOLVED, SolveStatus.ALMOST_SOLVED, SolveStatus.MAX_TIME)


@dataclass
class WheelState:
    """The actuator state a real robot has: velocity, wheel angles and roll directions.

    Attributes:
        model: The planner model.
        nu0: Current chassis velocity nu^0 [m/s, m/s, rad/s].
        angles: Steering angle of every wheel [rad] (read-only array, replaced, never written).
        signs: Roll direction of every wheel along its angle (+1 forward, -1 backward).
        previous: The last plan nu^1..nu^K, or None.
    """

    model: Model
    nu0: Array
    angles: Array
    signs: Array
    previous: Array | None = None
    moving: np.ndarray = field(init=False)  # bool, per wheel
    all_moving: bool = field(init=False)
    # (angles, their unit headings): angles are replaced, never written, so identity tells
    _unit: tuple[Array, Array] | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        self.set_velocity(self.nu0)

    def set_velocity(self, nu0: Array) -> None:
        """Make ``nu0`` the current velocity and refresh which wheels move."""
        self.nu0 = nu0
        z0 = self.wheels(nu0)
        self.moving = np.hypot(z0[:, 0], z0[:, 1]) > STOP_SPEED
        self.all_moving = bool(self.moving.all())

    def wheels(self, nu: Array) -> Array:
        """z_n = H_n nu for one velocity (3,) or a sequence (..., 3), shape (..., N, 2)."""
        z = np.asarray(nu) @ self.model.wheel_map
        return np.asarray(z.reshape(*z.shape[:-1], self.model.N, 2))

    def directions(self, z1: Array | None) -> Array:
        """Step-1 headings: held angle, signed by roll direction (chosen by z1 when stopped;
        z1 may be None when every wheel moves)."""
        if self._unit is None or self._unit[0] is not self.angles:
            u = np.empty((self.model.N, 2))
            np.cos(self.angles, out=u[:, 0])
            np.sin(self.angles, out=u[:, 1])
            self._unit = (self.angles, u)
        e = self._unit[1]
        if self.all_moving or z1 is None:
            return np.asarray(self.signs[:, None] * e)
        along = (e * z1).sum(axis=1)
        signs = np.where(self.moving, self.signs, np.where(along < 0, -1.0, 1.0))
        return np.asarray(signs[:, None] * e)

    def turn_rates(self) -> Array:
        """omega-hat^0..omega-hat^(K-1) for the pose handles' headings: omega^0 is known, the
        rest come from the shifted previous plan (nu-hat^l = previous^(l+1))."""
        if self.previous is None:
            return np.full(self.model.K, self.nu0[2])
        return np.concatenate([self.nu0[2:], self.previous[1:, 2]])


@dataclass
class Period:
    """What the strategies see of one control period.

    Attributes:
        model: The planner model.
        structure: The compiled pattern.
        horizon: This period's handles (state, pose, reference window).
        state: The wheel state at the start of the period.
        pose: World pose [m, m, rad].
        reference: Reference poses at t_0..t_K, shape (K+1, 3).
        deadline: ``time.perf_counter()`` value the step should end by, or None.
        backend: The solver backend (for the small problems).
    """

    model: Model
    structure: Structure
    horizon: Horizon
    state: WheelState
    pose: Array
    reference: Array
    deadline: float | None
    backend: Backend
    _step: StepData | None = None
    _dirs: Array | None = None
    failures: list[str] = field(default_factory=list)  # why small problems went unsolved

    def step_for(self, directions: Array) -> StepData:
        """The period's step data with these step-1 headings (built once, then redirected)."""
        if self._step is None:
            self._step = build_step(self.model, self.structure, self.horizon, directions)
        elif self._dirs is None or not np.array_equal(directions, self._dirs):
            self._step = redirect(self.model, self.structure, self._step, directions)
        self._dirs = directions
        return self._step

    def remaining(self) -> float | None:
        """Seconds left before the deadline (None without one)."""
        return None if self.deadline is None else self.deadline - time.perf_counter()

    def expired(self) -> bool:
        """The deadline has passed."""
        return self.deadline is not None and time.perf_counter() >= self.deadline


@dataclass(frozen=True)
class Start:
    """A period's first iterate, or the final plan when no optimisation is to run.

    Attributes:
        first: Which strategy produced it.
        plan: nu^1..nu^K, shape (K, 3).
        step: The step data its feasibility was checked on (None when final without one).
        directions: The step-1 headings of that check.
        final: When set, the plan is the command and Algorithm 1 does not run; the outcome.
        detail: More about ``final``, or None.
        angles: Wheel angles to take (turning in place), or None (from the command).
    """

    first: First
    plan: Array
    step: StepData | None
    directions: Array | None
    final: Outcome | None = None
    detail: str | None = None
    angles: Array | None = None


#: A strategy proposes a first iterate for a period, or None when it has none.
Strategy = Callable[[Period], Start | None]


def first_iterate(p: Period) -> Start:
    """The first strategy that has a feasible first iterate, in the documented order.

    Moving: warm, hold, brake, steer; otherwise a stop (``infeasible``). At rest:
    :func:`from_rest`.
    """
    if not np.count_nonzero(p.state.moving):
        return from_rest(p)
    for strategy in MOVING:
        start = strategy(p)
        if start is not None:
            return start
    # Nothing feasible (e.g. a keep-out the last prediction missed): command a stop, as an
    # emergency stop would, and flag the row with the limits that made it so.
    # A solver failure on the way is named: the stop may not be the limits' fault.
    why = p.failures[0] if p.failures else None
    stop = np.zeros((p.model.K, 3))
    held = np.repeat(p.state.nu0[None], p.model.K, axis=0)
    broken = infeasible_detail(_broken(p, held) + _broken(p, stop), why)
    return Start(First.INFEASIBLE, stop, None, None, Outcome.STOP, broken)


def _broken(p: Period, plan: Array) -> list[str]:
    """The limits (term names) a plan held from the current state breaks, in check order."""
    s = p.state
    directions = s.directions(None if s.all_moving else s.wheels(plan[0]))
    names = broken_limits(p.model, p.step_for(directions), directions, plan)
    return [n.split("[")[0].split(".")[0] for n in names]


def infeasible_detail(limits: list[str], failure: str | None) -> str:
    """The detail of an ``infeasible`` status: the limits that made the period infeasible,
    ``+``-joined without repeats, then ``/<solver failure>`` when one happened on the way."""
    names = "+".join(dict.fromkeys(limits))
    return names if failure is None else f"{names}/{failure}"


def _candidate_start(p: Period, first: First, cand: Array) -> Start | None:
    s = p.state
    # headings depend on the candidate only through stopped wheels
    if p._step is None or p._dirs is None or not s.all_moving:
        p.step_for(s.directions(None if s.all_moving else s.wheels(cand[0])))
    step, dirs = p._step, p._dirs
    assert step is not None and dirs is not None
    return Start(first, cand, step, dirs) if is_feasible(p.model, step, dirs, cand) else None


def warm(p: Period) -> Start | None:
    """The previous plan shifted by one period, its last velocity repeated."""
    prev = p.state.previous
    if prev is None:
        return None
    return _candidate_start(p, First.WARM, np.concatenate([prev[1:], prev[-1:]]))


def hold(p: Period) -> Start | None:
    """The current velocity held over the horizon (feasible whenever nu^0 meets the terms)."""
    return _candidate_start(p, First.HOLD, np.repeat(p.state.nu0[None], p.model.K, axis=0))


def brake(p: Period) -> Start | None:
    """nu^0 itself breaks a limit: slow down along it (keeps every wheel's heading)."""
    s = p.state
    directions = s.directions(s.wheels(s.nu0))
    step = p.step_for(directions)
    # nu^0 held is what failed: try it scaled down at once, then the best profile along it
    # (one small problem covers every ramp), and the fixed ramps only if that fails
    init = scaled_hold(p, s.nu0, step, directions, slopes=(1.0,), skip_full=True)
    if init is None:
        before = len(p.failures)
        init = brake_profile(p, step, directions)
        if init is None and len(p.failures) > before:  # not solved, so not known infeasible
            init = scaled_hold(p, s.nu0, step, directions, skip_full=True)
    return None if init is None else Start(First.BRAKE, init, step, directions)


def steer(p: Period) -> Start | None:
    """Slowing down along nu^0 is not enough (e.g. drifting into a keep-out under an
    acceleration limit): the nearest velocity, held, that steers the wheels by at most
    delta/2 and meets every term."""
    s = p.state
    directions = s.directions(s.wheels(s.nu0))
    step = p.step_for(directions)
    init = nearest_hold(p, step, directions)
    return None if init is None else Start(First.STEER, init, step, directions)


#: The strategies tried, in order, when the robot moves.
MOVING: tuple[Strategy, ...] = (warm, hold, brake, steer)


def from_rest(p: Period) -> Start:
    """Start from rest (the contraction collapses at nu^0 = 0, so Algorithm 1 cannot start).

    Two small convex problems over a velocity held for the whole horizon: the one with the
    least cost g that every constraint term allows (the target), and the same with every
    wheel also within delta/2 of its held angle. When the second gains at least
    :data:`DRIVE_FIT` of the target's cost reduction the robot drives off along it (from
    :func:`drive_profile`, or the velocity held or ramped by :func:`scaled_hold` when the
    profile breaks a term); otherwise it turns the wheels in place toward the target.
    Staying at rest is checked like any other command: when it breaks a term (e.g. a keep-in
    the robot stands outside of), the period is ``infeasible``.
    """
    m, s = p.model, p.state
    K = m.K
    stop = np.zeros((K, 3))
    # the step-1 half-planes do not enter the small problems (their plans keep the steering
    # cones by construction): the held headings serve until the target picks the roll signs
    directions = s.directions(None)
    step = p.step_for(directions)

    def stay(outcome: Outcome, detail: str | None = None) -> Start:
        if not is_feasible(m, step, directions, stop):
            broken = infeasible_detail(_broken(p, stop), detail)
            return Start(First.INFEASIBLE, stop, None, None, Outcome.STOP, broken)
        return Start(First.REST, stop, step, directions, outcome, detail)

    # plans holding one velocity (directions only change A's step-1 rows, so this serves
    # both small problems)
    f = step.cost_map @ step.x_stop + step.cost_c  # the cost's residuals standing still
    g_rest = float(step.cost_w @ (f * f))  # = cost_value(step, step.x_stop)
    if not g_rest > 0.0:
        return stay(Outcome.IDLE)
    qp = held_qp(p.structure, step, g_rest, f)
    # the constant motion the cost likes best among those every constraint term allows
    target, why = held_motion(p, step, None, qp)
    if target is None:
        # a problem proven infeasible means no held motion is allowed: nothing to gain
        failed = why not in ("primal_infeasible", "dual_infeasible")
        return stay(Outcome.SOLVER_FAILED if failed else Outcome.IDLE, why if failed else None)
    gain = qp.gain(target)
    if gain <= 1e-9:  # no allowed motion lowers the cost
        return stay(Outcome.IDLE)
    z_t = s.wheels(target)
    directions = s.directions(z_t)
    step = p.step_for(directions)
    # ... and the best one the held wheel angles allow: drive off if it gains at least
    # DRIVE_FIT of what the target gains, else turn the wheels toward the target first
    G = wedge(m, directions)
    why = None
    if (G @ target >= 0.0).all():
        drive: Array | None = target
    else:
        drive, why = held_motion(p, step, G, qp)
    fit = 0.0 if drive is None else qp.gain(drive) / gain
    init = None
    if drive is not None and fit >= DRIVE_FIT:
        init = drive_profile(p, step, directions, drive, f)
        if init is None:
            init = scaled_hold(p, drive, step, directions)
    if init is None:
        if not is_feasible(m, step, directions, stop):
            broken = infeasible_detail(_broken(p, stop), why)
            return Start(First.INFEASIBLE, stop, None, None, Outcome.STOP, broken)
        # a drive problem that failed (not one that was only worse) is named
        failed = why is not None and why not in ("primal_infeasible", "dual_infeasible")
        return turn_in_place(p, z_t, why if failed else None)
    return Start(First.REST, init, step, directions)


def turn_in_place(p: Period, z_target: Array, detail: str | None = None) -> Start:
    """Rotate each stopped wheel toward its target heading at up to omega_max (the chassis
    stays at rest; the caller has checked that standing still meets every term)."""
    m, s = p.model, p.state
    limit = m.delta * (1.0 - CHECK_TIGHTEN)
    moving = np.hypot(z_target[:, 0], z_target[:, 1]) > STOP_SPEED
    target = np.arctan2(z_target[:, 1], z_target[:, 0])
    turn = np.clip(wrap_half_pi(target - s.angles), -limit, limit)
    angles = s.angles + np.where(moving, turn, 0.0)
    return Start(First.TURN, np.zeros((m.K, 3)), None, None, Outcome.TURNING, detail, angles)


def price_stop(p: Period, start: Start, solution: Solution) -> Solution | None:
    """Standing still, when it beats the best motion the contraction reached.

    The iterates would only creep toward a stop (a wheel reverses only through zero speed,
    and the contracted cones never contain it). Stopped, the wheels may roll either way next
    period, keeping their angles. A gain within the solver's own tolerance is noise.

    Returns:
        The stop as a solution (its g ends the history), or None to keep ``solution``.
    """
    if start.first is First.REST:
        return None
    assert start.step is not None and start.directions is not None
    m = p.model
    stop = np.zeros((m.K, 3))
    g_stop = cost_value(start.step, start.step.x_stop)
    if g_stop < solution.cost - m.solver_tolerance * max(1.0, g_stop) and is_feasible(
        m, start.step, start.directions, stop
    ):
        failed = solution.outcome is Outcome.SOLVER_FAILED  # the failure stays the news
        return replace(
            solution,
            nu=stop,
            cost=g_stop,
            outcome=solution.outcome if failed else Outcome.STOP,
            detail=solution.detail if failed else None,
            history=[*solution.history, g_stop],
        )
    return None


def reversed_tails(
    model: Model, nu0: Array, nu: Array, directions: Array, reverse: np.ndarray, start: np.ndarray
) -> Array:
    """``nu`` with every wheel in ``reverse`` rolling backward from its step ``start`` on,
    along the line it had before (the drive reverses, the angle is held), its speeds those
    of its approach mirrored (the step before the reversal first, then the one before that,
    ...; a velocity through zero at a steady rate has these speeds); the other wheels as
    little changed as least squares allows.

    Args:
        nu0: The current velocity nu^0.
        nu: Plan nu^1..nu^K, shape (K, 3).
        directions: Step-1 headings (the line of a reversal at step 1), shape (N, 2).
        reverse: Which wheels to reverse, shape (N,), bool.
        start: Per wheel, the index (0 = nu^1) of its first reversed step, shape (N,).
    """
    out = np.array(nu, dtype=float)
    H = model.H
    K, N = nu.shape[0], model.N
    Z = (np.concatenate([nu0[None], nu]) @ model.wheel_map).reshape(K + 1, N, 2)  # steps 0..K
    speeds = np.hypot(Z[..., 0], Z[..., 1])
    wheels = np.arange(N)
    before = np.where((start == 0)[:, None], directions, Z[start, wheels])  # step start
    line = before / np.maximum(np.hypot(before[:, 0], before[:, 1]), STOP_SPEED)[:, None]
    for k in range(K):
        sel = reverse & (start <= k)
        if not sel.any():
            continue
        mirror = np.maximum(2 * start[sel] - k, 0)  # step start - 1 - (k - start), 0-based
        target = -speeds[mirror, wheels[sel]][:, None] * line[sel]
        Hs = H[sel].reshape(-1, 3)  # the wheels' rows of z = H nu, stacked
        # the least-norm change of nu^k that takes those wheels to their targets
        change = (target - Z[k + 1, sel]).ravel()
        out[k] = nu[k] + np.linalg.lstsq(Hs, change, rcond=None)[0]
    return out


def price_reversal(
    p: Period,
    start: Start,
    solution: Solution,
    solver: SubproblemSolver,
    deadline: float | None = None,
) -> Solution | None:
    """The plan with the wheels whose speed passes near zero reversed, when it costs less.

    Algorithm 1 keeps every wheel on the branch it started on (a wheel's velocity leaves the
    cone about +a only through zero speed, where the contracted cones collapse), so a reversal
    of the drive is priced as the stop is: for each fraction of :data:`REVERSE_NEAR`, every
    wheel whose speed in the plan falls to that fraction of its fastest (nu^0 included) rolls
    backward from its first such step on (:func:`reversed_tails`; all of them together: one
    decision for the whole robot, not module by module). When that plan passes the exact
    check, Algorithm 1 runs from it on its own branches; the best answer is taken when it
    lowers g by more than the solver's relative tolerance.

    Args:
        deadline: When the runs of Algorithm 1 must end (``perf_counter()``); default the
            period's.

    Returns:
        The reversed plan as a solution (its g ends the history), or None to keep ``solution``.
    """
    m = p.model
    until = p.deadline if deadline is None else deadline
    late = until is not None and time.perf_counter() >= until
    if not m.reversible or m.contraction != "ball" or start.step is None or late:
        return None  # the tangent cones of contraction = cone are built about +a only
    assert start.directions is not None
    s = p.state
    speeds = np.hypot(*np.moveaxis(s.wheels(solution.nu), -1, 0))  # (K, N)
    fastest = np.maximum(speeds.max(axis=0), np.hypot(*s.wheels(s.nu0).T))
    best: Solution | None = None
    tried: list[np.ndarray] = []
    runs: list[Solution] = []  # every run's subproblems and time count
    for near in REVERSE_NEAR:
        low = speeds <= near * fastest
        first = np.argmax(low, axis=0)  # the first slow step of each wheel
        reverse = low.any(axis=0) & (fastest > STOP_SPEED)
        where = np.where(reverse, first, -1)
        if not reverse.any() or any(np.array_equal(where, t) for t in tried):
            continue
        tried.append(where)
        centre = reversed_tails(m, s.nu0, solution.nu, start.directions, reverse, first)
        if not is_feasible(m, start.step, start.directions, centre):
            continue
        # Algorithm 1 from a feasible plan: every iterate feasible, g non-increasing from there
        alt = algorithm1(m, p.structure, start.step, solver, centre, start.directions, until)
        runs.append(alt)
        if best is None or alt.cost < best.cost:
            best = alt
    # any gain beyond rounding is one (relative: g near the reference may be far below 1)
    if best is None or not best.cost < solution.cost - m.solver_tolerance * solution.cost:
        return None
    return replace(
        solution,
        nu=best.nu,
        cost=best.cost,
        iterations=solution.iterations + sum(r.iterations for r in runs),
        outcome=best.outcome,
        detail=best.detail,
        solver_ms=solution.solver_ms + sum(r.solver_ms for r in runs),
        history=[*solution.history, best.cost],
        solver_iterations=solution.solver_iterations + sum(r.solver_iterations for r in runs),
    )


# -- the small problems ---------------------------------------------------------------------
def hold_basis(K: int) -> Array:
    """Plans holding e_x, e_y, e_omega over the horizon, shape (3, K, 3)."""
    return np.repeat(np.eye(3)[:, None, :], K, axis=1)


def plan_map(step: StepData, basis: Array) -> tuple[Array, Array]:
    """x0, T with ``complete(sum_j theta_j basis_j) = x0 + T theta``.

    Exact with the first-order prediction (complete is affine); with the exact one it is the
    first-order map about the exact prediction of standing still, so the small problems
    optimise an approximation of g there (their plans are checked exactly all the same).

    Args:
        basis: Velocity plans nu^1..nu^K, shape (J, K, 3).

    Returns:
        x0, shape (6K,), and T, shape (6K, J).
    """
    J = basis.shape[0]
    x0 = step.x_stop  # complete() of standing still
    # the errors' linear part: e^k gains (nu^(k-1) moved by the model's step map) for k > 1
    before = np.concatenate([np.zeros((J, 1, 3)), basis[:, :-1]], axis=1)
    e = np.cumsum(before @ step.move, axis=1)
    T = np.concatenate([basis.reshape(J, -1), e.reshape(J, -1)], axis=1).T
    return x0, T


def wedge(model: Model, directions: Array) -> Array:
    """Rows G with G nu >= 0 iff every wheel's velocity lies within delta/2 of its heading:
    row (j, n) is (R_j d_n)' H_n (two batched products: einsum costs several times more)."""
    N = model.N
    Rd = (directions @ stacked_rotations(0.5 * model.delta)).reshape(N, 2, 1, 2)  # (n, j, 1, xy)
    return (Rd @ model.H[:, None]).reshape(N, 2, 3).transpose(1, 0, 2).reshape(2 * N, 3)


@lru_cache(maxsize=8)
def _pairs(m: int) -> tuple[np.ndarray, np.ndarray]:
    """Every pair i < j of m rows (numpy's triu_indices costs more than the rest of a solve)."""
    return np.triu_indices(m, 1)


def _cross(a: Array, b: Array) -> Array:
    """Row-wise cross products of (m, 3) arrays (np.cross costs ten times as much here)."""
    out = np.empty(a.shape)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def wedge_qp(P: Array, q: Array, G: Array, free: Array | None = None) -> Array | None:
    """argmin 1/2 x'Px + q'x over velocities x (3,) with G x >= 0, P positive definite.

    The feasible set is a polyhedral cone with its apex at 0 (e.g. every wheel within delta/2
    of its heading, :func:`wedge`), so the minimiser is the apex, the free minimiser, or the
    minimiser on one row's plane or on the line where two rows' planes meet (in three
    dimensions a face of the cone lies in at most two of them). Every such candidate is
    computed at once and the feasible one of least cost is the answer: no solver, no
    iterations. Each candidate meets its own rows by construction (on a plane x = B y, B an
    orthonormal basis of it; on a line x = t (G_i x G_j)), never through P^-1, so a P that
    hardly weighs one direction (a cost blind to it, the held QP's 1e-6 ridge alone) leaves
    them exact; the other rows are checked to rounding (G x >= -1e-12 |G_i| |x|).

    Args:
        free: -P^-1 q, if the caller has it.

    Returns:
        The minimiser, or None when the numbers are not finite or no candidate is.
    """
    if not math.isfinite(float(P.sum() + q.sum() + G.sum())):  # finite only if every entry is
        return None
    norms = np.hypot.reduce(G, axis=1)
    rows = norms > 0.0  # a zero row holds everywhere: it bounds nothing
    G, norms = G[rows], norms[rows]
    cands: list[Array] = [np.zeros((1, 3))]
    if free is not None:
        cands.append(free[None])
    else:
        with contextlib.suppress(np.linalg.LinAlgError):  # singular: the faces still answer
            cands.append(np.asarray(np.linalg.solve(P, -q), dtype=float)[None])
    if G.shape[0]:
        # each row's plane: an orthonormal basis (b1, b2) of the vectors it is zero on
        n = G / norms[:, None]
        b1 = _cross(n, np.eye(3)[np.argmin(np.abs(n), axis=1)])
        b1 /= np.hypot.reduce(b1, axis=1)[:, None]
        B = np.stack([b1, _cross(n, b1)], axis=2)  # (m, 3, 2)
        M = B.transpose(0, 2, 1) @ P @ B  # B'PB, positive definite
        r = -(q @ B)  # (m, 2)
        det = M[:, 0, 0] * M[:, 1, 1] - M[:, 0, 1] ** 2
        with np.errstate(divide="ignore", invalid="ignore"):
            y = np.stack(
                [
                    (M[:, 1, 1] * r[:, 0] - M[:, 0, 1] * r[:, 1]) / det,
                    (M[:, 0, 0] * r[:, 1] - M[:, 0, 1] * r[:, 0]) / det,
                ],
                axis=1,
            )
        cands.append((B @ y[:, :, None])[:, :, 0])
        # each pair of rows whose planes meet in a line: the minimiser on that line
        i, j = _pairs(G.shape[0])
        U = _cross(G[i], G[j])
        meet = np.hypot.reduce(U, axis=1) > 1e-12 * norms[i] * norms[j]
        U = U[meet]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -(U @ q) / ((U @ P) * U).sum(axis=1)
        cands.append(U * t[:, None])
    X = np.concatenate(cands)
    tol = 1e-12 * norms * np.hypot.reduce(X, axis=1)[:, None]
    ok = np.isfinite(X).all(axis=1) & np.all(X @ G.T + tol >= 0.0, axis=1)
    cost = 0.5 * ((X @ P) * X).sum(axis=1) + X @ q
    cost[~ok] = np.inf
    best = int(np.argmin(cost))
    return X[best] if np.isfinite(cost[best]) else None


@dataclass(frozen=True)
class HeldQP:
    """g of plans holding one velocity nu over the horizon, as a QP in nu (up to a constant
    and a scale): g(x0 + T nu) / scale ~ 1/2 nu' P nu + q' nu, x0 the plan standing still.

    Attributes:
        step: The period's step data (x0 is its ``x_stop``).
        P: Hessian, with a tiny ridge, shape (3, 3).
        q: Gradient at rest, shape (3,).
        free: The unconstrained minimiser -P^-1 q, shape (3,).
    """

    step: StepData
    P: Array
    q: Array
    free: Array

    @property
    def x0(self) -> Array:
        """The plan standing still, shape (6K,)."""
        return self.step.x_stop

    @cached_property
    def T(self) -> Array:
        """The plan's change per unit of held velocity, shape (6K, 3) (built only when a
        small problem needs it)."""
        return plan_map(self.step, hold_basis(self.step.horizon.K))[1]

    def gain(self, nu: Array) -> float:
        """What holding ``nu`` gains over standing still, g(x0) - g(x0 + T nu), in units of the
        scale (exact with the first-order prediction but for the ridge; with the exact one,
        the model the small problems optimise)."""
        return -float((0.5 * (self.P @ nu) + self.q) @ nu)


def _normal_equations(step: StepData, F: Array, f: Array) -> tuple[Array, Array]:
    """(F'WF, F'Wf) of g(x0 + T theta) = sum w (F theta + f)^2, F = M T, f = M x0 + c (M the
    cost map, W its weights): g is quadratic in theta with Hessian 2 F'WF, gradient 2 F'Wf at 0."""
    WF = step.cost_w[:, None] * F
    return F.T @ WF, WF.T @ f


def held_qp(s: Structure, step: StepData, scale: float, f: Array | None = None) -> HeldQP:
    """The :class:`HeldQP` of a period, scaled by ``scale`` (a typical value of g, the cost of
    standing still) so that the solver's tolerances are relative to it.

    Args:
        s: The structure (its held-velocity maps give F without building T).
        f: The cost's residuals standing still, ``cost_map @ x_stop + cost_c``, if known.
    """
    if step.cost_map is s.cost_map:  # the compiled map: F from its held-velocity response
        S_nu, S_e = s.hold_maps
        F = S_nu + S_e @ step.move.T
    else:
        F = np.asarray(step.cost_map @ plan_map(step, hold_basis(s.K))[1])
    if f is None:
        f = step.cost_map @ step.x_stop + step.cost_c
    M, v = _normal_equations(step, F, f)
    # scaled to O(1); the tiny ridge picks the slowest of equally good motions (a cost
    # blind to one velocity component would otherwise leave it to solver noise)
    P = 2.0 * M / scale
    P.flat[::4] += 1e-6
    q = 2.0 * v / scale
    return HeldQP(step, P, q, _spd_solve3(P, -q))


def _spd_solve3(P: Array, r: Array) -> Array:
    """x with P x = r for a symmetric 3 x 3 P (its upper triangle is read), by Cholesky on
    floats (numpy's solve costs tens of microseconds in a control loop for these nine
    numbers); numpy's LU where the factorisation meets a pivot <= 0 (P singular or indefinite
    in rounding); NaN where P or r is not finite or P is singular."""
    (a, b, c), (_, d, e), (_, _, f) = P.tolist()
    r0, r1, r2 = r.tolist()
    if not math.isfinite(a + b + c + d + e + f + r0 + r1 + r2):
        return np.full(3, math.nan)
    s11 = s22 = 0.0
    if a > 0.0:
        l00 = math.sqrt(a)
        l10, l20 = b / l00, c / l00
        s11 = d - l10 * l10
        if s11 > 0.0:
            l11 = math.sqrt(s11)
            l21 = (e - l20 * l10) / l11
            s22 = f - l20 * l20 - l21 * l21
    if not (a > 0.0 and s11 > 0.0 and s22 > 0.0):
        try:
            return np.asarray(np.linalg.solve(np.triu(P) + np.triu(P, 1).T, r), dtype=float)
        except np.linalg.LinAlgError:
            return np.full(3, math.nan)
    l22 = math.sqrt(s22)
    y0 = r0 / l00
    y1 = (r1 - l10 * y0) / l11
    y2 = (r2 - l20 * y0 - l21 * y1) / l22
    x2 = y2 / l22
    x1 = (y1 - l21 * x2) / l11
    x0 = (y0 - l10 * x1 - l20 * x2) / l00
    return np.array([x0, x1, x2])


def held_motion(
    p: Period, step: StepData, wedge_rows: Array | None, qp: HeldQP
) -> tuple[Array | None, str | None]:
    """The velocity whose hold over the whole horizon has the least cost g among those that
    meet every constraint term (strictly, by a small margin) and, when ``wedge_rows`` are
    given, satisfy ``wedge_rows @ nu >= 0``.

    Args:
        qp: The period's held-velocity QP (:func:`held_qp`).

    Returns:
        (the velocity, None), or (None, why it was not solved).
    """
    m = p.model
    P, q = qp.P, qp.q
    # The unconstrained best (:attr:`HeldQP.free`) is the answer when it already meets every
    # term strictly (the common case at rest): one check instead of a conic problem. The same
    # holds one level up: the best motion within the wedge (no solver) is the answer when it
    # meets every term.
    best: Array | None = qp.free
    if wedge_rows is not None and not bool((wedge_rows @ qp.free > 0.0).all()):
        best = wedge_qp(P, q, wedge_rows, qp.free)
    if best is not None and terms_satisfied(m, step, np.repeat(best[None], m.K, 0), FREE_MARGIN):
        return best, None
    extra = [] if wedge_rows is None else [(-wedge_rows, np.zeros(wedge_rows.shape[0]))]
    return small_program(p, step, qp.x0, qp.T, P, q, extra, p.deadline)


def nearest_hold(p: Period, step: StepData, directions: Array) -> Array | None:
    """The plan holding the velocity nearest nu^0 that keeps every wheel within delta/2 of
    its heading and meets every constraint term, if it passes the exact check."""
    m = p.model
    G = wedge(m, directions)
    sol = wedge_qp(np.eye(3), -p.state.nu0, G)  # the answer when it meets every term
    if sol is None or not terms_satisfied(m, step, np.tile(sol, (m.K, 1)), FREE_MARGIN):
        x0, T = plan_map(step, hold_basis(m.K))
        extra = [(-G, np.zeros(G.shape[0]))]
        sol, _ = small_program(p, step, x0, T, np.eye(3), -p.state.nu0, extra, p.deadline)
    if sol is None:
        return None
    cand = np.tile(sol, (m.K, 1))
    return cand if is_feasible(m, step, directions, cand) else None


def drive_profile(
    p: Period, step: StepData, directions: Array, drive: Array, f: Array
) -> Array | None:
    """The plan nu^k = alpha_k drive of least g, when alpha_1 > 0, every alpha_k >= 0 and it
    passes the exact check (else None): the first iterate of a drive-off.

    Every step is a non-negative multiple of ``drive``, so each wheel keeps the heading
    ``drive`` gives it (within delta/2 of its held angle) and the steering cones hold; the
    constraint terms and the exact check decide the rest. g is quadratic in alpha through
    :func:`plan_map` (exactly with the first-order prediction), so alpha is one K x K linear
    solve. Held, ``drive`` lacks the ramp a start from rest has; the profile has it, and is
    often Algorithm 1's own answer, so the iterations start near their end.

    Args:
        f: The cost's residuals standing still, ``cost_map @ x_stop + cost_c``.
    """
    K = p.model.K
    _, T = plan_map(step, np.eye(K)[:, :, None] * drive)  # theta = alpha
    M, v = _normal_equations(step, np.asarray(step.cost_map @ T), f)
    M.flat[:: K + 1] += 1e-12 * float(M.trace())  # a cost blind to some steps: the least alpha
    try:
        alpha = np.linalg.solve(M, -v)
    except np.linalg.LinAlgError:  # a cost blind to ``drive`` altogether
        return None
    # a wheel would reverse, or the first step would not move (NaN fails too)
    if not ((alpha >= 0.0).all() and alpha[0] > 0.0):
        return None
    cand = alpha[:, None] * drive
    return cand if is_feasible(p.model, step, directions, cand) else None


def brake_profile(p: Period, step: StepData, directions: Array) -> Array | None:
    """Phase 1 along nu^0: the profile nu^k = alpha_k nu^0, 0 <= alpha <= 1, closest to
    alpha = 1 that meets every constraint term (a small convex problem).

    Every such profile keeps each wheel's direction, so the steering cones hold; only the
    convex terms (speed, acceleration, keep-outs, ...) decide, and they are convex in alpha.
    """
    m = p.model
    K = m.K
    nu0 = p.state.nu0
    x0, T = plan_map(step, np.eye(K)[:, :, None] * nu0)  # theta = alpha
    bounds = [(-np.eye(K), np.zeros(K)), (np.eye(K), np.ones(K))]  # 0 <= alpha <= 1
    sol, _ = small_program(p, step, x0, T, np.eye(K), -np.ones(K), bounds, p.deadline)
    if sol is None:
        return None
    cand = np.clip(sol, 0.0, 1.0)[:, None] * nu0
    return cand if is_feasible(m, step, directions, cand) else None


def small_program(
    p: Period,
    step: StepData,
    x0: Array,
    T: Array,
    P: Array,
    q: Array,
    extra: list[tuple[Array, Array]],
    deadline: float | None,
) -> tuple[Array | None, str | None]:
    """min 1/2 theta' P theta + q' theta over plans x = x0 + T theta that meet every
    constraint term strictly (inequalities and cone radii tightened by a small margin, so
    the exact check passes), and the extra rows ``G theta <= h`` given as (G, h).

    An answer cut short by the deadline is returned too: callers check what they use.

    Returns:
        (theta, None), or (None, why not: the solver's status or ``raised``).
    """
    program = small_program_data(p.structure, step, x0, T, P, q, extra, SMALL_MARGIN)
    limit = None if deadline is None else max(deadline - time.perf_counter(), 1e-4)
    try:
        result = solve_once(p.backend, program, SolverOptions(), limit)
    except Exception:  # SolverError, or whatever a third-party backend raises
        p.failures.append("raised")
        return None, "raised"
    if result.status not in _ANSWERED or result.x is None:
        why = unusable_reason(result)
        if not result.status.infeasible:
            p.failures.append(why)
        return None, why
    # a small problem's answer is used without Algorithm 1's checks: it must be a point of
    # the problem (a cut-short answer may be a little outside; garbage is far outside)
    scale = 1.0 + float(np.abs(program.b).max(initial=0.0))
    if primal_violation(program, result.x) > SMALL_ANSWER_TOLERANCE * scale:
        p.failures.append("bad_answer")
        return None, "bad_answer"
    return result.x, None


#: Ramps of :func:`scaled_hold`: from a jump to the target, to 1/200 of the way per period.
RAMP_SLOPES = (1.0, 0.5, 0.25, 0.1, 0.05, 0.02, 0.01, 0.005)


def scaled_hold(
    p: Period,
    nu: Array,
    step: StepData,
    directions: Array,
    slopes: tuple[float, ...] = RAMP_SLOPES,
    skip_full: bool = False,
) -> Array | None:
    """A first iterate along ``nu``: held, scaled down or ramped until every limit holds.

    Every candidate is a positive multiple of ``nu`` at every step, so each wheel keeps its
    direction and the steering cones between steps hold strictly. Ramps (from the current
    velocity toward ``nu``) serve acceleration-like limits.

    Args:
        slopes: The ramps tried for each scale.
        skip_full: Leave out scale 1 (``nu`` itself held, already known to fail).
    """
    m = p.model
    k = np.arange(1.0, m.K + 1.0)[:, None]
    current = p.state.nu0
    scales: tuple[float, ...] = (1.0, 0.9, 0.75, 0.5, 0.25, 0.1, 0.03, 0.01, 0.001)
    if skip_full:
        scales = scales[1:]
    skip = 0
    if current.any():
        scales += (0.0,)  # brake to a stop (a gradual one, with the slower ramps)
    elif scales[0] == 1.0 and slopes[0] == 1.0:  # from rest the first plan is nu held
        held = np.repeat(np.asarray(nu, dtype=float)[None], m.K, 0)
        if is_feasible(m, step, directions, held):
            return held
        skip = 1
    for scale in scales:
        change = scale * nu - current
        ramps = slopes if change.any() else slopes[:1]  # no change: every ramp is one plan
        if skip:  # its first plan was the one held above
            ramps, skip = ramps[1:], 0
        for slope in ramps:
            cand = current + np.minimum(1.0, slope * k) * change
            if is_feasible(m, step, directions, cand):
                return np.asarray(cand)
    return None
