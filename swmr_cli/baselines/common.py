"""What every baseline shares: P^K's numbers (eq. 13, 18-19, 20b), the step result, the state."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from ..constraints.wheel_speed import WheelSpeed
from ..costs.tracking import Tracking
from ..errors import ConfigError
from ..kinematics import STOP_SPEED, next_angles, steer_rotations
from ..model.build import Model
from ..terms import Array

#: Constraint terms (entry-point names) the baselines honour; any other term is refused.
SUPPORTED_CONSTRAINTS: tuple[str, ...] = ("wheel_speed",)
#: Cost terms the baselines honour.
SUPPORTED_COSTS: tuple[str, ...] = ("tracking",)


@dataclass(frozen=True)
class BaselineResult:
    """One control period of a baseline, with the fields of :class:`swmr_cli.planner.StepResult`
    that :func:`swmr_cli.closed_loop.simulate` reads.

    Attributes:
        nu: Planned nu^0..nu^K, shape (K+1, 3); nu[1] is the command [m/s, m/s, rad/s].
        angles: Steering angles after executing nu[1], shape (N,) [rad].
        iterations: SQP / NLP / subproblem iterations of this step.
        status: ``<first iterate>:<outcome>:<detail>`` as the planner's statuses: ``warm``
            (the shifted previous plan) or ``hold`` (nu^0 held), then ``converged``,
            ``max_iterations`` or ``solver_failed`` (no usable answer: the command is the
            warm start), then the method and the solver's own status.
        cost: g of eq. (18) for the returned plan.
        solve_ms: Wall time of the whole step [ms].
        solver_ms: Wall time inside the solver call(s) [ms].
        history: g after every iteration.
        solver_iterations: The solver's own iteration count (summed over calls).
    """

    nu: Array
    angles: Array
    iterations: int
    status: str
    cost: float
    solve_ms: float
    solver_ms: float = 0.0
    history: tuple[float, ...] = ()
    solver_iterations: int = 0


def supported(model: Model, method: str) -> None:
    """Refuse a layout whose cost or constraint terms ``method`` cannot honour.

    Raises:
        ConfigError: naming the first unsupported term's field.
    """
    for i, cost in enumerate(model.costs):
        if not isinstance(cost, Tracking) or len(model.costs) != 1:
            field = model.cost_refs[i][0] if i < len(model.cost_refs) else "cost"
            raise ConfigError(
                f"method {method} supports only one tracking cost (eq. 18); "
                "use method proposed for other costs",
                field=field,
            )
    for i, term in enumerate(model.constraints):
        if not isinstance(term, WheelSpeed):
            field, origin = (
                model.constraint_refs[i]
                if i < len(model.constraint_refs)
                else (f"constraints[{i}]", type(term).__name__)
            )
            raise ConfigError(
                f"method {method} honours only {', '.join(SUPPORTED_CONSTRAINTS)} constraints, "
                f"not {origin}; remove that term or use method proposed",
                field=field,
            )


class Problem:
    """P^K of eq. (14) with the tracking cost (18)-(19) on the decision x = (nu^1, ..., nu^K).

    Args:
        model: The planner model (tracking cost, wheel_speed constraints only).
        method: Method name for error messages.
    """

    def __init__(self, model: Model, method: str):
        supported(model, method)
        self.model = model
        K, N = model.K, model.N
        self.K, self.N = K, N
        cost = model.costs[0]
        assert isinstance(cost, Tracking)
        self.q = np.tile(np.asarray(cost.options.q, dtype=float), K)
        self.r = np.tile(np.asarray(cost.options.r, dtype=float), K)
        limits = [t.options.max for t in model.constraints if isinstance(t, WheelSpeed)]
        self.vmax: float | None = min(limits) if limits else None
        R1, R2 = steer_rotations(model.delta)
        self.M = np.stack([R1, R2])  # (2, 2, 2): (M_i a)' b >= 0, i = 1, 2 (eq. 12)
        self.H = model.H  # (N, 2, 3)
        self.W = model.wheel_map  # (3, 2N)
        # u = D x - d0 (d0 = nu^0 in the first block); e = c + S x with S = kron(L, tau Rot)
        self.D = np.eye(3 * K) - np.eye(3 * K, k=-3)
        self.L = np.tril(np.ones((K, K)), k=-1)

    # -- cost -----------------------------------------------------------------------------
    def rot(self, psi: float) -> Array:
        """tau * blockdiag(R(psi), 1) of eq. (19)."""
        c, s = math.cos(psi), math.sin(psi)
        rot: Array = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        return self.model.tau * rot

    def offsets(self, nu0: Array, pose: Array, reference: Array) -> Array:
        """c of e = c + S x: the errors with nu^1..nu^K = 0, shape (3K,)."""
        return np.asarray((pose + self.rot(pose[2]) @ nu0 - reference[1:]).reshape(-1))

    def quadratic(self, nu0: Array, pose: Array, reference: Array) -> tuple[Array, Array, float]:
        """g(x) = 1/2 x' P x + q' x + c0 for this period (eq. 18 with eq. 19)."""
        S = np.kron(self.L, self.rot(pose[2]))
        c = self.offsets(nu0, pose, reference)
        d0 = np.zeros(3 * self.K)
        d0[:3] = nu0
        QS = self.q[:, None] * S
        RD = self.r[:, None] * self.D
        P = 2.0 * (S.T @ QS + self.D.T @ RD)
        q = 2.0 * (QS.T @ c - RD.T @ d0)
        c0 = float(c @ (self.q * c) + d0 @ (self.r * d0))
        return 0.5 * (P + P.T), q, c0

    # -- constraints ----------------------------------------------------------------------
    def wheels(self, x: Array) -> Array:
        """z_n^k = H_n nu^k for k = 1..K, shape (K, N, 2)."""
        return np.asarray((x.reshape(self.K, 3) @ self.W).reshape(self.K, self.N, 2))

    def bilinear(self, x: Array, d: Array) -> Array:
        """(M_i a)' b for every step k = 1..K, wheel n and i (eq. 13), flat (K*N*2,).

        a is z_n^(k-1) (``d``, the current unit wheel directions, for k = 1), b is z_n^k.
        """
        z = self.wheels(x)
        a = np.concatenate([d[None], z[:-1]])  # (K, N, 2)
        Ma = np.einsum("ipq,knq->knip", self.M, a)
        return np.asarray(np.einsum("knip,knp->kni", Ma, z).reshape(-1))

    def bilinear_jacobian(self, x: Array, d: Array) -> Array:
        """d bilinear / dx, shape (K*N*2, 3K)."""
        K, N = self.K, self.N
        z = self.wheels(x)
        a = np.concatenate([d[None], z[:-1]])
        Ma = np.einsum("ipq,knq->knip", self.M, a)  # gradient in b
        Mb = np.einsum("ipq,knp->kniq", self.M, z)  # gradient in a: M' b
        J = np.zeros((K, N, 2, K, 3))
        gb = np.einsum("knip,npj->knij", Ma, self.H)
        ga = np.einsum("kniq,nqj->knij", Mb, self.H)
        for k in range(K):
            J[k, :, :, k] = gb[k]
            if k:
                J[k, :, :, k - 1] = ga[k]
        return J.reshape(K * N * 2, 3 * K)

    def speed_squares(self, x: Array) -> Array:
        """|z_n^k|^2, flat (K*N,)."""
        z = self.wheels(x)
        return np.asarray((z * z).sum(axis=2).reshape(-1))

    def speed_jacobian(self, x: Array) -> Array:
        """d |z_n^k|^2 / dx, shape (K*N, 3K)."""
        K, N = self.K, self.N
        z = self.wheels(x)
        g = 2.0 * np.einsum("knp,npj->knj", z, self.H)
        J = np.zeros((K, N, K, 3))
        for k in range(K):
            J[k, :, k] = g[k]
        return J.reshape(K * N, 3 * K)

    def speed_rows(self, z_hat: Array) -> tuple[Array, Array]:
        """||z|| <= vmax linearised at ``z_hat`` (K, N, 2): rows G x <= h (e-LMPC's form).

        A wheel planned at rest has no gradient; its row is left out.
        """
        assert self.vmax is not None
        K, N = self.K, self.N
        norm = np.hypot(z_hat[..., 0], z_hat[..., 1])
        unit = z_hat / np.maximum(norm, STOP_SPEED)[..., None]
        g = np.einsum("knp,npj->knj", unit, self.H)
        G = np.zeros((K, N, K, 3))
        for k in range(K):
            G[k, :, k] = g[k]
        keep = (norm > STOP_SPEED).reshape(-1)
        return G.reshape(K * N, 3 * K)[keep], np.full(int(keep.sum()), self.vmax)


class BaselineState:
    """The actuator state a baseline carries between periods, as :class:`Planner` does.

    Args:
        model: The planner model.
        nu0: Initial chassis velocity [m/s, m/s, rad/s].
        angles: Initial steering angles [rad]; default aligned with ``nu0``.
    """

    method = "baseline"

    def __init__(self, model: Model, nu0: Array | None = None, angles: Array | None = None):
        self.model = model
        self.problem = Problem(model, self.method)
        self.nu0 = np.zeros(3) if nu0 is None else np.asarray(nu0, dtype=float).copy()
        z0 = self.nu0 @ model.wheel_map
        z0 = z0.reshape(model.N, 2)
        start = np.zeros(model.N) if angles is None else np.asarray(angles, dtype=float).copy()
        self.angles = next_angles(start, z0) if angles is None else start
        self.previous: Array | None = None
        self.first = "hold"

    def warm_start(self) -> Array:
        """The shifted previous plan (``first`` = ``warm``), or nu^0 held (``hold``) in the
        first period, flat (3K,)."""
        if self.previous is None:
            self.first = "hold"
            return np.tile(self.nu0, self.model.K)
        self.first = "warm"
        return np.concatenate([self.previous[1:], self.previous[-1:]]).reshape(-1)

    def directions(self) -> Array:
        """Unit direction of each wheel now: along its velocity, else its held angle, (N, 2)."""
        z0 = (self.nu0 @ self.model.wheel_map).reshape(self.model.N, 2)
        norm = np.hypot(z0[:, 0], z0[:, 1])
        held = np.column_stack([np.cos(self.angles), np.sin(self.angles)])
        moving = norm > STOP_SPEED
        return np.where(moving[:, None], z0 / np.maximum(norm, STOP_SPEED)[:, None], held)

    def commit(
        self,
        x: Array,
        status: str,
        iterations: int,
        cost: float,
        t0: float,
        solver_ms: float,
        history: tuple[float, ...] = (),
        solver_iterations: int = 0,
    ) -> BaselineResult:
        """Advance the state to the plan's first command and return the step's result.

        Args:
            status: ``<outcome>:<detail>``; :attr:`first` is put in front.
        """
        plan = np.array(x, dtype=float).reshape(self.model.K, 3)  # a copy: solvers reuse buffers
        nu = np.concatenate([self.nu0[None], plan])
        z1 = (plan[0] @ self.model.wheel_map).reshape(self.model.N, 2)
        self.angles = next_angles(self.angles, z1)
        self.nu0 = plan[0].copy()
        self.previous = plan
        return BaselineResult(
            nu=nu,
            angles=self.angles.copy(),
            iterations=iterations,
            status=f"{self.first}:{status}",
            cost=cost,
            solve_ms=1e3 * (time.perf_counter() - t0),
            solver_ms=solver_ms,
            history=history,
            solver_iterations=solver_iterations,
        )

    @staticmethod
    def check_inputs(model: Model, pose: Array, reference: Array) -> tuple[Array, Array]:
        """pose (3,) and reference (K+1, 3) as float arrays, checked as the planner does."""
        from ..planner.states import check_window

        return check_window(pose, reference, model.K)
