"""The motion model: the pose prediction of the cost and pose handles, and the plant's integrator.

Two integrators of a body twist nu = (vx, vy, omega) held over one period tau from heading psi:
``euler`` (the paper's eq. 19: the chassis moves by tau * Rot(psi) nu) and ``exact`` (the SE(2)
exponential: it moves along an arc, tau * Rot(psi) V(omega * tau) (vx, vy), with
V(t) = [[sin t / t, -(1 - cos t) / t], [(1 - cos t) / t, sin t / t]]). The heading changes by
tau * omega in both. Everything that depends on which one the plant follows lives here.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from .errors import ConfigError

Array = NDArray[np.float64]

#: The integrators: ``exact`` (SE(2) exponential, the default plant) and ``euler`` (eq. 19).
PLANTS: tuple[str, ...] = ("exact", "euler")
#: The tracking cost's predictions: ``first_order`` (eq. 19, heading frozen at psi(t_0)) and
#: ``exact`` (the plant's integrator along the iterate's headings, linearised per iteration).
PREDICTIONS: tuple[str, ...] = ("first_order", "exact")

#: Below this |omega * tau| the arc factors are evaluated by their Taylor series [rad].
_SERIES = 0.5
#: Odd factorials 1!, 3!, ..., 17! for the series.
_ODD_FACT = np.array([math.factorial(2 * i + 1) for i in range(9)], dtype=float)
_EVEN_FACT = np.array([math.factorial(2 * i + 2) for i in range(9)], dtype=float)


def arc(t: Array | float) -> tuple[Array, Array]:
    """The entries of V(t): a = sin t / t and b = (1 - cos t) / t (V = [[a, -b], [b, a]]).

    Both are evaluated in closed form, exact to rounding for every t != 0: sin t / t has no
    cancellation and 1 - cos t = 2 sin^2(t/2); t = 0 gives their limits 1 and 0. (A series
    is not needed here, and costs several times as much; :func:`arc_slope` keeps one.)

    Args:
        t: Heading change over the period, omega * tau [rad] (any shape).

    Returns:
        (a, b), each of the shape of ``t``.
    """
    t = np.asarray(t, dtype=float)
    zero = t == 0.0
    some = bool(zero.any())
    safe = np.where(zero, 1.0, t) if some else t
    half = np.sin(0.5 * safe)
    a = np.sin(safe) / safe
    b = 2.0 * half * half / safe
    if some:
        a = np.where(zero, 1.0, a)
        b = np.where(zero, 0.0, b)
    return np.asarray(a), np.asarray(b)


def arc_slope(t: Array | float) -> tuple[Array, Array]:
    """Derivatives (da/dt, db/dt) of the entries of :func:`arc` [1/rad]."""
    t = np.asarray(t, dtype=float)
    t2 = t * t
    small = np.abs(t) < _SERIES
    n = np.arange(1, _ODD_FACT.size)
    sign = (-1.0) ** n
    powers = t2[..., None] ** (n - 1)  # t^(2n-2)
    # a' = sum_{n>=1} (-1)^n 2n t^(2n-1) / (2n+1)!;  b' = sum_{n>=0} (-1)^n (2n+1) t^(2n) / (2n+2)!
    da_s = t * (powers * (sign * 2 * n / _ODD_FACT[1:])).sum(axis=-1)
    m = np.arange(_EVEN_FACT.size)
    db_s = ((t2[..., None] ** m) * ((-1.0) ** m * (2 * m + 1) / _EVEN_FACT)).sum(axis=-1)
    safe = np.where(small, 1.0, t)
    c, s = np.cos(safe), np.sin(safe)
    da = np.where(small, da_s, (safe * c - s) / (safe * safe))
    db = np.where(small, db_s, (safe * s - (1.0 - c)) / (safe * safe))
    return np.asarray(da), np.asarray(db)


def _check_plant(plant: str) -> None:
    if plant not in PLANTS:
        raise ConfigError(f"unknown plant {plant!r}; use one of {', '.join(PLANTS)}", field="plant")


def displacement(psi: float, nu: Array, tau: float, plant: str = "euler") -> Array:
    """Pose change over one period holding body twist ``nu`` from heading ``psi``.

    Args:
        psi: Heading at the start of the period [rad].
        nu: Body twist (vx, vy, omega) [m/s, m/s, rad/s].
        tau: Period [s].
        plant: ``euler`` (eq. 19) or ``exact`` (the SE(2) exponential).

    Returns:
        (dx, dy, dpsi) in the world frame [m, m, rad].
    """
    c, s = math.cos(psi), math.sin(psi)
    vx, vy, om = float(nu[0]), float(nu[1]), float(nu[2])
    if plant == "exact":
        a_, b_ = arc(om * tau)
        a, b = float(a_), float(b_)
        vx, vy = a * vx - b * vy, b * vx + a * vy
    else:
        _check_plant(plant)
    return np.array([tau * (c * vx - s * vy), tau * (s * vx + c * vy), tau * om])


def integrate(pose: Array, nu: Array, tau: float, plant: str = "exact") -> Array:
    """The plant: pose after holding body twist ``nu`` for ``tau``.

    Args:
        pose: World pose (x, y, psi) [m, m, rad].
        nu: Body twist [m/s, m/s, rad/s].
        tau: Period [s].
        plant: ``exact`` (the SE(2) exponential, what a rigid chassis does) or ``euler``
            (forward Euler, as eq. 19 and the paper's simulation).
    """
    if plant == "euler":  # the paper's rule, bit for bit as before
        c, s = np.cos(pose[2]), np.sin(pose[2])
        return np.asarray(
            pose + tau * np.array([c * nu[0] - s * nu[1], s * nu[0] + c * nu[1], nu[2]])
        )
    return np.asarray(pose + displacement(float(pose[2]), nu, tau, plant))


def moves(headings: Array, nus: Array, tau: float, plant: str) -> Array:
    """Pose changes of twists ``nus`` held one period each from ``headings``, shape (L, 3).

    Args:
        headings: Heading at the start of each period, shape (L,) [rad].
        nus: Twists, shape (L, 3) [m/s, m/s, rad/s].
    """
    vx, vy, om = nus[:, 0], nus[:, 1], nus[:, 2]
    if plant == "exact":
        a, b = arc(om * tau)
        vx, vy = a * vx - b * vy, b * vx + a * vy
    else:
        _check_plant(plant)
    c, s = np.cos(headings), np.sin(headings)
    out = np.empty((om.size, 3))  # tau * [c vx - s vy, s vx + c vy, om], one row a period
    out[:, 0] = c * vx - s * vy
    out[:, 1] = s * vx + c * vy
    out[:, 2] = om
    out *= tau
    return out


def rollout(pose0: Array, nus: Array, tau: float, plant: str) -> Array:
    """Poses after each of the twists ``nus`` (L, 3), held one period each from ``pose0``,
    with the headings they produce themselves, shape (L, 3) [m, m, rad]."""
    headings = pose0[2] + tau * np.concatenate([[0.0], np.cumsum(nus[:-1, 2])])
    return np.asarray(pose0 + np.cumsum(moves(headings, nus, tau, plant), axis=0))


def linearised_moves(headings: Array, nus: Array, tau: float, plant: str) -> tuple[Array, ...]:
    """The x, y pose change of each period and its derivatives at (headings, nus).

    Returns:
        (F, J_v, J_om, J_psi): F (L, 2) the change [m]; J_v (L, 2, 2) by (vx, vy) [s];
        J_om (L, 2) by omega [m s/rad]; J_psi (L, 2) by the heading [m/rad].
    """
    L = nus.shape[0]
    c, s = np.cos(headings), np.sin(headings)
    Rot = np.empty((L, 2, 2))
    Rot[:, 0, 0], Rot[:, 0, 1], Rot[:, 1, 0], Rot[:, 1, 1] = c, -s, s, c
    v = nus[:, :2]
    if plant == "exact":
        t = nus[:, 2] * tau
        a, b = arc(t)
        da, db = arc_slope(t)
        V = np.empty((L, 2, 2))
        V[:, 0, 0], V[:, 0, 1], V[:, 1, 0], V[:, 1, 1] = a, -b, b, a
        dV = np.empty((L, 2, 2))
        dV[:, 0, 0], dV[:, 0, 1], dV[:, 1, 0], dV[:, 1, 1] = da, -db, db, da
        J_v = tau * Rot @ V
        J_om = tau * tau * np.einsum("lij,ljk,lk->li", Rot, dV, v)
    else:
        _check_plant(plant)
        J_v = tau * Rot
        J_om = np.zeros((L, 2))
    F = np.einsum("lij,lj->li", J_v, v)
    J_psi = np.column_stack([-F[:, 1], F[:, 0]])  # d/dpsi Rot(psi) w = Rot(psi + pi/2) w
    return F, J_v, J_om, J_psi


def step_map(psi: float, tau: float) -> Array:
    """tau * Rot(psi): the linear map from a body twist to the pose change of one period (3, 3)."""
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[tau * c, -tau * s, 0.0], [tau * s, tau * c, 0.0], [0.0, 0.0, tau]])


def step_maps(
    headings: Array, tau: float, turn_rates: Array | None = None, plant: str = "euler"
) -> Array:
    """:func:`step_map` for every heading, shape (L, 3, 3).

    With ``plant`` ``exact`` and ``turn_rates`` given, the translation block is
    tau * Rot(psi) V(omega-hat * tau): the SE(2) exponential's map at the scheduled turn rate
    (exact when the twist turns at omega-hat).
    """
    c, s = np.cos(headings), np.sin(headings)
    R = np.zeros((np.size(headings), 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 1, 0], R[:, 1, 1], R[:, 2, 2] = c, -s, s, c, 1.0
    if plant == "exact" and turn_rates is not None:
        a, b = arc(np.asarray(turn_rates, dtype=float) * tau)
        V = np.zeros_like(R)
        V[:, 0, 0], V[:, 0, 1], V[:, 1, 0], V[:, 1, 1], V[:, 2, 2] = a, -b, b, a, 1.0
        R = R @ V
    else:
        _check_plant(plant)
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
