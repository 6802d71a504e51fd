"""The audit's own formulas (deliberately not the planner's): wheel angles from velocities, poses
integrated by Euler and by the SE(2) exponential."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..terms import Array

#: A wheel at or below this ground speed is stopped and holds its angle [m/s].
STOP_SPEED = 1e-9


def wrap(angle: Array, period: float) -> Array:
    """Wrap angles into [-period/2, period/2) [rad]."""
    return np.asarray(np.mod(angle + period / 2, period) - period / 2, dtype=float)


def derive_angles(zx: Array, zy: Array) -> Array:
    """Wheel headings implied by wheel velocities, by the REP-103/WPILib convention.

    A moving wheel points along its velocity modulo pi, choosing the heading nearest its
    previous angle (so it may roll backward instead of steering more than 90 degrees); a stopped
    wheel (``|z| <= STOP_SPEED``) holds its angle. Before row 0 the angle is the heading of
    row 0's velocity if the wheel moves, else 0.

    Args:
        zx: Wheel velocity x component, shape (T, N) [m/s].
        zy: Wheel velocity y component, shape (T, N) [m/s].

    Returns:
        Angles, shape (T, N) [rad], counter-clockwise from the chassis x axis.
    """
    heading = np.arctan2(zy, zx)
    moving = np.hypot(zx, zy) > STOP_SPEED
    out = np.empty_like(heading)
    if heading.shape[0] == 0:
        return out
    prev = np.where(moving[0], heading[0], 0.0)
    for i in range(heading.shape[0]):
        prev = np.where(moving[i], prev + wrap(heading[i] - prev, math.pi), prev)
        out[i] = prev
    return out


def euler_poses(nu: Array, dt: Array, start: Sequence[float] = (0.0, 0.0, 0.0)) -> Array:
    """World poses by forward Euler, each velocity held for its step.

    Args:
        nu: Chassis velocities (vx, vy, omega), shape (T, 3) [m/s, m/s, rad/s].
        dt: Step lengths t_(k+1) - t_k, shape (T-1,) [s].
        start: Pose at row 0 (x, y, psi) [m, m, rad].

    Returns:
        Poses, shape (T, 3) [m, m, rad].
    """
    poses = np.empty((nu.shape[0], 3))
    x, y, psi = (float(v) for v in start)
    for i in range(nu.shape[0]):
        poses[i] = (x, y, psi)
        if i < dt.size:
            c, s = math.cos(psi), math.sin(psi)
            vx, vy, om = (float(v) for v in nu[i])
            h = float(dt[i])
            x, y, psi = x + h * (c * vx - s * vy), y + h * (s * vx + c * vy), psi + h * om
    return poses


def _arc(t: Array) -> tuple[Array, Array]:
    """sin t / t and (1 - cos t) / t, by their series near t = 0."""
    small = np.abs(t) < 1e-4
    safe = np.where(small, 1.0, t)
    half = np.sin(0.5 * safe)
    a = np.where(small, 1.0 - t * t / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 * t - t**3 / 24.0, 2.0 * half * half / safe)
    return a, b


def step_misses(poses: Array, nu: Array, dt: Array, integrator: str) -> Array:
    """Per row k >= 1, how far pose k is from pose k-1 moved by nu^(k-1) over dt [m | rad].

    Args:
        integrator: ``euler`` (forward Euler) or ``exact`` (the SE(2) exponential: the
            chassis moves along an arc, Rot(psi) V(omega dt) (vx, vy) dt, with
            V(t) = [[sin t / t, -(1 - cos t) / t], [(1 - cos t) / t, sin t / t]]).
    """
    x, y, psi = poses[:, 0], poses[:, 1], poses[:, 2]
    vx, vy, om = nu[:-1, 0], nu[:-1, 1], nu[:-1, 2]
    if integrator == "exact":
        a, b = _arc(om * dt)
        vx, vy = a * vx - b * vy, b * vx + a * vy
    c, s = np.cos(psi[:-1]), np.sin(psi[:-1])
    ex = x[:-1] + dt * (c * vx - s * vy) - x[1:]
    ey = y[:-1] + dt * (s * vx + c * vy) - y[1:]
    epsi = wrap(psi[:-1] + dt * om - psi[1:], 2 * math.pi)
    return np.asarray(np.max(np.abs(np.column_stack([ex, ey, epsi])), axis=1))


def exact_poses(nu: Array, dt: Array, start: Sequence[float] = (0.0, 0.0, 0.0)) -> Array:
    """World poses by the SE(2) exponential, each velocity held for its step (as
    :func:`euler_poses`)."""
    poses = np.empty((nu.shape[0], 3))
    pose = np.asarray(start, dtype=float)
    for i in range(nu.shape[0]):
        poses[i] = pose
        if i < dt.size:
            h = float(dt[i])
            vx, vy, om = (float(v) for v in nu[i])
            a_, b_ = _arc(np.asarray(om * h))
            a, b = float(a_), float(b_)
            c, s = math.cos(pose[2]), math.sin(pose[2])
            bx, by = a * vx - b * vy, b * vx + a * vy
            pose = pose + np.array([h * (c * bx - s * by), h * (s * bx + c * by), h * om])
    return poses
