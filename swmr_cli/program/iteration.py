"""The numbers of one iteration: the contracted subproblem of eq. (17) about an iterate, and the
decision vector, poses and cost of a plan."""

from __future__ import annotations

import numpy as np

from .. import kernels, motion
from ..backends import ConicProgram
from ..model.build import Model
from ..terms import Array
from .step import StepData
from .structure import Structure


def relinearise(model: Model, s: Structure, step: StepData, nu_hat: Array) -> tuple[Array, Array]:
    """A's values and b of the exact prediction's dynamics, linearised about ``nu_hat``.

    e^k = e^(k-1) + F(psi^(k-1), nu^(k-1)) - (xi_r^k - xi_r^(k-1)), F the plant's pose change
    (:func:`swmr_cli.motion.linearised_moves`) and psi^(k-1) = psi_r^(k-1) + e^(k-1)_psi, is
    replaced by its first-order expansion about the iterate's headings and velocities: the
    subproblem stays a convex program, and at ``nu_hat`` its errors are the exact ones of
    :func:`decision_vector`.

    Returns:
        (A_data, b): b with the dynamics rows set (the balls are filled by
        :func:`iteration_data`).
    """
    K, tau = model.K, model.tau
    A_data = step.A_data.copy()
    b = step.b.copy()
    if K < 2:
        return A_data, b
    h = step.horizon
    C = kernels.compiled
    if C is not None and K - 1 <= motion.SMALL and model.plant in motion.PLANTS:
        # the same numbers, compiled (the loop of motion._linearised_small and the writes
        # below); False where that loop would raise and take numpy's path
        try:
            if C.relinearise(
                A_data, b, s.rot_pos, s.dyn_om_pos, s.dyn_psi_pos, h.pose0, h.nu0, nu_hat,
                h.reference, tau, model.plant == "exact",
            ):  # fmt: skip
                return A_data, b
        except kernels.REFUSED:  # not float64 or not contiguous: the Python below
            pass
        A_data = step.A_data.copy()  # it may have written some rows
        b = step.b.copy()
    moved = nu_hat[:-1]  # nu^1..nu^(K-1), the velocities the subproblem moves
    # psi-hat^1..psi-hat^(K-1) = psi_0 + tau * (omega^0 + ... + omega-hat^(k-1))
    turn = np.empty(K - 1)
    turn[0] = h.nu0[2]
    turn[1:] = moved[:-1, 2]
    headings = h.pose0[2] + tau * np.cumsum(turn)
    _, J_v, J_om, J_psi = motion.linearised_moves(headings, moved, tau, model.plant)
    A_data[s.rot_pos] = -J_v.reshape(K - 1, 4)
    A_data[s.dyn_om_pos] = -J_om
    A_data[s.dyn_psi_pos] = -J_psi
    # rows e^2..e^K, x and y: b holds xi_r^(k-1) - xi_r^k; F_hat - J_v v_hat = 0, so what
    # stays of the expansion's constant is -J_om omega_hat + J_psi (psi_r^(k-1) - psi_hat^(k-1))
    rows = b[3 : 3 * K].reshape(K - 1, 3)
    rows[:, :2] += J_psi * (h.reference[1:-1, 2] - headings)[:, None] - J_om * moved[:, 2:3]
    return A_data, b


def iteration_data(
    model: Model,
    s: Structure,
    step: StepData,
    nu_hat: Array,
    b_base: Array | None = None,
    signs: Array | None = None,
) -> tuple[Array, Array]:
    """b and q of the contracted subproblem Q^K(u_hat) of eq. (17).

    Args:
        nu_hat: The current iterate as velocities nu_hat^1..nu_hat^K, shape (K, 3).
        b_base: b with everything but the balls filled, if not ``step.b`` (the exact
            prediction's, from :func:`relinearise`; it is written in place).
        signs: Branch of every wheel at steps 2..K, shape (K-1, N): +1 the cone about
            z_n^(k-1), -1 the cone about -z_n^(k-1) (reversible wheels); None: all +1.

    Returns:
        (b, q) for Clarabel.
    """
    flat = nu_hat.ravel()
    b = step.b if b_base is None else b_base
    if s.ball_count:
        b = b.copy() if b_base is None else b
        wr = s.ball_map @ flat  # per ball: -w (2), -R' w (2)
        row0, count = s.ball_row0, s.ball_count
        balls = b[row0 : row0 + 5 * count].reshape(count, 5)
        if signs is not None and (signs < 0.0).any():
            # w = s a_hat + R b_hat, and the a rows take -s w (see the module docstring)
            sb = np.tile(np.asarray(signs, dtype=float).ravel(), 2)[:, None]  # balls (j, k, n)
            W = wr.reshape(count, 4) + (sb - 1.0) * (s.ball_prev_map @ flat).reshape(count, 4)
            balls[:, 1:3] = sb * W[:, :2]
            balls[:, 3:] = W[:, 2:]
            balls[:, 0] = np.hypot(W[:, 0], W[:, 1])
        else:
            balls[:, 1:] = wr.reshape(count, 4)
            balls[:, 0] = np.hypot(wr[0::4], wr[1::4])
    q = step.q - s.prox_map @ flat
    return b, q


