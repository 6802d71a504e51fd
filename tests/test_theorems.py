"""Properties of Algorithm 1 (paper Sections II-III, Prop. 1-2, Theorems 1-2) on random layouts.

Everything the assertions compare against is computed here with plain numpy from the paper's
formulas (eq. 3-4, 12-14, 18-19): the characteristic matrices, the bilinear steering values, the
wheel speeds and the tracking cost g. The library's own numbers (``is_feasible``, ``cost_value``,
the trace's costs) are only cross-checked against those.

Random cases: N = 3..8 wheels at 0.2..0.8 m from the centre, a moving start nu0 with every wheel
rolling (aligned wheels), and a reference window obtained by integrating a perturbed chassis
velocity (linear velocity turned by 0.3..1.2 rad and sped up, yaw rate changed), so the steering
limit delta = steer_rate * tau = 0.157 rad binds. "tight" cases set the wheel speed limit to 1.05
times the fastest starting wheel, so that the speed cones bind too.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from scipy.optimize import nnls

from swmr_cli.closed_loop import simulate
from swmr_cli.model.build import build_model
from swmr_cli.model.config import parse_config
from swmr_cli.planner.feasibility import is_feasible
from swmr_cli.planner.stateful import Planner
from swmr_cli.program.iteration import cost_value, decision_vector
from swmr_cli.program.step import build_step
from swmr_cli.program.structure import build_structure, horizon_for
from swmr_cli.references.samples import paper_bezier, resample

STEER_RATE = 15.7  # rad/s
TAU = 0.01  # s
DELTA = STEER_RATE * TAU  # eq. (11), computed here, not taken from the model
K = 6
Q_W = np.array([30.0, 30.0, 1.0])
R_W = np.array([0.3, 0.3, 0.3])


# --------------------------------------------------------------------------------------------
# Independent numpy implementation of the paper's quantities
# --------------------------------------------------------------------------------------------


def rot2(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def own_H(positions: np.ndarray) -> np.ndarray:
    """H_n = [[1, 0, -d_y], [0, 1, d_x]] (eq. 3)."""
    return np.array([[[1.0, 0.0, -dy], [0.0, 1.0, dx]] for dx, dy in positions])


def own_wheels(nus: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """z_n^k = H_n nu^k for nus of shape (T, 3): returns (T, N, 2)."""
    H = own_H(positions)
    return np.einsum("nij,kj->kni", H, nus)


def bilinear_values(nus: np.ndarray, positions: np.ndarray, delta: float = DELTA) -> np.ndarray:
    """(R_i z_n^(k-1))' z_n^k for k = 1..T-1, i = 1, 2 (eq. 12); nus includes nu^0.

    Returns shape (2, T-1, N).
    """
    R1 = rot2(math.pi / 2 - delta)
    R2 = R1.T
    Z = own_wheels(nus, positions)
    a, b = Z[:-1], Z[1:]
    return np.stack([np.sum((a @ R.T) * b, axis=-1) for R in (R1, R2)])


def check_pk(nu0: np.ndarray, nu: np.ndarray, positions: np.ndarray, vmax: float) -> list[str]:
    """Exact float64 check of P^K at nu^1..nu^K (true delta, no margin); list of violations."""
    nus = np.vstack([nu0, nu])
    bad = []
    if not np.all(np.isfinite(nu)):
        return ["non-finite"]
    v = bilinear_values(nus, positions)
    if np.any(v < 0.0):
        i, k, n = np.unravel_index(int(np.argmin(v)), v.shape)
        bad.append(f"steering R{i + 1} wheel {n} step {k + 1}: {v[i, k, n]:.3e}")
    speed = np.linalg.norm(own_wheels(nu, positions), axis=-1)
    if np.any(speed > vmax):
        bad.append(f"wheel speed {speed.max():.12g} > {vmax}")
    return bad


def increments(nu0: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """u^k = nu^k - nu^(k-1), k = 1..K, flattened (eq. 9)."""
    return np.diff(np.vstack([nu0, nu]), axis=0).ravel()


def pose_rotation(psi: float) -> np.ndarray:
    Rt = np.eye(3)
    Rt[:2, :2] = rot2(psi)
    return Rt


def own_cost(nu0, nu, pose0, ref) -> float:
    """g of eq. (18) with the prediction of eq. (19):
    e^k = pose0 + Rot(psi0) * tau * sum_{l<k} nu^l - ref^k."""
    nus = np.vstack([nu0, nu])
    Rt = pose_rotation(pose0[2])
    u = np.diff(nus, axis=0)
    total = 0.0
    for k in range(1, nus.shape[0]):
        e = pose0 + TAU * Rt @ nus[:k].sum(axis=0) - ref[k]
        total += float(e @ (Q_W * e) + u[k - 1] @ (R_W * u[k - 1]))
    return total


def cost_jacobians(nu0, pose0, ref):
    """g(u) = (E0 + G u)' Q (E0 + G u) + u' R u as explicit matrices.

    d e^k / d u^j = tau * Rot(psi0) * (k - j) for j < k (u^j enters nu^j..nu^(k-1)).
    """
    Rt = pose_rotation(pose0[2])
    G = np.zeros((3 * K, 3 * K))
    for k in range(1, K + 1):
        for j in range(1, k):
            G[3 * (k - 1) : 3 * k, 3 * (j - 1) : 3 * j] = TAU * (k - j) * Rt
    E0 = np.concatenate([pose0 + TAU * k * Rt @ nu0 - ref[k] for k in range(1, K + 1)])
    return E0, G


def grad_cost(nu0, nu, pose0, ref) -> np.ndarray:
    E0, G = cost_jacobians(nu0, pose0, ref)
    u = increments(nu0, nu)
    e = E0 + G @ u
    return 2.0 * G.T @ (np.tile(Q_W, K) * e) + 2.0 * np.tile(R_W, K) * u


def unconstrained_minimiser(nu0, pose0, ref) -> np.ndarray:
    """nu^1..nu^K minimising g without any constraint."""
    E0, G = cost_jacobians(nu0, pose0, ref)
    Qd, Rd = np.diag(np.tile(Q_W, K)), np.diag(np.tile(R_W, K))
    u = np.linalg.solve(G.T @ Qd @ G + Rd, -G.T @ Qd @ E0)
    return nu0 + np.cumsum(u.reshape(K, 3), axis=0)


# --------------------------------------------------------------------------------------------
# Random cases
# --------------------------------------------------------------------------------------------


def make_model(positions, vmax, **planner):
    # The theorems are about the exact subproblem solution S(u_hat) and Algorithm 1 as stated:
    # the solver runs at 1e-6 (a solver_tolerance of 1e-4 leaves near the fixed point a raw
    # answer up to ~1e-6 g above the descent bound; what the planner promises at that setting
    # is tested in test_loose_solver_keeps_every_iterate_feasible_and_g_monotone), and
    # cost_tolerance 0 runs the iterations to max_iterations or the step tolerance.
    settings = {
        "tau": TAU,
        "horizon": K,
        "max_iterations": 3,
        "rho": 0.01,
        "tolerance": 1e-6,
        "cost_tolerance": 0.0,
        "solver_tolerance": 1e-6,
        "prediction": "first_order",  # eq. (19): the cost the theorems and own_cost are about
    }
    settings.update(planner)
    data = {
        "robot": {
            "name": "r",
            # the paper's P^K: directional cones, which check_pk checks (a reversible robot's
            # iterate may reverse a wheel, which its own exact check rightly accepts)
            "reversible": False,
            "wheels": [
                {"name": f"w{i}", "position": [float(x), float(y)]}
                for i, (x, y) in enumerate(positions)
            ],
        },
        "limits": {"steer_rate": STEER_RATE},
        "planner": settings,
        "cost": {"type": "tracking", "q": Q_W.tolist(), "r": R_W.tolist()},
        "constraints": [{"type": "wheel_speed", "max": float(vmax)}],
    }
    return build_model(parse_config(data, "test"))


def random_layout(rng, N=None):
    N = int(rng.integers(3, 9)) if N is None else N
    ang = rng.uniform(0.0, 2 * np.pi, N)
    r = rng.uniform(0.2, 0.8, N)
    return np.column_stack([r * np.cos(ang), r * np.sin(ang)])


@functools.cache
def make_case(seed: int, tight: bool):
    """(positions, nu0, pose0, reference window (K+1, 3), wheel speed limit)."""
    rng = np.random.default_rng(seed)
    pos = random_layout(rng)
    while True:  # every wheel moving, clearly below the limit
        nu0 = np.r_[rng.uniform(-2, 2, 2), rng.uniform(-3, 3)]
        speed = np.linalg.norm(own_wheels(nu0[None], pos)[0], axis=-1)
        if speed.min() > 0.3 and speed.max() < 4.0:
            break
    vmax = 1.05 * speed.max() if tight else 5.0
    pose0 = np.r_[rng.uniform(-1, 1, 2), rng.uniform(-np.pi, np.pi)]
    turn = rng.uniform(0.3, 1.2) * rng.choice([-1.0, 1.0])
    nu_ref = np.r_[rot2(turn) @ nu0[:2] * rng.uniform(1.0, 1.6), nu0[2] + rng.uniform(-3, 3)]
    ref = [pose0.copy()]
    p = pose0.copy()
    for _ in range(K):
        p = p + TAU * np.r_[rot2(p[2]) @ nu_ref[:2], nu_ref[2]]
        ref.append(p)
    return pos, nu0, pose0, np.array(ref), vmax


@functools.cache
def planner_run(seed: int, tight: bool, max_iterations: int, rho: float, tolerance: float):
    pos, nu0, pose0, ref, vmax = make_case(seed, tight)
    m = make_model(pos, vmax, max_iterations=max_iterations, rho=rho, tolerance=tolerance)
    trace: list = []
    res = Planner(m, nu0).step(pose0, ref, trace=trace)
    return m, res, trace


# (seed, tight, rho): 3..8 wheels, both speed-limit regimes, three proximal weights.
CASES = [
    (0, False, 0.01),
    (1, True, 0.01),
    (2, False, 0.1),  # a wheel is driven to (almost) zero speed here: degenerate but valid
    (3, True, 0.01),
    (4, False, 1.0),
    (5, True, 0.1),
    (6, True, 0.01),
    (9, False, 0.01),
    (11, True, 1.0),
    (14, False, 0.1),
]
CASE_IDS = [f"seed{s}-{'tight' if t else 'loose'}-rho{r}" for s, t, r in CASES]


def many_iterations(seed, tight, rho):
    return planner_run(seed, tight, 30, rho, 1e-9)


# --------------------------------------------------------------------------------------------
# Sanity of the independent implementation and of the cases
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("seed", "tight", "rho"), CASES, ids=CASE_IDS)
def test_cases_are_constrained_and_own_cost_matches_library(seed, tight, rho):
    """The steering limit matters in every case (the unconstrained optimum violates P^K), the
    start is feasible, and g computed here equals the library's cost_value."""
    pos, nu0, pose0, ref, vmax = make_case(seed, tight)
    m = make_model(pos, vmax, rho=rho)
    np.testing.assert_array_equal(m.H, own_H(pos))
    assert m.delta == pytest.approx(DELTA, rel=1e-15)

    hold = np.tile(nu0, (K, 1))
    assert check_pk(nu0, hold, pos, vmax) == []
    free = unconstrained_minimiser(nu0, pose0, ref)
    assert check_pk(nu0, free, pos, vmax) != [], "case does not exercise the steering limit"
    # The gradient formula used by the KKT test is the gradient of own_cost.
    g_free = grad_cost(nu0, free, pose0, ref)
    assert np.linalg.norm(g_free) < 1e-9 * np.linalg.norm(grad_cost(nu0, hold, pose0, ref))

    h = horizon_for(m, nu0, pose0, ref)
    s = build_structure(m, h)
    z0 = own_wheels(nu0[None], pos)[0]
    step = build_step(m, s, h, z0 / np.linalg.norm(z0, axis=1)[:, None])
    rng = np.random.default_rng(seed + 100)
    for nu in (hold, free, hold + 0.3 * rng.normal(size=hold.shape)):
        mine = own_cost(nu0, nu, pose0, ref)
        assert cost_value(step, decision_vector(m, step, nu)) == pytest.approx(mine, rel=1e-12)


