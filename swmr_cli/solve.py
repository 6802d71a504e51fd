"""Algorithm 1: contract, solve with Clarabel, back off to strict feasibility, stop anytime."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import clarabel
import numpy as np

from .compile import (
    StepData,
    Structure,
    complete,
    cost_value,
    iteration_data,
    predicted_poses,
)
from .kinematics import steer_rotations
from .model import Model
from .terms import Array, ConstraintTerm, Trajectory

#: Relative margin of the exact float64 check: a plan passes only if it satisfies every limit
#: tightened by this much, so an independent audit (with its own rounding) sees no violation.
CHECK_TIGHTEN = 1e-9
#: Step lengths tried, in order, when a solver answer misses strict feasibility or descent.
#: Clarabel's gap and feasibility tolerances (its defaults are 1e-8).
SOLVER_TOLERANCE = 1e-6
BACKOFF = (1.0, 1.0 - 1e-6, 1.0 - 1e-4, 1.0 - 1e-2, 0.9, 0.5, 0.25, 0.1)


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
class Outcome:
    """Result of Algorithm 1 for one control period.

    Attributes:
        nu: Planned nu^1..nu^K, shape (K, 3).
        cost: g at ``nu``.
        iterations: Subproblems solved.
        status: ``converged``, ``max_iterations``, ``time_budget``, ``backoff`` (the last
            answer was shortened to stay strictly feasible) or ``kept:<why>`` (the last answer
            was rejected and the previous iterate returned).
        solver_ms: Wall time inside Clarabel (update and solve calls) [ms].
        history: g of every accepted iterate, starting with the initial one.
        solver_iterations: Clarabel's interior-point iterations, summed over the subproblems.
    """

    nu: Array
    cost: float
    iterations: int
    status: str
    solver_ms: float
    history: list[float] = field(default_factory=list)
    solver_iterations: int = 0


class ConicSolver:
    """A Clarabel solver kept across iterations and control periods (numbers refreshed only)."""

    def __init__(self, structure: Structure, reuse: bool = True):
        self.structure = structure
        self.reuse = reuse  # False rebuilds Clarabel for every solve (a benchmark baseline)
        self._solver: Any = None
        self._A_data: Array | None = None
        self._settings: Any = None
        self.last_iterations = 0  # Clarabel's interior-point iterations in the last solve

    def solve(
        self, A_data: Array | None, b: Array, q: Array, time_limit: float | None
    ) -> tuple[Array | None, str, float]:
        """Solve ``min 1/2 x'Px + q'x, Ax + s = b, s in K``.

        Returns:
            (x or None when not solved, Clarabel status, wall time of Clarabel's setup or
            update and solve [s]).
        """
        started = time.perf_counter()
        s = self.structure
        if A_data is not None:
            self._A_data = A_data
        if not self.reuse:
            self._solver = None
            A_data = self._A_data
        if self._solver is None:
            settings = clarabel.DefaultSettings()
            settings.verbose = False
            settings.presolve_enable = False
            settings.input_sparse_dropzeros = False
            # Every answer is re-checked exactly in float64 and backed off if needed, so the
            # KKT refinement need not go to 1e-13: 1e-8 keeps the same IPM iterations and
            # answer on the paper scenario and saves about a fifth of the solve time.
            settings.iterative_refinement_reltol = 1e-8
            settings.iterative_refinement_abstol = 1e-8
            # Same reason: a 1e-6 duality gap saves an interior-point iteration or two; the
            # answer is still verified exactly and the cost checked for descent.
            for name in ("tol_gap_abs", "tol_gap_rel", "tol_feas"):
                setattr(settings, name, SOLVER_TOLERANCE)
            settings.tol_ktratio = 10 * SOLVER_TOLERANCE
            A = s.A.copy()
            if A_data is not None:
                A.data = A_data
            if time_limit is not None:
                # One subproblem may use at most the whole budget of a period.
                settings.time_limit = max(time_limit, 1e-4)
            self._settings = settings
            self._solver = clarabel.DefaultSolver(s.P, q, A, b, s.cones, settings)
        else:
            solver = self._solver
            data: dict[str, Any] = {"b": b, "q": q}
            if A_data is not None:
                data["A"] = A_data
            if time_limit is not None:  # the settings keep the first solve's limit otherwise
                self._settings.time_limit = max(time_limit, 1e-4)
                data["settings"] = self._settings
            solver.update(**data)
        sol = self._solver.solve()
        elapsed = time.perf_counter() - started
        status = str(sol.status)
        self.last_iterations = int(sol.iterations)
        # Any finite answer is worth trying (e.g. one cut short by the time limit): it is
        # checked exactly and for descent before it is used.
        x = np.asarray(sol.x, dtype=float)
        # the sum is finite only if every entry is
        if "Infeasible" in status or x.shape != (s.n,) or not math.isfinite(x.sum()):
            return None, status, elapsed
        return x, status, elapsed


@lru_cache(maxsize=32)
def _check_rotations_stacked(delta: float) -> Array:
    """[R_1' R_2'] of eq. (12) with the check's margin, so that ``a @ RR`` is (R_1 a, R_2 a)."""
    R1, R2 = steer_rotations(delta * (1.0 - CHECK_TIGHTEN))
    return np.hstack([R1.T, R2.T])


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


