"""Algorithm 1: contract, solve through a backend, back off to strict feasibility, stop anytime."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from .backends import Backend, SolveResult, SolverOptions, SolverSession, SolveStatus
from .compile import (
    StepData,
    Structure,
    complete,
    conic_program,
    cost_value,
    iteration_data,
    iteration_matrix,
    predicted_poses,
    redirect,
    relinearise,
    step_directions_rows,
)
from .errors import Inputs, SolverError, plugin_call
from .kinematics import STOP_SPEED, stacked_rotations
from .model import Model
from .status import Outcome
from .terms import Array, ConstraintTerm, Trajectory

#: Relative margin of the exact float64 check: a plan passes only if it satisfies every limit
#: tightened by this much, so an independent audit (with its own rounding) sees no violation.
CHECK_TIGHTEN = 1e-9
#: The solver's gap and feasibility tolerances (Clarabel's defaults are 1e-8).
SOLVER_TOLERANCE = 1e-6
#: Step lengths tried, in order, when a solver answer misses strict feasibility or descent.
BACKOFF = (1.0, 1.0 - 1e-6, 1.0 - 1e-4, 1.0 - 1e-2, 0.9, 0.5, 0.25, 0.1)
#: Time kept back from a subproblem's time limit for what follows the solve in the same
#: iteration (exact check, backoff, bookkeeping) [s].
POST_SOLVE_RESERVE = 1e-4
#: Least time limit [s] with which a second or later subproblem of a period is started.
MIN_LATER_SOLVE = 2e-4


def subproblem_options(tolerance: float = SOLVER_TOLERANCE) -> SolverOptions:
    """Settings of the planner's subproblems, with gap and feasibility ``tolerance``.

    Every answer is re-checked exactly in float64 and backed off if needed, so the KKT
    refinement need not go to 1e-13: 1e-8 keeps the same interior-point iterations and answer
    on the paper scenario and saves about a fifth of the solve time. The layout's
    ``[planner] solver_tolerance`` (default 1e-6; the README measures 1e-4) sets the rest.
    No presolve: the pattern must stay fixed for ``update``.
    """
    return SolverOptions(tolerance=tolerance, refinement_tolerance=1e-8, presolve=False)


#: The subproblem settings at :data:`SOLVER_TOLERANCE`.
SUBPROBLEM_OPTIONS = subproblem_options()


@dataclass
class IterationRecord:
    """What one iteration did (kept only when a trace is asked for, e.g. by the tests)."""

    nu_hat: Array
    nu_solver: Array | None
    nu_next: Array
    cost_hat: float
    cost_solver: float | None
    cost_next: float
    step: float


@dataclass
class Solution:
    """Result of Algorithm 1 for one control period.

    Attributes:
        nu: Planned nu^1..nu^K, shape (K, 3).
        cost: g at ``nu``.
        iterations: Subproblems solved.
        outcome: How the iterations ended (converged, max_iterations, time_budget, backoff,
            kept, solver_failed).
        detail: Why, for ``kept``, ``solver_failed`` and ``time_budget``; else None.
        solver_ms: Wall time inside the backend (setup, update and solve calls) [ms].
        history: g of every accepted iterate, starting with the initial one.
        solver_iterations: The backend's iterations, summed over the subproblems.
    """

    nu: Array
    cost: float
    iterations: int
    outcome: Outcome
    detail: str | None
    solver_ms: float
    history: list[float] = field(default_factory=list)
    solver_iterations: int = 0


def unusable_reason(result: SolveResult) -> str:
    """Why an answer cannot be used: the backend's status, or ``bad_answer`` when it claimed
    a solution but gave no finite point of the right size."""
    if result.status in (SolveStatus.SOLVED, SolveStatus.ALMOST_SOLVED):
        return "bad_answer"
    return result.status.value


class SubproblemSolver:
    """The backend session of one structure, kept across iterations and control periods.

    The session is set up at the first solve, with that subproblem's own numbers (a backend
    may scale the problem by them), and refreshed with ``update`` afterwards.

    Args:
        structure: The compiled pattern.
        backend: The solver backend.
        reuse: False sets the backend up again for every solve (a benchmark baseline).
        options: The backend's settings (see :func:`subproblem_options`).
    """

    def __init__(
        self,
        structure: Structure,
        backend: Backend,
        reuse: bool = True,
        options: SolverOptions = SUBPROBLEM_OPTIONS,
    ):
        self.structure = structure
        self.backend = backend
        self.reuse = reuse
        self.options = options
        #: The work after a solve in one iteration (backoff, exact checks, step extension) as
        #: :func:`learned` tracks it [s]: 1.5 times it (at least :data:`POST_SOLVE_RESERVE`)
        #: is kept back from each subproblem's limit.
        self.post_s = POST_SOLVE_RESERVE
        #: The same for one exact check of a candidate (complete, g, is_feasible) [s].
        self.check_s = 0.0
        self._session: SolverSession | None = None
        self._A_data: Array | None = None

    def solve(
        self, A_data: Array | None, b: Array, q: Array, time_limit: float | None
    ) -> SolveResult:
        """Solve ``min 1/2 x'Px + q'x, Ax + s = b, s in K`` (``A_data`` None: unchanged).

        Returns:
            The backend's result, its ``solve_time`` covering setup too.

        Raises:
            SolverError: the backend failed; the session is dropped (set up again next time).
        """
        started = time.perf_counter()
        if A_data is not None:
            self._A_data = A_data
        try:
            if self._session is None or not self.reuse:
                assert self._A_data is not None, "the first solve needs the values of A"
                program = conic_program(self.structure, self._A_data, b, q)
                self._session = self.backend.setup(program, self.options)
            else:
                self._session.update(A_data=A_data, b=b, q=q)
            result = self._session.solve(time_limit)
        except SolverError:
            self._session = None
            raise
        except Exception as err:  # a third-party backend's own error: the same contract
            self._session = None
            raise SolverError(f"{self.backend.name} failed: {type(err).__name__}: {err}") from None
        elapsed = time.perf_counter() - started
        r = result  # rebuilt by hand: dataclasses.replace costs more than the rest of this
        return SolveResult(r.status, r.x, r.iterations, elapsed, r.z_raw, r.m)


def _check_rotations_stacked(delta: float) -> Array:
    """[R_1' R_2'] of eq. (12) with the check's margin, so that ``a @ RR`` is (R_1 a, R_2 a)."""
    return stacked_rotations(delta * (1.0 - CHECK_TIGHTEN))


