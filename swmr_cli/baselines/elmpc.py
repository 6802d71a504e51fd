"""e-LMPC: warm-started SQP on P^K, its steering cones and wheel speeds linearised; PIQP QPs."""

from __future__ import annotations

import time

import numpy as np
from qpsolvers import solve_qp

from ..model.build import Model
from ..terms import Array
from .common import BaselineResult, BaselineState


class ELMPC(BaselineState):
    """e-LMPC (the paper's baseline 3): ``sqp_steps`` SQP steps per period from the shifted
    previous plan (nu^0 held at the first period).

    Each SQP step keeps the exact quadratic cost (18)-(19) and replaces every bilinear steering
    constraint (13) and every wheel-speed bound ||H_n nu^k|| <= max by its first-order
    expansion at the current iterate, then takes the full QP step (no line search, no merit
    function: the paper's "at most one iteration"). The QP is solved by PIQP through qpsolvers.
    Neither set is kept exactly: the plans may break the steering cones and the speed limit.

    Args:
        model: The planner model (tracking cost, wheel_speed constraints only).
        nu0: Initial chassis velocity [m/s, m/s, rad/s].
        angles: Initial steering angles [rad].
        sqp_steps: SQP steps per period (1: e-LMPC, 2: the paper's Fig. 7).
    """

    method = "elmpc"

    def __init__(
        self,
        model: Model,
        nu0: Array | None = None,
        angles: Array | None = None,
        sqp_steps: int = 1,
    ):
        self.method = "elmpc" if sqp_steps == 1 else f"elmpc{sqp_steps}"
        super().__init__(model, nu0, angles)
        self.sqp_steps = sqp_steps

    def step(
        self, pose: Array, reference: Array, trace: list[object] | None = None
    ) -> BaselineResult:
        """Plan one period; the state advances to the plan's first command."""
        t0 = time.perf_counter()
        pose, reference = self.check_inputs(self.model, pose, reference)
        pb = self.problem
        P, q, c0 = pb.quadratic(self.nu0, pose, reference)
        d = self.directions()
        x = self.warm_start()
        solver_ms = 0.0
        history: list[float] = []
        status = f"max_iterations:{self.method}"
        done = 0
        for _ in range(self.sqp_steps):
            # c(x) >= 0 linearised: c(x_hat) + J (x - x_hat) >= 0  ->  -J x <= c - J x_hat
            J = pb.bilinear_jacobian(x, d)
            c = pb.bilinear(x, d)
            G_parts = [-J]
            h_parts = [c - J @ x]
            if pb.vmax is not None:
                Gs, hs = pb.speed_rows(pb.wheels(x))
                G_parts.append(Gs)
                h_parts.append(hs)
            s0 = time.perf_counter()
            sol = solve_qp(P, q, np.vstack(G_parts), np.concatenate(h_parts), solver="piqp")
            solver_ms += 1e3 * (time.perf_counter() - s0)
            if sol is None or not np.all(np.isfinite(sol)):
                status = f"solver_failed:{self.method} piqp"
                break
            x = np.array(sol, dtype=float)  # PIQP's answer is a view of its own buffer
            done += 1
            history.append(float(0.5 * x @ P @ x + q @ x + c0))
        cost = float(0.5 * x @ P @ x + q @ x + c0)
        return self.commit(x, status, done, cost, t0, solver_ms, tuple(history))


def elmpc2(model: Model, nu0: Array | None = None, angles: Array | None = None) -> ELMPC:
    """e-LMPC with two SQP steps per period."""
    return ELMPC(model, nu0, angles, sqp_steps=2)
