"""Algorithm 1: contract, solve through a backend, back off to strict feasibility, stop anytime."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from ..backends import SolveResult, SolveStatus
from ..errors import SolverError
from ..model.build import Model
from ..program.iteration import (
    cost_value,
    decision_vector,
    iteration_data,
    iteration_matrix,
    relinearise,
)
from ..program.step import (
    StepData,
    about_iterate,
    iterate_hooks,
    step_directions_rows,
    with_headings,
)
from ..program.structure import Structure
from ..status import NO_SOLVE, Outcome
from ..terms import Array
from .extension import _extended
from .feasibility import branch_signs, is_feasible
from .session import (
    POST_SOLVE_RESERVE,
    SubproblemSolver,
    running_estimate,
    too_late,
    unusable_reason,
)

#: Step lengths tried, in order, when a solver answer misses strict feasibility or descent.
BACKOFF = (1.0, 1.0 - 1e-6, 1.0 - 1e-4, 1.0 - 1e-2, 0.9, 0.5, 0.25, 0.1)


#: Least time limit [s] with which a second or later subproblem of a period is started.
MIN_LATER_SOLVE = 2e-4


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


class Candidate(NamedTuple):
    """An accepted point: velocities nu^1..nu^K, g there, the step length it was taken at
    along the solver's answer (1: the answer itself, or a point beyond it), its decision
    vector."""

    nu: Array
    g: float
    length: float
    x: Array


@dataclass
class Verdict:
    """What the back-off made of one solver answer.

    Attributes:
        accepted: The point taken, or None (the iterate stands).
        g_answer: g at the answer itself (NaN when not evaluated).
        descent_seen: Some step length lowered g (so a rejection is for feasibility).
        cut: The deadline left no time for another candidate.
    """

    accepted: Candidate | None
    g_answer: float
    descent_seen: bool
    cut: bool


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
    plant's integrator along each candidate's own headings (:func:`decision_vector`); every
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
    x_hat = decision_vector(model, step, nu_hat) if x_init is None else x_init
    g_hat = cost_value(step, x_hat)
    history = [g_hat]
    outcome, detail = Outcome.MAX_ITERATIONS, None
    solver_s = 0.0
    iterations = 0
    ipm = 0
    sub = _Subproblems(model, structure, step, directions)
    for _ in range(model.max_iterations):
        reserve = max(POST_SOLVE_RESERVE, 1.5 * solver.post_s)
        if deadline is not None:
            left = deadline - time.perf_counter()
            # the first solve of a period keeps the plan tracking: it may take up to half of
            # what is left when the usual reserve would leave it nothing
            reserve = min(reserve, 0.5 * left) if not iterations else reserve
            if left - reserve <= 0.0:
                outcome, detail = Outcome.TIME_BUDGET, _cut(history)
                break
        A_data, b, q = sub.about(nu_hat)
        limit = None
        if deadline is not None:  # what was built above counts against the budget too
            limit = deadline - time.perf_counter() - reserve
            # a later subproblem given less than MIN_LATER_SOLVE ends at its set-up or after
            # one interior-point iteration (about 0.08 ms each here) with nothing to show
            if limit <= 0.0 or (iterations and limit < MIN_LATER_SOLVE):
                outcome, detail = Outcome.TIME_BUDGET, _cut(history)
                break
        try:
            result = solver.solve(A_data, b, q, limit)
        except SolverError:
            outcome, detail = Outcome.SOLVER_FAILED, "raised"
            iterations += 1
            break
        sub.sent()
        solver_s += result.solve_time
        ipm += result.iterations
        iterations += 1
        if not result.usable:
            if result.status is SolveStatus.MAX_TIME:  # cut before it had a point: the budget
                outcome, detail = Outcome.TIME_BUDGET, _cut(history)
            else:
                outcome, detail = Outcome.SOLVER_FAILED, unusable_reason(result)
            if trace is not None:
                kept = nu_hat.copy()
                trace.append(IterationRecord(kept, None, kept, g_hat, None, g_hat, 0.0))
            break
        assert result.x is not None
        solved_at = time.perf_counter()
        nu_new = result.x[: 3 * K].reshape(K, 3)
        verdict = _back_off(
            model, step, solver, directions, (nu_hat, g_hat, x_hat), nu_new, result, deadline
        )
        solver.post_s = running_estimate(solver.post_s, time.perf_counter() - solved_at)
        if verdict.accepted is None:
            if verdict.cut or result.status is SolveStatus.MAX_TIME:  # the budget's doing
                outcome, detail = Outcome.TIME_BUDGET, _cut(history)
            else:  # no-descent: every step length raised g (the answer is at solver noise)
                why = "infeasible" if verdict.descent_seen else "no_descent"
                outcome, detail = Outcome.KEPT, why
            if trace is not None:
                kept = nu_hat.copy()
                trace.append(
                    IterationRecord(kept, nu_new.copy(), kept, g_hat, verdict.g_answer, g_hat, 0.0)
                )
            break
        cand, g_c, t_len, x_c = verdict.accepted
        d = cand - nu_hat
        du = d.copy()
        du[1:] -= d[:-1]  # u-space step: u^k = nu^k - nu^(k-1), nu^0 fixed
        size = math.sqrt(float(np.vdot(du, du)))
        if trace is not None:
            # copies: the planner keeps the accepted plan as its state
            record = IterationRecord(
                nu_hat.copy(), nu_new.copy(), cand.copy(), g_hat, verdict.g_answer, g_c, size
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


def _cut(history: list[float]) -> str | None:
    """The detail of a period the budget ended: :data:`NO_SOLVE` while no answer has been
    accepted (the first iterate stands), else none."""
    return NO_SOLVE if len(history) == 1 else None


class _Subproblems:
    """The numbers of each subproblem Q^K(u_hat) of a period (eq. 17), built about the
    iterate: b and q always, A's values only when they change (the backend keeps the last
    ones it was sent).

    With reversible wheels every subproblem is built on the branches the iterate lies in (the
    union of the two cones is not convex), its step-1 rows following the iterate's roll
    signs; with the exact prediction the dynamics are re-linearised about each iterate.
    """

    def __init__(self, model: Model, structure: Structure, step: StepData, directions: Array):
        self.model, self.structure, self.step, self.directions = model, structure, step, directions
        self.pending: Array | None = step.A_data  # A's values the backend does not have yet
        self.first_signs = np.ones(model.N)
        self.hooks = iterate_hooks(model, structure)  # terms with a set about the iterate
        self.held = step.A_data  # the values the backend has (with hooks: their base)

    def about(self, nu_hat: Array) -> tuple[Array | None, Array, Array]:
        """(A's values if they changed, else None; b; q) of the subproblem about ``nu_hat``."""
        model, s, step = self.model, self.structure, self.step
        later, heads = None, None
        if model.reversible and model.contraction == "ball":  # the tangent cones: +a only
            signs = branch_signs(model, self.directions, nu_hat)
            later = signs[1:]
            if (signs[0] < 0.0).any():
                heads = signs[0][:, None] * self.directions
            if not np.array_equal(signs[0], self.first_signs):
                self.first_signs = signs[0]
                turned = with_headings(model, s, step, self.first_signs[:, None] * self.directions)
                self.pending = turned.A_data
        exact = model.prediction == "exact"
        if exact:  # the dynamics re-linearised about this iterate (A's values change)
            A_lin, b_base = relinearise(model, s, step, nu_hat)
            b, q = iteration_data(model, s, step, nu_hat, b_base, later)
        else:
            b, q = iteration_data(model, s, step, nu_hat, signs=later)
        A_iter = iteration_matrix(s, step, nu_hat)
        if exact:
            if A_iter is not None:  # the tangent cones' entries too
                A_lin[s.tangent_pos] = A_iter[s.tangent_pos]
            A_iter = A_lin
        if A_iter is not None and heads is not None:  # the iterate's roll signs at step 1
            A_iter[s.step1_pos] = -step_directions_rows(model, s, heads)
        if A_iter is not None:
            self.pending = A_iter
        if self.hooks:  # their cones about this iterate, on what the backend would have
            A_now = (self.held if self.pending is None else self.pending).copy()
            b = b.copy()
            about_iterate(model, s, step, self.hooks, nu_hat, A_now, b)
            self.pending = A_now
        return self.pending, b, q

    def sent(self) -> None:
        """The backend has A's values now."""
        if self.pending is not None:
            self.held = self.pending
        self.pending = None


def _back_off(
    model: Model,
    step: StepData,
    solver: SubproblemSolver,
    directions: Array,
    iterate: tuple[Array, float, Array],
    nu_new: Array,
    result: SolveResult,
    deadline: float | None,
) -> Verdict:
    """The first step length of :data:`BACKOFF` along the answer ``nu_new`` whose point
    lowers g and passes the exact check (a point beyond the answer first, when the step
    extension finds one), or none.

    Args:
        iterate: (nu, g, decision vector) of the current iterate.
    """
    nu_hat, g_hat, x_hat = iterate
    g_new = float("nan")
    descent_seen = False
    extend = model.step_extension > 1.0 and result.status is not SolveStatus.MAX_TIME
    for t_len in BACKOFF:
        if t_len != 1.0 and too_late(deadline, 1.5 * solver.check_s):
            return Verdict(None, g_new, descent_seen, True)  # the last iterate stands
        started = time.perf_counter()
        cand = nu_new if t_len == 1.0 else nu_hat + t_len * (nu_new - nu_hat)
        x_c = decision_vector(model, step, cand)
        g_c = cost_value(step, x_c)
        evaluated = time.perf_counter() - started
        if t_len == 1.0:
            g_new = g_c
        if not g_c <= g_hat:
            continue
        descent_seen = True
        if t_len == 1.0 and extend:  # a point beyond, if taken, is checked instead
            beyond = _extended(
                model, step, directions, nu_hat, g_hat, cand, g_c, deadline, solver, x_hat, x_c
            )
            if beyond is not None:
                return Verdict(Candidate(beyond[0], beyond[1], 1.0, beyond[2]), g_new, True, False)
        started = time.perf_counter()
        ok = is_feasible(model, step, directions, cand)
        # one check: g's evaluation and the exact check, not the extension's tries
        solver.check_s = running_estimate(solver.check_s, evaluated + time.perf_counter() - started)
        if ok:
            return Verdict(Candidate(cand, g_c, t_len, x_c), g_new, True, False)
    return Verdict(None, g_new, descent_seen, False)
