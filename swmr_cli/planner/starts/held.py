"""Plans holding, ramping or scaling one velocity: the held-velocity QP and the small problems."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ...backends import SolverOptions, SolveStatus, primal_violation, solve_once
from ...program.small import small_program_data
from ...program.step import StepData
from ...program.structure import Structure
from ...status import BUDGET_CUT
from ...terms import Array
from ..feasibility import is_feasible, terms_satisfied
from ..session import unusable_reason
from .period import Period
from .wedge import wedge, wedge_qp

#: Margin by which the small problems keep strictly inside every constraint term, so that the
#: exact check (1e-9 relative) passes.
SMALL_MARGIN = 1e-7


#: Relative margin by which the unconstrained best held velocity must meet every term to be
#: taken without solving the small problem.
FREE_MARGIN = 1e-6


#: Largest cone violation, relative to 1 + max |b|, of a small problem's answer that is used.
SMALL_ANSWER_TOLERANCE = 1e-4


#: Statuses of a small problem whose answer is worth checking.
_ANSWERED = (SolveStatus.SOLVED, SolveStatus.ALMOST_SOLVED, SolveStatus.MAX_TIME)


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

    When the budget cuts the small problem (it would not end in time, or ended without an
    answer) the solver-free :func:`stand_in` answers instead, unless the robot braked for
    want of a solve since its last one (:meth:`.period.Period.solver_free_start`).

    Returns:
        (the velocity, None), (the stand-in, :data:`~swmr_cli.status.BUDGET_CUT`), or
        (None, why it was not solved).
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
    nu, why = small_program(p, step, qp.x0, qp.T, P, q, extra, p.small_deadline)
    if nu is None and why == BUDGET_CUT and best is not None and p.solver_free_start():
        return stand_in(p, step, best), BUDGET_CUT
    return nu, why


#: :func:`stand_in`'s scales are 2^-e for e = 1 .. STAND_IN_HALVINGS (down to 1/1024 of the
#: best motion), then refined.
STAND_IN_HALVINGS = 10
#: Bisection steps of :func:`stand_in` once a scale meets the terms (to within 1/4 of it).
STAND_IN_REFINE = 2


def stand_in(p: Period, step: StepData, best: Array) -> Array | None:
    """The solver-free stand-in for a held motion whose small problem the budget cut: ``best``
    (the best motion without the terms, or within the wedge, which breaks a term) scaled
    down until its hold meets every term by :data:`FREE_MARGIN`, or None.

    The terms are convex and hold at rest, so the scales that meet them form an interval
    [0, s*]. The scale 1/2 is tried first (the common case: a motion a little over a cap),
    then the least, 2^-STAND_IN_HALVINGS: when that fails too no scale worth driving at
    meets them (a term that a scale cannot fix, e.g. a wheel's velocity direction, has
    s* = 0), and the search ends after two checks. Otherwise the largest 2^-e that meets
    them is found by bisection over e, then the scale is bisected :data:`STAND_IN_REFINE`
    times toward s* while time is left. Scaling keeps ``best``'s direction, and so its wheel
    headings and the wedge."""
    m = p.model

    def meets(scale: float) -> bool:
        return terms_satisfied(m, step, np.repeat(scale * best[None], m.K, 0), FREE_MARGIN)

    if meets(0.5):
        low, high = 0.5, 1.0  # low meets the terms, high does not (the caller checked)
    elif not meets(0.5**STAND_IN_HALVINGS):
        return None
    else:
        fails, holds = 1, STAND_IN_HALVINGS  # 2^-fails breaks a term, 2^-holds meets them
        while holds - fails > 1:
            e = (fails + holds) // 2
            fails, holds = (fails, e) if meets(0.5**e) else (e, holds)
        low, high = 0.5**holds, 0.5**fails
    for _ in range(STAND_IN_REFINE):
        if p.expired():
            break
        middle = 0.5 * (low + high)
        low, high = (middle, high) if meets(middle) else (low, middle)
    return low * best


def nearest_hold(p: Period, step: StepData, directions: Array) -> Array | None:
    """The plan holding the velocity nearest nu^0 that keeps every wheel within delta/2 of
    its heading and meets every constraint term, if it passes the exact check."""
    m = p.model
    G = wedge(m, directions)
    # the answer when it meets every term (the free minimiser of 1/2 |x|^2 - nu0'x is nu0)
    sol = wedge_qp(np.eye(3), -p.state.nu0, G, p.state.nu0)
    if sol is None or not terms_satisfied(m, step, np.tile(sol, (m.K, 1)), FREE_MARGIN):
        x0, T = plan_map(step, hold_basis(m.K))
        extra = [(-G, np.zeros(G.shape[0]))]
        sol, _ = small_program(p, step, x0, T, np.eye(3), -p.state.nu0, extra, p.small_deadline)
    if sol is None:
        return None
    cand = np.tile(sol, (m.K, 1))
    return cand if is_feasible(m, step, directions, cand) else None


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
    sol, _ = small_program(p, step, x0, T, np.eye(K), -np.ones(K), bounds, p.small_deadline)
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

    An answer cut short by the deadline is returned too: callers check what they use. No
    problem is built or solved when what one cost of late would take the step past the
    deadline (:meth:`.period.Period.small_fits`); that, and a cut-short answer that is not
    yet a point of the problem, is a budget cut (:data:`~swmr_cli.status.BUDGET_CUT`), not a
    solver failure.

    Returns:
        (theta, None), or (None, why not: the solver's status, ``raised``, ``bad_answer``
        or :data:`~swmr_cli.status.BUDGET_CUT`).
    """
    if deadline is not None and (time.perf_counter() >= deadline or not p.small_fits()):
        if p.budget is not None:
            p.budget.refused_small()
        p.failures.append(BUDGET_CUT)  # the solver-free candidates go on
        p.small_ended = time.perf_counter()  # what follows is timed as after a solve
        return None, BUDGET_CUT
    started = time.perf_counter()  # what the problem costs: building it and solving it
    program = small_program_data(p.structure, step, x0, T, P, q, extra, SMALL_MARGIN)
    limit = None if deadline is None else max(deadline - time.perf_counter(), 1e-4)
    try:
        result = solve_once(p.backend, program, SolverOptions(), limit)
    except Exception:  # SolverError, or whatever a third-party backend raises
        p.failures.append("raised")
        return None, "raised"
    finally:
        p.small_ended = time.perf_counter()
        spent = p.small_ended - started
        p.solver_s += spent
        if p.budget is not None:
            p.budget.sample_small(spent)
    cut = result.status is SolveStatus.MAX_TIME
    if result.status not in _ANSWERED or result.x is None:
        why = BUDGET_CUT if cut else unusable_reason(result)
        if not result.status.infeasible:
            p.failures.append(why)
        return None, why
    # a small problem's answer is used without Algorithm 1's checks: it must be a point of
    # the problem (a cut-short answer may be a little outside; garbage is far outside)
    scale = 1.0 + float(np.abs(program.b).max(initial=0.0))
    if primal_violation(program, result.x) > SMALL_ANSWER_TOLERANCE * scale:
        why = BUDGET_CUT if cut else "bad_answer"
        p.failures.append(why)
        return None, why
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
