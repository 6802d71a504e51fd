"""Wheel kinematics of eq. (2)-(4): characteristic matrices, alignment and wheel commands."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

#: A wheel whose ground speed is at or below this is "stopped" and keeps its angle [m/s].
STOP_SPEED = 1e-9


def characteristic_matrices(positions: Array) -> Array:
    """Stack H_n of eq. (3) for every wheel.

    Args:
        positions: Wheel positions d_n in the chassis frame, shape (N, 2) [m].

    Returns:
        Array of shape (N, 2, 3) with H_n = [[1, 0, -d_y], [0, 1, d_x]].
    """
    d = np.asarray(positions, dtype=float)
    H = np.zeros((d.shape[0], 2, 3))
    H[:, 0, 0] = 1.0
    H[:, 1, 1] = 1.0
    H[:, 0, 2] = -d[:, 1]
    H[:, 1, 2] = d[:, 0]
    return H


def wheel_velocities(nu: Array, positions: Array) -> Array:
    """Alignment z_n = H_n nu of eq. (4), vectorised over leading axes.

    Args:
        nu: Chassis velocities (vx, vy, omega), shape (..., 3) [m/s, m/s, rad/s].
        positions: Wheel positions, shape (N, 2) [m].

    Returns:
        Wheel ground velocities in the chassis frame, shape (..., N, 2) [m/s].
    """
    nu = np.asarray(nu, dtype=float)
    d = np.asarray(positions, dtype=float)
    vx = nu[..., 0:1]
    vy = nu[..., 1:2]
    om = nu[..., 2:3]
    return np.stack([vx - om * d[:, 1], vy + om * d[:, 0]], axis=-1)


def wrap_half_pi(angle: Array) -> Array:
    """Wrap angles into [-pi/2, pi/2) (a wheel's heading is defined modulo pi with signed speed)."""
    return np.mod(np.asarray(angle) + np.pi / 2, np.pi) - np.pi / 2


def next_angles(previous: Array, z: Array, stop_speed: float = STOP_SPEED) -> Array:
    """Continue each wheel's steering angle to the next velocity sample.

    A moving wheel points along its velocity, choosing between the two headings that give it
    (forward or backward roll, as WPILib's ``SwerveModuleState``) the one nearest the previous
    angle, so angles are continuous (no 2*pi jumps). A stopped wheel keeps its previous angle.

    Args:
        previous: Steering angles at the previous sample, shape (..., N) [rad].
        z: Wheel velocities at this sample, shape (..., N, 2) [m/s].
        stop_speed: Speed at or below which the wheel counts as stopped [m/s].

    Returns:
        Steering angles, shape (..., N) [rad], counter-clockwise from the chassis +x axis.
    """
    heading = np.arctan2(z[..., 1], z[..., 0])
    moved = previous + wrap_half_pi(heading - previous)
    speed = np.hypot(z[..., 0], z[..., 1])
    return np.where(speed > stop_speed, moved, previous)


def angle_track(z: Array, initial: Array, stop_speed: float = STOP_SPEED) -> Array:
    """Steering angles along a whole sequence of wheel velocities.

    Args:
        z: Wheel velocities, shape (T+1, N, 2) [m/s].
        initial: Angles before the first sample, shape (N,) [rad].
        stop_speed: See :func:`next_angles` [m/s].

    Returns:
        Angles, shape (T+1, N) [rad].
    """
    out = np.empty(z.shape[:2])
    prev = np.asarray(initial, dtype=float)
    for k in range(z.shape[0]):
        prev = next_angles(prev, z[k], stop_speed)
        out[k] = prev
    return out


def signed_speeds(z: Array, angles: Array) -> Array:
    """Ground speed signed along each wheel's heading [m/s], shape (..., N)."""
    return z[..., 0] * np.cos(angles) + z[..., 1] * np.sin(angles)


def steer_rotations(delta: float) -> tuple[Array, Array]:
    """R_1 = R(pi/2 - delta) and R_2 = R_1^T of eq. (12)."""
    c, s = np.cos(np.pi / 2 - delta), np.sin(np.pi / 2 - delta)
    R1 = np.array([[c, -s], [s, c]])
    return R1, R1.T.copy()


@lru_cache(maxsize=32)
def stacked_rotations(delta: float) -> Array:
    """[R_1' R_2'] of eq. (12) at ``delta``, so that ``a @ RR`` is (R_1 a, R_2 a), shape (2, 4)
    (cached: the hot paths ask for the same few angles every period; do not write to it)."""
    R1, R2 = steer_rotations(delta)
    return np.hstack([R1.T, R2.T])
