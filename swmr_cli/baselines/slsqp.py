"""P^K solved directly by scipy's SLSQP (an active-set SQP), warm-started from the last plan."""

from __future__ import annotations

import time

import numpy as np
from scipy.optimize import minimize

from ..model.build import Model
from ..terms import Array
from .common import BaselineResult, BaselineState

#: SLSQP's iteration cap per period.
MAX_ITERATIONS = 100


class SLSQP(BaselineState):
    """The paper's active-set baseline: P^K (14) with the tracking cost (18)-(19) and
    ||H_n nu^k||^2 <= max^2, exact gradients, scipy's default tolerance, from the shifted
    previous plan (nu^0 held at the first period).

    Args:
        model: The planner model (tracking cost, wheel_speed constraints only).
        nu0: Initial chassis velocity [m/s, m/s, rad/s].
        angles: Initial steering angles [rad].
    """

    method = "slsqp"

    def __init__(self, model: Model, nu0: Array | None = None, angles: Array | None = None):
        super().__init__(model, nu0, angles)

    def step(
        self, pose: Array, reference: Array, trace: list[object] | None = None
    ) -> BaselineResult:
        """Plan one period; the state advances to the plan's first command."""
        t0 = time.perf_counter()
        pose, reference = self.check_inputs(self.model, pose, reference)
        pb = self.problem
        P, q, c0 = pb.quadratic(self.nu0, pose, reference)
        d = self.directions()
        constraints = [
            {
                "type": "ineq",
                "fun": lambda x: pb.bilinear(x, d),
                "jac": lambda x: pb.bilinear_jacobian(x, d),
            }
        ]
        if pb.vmax is not None:
            vmax2 = pb.vmax**2
            constraints.append(
                {
                    "type": "ineq",
                    "fun": lambda x: vmax2 - pb.speed_squares(x),
                    "jac": lambda x: -pb.speed_jacobian(x),
                }
            )
        x0 = self.warm_start()
        s0 = time.perf_counter()
        res = minimize(
            lambda x: 0.5 * x @ P @ x + q @ x + c0,
            x0,
            jac=lambda x: P @ x + q,
            method="SLSQP",
            constraints=constraints,
            options={"maxiter": MAX_ITERATIONS},
        )
        solver_ms = 1e3 * (time.perf_counter() - s0)
        x = np.asarray(res.x, dtype=float)
        if res.success and np.all(np.isfinite(x)):
            status = "converged:slsqp"
        else:
            status = f"solver_failed:slsqp status {res.status}"
            if not np.all(np.isfinite(x)):
                x = x0
        cost = float(0.5 * x @ P @ x + q @ x + c0)
        return self.commit(x, status, int(res.nit), cost, t0, solver_ms, (), int(res.nit))
