"""The stateful planner step: first iterate (warm start, hold, start from rest), Algorithm 1."""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import clarabel
import numpy as np
import scipy.sparse as sp

from .compile import (
    StepData,
    Structure,
    build_step,
    build_structure,
    complete,
    cost_value,
    horizon_for,
    redirect,
)
from .errors import StateError
from .kinematics import STOP_SPEED, next_angles, signed_speeds, steer_rotations, wrap_half_pi
from .model import Model
from .solve import (
    CHECK_TIGHTEN,
    SOLVER_TOLERANCE,
    ConicSolver,
    Outcome,
    algorithm1,
    is_feasible,
)
from .terms import Array

#: At rest, drive off along the best motion the held angles allow when it gains at least this
#: fraction of the cost reduction the best unconstrained-angle motion gains; otherwise turn the
#: wheels in place toward that motion first.
DRIVE_FIT = 0.5


@dataclass(frozen=True)
class StepResult:
    """One control period's plan.

    Attributes:
        nu: Planned nu^0..nu^K, shape (K+1, 3); nu[1] is the command [m/s, m/s, rad/s].
        angles: Steering angles after executing nu[1], shape (N,) [rad]; read-only (the
            planner keeps the same array as its state).
        iterations: Subproblems solved.
        status: How the step ended (see :class:`swmr_cli.solve.Outcome`), or ``rest``
            (nothing to do), ``turn`` (wheels turning in place), ``start:<kind>`` prefixes.
        cost: g of the returned plan (0 when no optimisation ran).
        solve_ms: Wall time of the whole step [ms].
        solver_ms: Wall time inside Clarabel (update and solve calls) [ms].
        history: g of every accepted iterate.
        solver_iterations: Clarabel's interior-point iterations in this step.
    """

    nu: Array
    angles: Array
    iterations: int
    status: str
    cost: float
    solve_ms: float
    solver_ms: float
    history: tuple[float, ...]
    solver_iterations: int = 0


