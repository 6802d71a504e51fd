"""What a step takes and gives: measured feedback, the step's result and each module's command."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..kinematics import signed_speeds, wheel_velocities
from ..status import Status
from ..terms import Array


@dataclass(frozen=True)
class Measured:
    """What the robot measured at the start of a period (either part may be missing).

    Attributes:
        velocity: Chassis velocity (vx, vy, omega) in the chassis frame, as the plan's
            columns [m/s, m/s, rad/s], e.g. from wheel odometry; None: the last command.
        angles: Steering angle of every wheel, in layout order [rad], from the steering
            encoders; None: the planner's own.
    """

    velocity: Array | None = None
    angles: Array | None = None


@dataclass(frozen=True)
class WarmUp:
    """What :meth:`Planner.warm_up` measured on this machine.

    Attributes:
        floor_ms: The step without a solve (the made-up motion with no time left for any
            subproblem): the least a budgeted step costs here, from rest or moving [ms].
        step_ms: The step with its solves (the layout's iterations, no budget), median [ms].
        warning: One line when the layout's ``time_budget_ms`` is below the floor (no
            period could solve: the robot would not drive off), naming the budget, the floor
            and the fix; else None.
    """

    floor_ms: float
    step_ms: float
    warning: str | None


@dataclass(frozen=True)
class ModuleState:
    """One wheel's command, as WPILib's ``SwerveModuleState`` (plus its steering rate).

    Attributes:
        name: Wheel name.
        angle: Steering angle, counter-clockwise from the chassis +x axis, continuous [rad].
        speed: Ground speed signed along that angle [m/s].
        rate: Steering rate over the period (angle change / tau) [rad/s].
    """

    name: str
    angle: float
    speed: float
    rate: float


@dataclass(frozen=True)
class StepResult:
    """One control period's plan.

    Attributes:
        nu: Planned nu^0..nu^K, shape (K+1, 3); nu[1] is the command [m/s, m/s, rad/s].
        angles: Steering angles after executing nu[1], shape (N,) [rad]; read-only (the
            planner keeps the same array as its state).
        iterations: Subproblems solved.
        status: How the step ended, ``<first iterate>:<outcome>[:<detail>]`` (see
            :mod:`swmr_cli.status`; :attr:`parsed` reads it).
        cost: g of the returned plan (0 when no optimisation ran).
        solve_ms: Wall time of the whole step [ms].
        solver_ms: Wall time inside the solver backend [ms].
        history: g of every accepted iterate.
        solver_iterations: The backend's iterations in this step (interior-point steps).
        wheel_names: Wheel names, in layout order.
        previous_angles: Steering angles the period started from [rad].
        tau: The period [s].
        positions: Wheel positions [m], for :attr:`modules`.
        over_budget: The layout has a time budget and this step took longer than it
            (``solve_ms`` says by how much; the command is feasible all the same).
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
    wheel_names: tuple[str, ...] = ()
    previous_angles: Array | None = None
    tau: float = 0.0
    positions: Array | None = None
    over_budget: bool = False

    @property
    def command(self) -> Array:
        """The chassis velocity to execute now, nu^1 [m/s, m/s, rad/s]."""
        return np.asarray(self.nu[1])

    @property
    def parsed(self) -> Status:
        """:attr:`status`, parsed."""
        return Status.parse(self.status)

    @cached_property
    def modules(self) -> tuple[ModuleState, ...]:
        """Per-wheel command (angle, signed speed, steering rate), in layout order."""
        assert self.positions is not None and self.previous_angles is not None
        speeds = signed_speeds(wheel_velocities(self.nu[1], self.positions), self.angles)
        rates = (self.angles - self.previous_angles) / self.tau
        return tuple(
            ModuleState(name, float(a), float(v), float(r))
            for name, a, v, r in zip(self.wheel_names, self.angles, speeds, rates, strict=True)
        )