def iteration_matrix(s: Structure, step: StepData, nu_hat: Array) -> Array | None:
    """Values of A for the tangent cones about ``nu_hat`` (None with the ball contraction,
    whose A never changes within a period).

    The steering cone a' R_j b >= 0 of eq. (12) is ||a - R_j b|| <= ||a + R_j b||; the right
    side is convex, so its linearisation e'(a + R_j b), e = w / ||w||, w = a_hat + R_j b_hat,
    is a lower bound and ||a - R_j b|| <= e'(a + R_j b) is a convex subset of the cone that
    holds at the iterate and is tangent to the cone's boundary there. Unlike Prop. 1's ball
    (the subset of points within ||w|| of w), it does not bound the step.
    """
    if not s.tangent_pos.size:
        return None
    G = s.tangent_maps  # (2, N, 2, 6)
    X = np.concatenate([nu_hat[:-1], nu_hat[1:]], axis=1)  # (nu_hat^(k-1), nu_hat^k), (K-1, 6)
    w = np.einsum("jnab,kb->jkna", G, X)
    norm = np.hypot(w[..., 0], w[..., 1])
    # a wheel at rest at both steps: any unit e gives a convex subset of the cone holding 0
    flat = norm <= 1e-12
    e = w / np.where(flat, 1.0, norm)[..., None]
    if flat.any():
        e[flat] = (1.0, 0.0)
    coef = np.einsum("jkna,jnab->jknb", e, G)
    A_data = step.A_data.copy()
    A_data[s.tangent_pos] = -coef.reshape(-1, 6)
    return A_data


def decision_vector(model: Model, step: StepData, nu: Array) -> Array:
    """The full decision vector for velocities nu^1..nu^K with the exact errors of the
    prediction: eq. (19) (``first_order``), or the plant's integrator along the plan's own
    headings (``exact``; then g of this vector is the cost being minimised)."""
    h = step.horizon
    if model.prediction == "exact" and nu.shape[0] <= motion.SMALL:
        C = kernels.compiled
        if C is not None and model.plant in motion.PLANTS:  # the same numbers, compiled
            x = np.empty(6 * nu.shape[0])
            try:
                exact = model.plant == "exact"
                if C.decision(x, h.pose0, h.nu0, nu, h.reference, model.tau, exact):
                    return x
            except kernels.REFUSED:  # not float64 or not contiguous: the Python below
                pass
    nus = np.concatenate([h.nu0[None], nu[:-1]])  # nu^0..nu^(K-1)
    if model.prediction == "exact":
        e = motion.rollout(h.pose0, nus, model.tau, model.plant) - h.reference[1:]
    else:
        e = step.e_offset + np.add.accumulate(nus @ step.move, axis=0)
    return np.concatenate([nu.ravel(), e.ravel()])


def predicted_poses(step: StepData, nu: Array) -> Array:
    """xi^1..xi^K for velocities nu^1..nu^K at the pose handles' headings, shape (K, 3).

    With the ``exact`` plant each period's arc is the plan's own (the handles take it at the
    scheduled turn rate), so xi^1 and xi^2 are the poses the plant reaches.
    """
    h = step.horizon
    nus = np.concatenate([h.nu0[None], nu[:-1]])
    if h.plant == "exact" and h.turn_rates is not None:
        moves = motion.moves(h.headings(), nus, h.tau, h.plant)
    else:
        moves = np.einsum("lij,lj->li", h.pose_steps(), nus)
    return np.asarray(h.pose0 + np.cumsum(moves, axis=0))


def cost_value(step: StepData, x: Array) -> float:
    """g at a decision vector: sum of the cost terms' weighted squares."""
    r = step.cost_map @ x + step.cost_c
    return float(step.cost_w @ (r * r))


def conic_program(s: Structure, A_data: Array, b: Array, q: Array) -> ConicProgram:
    """The backend-neutral program of one subproblem (pattern and P from the structure)."""
    A = s.A.copy()
    A.data = A_data
    return ConicProgram(s.P, q, A, b, s.cones)
