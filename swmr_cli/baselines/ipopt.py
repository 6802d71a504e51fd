"""P^K solved directly by IPOPT through CasADi, warm-started from the shifted previous plan."""

from __future__ import annotations

import time
from typing import Any

import casadi as ca
import numpy as np

from ..model.build import Model
from ..terms import Array
from .common import BaselineResult, BaselineState


class IPOPT(BaselineState):
    """The paper's interior-point baseline: the nonconvex P^K (14) with the tracking cost
    (18)-(19) and ||H_n nu^k||^2 <= max^2, built once as a CasADi NLP with parameters
    (nu^0, pose, reference, the wheels' current directions) and solved by IPOPT every period
    with its default tolerances (so the cones hold only to IPOPT's constraint tolerance).

    Args:
        model: The planner model (tracking cost, wheel_speed constraints only).
        nu0: Initial chassis velocity [m/s, m/s, rad/s].
        angles: Initial steering angles [rad].
    """

    method = "ipopt"

    def __init__(self, model: Model, nu0: Array | None = None, angles: Array | None = None):
        super().__init__(model, nu0, angles)
        pb = self.problem
        K, N = model.K, model.N
        x = ca.SX.sym("x", 3 * K)
        nu0_p = ca.SX.sym("nu0", 3)
        pose_p = ca.SX.sym("pose", 3)
        ref_p = ca.SX.sym("ref", 3 * K)
        dir_p = ca.SX.sym("dir", 2 * N)
        c, s = ca.cos(pose_p[2]), ca.sin(pose_p[2])
        tau = model.tau
        nus = [nu0_p] + [x[3 * k : 3 * k + 3] for k in range(K)]
        g = 0
        position = pose_p
        for k in range(1, K + 1):
            v = nus[k - 1]
            position = position + tau * ca.vertcat(c * v[0] - s * v[1], s * v[0] + c * v[1], v[2])
            e = position - ref_p[3 * (k - 1) : 3 * k]
            u = nus[k] - nus[k - 1]
            for j in range(3):
                g += pb.q[j] * e[j] ** 2 + pb.r[j] * u[j] ** 2
        H = model.H
        cons = []
        for k in range(1, K + 1):
            for n in range(N):
                b = ca.mtimes(ca.DM(H[n]), nus[k])
                a = dir_p[2 * n : 2 * n + 2] if k == 1 else ca.mtimes(ca.DM(H[n]), nus[k - 1])
                for i in range(2):
                    cons.append(ca.dot(ca.mtimes(ca.DM(pb.M[i]), a), b))
        lbg = [0.0] * len(cons)
        ubg = [float("inf")] * len(cons)
        if pb.vmax is not None:
            for k in range(1, K + 1):
                for n in range(N):
                    z = ca.mtimes(ca.DM(H[n]), nus[k])
                    cons.append(ca.dot(z, z))
                    lbg.append(-float("inf"))
                    ubg.append(pb.vmax**2)
        nlp: dict[str, Any] = {
            "x": x,
            "p": ca.vertcat(nu0_p, pose_p, ref_p, dir_p),
            "f": g,
            "g": ca.vertcat(*cons),
        }
        opts: dict[str, Any] = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes"}
        self._solver: Any = ca.nlpsol("pk", "ipopt", nlp, opts)
        self._lbg = np.array(lbg)
        self._ubg = np.array(ubg)

    def step(
        self, pose: Array, reference: Array, trace: list[object] | None = None
    ) -> BaselineResult:
        """Plan one period; the state advances to the plan's first command."""
        t0 = time.perf_counter()
        pose, reference = self.check_inputs(self.model, pose, reference)
        p = np.concatenate(
            [self.nu0, pose, reference[1:].reshape(-1), self.directions().reshape(-1)]
        )
        x0 = self.warm_start()
        s0 = time.perf_counter()
        sol = self._solver(x0=x0, p=p, lbg=self._lbg, ubg=self._ubg)
        solver_ms = 1e3 * (time.perf_counter() - s0)
        stats = self._solver.stats()
        x = np.array(sol["x"], dtype=float).reshape(-1)
        ok = bool(stats.get("success", False)) and bool(np.all(np.isfinite(x)))
        ret = stats.get("return_status", "unknown")
        status = f"converged:ipopt {ret}" if ok else f"solver_failed:ipopt {ret}"
        if not np.all(np.isfinite(x)):
            x = x0
        iters = int(stats.get("iter_count", 0))
        return self.commit(x, status, iters, float(sol["f"]), t0, solver_ms, (), iters)