# --------------------------------------------------------------------------------------------
# 1. Every iterate satisfies P^K (Prop. 2.1 / Theorem 1.3 sustainability)
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("seed", "tight", "rho"), CASES, ids=CASE_IDS)
def test_every_iterate_is_feasible_for_pk(seed, tight, rho):
    pos, nu0, pose0, ref, vmax = make_case(seed, tight)
    m, res, trace = many_iterations(seed, tight, rho)
    assert len(trace) >= 2, res.status
    z0 = own_wheels(nu0[None], pos)[0]
    directions = z0 / np.linalg.norm(z0, axis=1)[:, None]
    step = build_step(
        m,
        build_structure(m, horizon_for(m, nu0, pose0, ref)),
        horizon_for(m, nu0, pose0, ref),
        directions,
    )
    for i, rec in enumerate(trace):
        for name, nu in (("nu_hat", rec.nu_hat), ("nu_next", rec.nu_next)):
            assert nu.shape == (K, 3)
            assert check_pk(nu0, nu, pos, vmax) == [], f"iteration {i} {name}"
            assert is_feasible(m, step, directions, nu), f"iteration {i} {name}"
        if i:  # the trace is a chain: each iteration starts where the previous one ended
            np.testing.assert_array_equal(rec.nu_hat, trace[i - 1].nu_next)
    np.testing.assert_array_equal(res.nu[0], nu0)
    np.testing.assert_array_equal(res.nu[1:], trace[-1].nu_next)
    assert check_pk(nu0, res.nu[1:], pos, vmax) == []
    # The iteration really moved to the steering boundary (the check is not vacuous): some
    # bilinear value of the plan is tiny relative to |a||b| (the solver's margin is ~1.6e-7).
    Z = own_wheels(res.nu, pos)
    norms = np.linalg.norm(Z, axis=-1)
    rel = bilinear_values(res.nu, pos) / (norms[:-1] * norms[1:])[None]
    assert rel.min() < 1e-4


