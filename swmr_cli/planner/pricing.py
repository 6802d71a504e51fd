"""Plans priced against Algorithm 1's answer: standing still, and the drives reversed."""

from __future__ import annotations

import time
from dataclasses import replace

import numpy as np

from ..kinematics import STOP_SPEED
from ..model.build import Model
from ..program.iteration import cost_value
from ..status import First, Outcome
from ..terms import Array
from .algorithm1 import Solution, algorithm1
from .feasibility import is_feasible
from .session import SubproblemSolver
from .starts.period import FirstIterate, Period

#: A reversible wheel's speed "passes near zero" in a plan when it falls to this fraction of its
#: fastest (nu^0 included); a plan with it reversed from its first such step on is priced for
#: each fraction (the reversal's timing matters: the better plan of the two is taken).
REVERSE_NEAR = (0.3, 0.5)


def price_stop(p: Period, start: FirstIterate, solution: Solution) -> Solution | None:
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
    start: FirstIterate,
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