def is_feasible(model: Model, step: StepData, directions: Array, nu: Array) -> bool:
    """Exact float64 check of P^K (eq. 14) at velocities nu^1..nu^K, with a tiny margin.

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
    lowest = np.minimum.reduce(Rab[..., 0] + Rab[..., 1], axis=None)
    if not lowest >= 0.0:  # written so that NaN (e.g. from overflow) fails too
        return False
    if not model.constraints:
        return True
    traj = _prediction(model, step, nu, Z)
    for t, term in enumerate(model.constraints):
        try:
            ok = bool(term.satisfied(traj, CHECK_TIGHTEN))
        except Exception as err:  # a plugin may fail in any way; name it
            method = (
                "evaluate()" if type(term).satisfied is ConstraintTerm.satisfied else "satisfied()"
            )
            problem = f"failed in {method}: {type(err).__name__}: {err}"
            raise model.blame("constraint", t, problem) from None
        if not ok:
            return False
    return True


def algorithm1(
    model: Model,
    structure: Structure,
    step: StepData,
    solver: ConicSolver,
    nu_init: Array,
    directions: Array,
    deadline: float | None = None,
    trace: list[IterationRecord] | None = None,
    x_init: Array | None = None,
) -> Outcome:
    """Iterate u_(m+1) = S(u_(m)) from a strictly feasible ``nu_init`` (Algorithm 1).

    Every returned iterate satisfies P^K exactly (checked by :func:`is_feasible`) and g never
    increases (Theorem 2.2): a solver answer that misses either is shortened along the segment
    from the previous iterate (the contracted set is convex and contains it) or rejected.

    Args:
        nu_init: Strictly feasible first iterate nu^1..nu^K, shape (K, 3).
        directions: Step-1 wheel headings, shape (N, 2).
        deadline: ``time.perf_counter()`` value after which no new iteration starts.
        trace: If given, one :class:`IterationRecord` is appended per iteration.
        x_init: ``complete(model, step, nu_init)`` if the caller has it already.
    """
    K = model.K
    nu_hat = np.array(nu_init, dtype=float)  # a copy: the outcome never aliases the input
    g_hat = cost_value(step, complete(model, step, nu_hat) if x_init is None else x_init)
    history = [g_hat]
    status = "max_iterations"
    solver_s = 0.0
    iterations = 0
    ipm = 0
    A_pending: Array | None = step.A_data
    for _ in range(model.max_iterations):
        remaining = None
        if deadline is not None:
            remaining = deadline - time.perf_counter()
            if remaining <= 0:
                status = "time_budget"
                break
        b, q = iteration_data(model, structure, step, nu_hat)
        x, solver_status, t = solver.solve(A_pending, b, q, remaining)
        A_pending = None
        solver_s += t
        ipm += solver.last_iterations
        iterations += 1
        if x is None:
            status = f"kept:{solver_status}"
            if trace is not None:
                kept = nu_hat.copy()
                trace.append(IterationRecord(kept, None, kept, g_hat, None, g_hat, 0.0))
            break
        nu_new = x[: 3 * K].reshape(K, 3)
        g_new = float("nan")
        accepted = None
        descent_seen = False
        for t_len in BACKOFF:
            cand = nu_new if t_len == 1.0 else nu_hat + t_len * (nu_new - nu_hat)
            x_c = complete(model, step, cand)
            g_c = cost_value(step, x_c)
            if t_len == 1.0:
                g_new = g_c
            if g_c <= g_hat:
                descent_seen = True
                if is_feasible(model, step, directions, cand):
                    accepted = (cand, g_c, t_len)
                    break
        if accepted is None:
            # no-descent: every step length raised g (the answer is at solver noise)
            status = "kept:infeasible" if descent_seen else "kept:no-descent"
            if trace is not None:
                kept = nu_hat.copy()
                trace.append(IterationRecord(kept, nu_new.copy(), kept, g_hat, g_new, g_hat, 0.0))
            break
        cand, g_c, t_len = accepted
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
        nu_hat, g_hat = cand, g_c
        history.append(g_hat)
        if t_len < 1.0:
            status = "backoff"
        if size <= model.tolerance:
            status = "converged"
            break
        if t_len == 1.0:
            status = "max_iterations"
    return Outcome(nu_hat, g_hat, iterations, status, 1e3 * solver_s, history, ipm)