@pytest.mark.parametrize(("seed", "tight"), [(0, False), (3, True), (6, True), (9, False)])
def test_backward_rolling_start_gives_same_feasible_plans(seed, tight):
    """Wheels given the opposite angle (rolling backward) keep the same velocity cone: every
    iterate still satisfies P^K about z_n^0, and the first command turns no wheel by more than
    delta from its given angle (eq. 11)."""
    pos, nu0, pose0, ref, vmax = make_case(seed, tight)
    m = make_model(pos, vmax, max_iterations=10)
    z0 = own_wheels(nu0[None], pos)[0]
    aligned = np.arctan2(z0[:, 1], z0[:, 0])
    flip = np.arange(len(pos)) % 2 == 0
    angles0 = aligned + np.where(flip, np.pi, 0.0)
    planner = Planner(m, nu0, angles0)
    trace: list = []
    res = planner.step(pose0, ref, trace=trace)
    assert trace, res.status
    for i, rec in enumerate(trace):
        assert check_pk(nu0, rec.nu_next, pos, vmax) == [], f"iteration {i}"
    turned = res.angles - angles0
    assert np.all(np.abs(turned) <= DELTA), turned
    # The flipped wheels still roll backward, the others forward.
    z1 = own_wheels(res.nu[1][None], pos)[0]
    e = np.stack([np.cos(res.angles), np.sin(res.angles)], axis=1)
    along = np.sum(e * z1, axis=1)
    assert np.all(along[flip] < 0) and np.all(along[~flip] > 0)
    # Same problem, same answer as with the aligned angles (the cone depends on z_n^0 only).
    _, res_aligned, _ = planner_run(seed, tight, 10, 0.01, 1e-6)
    np.testing.assert_allclose(res.nu, res_aligned.nu, atol=1e-5)


