"""The proposed convex subproblem (17) written in CVXPY with parameters, solved by Clarabel."""

from __future__ import annotations

import time
from typing import Any

import cvxpy as cp
import numpy as np

from ..model.build import Model
from ..terms import Array
from .common import BaselineResult, BaselineState


class CVXPY(BaselineState):
    """Algorithm 1 as a Python user would write it by hand: Q^K(u_hat) of eq. (17) (cost g plus
    rho ||u - u_hat||^2, step 1's exact half-planes about the current wheel directions, steps
    2..K's contracted balls ||[a - w; b - M' w]|| <= ||w||, w = a_hat + M b_hat, and the
    wheel-speed cones) as one parametrised CVXPY problem, re-solved by Clarabel
    ``max_iterations`` times per period. Unlike ``proposed`` there is no exact check, backoff,
    stop rule or start-from-rest logic: the iterate is whatever Clarabel returns, and from rest
    the balls have radius 0 (the robot does not move).

    Args:
        model: The planner model (tracking cost, wheel_speed constraints only).
        nu0: Initial chassis velocity [m/s, m/s, rad/s].
        angles: Initial steering angles [rad].
    """

    method = "cvxpy"

    def __init__(self, model: Model, nu0: Array | None = None, angles: Array | None = None):
        super().__init__(model, nu0, angles)
        pb = self.problem
        K, N = model.K, model.N
        x = cp.Variable(3 * K)
        self._x = x
        # balls: for k = 2..K, wheel n, i: rows [H_n on nu^(k-1); H_n on nu^k]
        balls = [(k, n, i) for k in range(2, K + 1) for n in range(N) for i in range(2)]
        A = np.zeros((4 * len(balls), 3 * K))
        for j, (k, n, _i) in enumerate(balls):
            A[4 * j : 4 * j + 2, 3 * (k - 2) : 3 * (k - 1)] = model.H[n]
            A[4 * j + 2 : 4 * j + 4, 3 * (k - 1) : 3 * k] = model.H[n]
        self._balls = balls
        self._offset = cp.Parameter(4 * len(balls))
        self._radius = cp.Parameter(len(balls), nonneg=True)
        self._step1 = cp.Parameter((2 * N, 3))
        self._c = cp.Parameter(3 * K)
        self._rot = cp.Parameter((3, 3))
        self._d0 = cp.Parameter(3 * K)
        self._u_hat = cp.Parameter(3 * K)
        cons: list[Any] = [self._step1 @ x[0:3] >= 0]
        if balls:
            rows = cp.reshape(A @ x - self._offset, (len(balls), 4), order="C")
            cons.append(cp.SOC(self._radius, rows, axis=1))
        if pb.vmax is not None:
            S = np.zeros((2 * N * K, 3 * K))
            for k in range(K):
                for n in range(N):
                    S[2 * (k * N + n) : 2 * (k * N + n) + 2, 3 * k : 3 * k + 3] = model.H[n]
            z = cp.reshape(S @ x, (K * N, 2), order="C")
            cons.append(cp.SOC(np.full(K * N, pb.vmax), z, axis=1))
        sums = cp.reshape(np.kron(pb.L, np.eye(3)) @ x, (K, 3), order="C")
        e = cp.reshape(self._c, (K, 3), order="C") + sums @ self._rot.T
        u = pb.D @ x - self._d0
        q = np.asarray(pb.q[:3])
        g = cp.sum_squares(cp.multiply(e, np.sqrt(q)[None, :])) + cp.sum_squares(
            cp.multiply(np.sqrt(pb.r), u)
        )
        objective = g + model.rho * cp.sum_squares(u - self._u_hat)
        self._prob = cp.Problem(cp.Minimize(objective), cons)
        assert self._prob.is_dpp()

    def _set_balls(self, x_hat: Array) -> None:
        """w = a_hat + M b_hat, M' w and ||w|| of every ball, in the order of ``_balls``."""
        pb = self.problem
        z = pb.wheels(x_hat)  # (K, N, 2)
        w = z[:-1, :, None, :] + np.einsum("ipq,knq->knip", pb.M, z[1:])  # (K-1, N, 2, 2)
        mtw = np.einsum("iqp,kniq->knip", pb.M, w)
        self._offset.value = np.concatenate([w, mtw], axis=3).reshape(-1)
        self._radius.value = np.hypot(w[..., 0], w[..., 1]).reshape(-1)

    def _feasible(self, x: Array, d: Array) -> bool:
        pb = self.problem
        if np.any(pb.bilinear(x, d) < 0.0):
            return False
        return pb.vmax is None or bool(np.all(pb.speed_squares(x) <= pb.vmax**2))

    def step(
        self, pose: Array, reference: Array, trace: list[object] | None = None
    ) -> BaselineResult:
        """Plan one period; the state advances to the plan's first command."""
        t0 = time.perf_counter()
        m = self.model
        pose, reference = self.check_inputs(m, pose, reference)
        pb = self.problem
        d = self.directions()
        x_hat = self.warm_start()
        if self.previous is not None and not self._feasible(x_hat, d):
            x_hat = np.tile(self.nu0, m.K)  # nu^0 held: strictly inside every cone
            self.first = "hold"
        self._step1.value = np.concatenate([np.einsum("pq,nq,npj->nj", M, d, m.H) for M in pb.M])
        self._c.value = pb.offsets(self.nu0, pose, reference)
        self._rot.value = pb.rot(pose[2])
        d0 = np.zeros(3 * m.K)
        d0[:3] = self.nu0
        self._d0.value = d0
        P, q, c0 = pb.quadratic(self.nu0, pose, reference)  # g in numpy (CVXPY's .value is slow)
        solver_ms = 0.0
        history: list[float] = []
        status = "max_iterations:cvxpy"
        done = 0
        solver_iterations = 0
        for _ in range(m.max_iterations):
            self._set_balls(x_hat)
            self._u_hat.value = pb.D @ x_hat - d0
            s0 = time.perf_counter()
            try:
                self._prob.solve(solver=cp.CLARABEL)
            except cp.SolverError:
                status = "solver_failed:cvxpy solver error"
                break
            finally:
                solver_ms += 1e3 * (time.perf_counter() - s0)
            stats = self._prob.solver_stats
            solver_iterations += int(stats.num_iters or 0) if stats is not None else 0
            value = self._x.value
            if self._prob.status not in ("optimal", "optimal_inaccurate") or value is None:
                status = f"solver_failed:cvxpy {self._prob.status}"
                break
            x_new = np.array(value, dtype=float)
            done += 1
            history.append(float(0.5 * x_new @ P @ x_new + q @ x_new + c0))
            step = float(np.linalg.norm(pb.D @ (x_new - x_hat)))
            x_hat = x_new
            if step < m.tolerance:
                status = "converged:cvxpy"
                break
        cost = float(0.5 * x_hat @ P @ x_hat + q @ x_hat + c0)
        return self.commit(
            x_hat, status, done, cost, t0, solver_ms, tuple(history), solver_iterations
        )