def _prediction(model: Model, step: StepData, nu: Array, Z: Array) -> Trajectory:
    """The predicted horizon as terms evaluate it (row k: nu^k, u^k, xi^k)."""
    return Trajectory(
        nu=nu,
        u=lambda: nu - np.concatenate([step.horizon.nu0[None], nu[:-1]]),
        poses=lambda: predicted_poses(step, nu),
        positions=model.positions,
        tau=model.tau,
        z=Z,
        fixed_rows=1,
    )


def branch_signs(model: Model, directions: Array, nu: Array) -> Array:
    """The branch each wheel takes at each step of a plan, shape (K, N): +1 where its velocity
    lies on the side of the one before (for step 1: of its held heading), -1 where it reverses.

    For a plan that meets the cones these are the cones it lies in (a feasible velocity in the
    cone about s a has s a' b >= 0); a stopped end gives +1.
    """
    K, N = nu.shape[0], model.N
    Z = (nu @ model.wheel_map).reshape(K, N, 2)
    prev = np.concatenate([directions[None], Z[:-1]])
    return np.where(np.einsum("kni,kni->kn", prev, Z) < 0.0, -1.0, 1.0)


def _only_stopped_fail(products: Array, prev: Array, Z: Array) -> bool:
    """Every negative cone product belongs to a wheel at or below the stop speed at one end
    of its step: that wheel is stopped (it keeps its angle, as the angle update does), and a
    stop meets the steering limit. Solver noise of 1e-13 m/s on a wheel at the centre of
    rotation otherwise fails the check (products of -1e-27) and stalls the planner."""
    if not np.isfinite(products).all():  # NaN or overflow fails, whatever the speeds
        return False
    stopped = (np.hypot(Z[..., 0], Z[..., 1]) <= STOP_SPEED) | (
        np.hypot(prev[..., 0], prev[..., 1]) <= STOP_SPEED
    )
    return bool(np.all((products >= 0.0) | stopped[..., None]))