# --------------------------------------------------------------------------------------------
# 2. Theorem 1.2: descent inequality for the raw solver answer S(u_hat)
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("seed", "tight", "rho"), CASES, ids=CASE_IDS)
def test_descent_inequality_of_solver_answer(seed, tight, rho):
    _pos, nu0, pose0, ref, _vmax = make_case(seed, tight)
    m, _res, trace = many_iterations(seed, tight, rho)
    assert m.rho == rho
    checked = 0
    for i, rec in enumerate(trace):
        g_hat = own_cost(nu0, rec.nu_hat, pose0, ref)
        assert rec.cost_hat == pytest.approx(g_hat, rel=1e-11, abs=1e-14)
        if rec.nu_solver is None:
            continue
        g_s = own_cost(nu0, rec.nu_solver, pose0, ref)
        assert rec.cost_solver == pytest.approx(g_s, rel=1e-11, abs=1e-14)
        du = increments(nu0, rec.nu_hat) - increments(nu0, rec.nu_solver)
        lhs = rho * float(du @ du)
        # Solver accuracy allows a tiny slack only. (With the library's Clarabel gap tolerance
        # of 1e-6, answers near the fixed point were seen to raise g by up to ~3e-7 g.)
        slack = 1e-6 * g_hat + 1e-12
        assert lhs <= g_hat - g_s + slack, (
            f"iteration {i}: rho|u_hat-S|^2 = {lhs:.6e} > g(u_hat)-g(S) = {g_hat - g_s:.6e}"
        )
        # Stronger form implied by the same argument: f = g + rho|u - u_hat|^2 is 2*rho-strongly
        # convex and u_hat lies in the contracted (convex) set, so f(u_hat) >= f(S) + rho|..|^2,
        # i.e. g(u_hat) - g(S) >= 2 rho |u_hat - S|^2. Catches a proximal weight below rho.
        assert 2.0 * lhs <= g_hat - g_s + slack, f"iteration {i}: strong-convexity bound"
        checked += 1
    assert checked >= 2
    # The first subproblem moves a lot, so the inequality is tested where the slack is
    # negligible (lhs is ~600..15000 times the slack in these cases).
    first = trace[0]
    du = increments(nu0, first.nu_hat) - increments(nu0, first.nu_solver)
    assert rho * float(du @ du) > 100.0 * (1e-6 * first.cost_hat + 1e-12)


# --------------------------------------------------------------------------------------------
# 3. Theorem 2.2: monotone improvement (exact, the planner promises it)
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("seed", "tight", "rho"), CASES, ids=CASE_IDS)
def test_history_is_non_increasing(seed, tight, rho):
    _pos, nu0, pose0, ref, _vmax = make_case(seed, tight)
    _m, res, trace = many_iterations(seed, tight, rho)
    h = np.asarray(res.history)
    assert h.size >= 3
    assert np.all(np.diff(h) <= 0.0), np.diff(h)
    assert h[-1] < h[0]  # it does improve on the hold start
    # history[0] is g of the hold start; history[-1] is g of the returned plan.
    assert h[0] == pytest.approx(own_cost(nu0, np.tile(nu0, (K, 1)), pose0, ref), rel=1e-12)
    assert h[-1] == pytest.approx(own_cost(nu0, res.nu[1:], pose0, ref), rel=1e-12)
    assert res.cost == h[-1]
    # Every iteration (accepted or kept) is non-increasing in the trace as well.
    for rec in trace:
        assert rec.cost_next <= rec.cost_hat
    accepted = [rec.cost_next for rec in trace if rec.step > 0.0]
    np.testing.assert_array_equal(h[1 : 1 + len(accepted)], accepted)
    assert len(trace) <= 30


# --------------------------------------------------------------------------------------------
# 4. Theorem 1.1 / 2.1: the limit of the iteration is a KKT point of P^K
# --------------------------------------------------------------------------------------------


def kkt_residual(nu0, nu, pos, vmax, pose0, ref, active_rel=1e-3):
    """Relative stationarity residual of P^K at nu^1..nu^K.

    P^K in the increments u: min g(u) s.t. c_j(u) = (R_i a)' b >= 0 (a = z_n^(k-1), b = z_n^k,
    a = z_n^0 fixed for k = 1) and s_j(u) = |z_n^k|^2 <= vmax^2. KKT: grad g = sum lam_j grad c_j
    - sum mu_j grad s_j with lam, mu >= 0 on the active constraints; NNLS gives the best
    multipliers and the residual. Returns (residual / |grad g|, #active steering, #active speed,
    complementarity sum(lam_j * |slack_j|) / g).
    """
    nus = np.vstack([nu0, nu])
    H = own_H(pos)
    T = np.kron(np.tril(np.ones((K, K))), np.eye(3))  # d nu^(1..K) / d u, so grad_u = T' grad_nu
    R1 = rot2(math.pi / 2 - DELTA)
    cols, slacks = [], []
    n_steer = n_speed = 0
    for k in range(1, K + 1):
        for n in range(len(pos)):
            a, b = H[n] @ nus[k - 1], H[n] @ nus[k]
            for R in (R1, R1.T):
                value = (R @ a) @ b
                if value <= active_rel * np.linalg.norm(a) * np.linalg.norm(b):
                    g_nu = np.zeros(3 * K)
                    g_nu[3 * (k - 1) : 3 * k] = H[n].T @ (R @ a)  # d/d nu^k
                    if k >= 2:
                        g_nu[3 * (k - 2) : 3 * (k - 1)] = H[n].T @ (R.T @ b)  # d/d nu^(k-1)
                    cols.append(T.T @ g_nu)
                    slacks.append(abs(value))
                    n_steer += 1
            if np.linalg.norm(b) >= vmax * (1 - active_rel):
                g_nu = np.zeros(3 * K)
                g_nu[3 * (k - 1) : 3 * k] = 2.0 * H[n].T @ b
                cols.append(-(T.T @ g_nu))
                slacks.append(abs(vmax**2 - b @ b))
                n_speed += 1
    grad = grad_cost(nu0, nu, pose0, ref)
    if not cols:
        return 1.0, 0, 0, 0.0
    lam, res = nnls(np.array(cols).T, grad)
    comp = float(lam @ np.array(slacks)) / own_cost(nu0, nu, pose0, ref)
    return res / np.linalg.norm(grad), n_steer, n_speed, comp