class Planner:
    """MPC planner with the actuator state a real robot has: velocity, wheel angles, last plan.

    Args:
        model: The planner model.
        nu0: Initial chassis velocity [m/s, m/s, rad/s].
        angles: Initial steering angles [rad]; default aligned with ``nu0`` (0 when at rest).
    """

    def __init__(self, model: Model, nu0: Array | None = None, angles: Array | None = None):
        self.model = model
        self.nu0 = np.zeros(3) if nu0 is None else np.asarray(nu0, dtype=float).copy()
        z0 = np.einsum("nij,j->ni", model.H, self.nu0)
        start = np.zeros(model.N) if angles is None else np.asarray(angles, dtype=float).copy()
        self.angles = next_angles(start, z0) if angles is None else start
        speeds = signed_speeds(z0, self.angles)
        self.signs = np.where(speeds < 0, -1.0, 1.0)
        self.previous: Array | None = None  # last plan nu^1..nu^K
        self._set_motion()
        self._structure: Structure | None = None
        self._solver: ConicSolver | None = None
        self.trace: list[object] | None = None

    # -- helpers --------------------------------------------------------------------------
    def _wheels(self, nu: Array) -> Array:
        """z_n = H_n nu for one velocity (3,) or a sequence (..., 3), shape (..., N, 2)."""
        z = np.asarray(nu) @ self.model.wheel_map
        return np.asarray(z.reshape(*z.shape[:-1], self.model.N, 2))

    def _directions(self, z1: Array | None) -> Array:
        """Step-1 headings: held angle, signed by roll direction (chosen by z1 when stopped;
        z1 may be None when every wheel moves)."""
        e = np.empty((self.model.N, 2))
        np.cos(self.angles, out=e[:, 0])
        np.sin(self.angles, out=e[:, 1])
        if self._all_moving or z1 is None:
            return np.asarray(self.signs[:, None] * e)
        along = (e * z1).sum(axis=1)
        signs = np.where(self._moving, self.signs, np.where(along < 0, -1.0, 1.0))
        return np.asarray(signs[:, None] * e)

    def _set_motion(self) -> None:
        z0 = self._wheels(self.nu0)
        self._moving = np.hypot(z0[:, 0], z0[:, 1]) > STOP_SPEED
        self._all_moving = bool(self._moving.all())

    def _turn_rates(self) -> Array:
        """omega-hat^0..omega-hat^(K-1) for the pose handles' headings: omega^0 is known, the
        rest come from the shifted previous plan (nu-hat^l = previous^(l+1))."""
        if self.previous is None:
            return np.full(self.model.K, self.nu0[2])
        return np.concatenate([self.nu0[2:], self.previous[1:, 2]])

    def desired_velocity(self, pose: Array, reference: Array) -> Array:
        """Mean chassis velocity that reaches the horizon's last reference pose."""
        span = self.model.K * self.model.tau
        d = (reference[-1] - pose) / span
        c, s = np.cos(pose[2]), np.sin(pose[2])
        return np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])

    # -- the step -------------------------------------------------------------------------
    def step(self, pose: Array, reference: Array, trace: list[object] | None = None) -> StepResult:
        """Plan one control period and commit its first command.

        Args:
            pose: Current world pose (x, y, psi) [m, m, rad].
            reference: Reference poses at t_0..t_K, shape (K+1, 3).
            trace: Optional list receiving Algorithm 1's iteration records.

        Returns:
            The plan; the planner's velocity and wheel angles advance to its first command.
        """
        t0 = time.perf_counter()
        m = self.model
        deadline = None if m.time_budget_ms is None else t0 + 1e-3 * m.time_budget_ms
        pose = np.asarray(pose, dtype=float)
        reference = np.asarray(reference, dtype=float)
        if pose.shape != (3,) or reference.shape != (m.K + 1, 3):
            raise StateError(
                f"pose must have shape (3,) and reference ({m.K + 1}, 3), got {pose.shape} "
                f"and {reference.shape}; pass x, y, psi and the horizon's K+1 reference poses"
            )
        if not (np.isfinite(pose).all() and np.isfinite(reference).all()):
            raise StateError("pose or reference is not finite; pass finite x, y, psi values")
        h = horizon_for(m, self.nu0, pose, reference, self._turn_rates())
        if self._structure is None:
            self._structure = build_structure(m, h)
            self._solver = ConicSolver(self._structure)
        assert self._solver is not None

        at_rest = not np.count_nonzero(self._moving)
        kind = "warm"
        init: Array | None = None
        directions: Array | None = None
        step = None
        if at_rest:
            # the desired velocity only picks the roll signs of the first small problem
            directions = self._directions(self._wheels(self.desired_velocity(pose, reference)))
            step = build_step(m, self._structure, h, directions)
            g_rest = cost_value(step, complete(m, step, np.zeros((m.K, 3))))
            # the constant motion the cost likes best among those every constraint term allows
            target = None if not g_rest > 0.0 else self._held_motion(step, None, g_rest, deadline)
            gain = 0.0 if target is None else g_rest - self._held_cost(step, target)
            if target is None or gain <= 1e-9 * g_rest:  # no allowed motion lowers the cost
                return self._finish(np.zeros((m.K, 3)), None, "rest", t0)
            z_t = self._wheels(target)
            directions = self._directions(z_t)
            step = redirect(m, self._structure, step, directions)
            # ... and the best one the held wheel angles allow: drive off if it gains at least
            # DRIVE_FIT of what the target gains, else turn the wheels toward the target first
            G = self._wedge(directions)
            if np.all(G @ target >= 0.0):
                drive: Array | None = target
            else:
                drive = self._held_motion(step, G, g_rest, deadline)
            fit = 0.0 if drive is None else (g_rest - self._held_cost(step, drive)) / gain
            if drive is None or fit < DRIVE_FIT:
                return self._turn_in_place(z_t, t0)
            init = self._scaled_hold(drive, step, directions)
            if init is None:
                return self._turn_in_place(z_t, t0)
            kind = "rest"
        else:
            built: tuple[Array, StepData] | None = None
            for name in ("warm", "hold"):
                if name == "warm":
                    if self.previous is None:
                        continue
                    cand = np.concatenate([self.previous[1:], self.previous[-1:]])
                else:
                    cand = np.repeat(self.nu0[None], m.K, axis=0)
                # headings depend on the candidate only through stopped wheels
                if built is None or not self._all_moving:
                    dirs = self._directions(None if self._all_moving else self._wheels(cand[0]))
                    built = (dirs, build_step(m, self._structure, h, dirs))
                dirs, st = built
                if is_feasible(m, st, dirs, cand):
                    kind, init, directions, step = name, cand, dirs, st
                    break
            if init is None:  # nu0 itself breaks a limit: brake along it (keeps every heading)
                assert built is not None  # the hold candidate always builds a step
                directions = self._directions(self._wheels(self.nu0))
                step = redirect(m, self._structure, built[1], directions)
                init = self._scaled_hold(self.nu0, step, directions)
                if init is None:
                    init = self._brake_profile(step, directions)
                kind = "brake"
                if init is None:
                    # slowing down along nu^0 is not enough (e.g. drifting into a keep-out
                    # under an acceleration limit): the nearest velocity, held, that steers
                    # the wheels by at most delta/2 and meets every term
                    init = self._nearest_hold(step, directions, deadline)
                    kind = "steer"
                if init is None:
                    # Nothing feasible (e.g. a keep-out the last prediction missed): command a
                    # stop, as an emergency stop would, and flag the row; `status` says so.
                    return self._finish(np.zeros((m.K, 3)), None, "infeasible", t0)
        assert step is not None and init is not None and directions is not None
        outcome = algorithm1(
            m,
            self._structure,
            step,
            self._solver,
            init,
            directions,
            deadline,
            trace,  # type: ignore[arg-type]
        )
        stop = np.zeros((m.K, 3))
        g_stop = cost_value(step, complete(m, step, stop)) if kind != "rest" else np.inf
        # a gain within the solver's own tolerance is noise: do not stop for it
        if g_stop < outcome.cost - SOLVER_TOLERANCE * max(1.0, g_stop) and is_feasible(
            m, step, directions, stop
        ):
            # Standing still beats the best motion the contraction reached: the iterates would
            # only creep toward a stop (a wheel reverses only through zero speed, and the
            # contracted cones never contain it). Stop now; stopped, the wheels may roll
            # either way next period, keeping their angles.
            stopped = replace(
                outcome, nu=stop, cost=g_stop, status="stop", history=[*outcome.history, g_stop]
            )
            return self._finish(stop, stopped, f"{kind}:stop", t0)
        return self._finish(outcome.nu, outcome, f"{kind}:{outcome.status}", t0)

    def _finish(
        self,
        plan: Array,
        outcome: Outcome | None,
        status: str,
        t0: float,
        angles: Array | None = None,
    ) -> StepResult:
        nu = np.concatenate([self.nu0[None], plan])
        z1 = self._wheels(plan[0])
        moving = np.hypot(z1[:, 0], z1[:, 1]) > STOP_SPEED
        all_moving = np.count_nonzero(moving) == self.model.N
        if angles is None:
            # as kinematics.next_angles: the heading modulo pi nearest the held angle
            heading = np.arctan2(z1[:, 1], z1[:, 0])
            new_angles = self.angles + wrap_half_pi(heading - self.angles)
            # angle and heading differ by a multiple of pi: an odd one rolls the wheel backward
            roll = np.copysign(1.0, np.cos(new_angles - heading))
            if not all_moving:  # a stopped wheel keeps its angle
                new_angles = np.where(moving, new_angles, self.angles)
        else:
            new_angles = angles
            roll = np.where(signed_speeds(z1, new_angles) < 0.0, -1.0, 1.0)
        self.signs = roll if all_moving else np.where(moving, roll, self.signs)
        # the state arrays are replaced, never written in place, so the result may share them
        new_angles.flags.writeable = False
        self.angles = new_angles
        self.nu0 = plan[0]
        self.previous = plan
        self._moving = moving
        self._all_moving = all_moving
        return StepResult(
            nu=nu,
            angles=new_angles,
            iterations=0 if outcome is None else outcome.iterations,
            status=status,
            cost=0.0 if outcome is None else outcome.cost,
            solve_ms=1e3 * (time.perf_counter() - t0),
            solver_ms=0.0 if outcome is None else outcome.solver_ms,
            history=() if outcome is None else tuple(outcome.history),
            solver_iterations=0 if outcome is None else outcome.solver_iterations,
        )

    def _turn_in_place(self, z_target: Array, t0: float) -> StepResult:
        """Rotate each stopped wheel toward its target heading at up to omega_max."""
        m = self.model
        limit = m.delta * (1.0 - CHECK_TIGHTEN)
        moving = np.hypot(z_target[:, 0], z_target[:, 1]) > STOP_SPEED
        target = np.arctan2(z_target[:, 1], z_target[:, 0])
        turn = np.clip(wrap_half_pi(target - self.angles), -limit, limit)
        angles = self.angles + np.where(moving, turn, 0.0)
        return self._finish(np.zeros((m.K, 3)), None, "turn", t0, angles)

    def _hold_basis(self) -> Array:
        """Plans holding e_x, e_y, e_omega over the horizon, shape (3, K, 3)."""
        return np.repeat(np.eye(3)[:, None, :], self.model.K, axis=1)

    def _plan_map(self, step: StepData, basis: Array) -> tuple[Array, Array]:
        """x0, T with ``complete(sum_j theta_j basis_j) = x0 + T theta`` (complete is affine).

        Args:
            basis: Velocity plans nu^1..nu^K, shape (J, K, 3).

        Returns:
            x0, shape (6K,), and T, shape (6K, J).
        """
        J = basis.shape[0]
        x0 = complete(self.model, step, np.zeros(basis.shape[1:]))
        # the errors' linear part: e^k gains tau Rot(psi_0)' nu^(k-1) for every k > 1 (eq. 19)
        before = np.concatenate([np.zeros((J, 1, 3)), basis[:, :-1]], axis=1)
        e = np.cumsum(before @ step.move, axis=1)
        T = np.concatenate([basis.reshape(J, -1), e.reshape(J, -1)], axis=1).T
        return x0, T

    def _held_cost(self, step: StepData, nu: Array) -> float:
        """g of holding ``nu`` over the whole horizon."""
        m = self.model
        return cost_value(step, complete(m, step, np.tile(nu, (m.K, 1))))

    def _wedge(self, directions: Array) -> Array:
        """Rows G with G nu >= 0 iff every wheel's velocity lies within delta/2 of its heading."""
        m = self.model
        R1, R2 = steer_rotations(0.5 * m.delta)
        return np.concatenate(
            [
                np.einsum("ni,nij->nj", directions @ R1.T, m.H),
                np.einsum("ni,nij->nj", directions @ R2.T, m.H),
            ]
        )

    def _held_motion(
        self, step: StepData, wedge: Array | None, scale: float, deadline: float | None
    ) -> Array | None:
        """The velocity whose hold over the whole horizon has the least cost g among those
        that meet every constraint term (strictly, by a small margin) and, when ``wedge`` rows
        are given, satisfy ``wedge @ nu >= 0``. None when not solved.

        Args:
            scale: A typical value of g (the cost of standing still), which the objective is
                divided by so that the solver's tolerances are relative to it.
            deadline: ``time.perf_counter()`` value the solve should end by, or None.
        """
        x0, T = self._plan_map(step, self._hold_basis())
        # g(x0 + T nu) = sum w (F nu + f)^2 with F = M T, f = M x0 + c
        F = np.asarray(step.cost_map @ T)
        f = step.cost_map @ x0 + step.cost_c
        WF = step.cost_w[:, None] * F
        # scaled to O(1); the tiny ridge picks the slowest of equally good motions (a cost
        # blind to one velocity component would otherwise leave it to solver noise)
        P = 2.0 * (F.T @ WF) / scale + 1e-6 * np.eye(3)
        q = 2.0 * (WF.T @ f) / scale
        extra = [] if wedge is None else [(-wedge, np.zeros(wedge.shape[0]))]
        sol = self._small_program(step, x0, T, P, q, extra, deadline)
        return None if sol is None else np.asarray(sol)

    def _nearest_hold(
        self, step: StepData, directions: Array, deadline: float | None
    ) -> Array | None:
        """The plan holding the velocity nearest nu^0 that keeps every wheel within delta/2 of
        its heading and meets every constraint term, if it passes the exact check."""
        m = self.model
        x0, T = self._plan_map(step, self._hold_basis())
        wedge = self._wedge(directions)
        extra = [(-wedge, np.zeros(wedge.shape[0]))]
        sol = self._small_program(step, x0, T, np.eye(3), -self.nu0, extra, deadline)
        if sol is None:
            return None
        cand = np.tile(sol, (m.K, 1))
        return cand if is_feasible(m, step, directions, cand) else None

    def _brake_profile(self, step: StepData, directions: Array) -> Array | None:
        """Phase 1 along nu^0: the profile nu^k = alpha_k nu^0, 0 <= alpha <= 1, closest to
        alpha = 1 that meets every constraint term (a small convex problem).

        Every such profile keeps each wheel's direction, so the steering cones hold; only the
        convex terms (speed, acceleration, keep-outs, ...) decide, and they are convex in alpha.
        """
        m = self.model
        K = m.K
        x0, T = self._plan_map(step, np.eye(K)[:, :, None] * self.nu0)  # theta = alpha
        bounds = [(-np.eye(K), np.zeros(K)), (np.eye(K), np.ones(K))]  # 0 <= alpha <= 1
        sol = self._small_program(step, x0, T, np.eye(K), -np.ones(K), bounds, None)
        if sol is None:
            return None
        cand = np.clip(sol, 0.0, 1.0)[:, None] * self.nu0
        return cand if is_feasible(m, step, directions, cand) else None

    def _small_program(
        self,
        step: StepData,
        x0: Array,
        T: Array,
        P: Array,
        q: Array,
        extra: list[tuple[Array, Array]],
        deadline: float | None,
    ) -> Array | None:
        """min 1/2 theta' P theta + q' theta over plans x = x0 + T theta that meet every
        constraint term strictly (inequalities and cone radii tightened by a small margin, so
        the exact check passes), and the extra rows ``G theta <= h`` given as (G, h).

        An answer cut short by the deadline is returned too: callers check what they use.
        """
        s = self._structure
        assert s is not None
        A = s.A.copy()
        A.data = step.A_data
        A = sp.csr_matrix(A)
        margin = 1e-7  # strictly inside, so the exact check (1e-9 relative) passes
        (z0, z1), (n0, n1), (c0, c1) = s.plugin_rows
        parts_A, parts_b, cones = [], [], []
        if z1 > z0:
            parts_A.append(A[z0:z1] @ T)
            parts_b.append(step.b[z0:z1] - A[z0:z1] @ x0)
            cones.append(clarabel.ZeroConeT(z1 - z0))
        # only rows that theta moves get the margin: a row fixed by the state (e.g. one on
        # xi^1, already decided by nu^0) holds or not whatever theta is
        AT_nn = A[n0:n1] @ T
        moved = np.abs(AT_nn).sum(axis=1) > 0.0
        rows_nn = [AT_nn, *(G for G, _ in extra)]
        b_nn = [step.b[n0:n1] - A[n0:n1] @ x0 - margin * moved, *(h for _, h in extra)]
        parts_A.append(np.vstack(rows_nn))
        parts_b.append(np.concatenate(b_nn))
        cones.append(clarabel.NonnegativeConeT(parts_b[-1].size))
        if c1 > c0:
            b_soc = step.b[c0:c1] - A[c0:c1] @ x0
            AT_soc = A[c0:c1] @ T
            row = 0
            for dim in s.plugin_soc_dims:  # tighten the radius of every cone theta moves
                if np.any(AT_soc[row : row + dim]):
                    b_soc[row] -= margin
                row += dim
            parts_A.append(AT_soc)
            parts_b.append(b_soc)
            cones.extend(clarabel.SecondOrderConeT(d) for d in s.plugin_soc_dims)
        settings = clarabel.DefaultSettings()
        settings.verbose = False
        if deadline is not None:
            settings.time_limit = max(deadline - time.perf_counter(), 1e-4)
        solver = clarabel.DefaultSolver(
            sp.csc_matrix(P),
            q,
            sp.csc_matrix(np.vstack(parts_A)),
            np.concatenate(parts_b),
            cones,
            settings,
        )
        sol = solver.solve()
        x = np.asarray(sol.x, dtype=float)
        status = str(sol.status)
        if ("Solved" not in status and status != "MaxTime") or not np.all(np.isfinite(x)):
            return None
        return x

    def _scaled_hold(self, nu: Array, step: object, directions: Array) -> Array | None:
        """A first iterate along ``nu``: held, scaled down or ramped until every limit holds.

        Every candidate is a positive multiple of ``nu`` at every step, so each wheel keeps its
        direction and the steering cones between steps hold strictly. Ramps (from the current
        velocity toward ``nu``) serve acceleration-like limits.
        """
        m = self.model
        k = np.arange(1, m.K + 1)[:, None].astype(float)
        current = self.nu0
        scales: tuple[float, ...] = (1.0, 0.9, 0.75, 0.5, 0.25, 0.1, 0.03, 0.01, 0.001)
        if np.any(current != 0.0):
            scales += (0.0,)  # brake to a stop (a gradual one, with the slower ramps)
        for scale in scales:
            target = scale * nu
            # from a jump to the target, to ramps covering 1/200 of the way per period
            for slope in (1.0, 0.5, 0.25, 0.1, 0.05, 0.02, 0.01, 0.005):
                cand = current + np.minimum(1.0, slope * k) * (target - current)
                if is_feasible(m, step, directions, cand):  # type: ignore[arg-type]
                    return np.asarray(cand)
        return None