def is_feasible(model: Model, step: StepData, directions: Array, nu: Array) -> bool:
    """Exact float64 check of P^K (eq. 14) at velocities nu^1..nu^K, with a tiny margin.

    With reversible wheels (``model.reversible``) a step passes in the cone about either
    direction of the wheel's line: both products >= 0, or both <= 0.

    Args:
        directions: Step-1 headings of the wheels (unit), shape (N, 2).
        nu: Velocities, shape (K, 3).
    """
    if not math.isfinite(np.add.reduce(nu, axis=None)):  # finite only if every entry is
        return False
    RR = _check_rotations_stacked(model.delta)
    K, N = nu.shape[0], model.N
    Z = (nu @ model.wheel_map).reshape(K, N, 2)  # z_n^k = H_n nu^k
    prev = np.concatenate([directions[None], Z[:-1]])  # heading / velocity before each step
    # (R_i a)' b >= 0 for i = 1, 2 (eq. 12), all wheels and steps at once
    Rab = (prev @ RR).reshape(K, N, 2, 2) * Z[:, :, None, :]  # (K, N, i, xy)
    products = Rab[..., 0] + Rab[..., 1]
    if model.reversible:  # the cone about -a: both products <= 0; flip them to one test
        products = np.where(np.all(products <= 0.0, axis=-1, keepdims=True), -products, products)
    lowest = np.minimum.reduce(products, axis=None)
    if not lowest >= 0.0 and not _only_stopped_fail(products, prev, Z):
        return False
    return terms_satisfied(model, step, nu, CHECK_TIGHTEN, Z)


def broken_limits(model: Model, step: StepData, directions: Array, nu: Array) -> list[str]:
    """What :func:`is_feasible` finds broken at velocities nu^1..nu^K, itemised: the
    evaluation names (``steering_rate`` for the steering cones), in the order checked.

    Slow next to :func:`is_feasible` (every term is evaluated); for reports, e.g. the term
    named in an ``infeasible`` period's status.
    """
    names = []
    if not is_feasible(model.with_settings(constraints=()), step, directions, nu):
        names.append("steering_rate")
    Z = (nu @ model.wheel_map).reshape(nu.shape[0], model.N, 2)
    traj = _prediction(model, step, nu, Z)
    for t in range(len(model.constraints)):
        for ev in model.evaluate(t, traj):
            if not np.max(ev.used) <= ev.limit - CHECK_TIGHTEN * abs(ev.limit):
                names.append(ev.name)
    return names


def terms_satisfied(
    model: Model, step: StepData, nu: Array, margin: float, Z: Array | None = None
) -> bool:
    """Every constraint term holds at velocities nu^1..nu^K with a relative ``margin`` (the
    steering cones are not checked here; see :func:`is_feasible`).

    Args:
        Z: The wheel velocities of ``nu``, shape (K, N, 2), if the caller has them.
    """
    if not model.constraints:
        return True
    if Z is None:
        Z = (nu @ model.wheel_map).reshape(nu.shape[0], model.N, 2)
    traj = _prediction(model, step, nu, Z)
    for t, term in enumerate(model.constraints):
        # the term sees read-only copies, checked after the call: what passes here is the
        # candidate the caller holds, whatever the plugin did to its own
        inputs = Inputs()
        mine = traj.guarded(inputs)
        method = "evaluate()" if type(term).satisfied is ConstraintTerm.satisfied else "satisfied()"

        def run(term: ConstraintTerm = term, mine: Trajectory = mine) -> bool:
            return bool(term.satisfied(mine, margin))

        if not plugin_call(run, model._blamer("constraint", t), method, inputs):
            return False
    return True


def learned(estimate: float, sample: float) -> float:
    """A running estimate of a duration [s] that rises fast and falls slowly: a longer sample
    moves it halfway, a shorter one a tenth of the way; a sample over 4x the estimate (a
    collector pause, the machine) counts as 4x, so one spike cannot starve later periods."""
    if estimate > 0.0:
        sample = min(sample, 4.0 * estimate)
    weight = 0.5 if sample > estimate else 0.1
    return estimate + weight * (sample - estimate)


def _late(deadline: float | None, need: float) -> bool:
    """Work taking ``need`` seconds [s] would not end before ``deadline`` (never without one)."""
    return deadline is not None and time.perf_counter() + need >= deadline


#: Points tried on the ray beyond a solver answer: t*, then halfway back to 1 each time.
EXTENSION_TRIES = 3