# Non-degenerate cases (no wheel passes through ~zero speed, see the report) with steering and,
# for the tight ones, wheel-speed constraints active at the limit.
KKT_CASES = [
    (0, False),
    (3, False),
    (4, False),
    (5, True),
    (7, True),
    (13, True),
    (16, True),
    (17, False),
]


@pytest.mark.parametrize(
    ("seed", "tight"), KKT_CASES, ids=[f"seed{s}-{'tight' if t else 'loose'}" for s, t in KKT_CASES]
)
def test_limit_is_kkt_point_of_pk(seed, tight):
    pos, nu0, pose0, ref, vmax = make_case(seed, tight)
    # Run to the fixed point: many iterations, a tolerance far below the solver's accuracy.
    _m, res, trace = planner_run(seed, tight, 300, 0.01, 1e-10)
    nu = res.nu[1:]
    assert check_pk(nu0, nu, pos, vmax) == []
    # The fixed point is reached: either the step fell below the tolerance, or the last solver
    # answer was rejected because it no longer decreased g (solver noise near the fixed point).
    # Both must come after steps that shrank by orders of magnitude, not after a solver failure.
    last = trace[-1]
    assert res.status.endswith("converged") or last.nu_solver is not None, res.status
    accepted = [r.step for r in trace if r.step > 0.0]
    assert len(accepted) >= 2
    assert accepted[-1] < 1e-3 and accepted[-1] < 1e-2 * accepted[0], accepted
    # Non-degeneracy precondition of the KKT test (constraint qualification): no wheel stops.
    speeds = np.linalg.norm(own_wheels(res.nu, pos), axis=-1)
    assert speeds.min() > 0.05

    resid, n_steer, n_speed, comp = kkt_residual(nu0, nu, pos, vmax, pose0, ref)
    # Active constraints: bilinear value or speed slack within 1e-3 of |a||b| (resp. vmax).
    # Why 1e-3 and not ~1e-8: Algorithm 1 stops when the solver's answers (accurate only to its
    # gap/feasibility tolerances) no longer decrease g, i.e. at steps of ~1e-4..1e-8 while the
    # sequence still converges linearly; the remaining distance to the exact fixed point leaves
    # some constraints that are active in the limit at a relative slack up to ~1e-4. Measured
    # residuals are 1e-6..1e-4; the bound 1e-3 relative to |grad g| (O(0.1..1) here) is still
    # >100x below the residual after the first iteration (checked below, 0.25..0.7), so a
    # non-stationary limit would be caught.
    assert n_steer >= 1
    if tight:  # these tight cases were chosen so that wheel speed cones bind at the limit
        assert n_speed >= 1
    assert resid < 1e-3, (resid, n_steer, n_speed)
    assert comp < 1e-3
    # Discrimination: after the first iteration the point is clearly not stationary.
    early = trace[0].nu_next
    assert kkt_residual(nu0, early, pos, vmax, pose0, ref)[0] > 10 * max(resid, 1e-4)


# --------------------------------------------------------------------------------------------
# 5. Closed loop from rest on random layouts
# --------------------------------------------------------------------------------------------


def straight_reference(direction: float, speed: float, duration: float, yaw_rate: float):
    t = np.linspace(0.0, duration, 11)
    return np.column_stack(
        [t, speed * t * math.cos(direction), speed * t * math.sin(direction), yaw_rate * t]
    )


REST_CASES = [
    (21, "line", 5.0),
    (22, "line", 0.6),  # the wheel speed limit binds
    (23, "bezier", 5.0),
    (24, "line", 5.0),
]


