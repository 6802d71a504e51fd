"""The exact float64 check of P^K (eq. 14) that every command passes, with a tiny margin."""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from .. import kernels
from ..errors import Inputs, plugin_call
from ..kinematics import STOP_SPEED, stacked_rotations
from ..model.build import Model
from ..program.iteration import predicted_poses
from ..program.step import StepData
from ..terms import Array, ConstraintTerm, Trajectory

#: Relative margin of the exact float64 check: a plan passes only if it satisfies every limit
#: tightened by this much, so an independent audit (with its own rounding) sees no violation.
CHECK_TIGHTEN = 1e-9


def _check_rotations_stacked(delta: float) -> Array:
    """[R_1' R_2'] of eq. (12) with the check's margin, so that ``a @ RR`` is (R_1 a, R_2 a)."""
    return stacked_rotations(delta * (1.0 - CHECK_TIGHTEN))


@lru_cache(maxsize=32)
def _check_rotations_rows(delta: float) -> Array:
    """:func:`_check_rotations_stacked` in row-major order (the compiled check reads it so;
    the numpy path keeps the original's layout, whose matmul rounds as it always did)."""
    return np.ascontiguousarray(_check_rotations_stacked(delta))


def _prediction(model: Model, step: StepData, nu: Array, Z: Array) -> Trajectory:
    """The predicted horizon as terms evaluate it (row k: nu^k, u^k, xi^k)."""
    return Trajectory(
        nu,
        lambda: nu - np.concatenate([step.horizon.nu0[None], nu[:-1]]),
        lambda: predicted_poses(step, nu),
        model.positions,
        model.tau,
        Z,
        1,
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
    C = kernels.compiled
    if C is not None:  # the same test compiled (see swmr_cli.kernels)
        try:
            if not C.finite_sum(nu):
                return False
            Z = (nu @ model.wheel_map).reshape(nu.shape[0], model.N, 2)
            RR = _check_rotations_rows(model.delta)
            ok = C.steer_ok(Z, directions, RR, model.reversible, STOP_SPEED)
        except kernels.REFUSED:  # not float64 or not contiguous: the Python below
            pass
        else:
            return ok and terms_satisfied(model, step, nu, CHECK_TIGHTEN, Z)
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
    for term, blame, method in model.satisfied_calls:
        # the term sees read-only copies, checked after the call: what passes here is the
        # candidate the caller holds, whatever the plugin did to its own
        inputs = Inputs()
        mine = traj.guarded(inputs)

        def run(term: ConstraintTerm = term, mine: Trajectory = mine) -> bool:
            return bool(term.satisfied(mine, margin))

        if not plugin_call(run, blame, method, inputs):
            return False
    return True