def _steering_reach(model: Model, directions: Array, nu_hat: Array, cand: Array) -> float:
    """The largest T >= 1 such that every steering product of eq. (12), with the check's
    margin, stays >= 0 from ``cand`` (t = 1) to T on the ray nu_hat + t (cand - nu_hat).

    Each product (R_i a(t))' b(t) is a quadratic c0 + c1 s + c2 s^2 in s = t - 1 (a, b are
    affine in t; a is fixed at step 1) with c0 >= 0, whose first root s > 0, where there is
    one, is 2 c0 / (-c1 + sqrt(c1^2 - 4 c2 c0)) (the denominator is then > 0); inf when no
    product turns negative.
    """
    RR = _check_rotations_stacked(model.delta)
    K, N = nu_hat.shape[0], model.N
    W = model.wheel_map
    Z0 = cand @ W  # (K, 2N), at t = 1
    DZ = (cand - nu_hat) @ W
    P0 = np.empty_like(Z0)
    P0[0] = directions.ravel()
    P0[1:] = Z0[:-1]
    PD = np.zeros_like(DZ)
    PD[1:] = DZ[:-1]
    # rows (k, n), columns (i, xy): R_i a for both rotations of eq. (12)
    A0 = (P0.reshape(-1, 2) @ RR).reshape(-1, 2, 2)
    A1 = (PD.reshape(-1, 2) @ RR).reshape(-1, 2, 2)
    z0, dz = Z0.reshape(-1, 1, 2), DZ.reshape(-1, 1, 2)
    c0 = (A0 * z0).sum(axis=2)
    c1 = (A0 * dz + A1 * z0).sum(axis=2)
    c2 = (A1 * dz).sum(axis=2)
    disc = c1 * c1 - 4.0 * c2 * c0
    den = np.sqrt(np.abs(disc)) - c1
    hit = (disc >= 0.0) & (den > 0.0)
    if not hit.any():
        return math.inf
    # a wheel that stays stopped along the ray (solver noise at the centre of rotation) is
    # stopped for the exact check too (see _only_stopped_fail): its products do not limit
    still = (np.abs(Z0) + np.abs(DZ)).reshape(K, N, 2).max(axis=2) <= STOP_SPEED
    if still.any():
        still[1:] |= still[:-1]
        hit &= ~still.reshape(-1, 1)
        if not hit.any():
            return math.inf
    return 1.0 + float((2.0 * c0[hit] / den[hit]).min())


def _extended(
    model: Model,
    step: StepData,
    directions: Array,
    nu_hat: Array,
    g_hat: float,
    cand: Array,
    g_c: float,
    deadline: float | None,
    solver: SubproblemSolver,
    x_hat: Array,
    x_c: Array,
) -> tuple[Array, float, Array] | None:
    """A point beyond ``cand`` on the ray from ``nu_hat`` through it, or None.

    Along the ray the decision vector is x_hat + t (x_c - x_hat) with the first-order
    prediction (the errors are affine in nu), so g is the quadratic through g_hat and g_c
    whose curvature is g's weighted square of that change, and its minimiser t* is exact; with
    the exact prediction the errors are nearly affine along the ray and t* is an estimate
    there (the fit needs no evaluation of g). The first try is t*; after a miss, halfway back
    to 1 or just short of where the ray leaves a steering cone if that comes first, then
    halfway back to 1 again, up to :data:`EXTENSION_TRIES` points. A point is taken only if it
    lowers g further and passes the exact check of P^K (so the iterate stays strictly feasible
    and g falls). The contracted set bounds the solver's step; P^K often allows more along the
    same direction. With a deadline, no point is tried unless it and the check of ``cand``
    after it would both end before the deadline (one check is estimated at 1.5 times
    ``solver.check_s``, which every completed check here refreshes).

    ``cand`` itself need not have been checked: a point returned passes the check on its own,
    and the caller checks ``cand`` only when none is (most periods then need one check).

    Args:
        x_hat, x_c: ``complete`` of ``nu_hat`` and of ``cand``.

    Returns:
        (the point, its g, its ``complete``), or None when no point beyond ``cand`` is taken.
    """
    if _late(deadline, 3.0 * solver.check_s):
        return None
    d = cand - nu_hat
    r_d = step.cost_map @ (x_c - x_hat)
    curv = float(step.cost_w @ (r_d * r_d))
    slope = g_c - g_hat - curv
    if not curv > 0.0:
        return None
    t_star = min(-slope / (2.0 * curv), model.step_extension)
    if t_star <= 1.0 + 1e-3:
        return None
    t = t_star
    for attempt in range(EXTENSION_TRIES):
        if t <= 1.0 + 1e-3:
            break
        if _late(deadline, 3.0 * solver.check_s):  # this point, then cand's check
            break
        started = time.perf_counter()
        nu_t = nu_hat + t * d
        x_t = complete(model, step, nu_t)
        g_t = cost_value(step, x_t)
        if g_t < g_c:
            ok = is_feasible(model, step, directions, nu_t)
            solver.check_s = learned(solver.check_s, time.perf_counter() - started)
            if ok:
                return nu_t, g_t, x_t
        if attempt == 0:
            if _late(deadline, 4.5 * solver.check_s):
                break
            # t* misses: most misses are a steering cone, so stop short of the first one the
            # ray leaves (tried first only after a miss: t* passes in most periods)
            reach = _steering_reach(model, directions, nu_hat, cand)
            t = min(0.5 * (1.0 + t), 1.0 + 0.999 * (reach - 1.0))
        else:
            t = 0.5 * (1.0 + t)
    return None