@pytest.mark.parametrize(
    ("seed", "kind", "vmax"), REST_CASES, ids=[f"seed{s}-{k}-v{v}" for s, k, v in REST_CASES]
)
def test_start_from_rest_moves_within_limits(seed, kind, vmax):
    rng = np.random.default_rng(seed)
    pos = random_layout(rng)
    m = make_model(pos, vmax, max_iterations=3)
    if kind == "bezier":
        samples = resample(paper_bezier(), TAU)
    else:
        samples = resample(
            straight_reference(
                rng.uniform(0.6, 2.5), rng.uniform(0.4, 0.8), 0.8, rng.uniform(-0.5, 0.5)
            ),
            TAU,
        )
    sim = simulate(m, samples, start="rest")
    T = samples.shape[0] - 1
    assert sim.poses.shape == (T + 1, 3)
    np.testing.assert_array_equal(sim.nu[0], 0.0)

    # No executed command breaks the steering rate or the speed limit.
    assert np.all(np.abs(sim.rates) <= STEER_RATE), np.abs(sim.rates).max()
    own_rates = np.diff(sim.angles, axis=0) / TAU
    assert np.all(np.abs(own_rates) <= STEER_RATE)
    # Not vacuous: the wheels have to turn by more than 0.3 rad from 0, which the planner does at
    # (almost) the full rate.
    assert np.abs(sim.rates).max() > 0.9 * STEER_RATE
    Z = own_wheels(sim.nu, pos)
    speed = np.linalg.norm(Z, axis=-1)
    assert np.all(speed <= vmax)
    assert np.all(np.abs(sim.speeds) <= vmax)
    # Successive executed wheel velocities satisfy eq. (12) with the true delta (a stopped
    # wheel gives 0, which is allowed).
    assert np.all(bilinear_values(sim.nu, pos) >= 0.0)
    # The reported angles are the wheels' real headings: moving wheels are aligned with z.
    e = np.stack([np.cos(sim.angles), np.sin(sim.angles)], axis=-1)
    cross = e[..., 0] * Z[..., 1] - e[..., 1] * Z[..., 0]
    assert np.all(np.abs(cross) <= 1e-9 * np.maximum(speed, 1e-12))
    np.testing.assert_allclose(np.abs(sim.speeds), speed, rtol=1e-9, atol=1e-12)

    # The robot moves and makes progress toward the reference's end.
    goal = samples[-1, 1:3]
    start_dist = np.linalg.norm(goal - sim.poses[0, :2])
    final_dist = np.linalg.norm(goal - sim.poses[-1, :2])
    assert speed.max() > 0.1
    assert final_dist < 0.5 * start_dist, (start_dist, final_dist)
    # ...and follows it: the tracking error is small compared with the path length.
    err = np.linalg.norm(sim.poses[:, :2] - sim.reference[:, :2], axis=1)
    assert err[-1] < 0.25 * start_dist


def test_reused_solver_takes_each_solves_time_limit() -> None:
    """Clarabel keeps its settings across ``update``: a later, shorter budget must reach it."""
    from swmr_cli.backends import SolveStatus, default_backend
    from swmr_cli.planner.session import SubproblemSolver
    from swmr_cli.program.iteration import iteration_data

    pos, nu0, pose0, ref, vmax = make_case(0, False)
    m = make_model(pos, vmax)
    h = horizon_for(m, nu0, pose0, ref)
    s = build_structure(m, h)
    dirs = Planner(m, nu0)._state.directions(None)
    step = build_step(m, s, h, dirs)
    b, q = iteration_data(m, s, step, np.tile(nu0, (m.K, 1)))
    solver = SubproblemSolver(s, default_backend())
    assert solver.solve(step.A_data, b, q, None).status is SolveStatus.SOLVED
    # 0.1 ms, a fraction of one solve
    assert solver.solve(None, b, q, 1e-4).status is SolveStatus.MAX_TIME


def test_ball_map_gives_every_balls_centre() -> None:
    """Rows of the ball map are -(w, R_j' w), w = H_n nu_hat^(k-1) + R_j H_n nu_hat^k (eq. 15),
    in ball order (j, k, n), checked ball by ball on a random layout and iterate."""
    from swmr_cli.kinematics import steer_rotations
    from swmr_cli.program.structure import SOLVER_TIGHTEN, _ball_map

    rng = np.random.default_rng(3)
    m = make_model(random_layout(rng, 5), 5.0)
    R = steer_rotations(m.delta * (1.0 - SOLVER_TIGHTEN))
    nu = rng.normal(size=(m.K, 3))
    M = _ball_map(m, R)
    got = -(M @ nu.ravel()).reshape(2, m.K - 1, m.N, 4)
    for j in range(2):
        for k in range(2, m.K + 1):
            for n in range(m.N):
                w = m.H[n] @ nu[k - 2] + R[j] @ m.H[n] @ nu[k - 1]
                assert np.allclose(got[j, k - 2, n], np.r_[w, R[j].T @ w], rtol=0, atol=1e-12)


def test_redirect_equals_a_fresh_build() -> None:
    """Changing the step-1 headings of built step data gives what building anew gives."""
    from swmr_cli.program.step import with_headings

    pos, nu0, pose0, ref, vmax = make_case(2, False)
    m = make_model(pos, vmax)
    h = horizon_for(m, nu0, pose0, ref)
    s = build_structure(m, h)
    rng = np.random.default_rng(4)
    d1, d2 = (rng.normal(size=(m.N, 2)) for _ in range(2))
    d1 /= np.linalg.norm(d1, axis=1, keepdims=True)
    d2 /= np.linalg.norm(d2, axis=1, keepdims=True)
    moved, fresh = with_headings(m, s, build_step(m, s, h, d1), d2), build_step(m, s, h, d2)
    assert np.array_equal(moved.A_data, fresh.A_data)
    assert np.array_equal(moved.b, fresh.b) and np.array_equal(moved.q, fresh.q)
    assert not np.array_equal(moved.A_data, build_step(m, s, h, d1).A_data)


# --------------------------------------------------------------------------------------------
# 6. Faster convergence (issue 12): the tangent-cone contraction and the step extension keep
#    every property above
# --------------------------------------------------------------------------------------------

VARIANTS = {
    "cone": {"contraction": "cone"},
    "cone-no-extension": {"contraction": "cone", "step_extension": 1.0},
    "ball-no-extension": {"step_extension": 1.0},
}


def variant_run(seed, tight, variant, max_iterations=30, tolerance=1e-9, rho=0.01):
    pos, nu0, pose0, ref, vmax = make_case(seed, tight)
    m = make_model(
        pos, vmax, max_iterations=max_iterations, tolerance=tolerance, rho=rho, **VARIANTS[variant]
    )
    trace: list = []
    res = Planner(m, nu0).step(pose0, ref, trace=trace)
    return m, res, trace


