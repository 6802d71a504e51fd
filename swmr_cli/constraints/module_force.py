"""``module_force``: the chassis' motion needs module forces within the traction and motor limits.

Each module i pushes the chassis with a force F_i [N] (chassis frame). A step k is admissible
when forces exist with

    sum_i F_i = m a^k,   sum_i r_i x F_i = I alpha^k,   ||F_i|| <= F_max for every i,

where, over the period from nu^(k-1) to nu^k (the discretisation the planner and ``swmr check``
share): a^k = (v^k - v^(k-1)) / tau + omega-bar J v-bar is the chassis' inertial acceleration in
its own (rotating) frame, v-bar and omega-bar the means of the two velocities, J v = (-v_y, v_x),
and alpha^k = (omega^k - omega^(k-1)) / tau. F_max is ``max_force`` or ``motor_torque * gearing /
wheel_radius``, capped by friction ``cof * mass * g / N`` (g = 9.8 m/s^2, Choreo's).

The exact test is the smallest max module force over all splits of the wrench (a second-order
cone program per step, :mod:`swmr_cli.planner.forces`): :meth:`ModuleForce.satisfied` is what
every command the planner executes passes. The solver's convex set in Algorithm 1
(:meth:`ModuleForce.about`) is an inner set about the iterate, the period's cones
(:meth:`ModuleForce.cones`) a linearisation about the held state; see docs/theory.md ("Module
forces").
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Annotated

import numpy as np
from pydantic import Field, ValidationInfo, field_validator

from ..expressions import Cone, Horizon
from ..planner.forces import ForceModel, force_model
from ..terms import Array, ConstraintTerm, Evaluation, TermOptions, Trajectory, Unit
from .force_set import ForceSet

#: Standard gravity as Choreo's generator takes it [m/s^2] (the friction cap cof m g / N).
G = 9.8

#: Relative tightening of F_max in the inner set (above the check's 1e-9), so that an
#: interior-point answer on its boundary still passes the exact check.
SET_TIGHTEN = 1e-6

#: The anchor's certified split polishes (a few Newton iterations toward the optimal split) the
#: wrenches above this fraction of the limit: their slack is what the inner set has to move in.
ANCHOR_POLISH = 0.9


class ModuleForceOptions(TermOptions):
    """Options of ``module_force``.

    Attributes:
        mass: The robot's mass [kg].
        moi: Its yaw moment of inertia about the chassis origin [kg m^2].
        max_force: Largest force of one module on the ground [N]; or give ``motor_torque``.
        motor_torque: Drive motor torque available per module [N m]: the module's force is
            at most motor_torque * gearing / wheel_radius ([robot] wheel_radius).
        gearing: Drive reduction, motor turns per wheel turn [-] (with ``motor_torque``).
        cof: Wheel-ground friction coefficient [-]: caps every module at cof * mass * g / N.
        brake_time: The planner keeps every plan's last velocity brakable to rest along
            itself in this time within the limit (the braking profile checked ahead, its
            fallback where holding a turn needs more force than there is) [s].
    """

    mass: Annotated[float, Unit("kg")]
    moi: Annotated[float, Unit("kg m^2")]
    max_force: Annotated[float | None, Unit("N")] = None
    motor_torque: Annotated[float | None, Unit("N m"), Field(validate_default=True)] = None
    gearing: Annotated[float | None, Unit("-"), Field(validate_default=True)] = None
    cof: Annotated[float | None, Unit("-")] = None
    brake_time: Annotated[float, Unit("s"), Field(gt=0.0, le=60.0)] = 1.0

    @field_validator("mass")
    @classmethod
    def _mass(cls, v: float) -> float:
        if not (0.0 < v <= 1e6):
            raise ValueError(f"mass = {v!r}: give the robot's mass in kg, > 0")
        return v

    @field_validator("moi")
    @classmethod
    def _moi(cls, v: float) -> float:
        if not (0.0 < v <= 1e6):
            raise ValueError(
                f"moi = {v!r}: a robot with no yaw inertia would spin up with no torque; give "
                "its moment of inertia in kg m^2, > 0 (a box: mass (length^2 + width^2) / 12)"
            )
        return v

    @field_validator("max_force", "cof")
    @classmethod
    def _positive(cls, v: float | None, info: ValidationInfo) -> float | None:
        if v is not None and not (0.0 < v <= 1e7):
            what = "a friction coefficient" if info.field_name == "cof" else "a force in N"
            raise ValueError(f"{info.field_name} = {v!r} allows no motion at all: give {what}, > 0")
        return v

    @field_validator("motor_torque")
    @classmethod
    def _motor(cls, v: float | None, info: ValidationInfo) -> float | None:
        given = info.data.get("max_force") is not None
        if v is None and not given and "max_force" in info.data:
            raise ValueError("give max_force [N] or motor_torque [N m] (with gearing)")
        if v is not None and given:
            raise ValueError("give max_force or motor_torque, not both; remove one")
        if v is not None and not (0.0 < v <= 1e5):
            raise ValueError(f"motor_torque = {v!r} allows no motion at all: give N m, > 0")
        return v

    @field_validator("gearing")
    @classmethod
    def _gearing(cls, v: float | None, info: ValidationInfo) -> float | None:
        torque = info.data.get("motor_torque")
        if v is not None and torque is None:
            raise ValueError("gearing goes with motor_torque; remove it or give motor_torque")
        if v is None and torque is not None:
            raise ValueError("motor_torque needs gearing (motor turns per wheel turn); add it")
        if v is not None and not (0.0 < v <= 1e4):
            raise ValueError(f"gearing = {v!r}: give the reduction, > 0")
        return v


class ModuleForce(ConstraintTerm):
    """Module forces within F_max that make the chassis' wrench (mass, inertia, omega x v)."""

    Options = ModuleForceOptions
    time_varying = True
    options: ModuleForceOptions

    def __init__(self, options: TermOptions, positions: Array, wheel_names: Sequence[str]):
        super().__init__(options, positions, wheel_names)
        self.forces: ForceModel = force_model(np.array(positions, dtype=float))
        self.wheel_radius: float | None = None
        self._hint: Array | None = None  # the last split found, a warm start for the next
        self._anchor: Array | None = None  # the split of the last inner set's iterate
        self._cache: dict[int, ForceSet] = {}

    # -- the limit ----------------------------------------------------------------------------
    def uses_robot(self, wheel_radius: float | None) -> str | None:
        """Take the layout's ``[robot] wheel_radius`` [m]; the problem (a field and a fix) when
        ``motor_torque`` needs it and there is none, else None (called by the model build)."""
        self.wheel_radius = wheel_radius
        if self.options.motor_torque is not None and wheel_radius is None:
            return "motor_torque: needs [robot] wheel_radius [m]; add it or give max_force"
        return None

    @property
    def max_force(self) -> float:
        """F_max [N]: the motor's force (or ``max_force``), capped by friction."""
        o = self.options
        if o.max_force is not None:
            cap = o.max_force
        elif o.motor_torque is not None and o.gearing is not None and self.wheel_radius:
            cap = o.motor_torque * o.gearing / self.wheel_radius
        else:
            cap = math.inf
        if o.cof is not None:
            cap = min(cap, o.cof * o.mass * G / len(self.positions))
        return float(cap)

    def relaxed(self, factor: float) -> ModuleForce:
        """The same term with F_max ``factor`` times as large (as ``max_force``)."""
        options = self.options.model_copy(
            update={
                "max_force": self.max_force * factor,
                "motor_torque": None,
                "gearing": None,
                "cof": None,
            }
        )
        term = ModuleForce(options, self.positions, self.wheel_names)
        term.wheel_radius = self.wheel_radius
        return term

    # -- the exact test -----------------------------------------------------------------------
    def wrenches(self, traj: Trajectory) -> Array:
        """The wrench (m a_x, m a_y, I alpha) of every row, shape (T, 3) [N, N, N m]."""
        nu, u, tau = traj.nu, traj.u, traj.tau
        bar = nu - 0.5 * u  # the mean of nu^(k-1) and nu^k
        m, inertia = self.options.mass, self.options.moi
        ax = u[:, 0] / tau - bar[:, 2] * bar[:, 1]
        ay = u[:, 1] / tau + bar[:, 2] * bar[:, 0]
        return np.column_stack([m * ax, m * ay, inertia * u[:, 2] / tau])

    def split(self, traj: Trajectory, threshold: float | None = None) -> tuple[Array, Array]:
        """Module forces (T, N, 2) [N] of a split of every row's wrench and its max (T,) [N]:
        the cheap certified split, then the optimal split for the rows still over
        ``threshold`` (all rows above it when None: then the max is the smallest achievable).
        A function of ``traj`` alone (no warm start), so that plan files do not depend on
        what was checked before."""
        w = self.wrenches(traj)
        cheap = self.forces.certified_split(w, None, threshold)
        F, top = cheap.forces.copy(), cheap.max_force.copy()
        over = np.arange(len(w)) if threshold is None else np.flatnonzero(top > threshold)
        if over.size and np.all(np.isfinite(w[over])):
            best = self.forces.optimal_split(w[over], F[over])
            better = best.max_force < top[over]
            F[over[better]] = best.forces[better]
            top[over[better]] = best.max_force[better]
        return F, top

    def brake_steps(self, tau: float) -> int:
        """J: the steps of the braking profile checked ahead, ceil(brake_time / tau)."""
        return max(1, math.ceil(self.options.brake_time / tau - 1e-9))

    def terminal_wrenches(self, nu: Array, tau: float) -> Array:
        """The two wrenches whose feasibility makes the ramp nu (1 - j/J), j = 1..J, to rest
        feasible (docs/theory.md): A, the ramp's deceleration, and A + C, C the
        centripetal wrench at nu; shape (2, 3) [N, N, N m]."""
        m, inertia = self.options.mass, self.options.moi
        J = self.brake_steps(tau)
        A = np.array([-m * nu[0], -m * nu[1], -inertia * nu[2]]) / (J * tau)
        C = np.array([-m * nu[2] * nu[1], m * nu[2] * nu[0], 0.0])
        return np.stack([A, A + C])

    def satisfied(self, traj: Trajectory, margin: float) -> bool:
        """A split with max ||F_i|| <= F_max (1 - margin) exists at every row, and at the two
        wrenches of the braking profile from the last row (exact): the cheap certified split
        decides where it is under the limit, or over it by more than its certified gap; the
        optimal split decides the rows left."""
        if not bool(np.isfinite(traj.nu).all()):
            return False
        limit = self.max_force * (1.0 - margin)
        w = np.vstack([self.wrenches(traj), self.terminal_wrenches(traj.nu[-1], traj.tau)])
        if bool(np.any(self.forces.lower_bound(w) > limit)):
            return False  # proven by a dual point: no split of that row is within the limit
        hint = self._start(w)
        cheap = self.forces.certified_split(w, hint, limit)
        over = cheap.max_force > limit
        if not over.any():
            self._hint = cheap.forces
            return True
        if bool(np.any(cheap.max_force[over] - cheap.gap[over] > limit)):
            return False  # proven: no split of that row is within the limit
        rows = np.flatnonzero(over)
        best = self.forces.optimal_split(w[rows], cheap.forces[rows])
        if not bool(np.all(best.max_force <= limit)):
            return False
        F = cheap.forces.copy()
        F[rows] = best.forces
        self._hint = F
        return True

    def _start(self, w: Array) -> Array | None:
        """The split to correct onto the wrenches ``w`` (K steps, then the braking profile's
        two): per row the best of the last split the check found, the same shifted by one step
        (the next period's warm start is the last plan shifted: its steps are that plan's
        next ones), and the inner set's anchor split (whose correction is the inner set's own
        split, within the limit at every point of the set: docs/theory.md)."""
        S = len(w)
        last = self._hint if self._hint is not None and self._hint.shape[0] == S else None
        hints = [F for F in (last, self._anchor) if F is not None and F.shape[0] == S]
        if last is not None and S > 3:
            shifted = last.copy()
            shifted[: S - 3] = last[1 : S - 2]
            hints.append(shifted)
        if len(hints) < 2:
            return hints[0] if hints else None
        best = self.forces.corrected(w, hints[0])
        top = np.max(np.hypot(best[..., 0], best[..., 1]), axis=1)
        for F in hints[1:]:
            fixed = self.forces.corrected(w, F)
            size = np.max(np.hypot(fixed[..., 0], fixed[..., 1]), axis=1)
            better = size < top
            best[better], top[better] = fixed[better], size[better]
        return best

    def evaluate(self, traj: Trajectory) -> Sequence[Evaluation]:
        F, _ = self.split(traj)
        size = np.hypot(F[..., 0], F[..., 1])
        return [
            Evaluation(f"module_force[{name}]", size[:, n], self.max_force, "N", name)
            for n, name in enumerate(self.wheel_names)
        ]

    # -- the solver's sets (docs/theory.md, "Module forces"; swmr_cli/constraints/force_set.py)
    def _set(self, h: Horizon) -> ForceSet:
        """The fixed pieces of horizon length ``h.K`` (built once per length)."""
        if h.K not in self._cache:
            L = self.forces.lstsq
            self._cache[h.K] = ForceSet(
                h, self.options.mass, self.options.moi, L, self.brake_steps(h.tau)
            )
        return self._cache[h.K]

    def cones(self, h: Horizon) -> Sequence[Cone]:
        """The period's cones (the small problems' set): ||F_i|| <= F_max for the
        minimum-norm split of every step's wrench and of the braking profile's two (the ones
        :meth:`satisfied` checks), omega x v linearised about the held velocity nu^0 (exact
        at nu^0 held), one second-order cone per module and wrench; the trust regions of
        :meth:`about`'s set, inactive. Not an inner set: Algorithm 1 solves :meth:`about`'s."""
        return self._set(h).held(np.asarray(h.nu0, dtype=float), self.max_force)

    def about(self, h: Horizon, nu_hat: Array) -> Sequence[Cone] | None:
        """The inner set about a feasible iterate ``nu_hat`` (K, 3), in the pattern of
        :meth:`cones`: every point has a split within F_max (1 - SET_TIGHTEN) (where the
        iterate's own is within it) and the iterate is in it (docs/theory.md). Its split
        F-hat: the certified split of the iterate's wrenches from :meth:`_start`'s, polished
        above ANCHOR_POLISH of the limit, the optimal split where that is over the limit."""
        nu0 = np.asarray(h.nu0, dtype=float)
        nu_hat = np.asarray(nu_hat, dtype=float)
        limit = self.max_force * (1.0 - SET_TIGHTEN)
        prev = np.vstack([nu0[None], nu_hat[:-1]])
        traj = Trajectory(nu_hat, nu_hat - prev, np.zeros_like(nu_hat), self.positions, h.tau)
        w = np.vstack([self.wrenches(traj), self.terminal_wrenches(nu_hat[-1], h.tau)])
        split = self.forces.certified_split(w, self._start(w), ANCHOR_POLISH * limit)
        F, top = split.forces, split.max_force
        over = np.flatnonzero(top > limit)
        if over.size and np.all(np.isfinite(w[over])):
            best = self.forces.optimal_split(w[over], F[over])
            better = best.max_force < top[over]
            F = F.copy()
            F[over[better]] = best.forces[better]
        if not np.all(np.isfinite(F)):
            return None  # no split to anchor on: the period's cones stand
        self._anchor = F
        return self._set(h).inner(nu0, nu_hat, F, limit)
