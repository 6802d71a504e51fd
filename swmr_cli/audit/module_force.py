"""The audit's test of ``module_force``: its own wrench of every row and its own smallest max
module force (:mod:`.forces`), not the term's ``evaluate`` (which is the planner's split)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..terms import Array
from .forces import smallest_max_force

#: Gravity of the friction cap, as Choreo's generator and the term take it [m/s^2].
G = 9.8


def force_cap(options: Any, wheel_radius: float | None, N: int) -> float:
    """F_max [N] from the term's options: ``max_force`` or ``motor_torque * gearing /
    wheel_radius``, capped by ``cof * mass * g / N`` (inf when neither is given)."""
    cap = math.inf
    if getattr(options, "max_force", None) is not None:
        cap = float(options.max_force)
    elif options.motor_torque is not None and options.gearing is not None and wheel_radius:
        cap = float(options.motor_torque) * float(options.gearing) / float(wheel_radius)
    if getattr(options, "cof", None) is not None:
        cap = min(cap, float(options.cof) * float(options.mass) * G / N)
    return cap


def row_wrenches(nu: Array, u: Array, tau: float, mass: float, moi: float) -> Array:
    """(m a_x, m a_y, I alpha) per row [N, N, N m]: a = u / tau + omega-bar J v-bar at the mean
    of the row's velocity and the one before (nu - u), alpha = u_omega / tau."""
    before = nu - u
    vx, vy, w = ((nu[:, j] + before[:, j]) / 2.0 for j in range(3))
    ax = u[:, 0] / tau - w * vy
    ay = u[:, 1] / tau + w * vx
    return np.column_stack([mass * ax, mass * ay, moi * u[:, 2] / tau])


def module_forces(positions: Array, wrench: Array) -> Array:
    """||F_i|| per row and module of the audit's split with the smallest max module force,
    shape (T, N) [N] (NaN where the wrench is not finite or no split makes it)."""
    split = smallest_max_force(positions, wrench)
    size = np.hypot(split.forces[..., 0], split.forces[..., 1])
    size[~split.achievable] = np.inf
    return np.asarray(size)