@pytest.mark.parametrize("variant", sorted(VARIANTS))
@pytest.mark.parametrize(("seed", "tight", "rho"), CASES[::2], ids=CASE_IDS[::2])
def test_variants_keep_feasibility_descent_and_monotone_cost(seed, tight, rho, variant):
    pos, nu0, pose0, ref, vmax = make_case(seed, tight)
    _m, res, trace = variant_run(seed, tight, variant, rho=rho)
    assert trace, res.status
    for i, rec in enumerate(trace):
        assert check_pk(nu0, rec.nu_next, pos, vmax) == [], f"iteration {i}"
        assert rec.cost_next <= rec.cost_hat
        if rec.nu_solver is None:
            continue
        # Theorem 1.2 for the raw answer: u_hat lies in the (convex) contracted set
        g_hat = own_cost(nu0, rec.nu_hat, pose0, ref)
        g_s = own_cost(nu0, rec.nu_solver, pose0, ref)
        du = increments(nu0, rec.nu_hat) - increments(nu0, rec.nu_solver)
        assert 2.0 * rho * float(du @ du) <= g_hat - g_s + 1e-6 * g_hat + 1e-12, f"iteration {i}"
    h = np.asarray(res.history)
    assert np.all(np.diff(h) <= 0.0) and h[-1] < h[0]
    assert h[-1] == pytest.approx(own_cost(nu0, res.nu[1:], pose0, ref), rel=1e-12)


@pytest.mark.parametrize(
    ("seed", "tight"), KKT_CASES[:4], ids=[f"seed{s}" for s, _ in KKT_CASES[:4]]
)
def test_cone_contraction_limit_is_kkt_point_of_pk(seed, tight):
    pos, nu0, pose0, ref, vmax = make_case(seed, tight)
    _m, res, _trace = variant_run(seed, tight, "cone", max_iterations=300, tolerance=1e-10)
    nu = res.nu[1:]
    assert check_pk(nu0, nu, pos, vmax) == []
    resid, n_steer, _n_speed, comp = kkt_residual(nu0, nu, pos, vmax, pose0, ref)
    assert n_steer >= 1
    assert resid < 1e-3 and comp < 1e-3, (resid, comp)


@pytest.mark.parametrize(("seed", "tight", "rho"), CASES, ids=CASE_IDS)
def test_one_iteration_gains_from_the_extension_and_the_cone(seed, tight, rho):
    """From the same first iterate, one iteration reaches a g no higher with the extension
    than without, and the tangent cone (which does not bound the step) no higher than
    Prop. 1's ball, up to solver noise."""
    plain = variant_run(seed, tight, "ball-no-extension", max_iterations=1, rho=rho)[1].cost
    cone = variant_run(seed, tight, "cone-no-extension", max_iterations=1, rho=rho)[1].cost
    pos, nu0, pose0, ref, vmax = make_case(seed, tight)
    m = make_model(pos, vmax, max_iterations=1, rho=rho)  # the default: ball and extension
    extended = Planner(m, nu0).step(pose0, ref).cost
    assert extended <= plain * (1 + 1e-12)
    assert cone <= plain * (1 + 1e-6)


def test_extension_and_cone_pay_on_the_random_cases():
    """Summed over the random cases, one iteration with the extension, and one with the cone,
    close a clear share of the gap to the converged g that the plain ball leaves."""
    gaps: dict[str, list[float]] = {"ball-no-extension": [], "default": [], "cone": []}
    for seed, tight, rho in CASES:
        best = variant_run(seed, tight, "ball-no-extension", max_iterations=300, rho=rho)[1].cost
        g0 = variant_run(seed, tight, "ball-no-extension", max_iterations=1, rho=rho)[1].history[0]
        for name in gaps:
            pos, nu0, pose0, ref, vmax = make_case(seed, tight)
            settings = {} if name == "default" else VARIANTS[name]
            m = make_model(pos, vmax, max_iterations=1, rho=rho, **settings)
            g1 = Planner(m, nu0).step(pose0, ref).cost
            gaps[name].append(max(g1 - best, 0.0) / (g0 - best))
    plain = sum(gaps["ball-no-extension"])
    assert sum(gaps["default"]) < 0.9 * plain, gaps
    assert sum(gaps["cone"]) < 0.5 * plain, gaps


