"""The step extension: a point beyond a solver answer on the ray from the iterate, taken when it
lowers g and passes the exact check."""

from __future__ import annotations

import math
import time

import numpy as np

from ..kinematics import STOP_SPEED
from ..model.build import Model
from ..program.iteration import cost_value, decision_vector
from ..program.step import StepData
from ..terms import Array
from .feasibility import _check_rotations_stacked, is_feasible
from .session import SubproblemSolver, running_estimate, too_late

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
        x_hat, x_c: ``decision_vector`` of ``nu_hat`` and of ``cand``.

    Returns:
        (the point, its g, its ``decision_vector``), or None when no point beyond ``cand`` is taken.
    """
    if too_late(deadline, 3.0 * solver.check_s):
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
        if too_late(deadline, 3.0 * solver.check_s):  # this point, then cand's check
            break
        started = time.perf_counter()
        nu_t = nu_hat + t * d
        x_t = decision_vector(model, step, nu_t)
        g_t = cost_value(step, x_t)
        if g_t < g_c:
            ok = is_feasible(model, step, directions, nu_t)
            solver.check_s = running_estimate(solver.check_s, time.perf_counter() - started)
            if ok:
                return nu_t, g_t, x_t
        if attempt == 0:
            if too_late(deadline, 4.5 * solver.check_s):
                break
            # t* misses: most misses are a steering cone, so stop short of the first one the
            # ray leaves (tried first only after a miss: t* passes in most periods)
            reach = _steering_reach(model, directions, nu_hat, cand)
            t = min(0.5 * (1.0 + t), 1.0 + 0.999 * (reach - 1.0))
        else:
            t = 0.5 * (1.0 + t)
    return None
