"""The actuator state a real robot has: velocity, wheel angles and roll directions."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..kinematics import STOP_SPEED, signed_speeds, wrap_half_pi
from ..model.build import Model
from ..terms import Array


@dataclass
class WheelState:
    """The actuator state a real robot has: velocity, wheel angles and roll directions.

    Attributes:
        model: The planner model.
        nu0: Current chassis velocity nu^0 [m/s, m/s, rad/s].
        angles: Steering angle of every wheel [rad] (read-only array, replaced, never written).
        signs: Roll direction of every wheel along its angle (+1 forward, -1 backward).
        previous: The last plan nu^1..nu^K, or None.
    """

    model: Model
    nu0: Array
    angles: Array
    signs: Array
    previous: Array | None = None
    moving: np.ndarray = field(init=False)  # bool, per wheel
    all_moving: bool = field(init=False)
    # (angles, their unit headings): angles are replaced, never written, so identity tells
    _unit: tuple[Array, Array] | None = field(default=None, init=False, repr=False)

    def __post_init__(self) -> None:
        self.set_velocity(self.nu0)

    def set_velocity(self, nu0: Array) -> None:
        """Make ``nu0`` the current velocity and refresh which wheels move."""
        self.nu0 = nu0
        z0 = self.wheels(nu0)
        self.moving = np.hypot(z0[:, 0], z0[:, 1]) > STOP_SPEED
        self.all_moving = bool(self.moving.all())

    def commit(self, plan: Array, angles: Array | None = None) -> Array:
        """Make ``plan`` (nu^1..nu^K) the last plan and its first velocity the current one;
        the wheel angles follow nu^1 (``angles`` when given); returns the new angles [rad].

        As :func:`~swmr_cli.kinematics.next_angles`: each moving wheel takes the heading of
        its velocity modulo pi nearest its held angle (an odd multiple of pi rolls it
        backward); a stopped wheel keeps its angle and roll direction, unless every wheel
        moves.
        """
        before = self.angles
        z1 = self.wheels(plan[0])
        moving = np.hypot(z1[:, 0], z1[:, 1]) > STOP_SPEED
        all_moving = np.count_nonzero(moving) == self.model.N
        if angles is None:
            heading = np.arctan2(z1[:, 1], z1[:, 0])
            new_angles = before + wrap_half_pi(heading - before)
            # angle and heading differ by a multiple of pi: an odd one rolls the wheel backward
            roll = np.copysign(1.0, np.cos(new_angles - heading))
            if not all_moving:  # a stopped wheel keeps its angle
                new_angles = np.where(moving, new_angles, before)
        else:
            new_angles = angles
            roll = np.where(signed_speeds(z1, new_angles) < 0.0, -1.0, 1.0)
        self.signs = roll if all_moving else np.where(moving, roll, self.signs)
        # the state arrays are replaced, never written in place, so a result may share them
        new_angles.flags.writeable = False
        self.angles = new_angles
        self.nu0 = plan[0]
        self.previous = plan
        self.moving = moving
        self.all_moving = bool(all_moving)
        return new_angles

    def wheels(self, nu: Array) -> Array:
        """z_n = H_n nu for one velocity (3,) or a sequence (..., 3), shape (..., N, 2)."""
        z = np.asarray(nu) @ self.model.wheel_map
        return np.asarray(z.reshape(*z.shape[:-1], self.model.N, 2))

    def directions(self, z1: Array | None) -> Array:
        """Step-1 headings: held angle, signed by roll direction (chosen by z1 when stopped;
        z1 may be None when every wheel moves)."""
        if self._unit is None or self._unit[0] is not self.angles:
            u = np.empty((self.model.N, 2))
            np.cos(self.angles, out=u[:, 0])
            np.sin(self.angles, out=u[:, 1])
            self._unit = (self.angles, u)
        e = self._unit[1]
        if self.all_moving or z1 is None:
            return np.asarray(self.signs[:, None] * e)
        along = (e * z1).sum(axis=1)
        signs = np.where(self.moving, self.signs, np.where(along < 0, -1.0, 1.0))
        return np.asarray(signs[:, None] * e)

    def turn_rates(self) -> Array:
        """omega-hat^0..omega-hat^(K-1) for the pose handles' headings: omega^0 is known, the
        rest come from the shifted previous plan (nu-hat^l = previous^(l+1))."""
        if self.previous is None:
            return np.full(self.model.K, self.nu0[2])
        return np.concatenate([self.nu0[2:], self.previous[1:, 2]])