def test_tangent_cone_rows_are_inside_the_steering_cone() -> None:
    """The t row of every tangent cone about an iterate: the iterate satisfies the cone, and
    random points of the cone satisfy a' R_j b >= 0 (eq. 12), the cone about the solver's
    tightened delta."""
    from swmr_cli.kinematics import steer_rotations
    from swmr_cli.program.iteration import iteration_matrix
    from swmr_cli.program.structure import SOLVER_TIGHTEN

    rng = np.random.default_rng(5)
    pos = random_layout(rng, 4)
    m = make_model(pos, 5.0, contraction="cone")
    nu0 = np.array([0.8, 0.3, 1.0])
    pose0, ref = np.zeros(3), np.zeros((m.K + 1, 3))
    h = horizon_for(m, nu0, pose0, ref)
    s = build_structure(m, h)
    step = build_step(m, s, h, Planner(m, nu0)._state.directions(None))
    nu_hat = np.tile(nu0, (m.K, 1)) + 0.01 * rng.normal(size=(m.K, 3))
    A_data = iteration_matrix(s, step, nu_hat)
    assert A_data is not None
    A = s.A.copy()
    A.data = A_data
    R = steer_rotations(m.delta * (1.0 - SOLVER_TIGHTEN))
    rows = s.ball_row0 + np.arange(3 * s.tangent_pos.shape[0])
    cones = A[rows].toarray().reshape(-1, 3, A.shape[1])  # slacks are -A x (b = 0 here)

    def slack(x):
        return -(cones @ x)  # (cones, 3)

    x_hat = np.r_[nu_hat.ravel(), np.zeros(3 * m.K)]
    sl = slack(x_hat)
    assert np.all(sl[:, 0] >= np.hypot(sl[:, 1], sl[:, 2]) - 1e-12)
    found = 0
    for _ in range(400):
        nu = nu_hat + rng.normal(scale=0.5, size=nu_hat.shape)
        sl = slack(np.r_[nu.ravel(), np.zeros(3 * m.K)])
        inside = sl[:, 0] >= np.hypot(sl[:, 1], sl[:, 2])
        idx = np.flatnonzero(inside)
        found += idx.size
        for c in idx:  # cone c is (j, k, n) in that order
            j, rest = divmod(int(c), (m.K - 1) * m.N)
            k, n = divmod(rest, m.N)
            a, b = m.H[n] @ nu[k], m.H[n] @ nu[k + 1]
            assert a @ R[j] @ b >= -1e-12
    assert found > 100  # the check ran on many points of the cones


def test_cost_tolerance_stops_when_an_iteration_gains_little():
    pos, nu0, pose0, ref, vmax = make_case(0, False)
    lax = make_model(pos, vmax, max_iterations=30, tolerance=0.0, cost_tolerance=0.5)
    strict = make_model(pos, vmax, max_iterations=30, tolerance=0.0, cost_tolerance=0.0)
    a, b = Planner(lax, nu0).step(pose0, ref), Planner(strict, nu0).step(pose0, ref)
    assert a.status.endswith("converged") and a.iterations < b.iterations
    h = np.asarray(a.history)  # stopped at the first iteration that gained under half of g
    assert np.all(h[:-2] - h[1:-1] > 0.5 * h[1:-1]) and h[-2] - h[-1] <= 0.5 * h[-1]


def lowest_product(m, dirs, nu_hat, cand, t: float) -> float:
    """The least steering product of eq. (12) (check margin) at nu_hat + t (cand - nu_hat)."""
    from swmr_cli.planner.feasibility import _check_rotations_stacked

    RR = _check_rotations_stacked(m.delta)
    nu = nu_hat + t * (cand - nu_hat)
    Z = (nu @ m.wheel_map).reshape(m.K, m.N, 2)
    prev = np.concatenate([dirs[None], Z[:-1]])
    Rab = (prev @ RR).reshape(m.K, m.N, 2, 2) * Z[:, :, None, :]
    return float((Rab[..., 0] + Rab[..., 1]).min())


def test_steering_reach_is_where_the_ray_leaves_a_cone() -> None:
    """_steering_reach: every steering product of eq. (12) stays >= 0 on [1, T] along the ray,
    and one turns negative just beyond T (random layouts and rays through feasible plans)."""
    from swmr_cli.planner.extension import _steering_reach

    rng = np.random.default_rng(11)
    finite = 0
    for trial in range(40):
        pos, nu0, _pose0, _ref, vmax = make_case(trial % 10, False)
        m = make_model(pos, vmax)
        dirs = Planner(m, nu0)._state.directions(None)
        nu_hat = np.tile(nu0, (m.K, 1))
        cand = nu_hat + 0.01 * rng.normal(size=nu_hat.shape)
        if not is_feasible(m, step_for(m, nu0), dirs, cand):
            continue
        T = _steering_reach(m, dirs, nu_hat, cand)
        for t in np.linspace(1.0, min(T, 50.0), 25)[:-1]:
            assert lowest_product(m, dirs, nu_hat, cand, float(t)) >= -1e-12, (trial, t, T)
        if np.isfinite(T):
            finite += 1
            assert lowest_product(m, dirs, nu_hat, cand, T * (1 + 1e-6) + 1e-6) < 0.0
    assert finite >= 10


def step_for(m, nu0):
    h = horizon_for(m, nu0, np.zeros(3), np.zeros((m.K + 1, 3)))
    s = build_structure(m, h)
    return build_step(m, s, h, Planner(m, nu0)._state.directions(None))


@pytest.mark.parametrize(("seed", "tight", "rho"), CASES, ids=CASE_IDS)
def test_loose_solver_keeps_every_iterate_feasible_and_g_monotone(seed, tight, rho):
    """With a loose solver (solver_tolerance 1e-4) and the default step extension and cost
    tolerance, every iterate is feasible for P^K and g never increases, as promised."""
    pos, nu0, pose0, ref, vmax = make_case(seed, tight)
    data = make_model(pos, vmax, rho=rho, max_iterations=30)
    m = data.with_settings(solver_tolerance=1e-4, cost_tolerance=1e-4)
    trace: list = []
    res = Planner(m, nu0).step(pose0, ref, trace=trace)
    assert trace, res.status
    for i, rec in enumerate(trace):
        assert check_pk(nu0, rec.nu_next, pos, vmax) == [], f"iteration {i}"
        assert rec.cost_next <= rec.cost_hat
    h = np.asarray(res.history)
    assert np.all(np.diff(h) <= 0.0) and h[-1] < h[0]
    assert h[-1] == pytest.approx(own_cost(nu0, res.nu[1:], pose0, ref), rel=1e-12)
