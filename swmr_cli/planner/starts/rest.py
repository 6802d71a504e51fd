"""The start from rest (the contraction collapses at nu^0 = 0): drive off, or turn in place."""

from __future__ import annotations

import numpy as np

from ...kinematics import STOP_SPEED, wrap_half_pi
from ...program.step import StepData
from ...status import BUDGET_CUT, FLOOR, NO_SOLVE, First, Outcome
from ...terms import Array
from ..feasibility import CHECK_TIGHTEN, is_feasible
from .held import (
    _normal_equations,
    held_motion,
    held_qp,
    plan_map,
    scaled_hold,
    small_program,
)
from .period import FirstIterate, Period, _broken, infeasible_detail
from .wedge import wedge

#: At rest, drive off along the best motion the held angles allow when it gains at least this
#: fraction of the cost reduction the best unconstrained-angle motion gains; otherwise turn the
#: wheels in place toward that motion first.
DRIVE_FIT = 0.5


def from_rest(p: Period) -> FirstIterate:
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

    def stay(outcome: Outcome, detail: str | None = None) -> FirstIterate:
        if not is_feasible(m, step, directions, stop):
            broken = infeasible_detail(_broken(p, stop), detail)
            return FirstIterate(First.INFEASIBLE, stop, None, None, Outcome.STOP, broken)
        return FirstIterate(First.REST, stop, step, directions, outcome, detail)

    # plans holding one velocity (directions only change A's step-1 rows, so this serves
    # both small problems)
    f = step.cost_map @ step.x_stop + step.cost_c  # the cost's residuals standing still
    g_rest = float(step.cost_w @ (f * f))  # = cost_value(step, step.x_stop)
    if not g_rest > 0.0:
        return stay(Outcome.IDLE)
    if p.floor_over_budget:  # driving off would leave the robot moving without a solve
        return stay(Outcome.TIME_BUDGET, FLOOR)
    qp = held_qp(p.structure, step, g_rest, f)
    # the constant motion the cost likes best among those every constraint term allows
    target, why = held_motion(p, step, None, qp)
    if target is None and why == BUDGET_CUT:
        return stay(Outcome.TIME_BUDGET, NO_SOLVE)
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
            return FirstIterate(First.INFEASIBLE, stop, None, None, Outcome.STOP, broken)
        # a drive problem that failed (not one that was only worse) is named
        failed = why is not None and why not in ("primal_infeasible", "dual_infeasible")
        return turn_in_place(p, z_t, why if failed else None)
    return FirstIterate(First.REST, init, step, directions)


def warm_small(p: Period) -> None:
    """Build and solve the target's small problem of a period at rest once (as when the best
    held motion breaks a term), whatever it answers: the backend's code paths for small
    problems are then warm, and the budget knows what one costs here."""
    step = p.step_for(p.state.directions(None))
    f = step.cost_map @ step.x_stop + step.cost_c
    g_rest = float(step.cost_w @ (f * f))
    qp = held_qp(p.structure, step, g_rest if g_rest > 0.0 else 1.0, f)
    small_program(p, step, qp.x0, qp.T, qp.P, qp.q, [], None)


def turn_in_place(p: Period, z_target: Array, detail: str | None = None) -> FirstIterate:
    """Rotate each stopped wheel toward its target heading at up to omega_max (the chassis
    stays at rest; the caller has checked that standing still meets every term)."""
    m, s = p.model, p.state
    limit = m.delta * (1.0 - CHECK_TIGHTEN)
    moving = np.hypot(z_target[:, 0], z_target[:, 1]) > STOP_SPEED
    target = np.arctan2(z_target[:, 1], z_target[:, 0])
    turn = np.clip(wrap_half_pi(target - s.angles), -limit, limit)
    angles = s.angles + np.where(moving, turn, 0.0)
    return FirstIterate(First.TURN, np.zeros((m.K, 3)), None, None, Outcome.TURNING, detail, angles)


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