def algorithm1(
    model: Model,
    structure: Structure,
    step: StepData,
    solver: SubproblemSolver,
    nu_init: Array,
    directions: Array,
    deadline: float | None = None,
    trace: list[IterationRecord] | None = None,
    x_init: Array | None = None,
) -> Solution:
    """Iterate u_(m+1) = S(u_(m)) from a strictly feasible ``nu_init`` (Algorithm 1).

    Every returned iterate satisfies P^K exactly (checked by :func:`is_feasible`) and g never
    increases (Theorem 2.2): a solver answer that misses either is shortened along the segment
    from the previous iterate (the contracted set is convex and contains it) or rejected. A
    solver that raises or answers nothing usable ends the iterations; the last accepted
    iterate stands (``solver_failed``). With the ``exact`` prediction g is the cost of the
    plant's integrator along each candidate's own headings (:func:`complete`); every
    subproblem is its linearisation about the current iterate (:func:`relinearise`).

    Args:
        nu_init: Strictly feasible first iterate nu^1..nu^K, shape (K, 3).
        directions: Step-1 wheel headings, shape (N, 2).
        deadline: ``time.perf_counter()`` value by which the step should end: no subproblem
            starts after it, and each gets the time left less :data:`POST_SOLVE_RESERVE`.
        trace: If given, one :class:`IterationRecord` is appended per iteration.
        x_init: ``complete(model, step, nu_init)`` if the caller has it already.
    """
    K = model.K
    nu_hat = np.array(nu_init, dtype=float)  # a copy: the result never aliases the input
    x_hat = complete(model, step, nu_hat) if x_init is None else x_init
    g_hat = cost_value(step, x_hat)
    history = [g_hat]
    outcome, detail = Outcome.MAX_ITERATIONS, None
    solver_s = 0.0
    iterations = 0
    ipm = 0
    A_pending: Array | None = step.A_data
    exact = model.prediction == "exact"
    # reversible wheels: every subproblem is built on the branches the iterate lies in (the
    # union of the two cones is not convex); its step-1 rows follow the iterate's roll signs
    first_signs = np.ones(model.N)
    for _ in range(model.max_iterations):
        limit = None
        reserve = max(POST_SOLVE_RESERVE, 1.5 * solver.post_s)
        if deadline is not None:
            left = deadline - time.perf_counter()
            # the first solve of a period keeps the plan tracking: it may take up to half of
            # what is left when the usual reserve would leave it nothing
            reserve = min(reserve, 0.5 * left) if not iterations else reserve
            limit = left - reserve
            if limit <= 0.0:
                outcome, detail = Outcome.TIME_BUDGET, None if iterations else "no_solve"
                break
        later, heads = None, None
        if model.reversible and model.contraction == "ball":  # the tangent cones: +a only
            signs = branch_signs(model, directions, nu_hat)
            later = signs[1:]
            if (signs[0] < 0.0).any():
                heads = signs[0][:, None] * directions
            if not np.array_equal(signs[0], first_signs):
                first_signs = signs[0]
                turned = redirect(model, structure, step, first_signs[:, None] * directions)
                A_pending = turned.A_data
        if exact:  # the dynamics re-linearised about this iterate (A's values change)
            A_lin, b_base = relinearise(model, structure, step, nu_hat)
            b, q = iteration_data(model, structure, step, nu_hat, b_base, later)
        else:
            b, q = iteration_data(model, structure, step, nu_hat, signs=later)
        A_iter = iteration_matrix(structure, step, nu_hat)
        if exact:
            if A_iter is not None:  # the tangent cones' entries too
                A_lin[structure.tangent_pos] = A_iter[structure.tangent_pos]
            A_iter = A_lin
        if A_iter is not None and heads is not None:  # the iterate's roll signs at step 1
            A_iter[structure.step1_pos] = -step_directions_rows(model, structure, heads)
        if A_iter is not None:
            A_pending = A_iter
        if deadline is not None:  # what was built above counts against the budget too
            limit = deadline - time.perf_counter() - reserve
            # a later subproblem given less than MIN_LATER_SOLVE ends at its set-up or after
            # one interior-point iteration (about 0.08 ms each here) with nothing to show
            if limit <= 0.0 or (iterations and limit < MIN_LATER_SOLVE):
                outcome, detail = Outcome.TIME_BUDGET, None if iterations else "no_solve"
                break
        try:
            result = solver.solve(A_pending, b, q, limit)
        except SolverError:
            outcome, detail = Outcome.SOLVER_FAILED, "raised"
            iterations += 1
            break
        A_pending = None
        solver_s += result.solve_time
        ipm += result.iterations
        iterations += 1
        if not result.usable:
            outcome, detail = Outcome.SOLVER_FAILED, unusable_reason(result)
            if trace is not None:
                kept = nu_hat.copy()
                trace.append(IterationRecord(kept, None, kept, g_hat, None, g_hat, 0.0))
            break
        assert result.x is not None
        solved_at = time.perf_counter()
        nu_new = result.x[: 3 * K].reshape(K, 3)
        g_new = float("nan")
        accepted = None
        descent_seen = False
        cut = False
        extend = model.step_extension > 1.0 and result.status is not SolveStatus.MAX_TIME
        for t_len in BACKOFF:
            if t_len != 1.0 and _late(deadline, 1.5 * solver.check_s):
                cut = True  # no time for another candidate: the last iterate stands
                break
            started = time.perf_counter()
            cand = nu_new if t_len == 1.0 else nu_hat + t_len * (nu_new - nu_hat)
            x_c = complete(model, step, cand)
            g_c = cost_value(step, x_c)
            evaluated = time.perf_counter() - started
            if t_len == 1.0:
                g_new = g_c
            if g_c <= g_hat:
                descent_seen = True
                if t_len == 1.0 and extend:  # a point beyond, if taken, is checked instead
                    beyond = _extended(
                        model,
                        step,
                        directions,
                        nu_hat,
                        g_hat,
                        cand,
                        g_c,
                        deadline,
                        solver,
                        x_hat,
                        x_c,
                    )
                    if beyond is not None:
                        accepted = (beyond[0], beyond[1], 1.0, beyond[2])
                        break
                started = time.perf_counter()
                ok = is_feasible(model, step, directions, cand)
                # one check: g's evaluation and the exact check, not the extension's tries
                solver.check_s = learned(solver.check_s, evaluated + time.perf_counter() - started)
                if ok:
                    accepted = (cand, g_c, t_len, x_c)
                    break
        if accepted is None:
            solver.post_s = learned(solver.post_s, time.perf_counter() - solved_at)
            if cut:
                outcome, detail = Outcome.TIME_BUDGET, None
            else:  # no-descent: every step length raised g (the answer is at solver noise)
                outcome, detail = Outcome.KEPT, "infeasible" if descent_seen else "no_descent"
            if trace is not None:
                kept = nu_hat.copy()
                trace.append(IterationRecord(kept, nu_new.copy(), kept, g_hat, g_new, g_hat, 0.0))
            break
        cand, g_c, t_len, x_c = accepted
        solver.post_s = learned(solver.post_s, time.perf_counter() - solved_at)
        d = cand - nu_hat
        du = d.copy()
        du[1:] -= d[:-1]  # u-space step: u^k = nu^k - nu^(k-1), nu^0 fixed
        size = math.sqrt(float(np.vdot(du, du)))
        if trace is not None:
            # copies: the planner keeps the accepted plan as its state
            record = IterationRecord(
                nu_hat.copy(), nu_new.copy(), cand.copy(), g_hat, g_new, g_c, size
            )
            trace.append(record)
        gained = g_hat - g_c
        nu_hat, g_hat, x_hat = cand, g_c, x_c
        history.append(g_hat)
        if t_len < 1.0:
            outcome, detail = Outcome.BACKOFF, None
        if result.status is SolveStatus.MAX_TIME:  # the budget's doing, whatever it gained
            outcome, detail = Outcome.TIME_BUDGET, "solver_cut"
            break
        if size <= model.tolerance or gained <= model.cost_tolerance * g_hat:
            outcome, detail = Outcome.CONVERGED, None
            break
        if t_len == 1.0:
            outcome, detail = Outcome.MAX_ITERATIONS, None
    return Solution(nu_hat, g_hat, iterations, outcome, detail, 1e3 * solver_s, history, ipm)
