"""The motion model: the pose prediction of the cost and pose handles, and the plant's integrator.

Today this is the paper's first-order model (eq. 19): over one period tau the chassis moves by
tau * Rot(psi) nu, with psi the heading at the start of the period, and the simulation
integrates by the same forward-Euler rule. An exact SE(2) model changes only this module.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


def displacement(psi: float, nu: Array, tau: float) -> Array:
    """Pose change over one period holding body twist ``nu`` from heading ``psi``.

    Args:
        psi: Heading at the start of the period [rad].
        nu: Body twist (vx, vy, omega) [m/s, m/s, rad/s].
        tau: Period [s].

    Returns:
        (dx, dy, dpsi) in the world frame [m, m, rad].
    """
    c, s = math.cos(psi), math.sin(psi)
    vx, vy, om = float(nu[0]), float(nu[1]), float(nu[2])
    return np.array([tau * (c * vx - s * vy), tau * (s * vx + c * vy), tau * om])


def integrate(pose: Array, nu: Array, tau: float) -> Array:
    """The plant: pose after holding body twist ``nu`` for ``tau`` (forward Euler, as eq. 19).

    Args:
        pose: World pose (x, y, psi) [m, m, rad].
        nu: Body twist [m/s, m/s, rad/s].
        tau: Period [s].
    """
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return np.asarray(pose + tau * np.array([c * nu[0] - s * nu[1], s * nu[0] + c * nu[1], nu[2]]))


def step_map(psi: float, tau: float) -> Array:
    """tau * Rot(psi): the linear map from a body twist to the pose change of one period (3, 3)."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[tau * c, -tau * s, 0.0], [tau * s, tau * c, 0.0], [0.0, 0.0, tau]])


def step_maps(headings: Array, tau: float) -> Array:
    """:func:`step_map` for every heading, shape (L, 3, 3)."""
    c, s = np.cos(headings), np.sin(headings)
    R = np.zeros((np.size(headings), 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
    return np.asarray(tau * R)


def scheduled_headings(psi0: float, turn_rates: Array | None, K: int, tau: float) -> Array:
    """Headings psi-hat^l = psi_0 + tau * sum_{j<l} omega-hat^j, l = 0..K-1 [rad].

    With ``turn_rates`` None the heading stays psi_0 (eq. 19's frozen heading).
    """
    if turn_rates is None:
        return np.full(K, psi0)
    turned = np.cumsum(turn_rates[:-1]) * tau
    return np.concatenate([[psi0], psi0 + turned])


def to_body(psi: float, world: Array) -> Array:
    """A world-frame velocity (dx, dy, dpsi)/dt expressed as a body twist (vx, vy, omega)."""
    c, s = np.cos(psi), np.sin(psi)
    return np.array([c * world[0] + s * world[1], -s * world[0] + c * world[1], world[2]])
