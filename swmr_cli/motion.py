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

from . import kernels
from .errors import ConfigError

Array = NDArray[np.float64]

#: The integrators: ``exact`` (SE(2) exponential, the default plant) and ``euler`` (eq. 19).
PLANTS: tuple[str, ...] = ("exact", "euler")
#: The tracking cost's predictions: ``first_order`` (eq. 19, heading frozen at psi(t_0)) and
#: ``exact`` (the plant's integrator along the iterate's headings, linearised per iteration).
PREDICTIONS: tuple[str, ...] = ("first_order", "exact")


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


#: Below this |t| the derivatives of the arc factor come from their series (the closed forms
#: cancel: relative error about 1e-16 / t^2 there, 1e-13 at the switch).
_SLOPE_SERIES = 0.05


def arc_slope(t: Array | float) -> tuple[Array, Array]:
    """Derivatives (da/dt, db/dt) of the entries of :func:`arc` [1/rad].

    Closed forms (t cos t - sin t) / t^2 and (t sin t - (1 - cos t)) / t^2, and below
    :data:`_SLOPE_SERIES` their series to t^7 and t^6 (truncation below 1e-16 there).
    """
    t = np.asarray(t, dtype=float)
    small = np.abs(t) < _SLOPE_SERIES
    some = bool(small.any())
    safe = np.where(small, 1.0, t) if some else t
    c, s = np.cos(safe), np.sin(safe)
    half = np.sin(0.5 * safe)
    t2 = safe * safe
    da = (safe * c - s) / t2
    db = (safe * s - 2.0 * half * half) / t2
    if some:
        u = t * t
        da_s = t * (-1.0 / 3.0 + u * (1.0 / 30.0 + u * (-1.0 / 840.0 + u / 45360.0)))
        db_s = 0.5 + u * (-1.0 / 8.0 + u * (1.0 / 144.0 - u / 5760.0))
        da = np.where(small, da_s, da)
        db = np.where(small, db_s, db)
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
        a, b = _arc1(om * tau)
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
    with the headings they produce themselves, shape (L, 3) [m, m, rad].

    Up to :data:`SMALL` periods the loop runs on Python floats (a planner's horizon: a few
    microseconds instead of some twenty numpy calls), or its compiled twin
    (:mod:`swmr_cli.kernels`, the same numbers bit for bit); both paths agree to rounding.
    """
    if nus.shape[0] <= SMALL:
        C = kernels.compiled
        if C is not None and plant in PLANTS:  # the same numbers, compiled
            out = np.empty((nus.shape[0], 3))
            try:
                if C.rollout(out, pose0, nus, tau, plant == "exact"):
                    return out
            except kernels.REFUSED:  # not float64 or not contiguous: the Python below
                pass
        try:
            flat = _rollout_small(pose0.tolist(), nus.tolist(), tau, plant)
            return np.array(flat).reshape(-1, 3)
        except (ValueError, OverflowError):  # an overflow (math raises): numpy's NaN below
            pass
    headings = pose0[2] + tau * np.concatenate([[0.0], np.cumsum(nus[:-1, 2])])
    return np.asarray(pose0 + np.cumsum(moves(headings, nus, tau, plant), axis=0))


#: Largest number of periods the motion kernels loop over on Python floats.
SMALL = 16


def _arc1(t: float) -> tuple[float, float]:
    """:func:`arc` of one float (NaN for a t that is not finite, as :func:`arc`)."""
    if t == 0.0:
        return 1.0, 0.0
    if not math.isfinite(t):
        return math.nan, math.nan
    half = math.sin(0.5 * t)
    return math.sin(t) / t, 2.0 * half * half / t


def _arc_slope1(t: float) -> tuple[float, float]:
    """:func:`arc_slope` of one float (the same closed forms and series)."""
    if abs(t) < _SLOPE_SERIES:
        u = t * t
        da = t * (-1.0 / 3.0 + u * (1.0 / 30.0 + u * (-1.0 / 840.0 + u / 45360.0)))
        return da, 0.5 + u * (-1.0 / 8.0 + u * (1.0 / 144.0 - u / 5760.0))
    c, s = math.cos(t), math.sin(t)
    half = math.sin(0.5 * t)
    t2 = t * t
    return (t * c - s) / t2, (t * s - 2.0 * half * half) / t2


def _rollout_small(
    pose0: list[float], nus: list[list[float]], tau: float, plant: str
) -> list[float]:
    """:func:`rollout` on Python floats, flattened row by row."""
    if plant != "exact":
        _check_plant(plant)
    x0, y0, psi0 = pose0
    dx = dy = turned = 0.0
    out: list[float] = []
    for vx, vy, om in nus:
        psi = psi0 + tau * turned  # as the numpy path: psi0 + tau * (sum of earlier omegas)
        if plant == "exact":
            a, b = _arc1(om * tau)
            vx, vy = a * vx - b * vy, b * vx + a * vy
        c, s = math.cos(psi), math.sin(psi)
        dx += tau * (c * vx - s * vy)
        dy += tau * (s * vx + c * vy)
        turned += om
        out += (x0 + dx, y0 + dy, psi0 + tau * turned)
    return out


def linearised_moves(headings: Array, nus: Array, tau: float, plant: str) -> tuple[Array, ...]:
    """The x, y pose change of each period and its derivatives at (headings, nus).

    F = tau Rot(psi) V(omega tau) (vx, vy); with Rot V = [[p, -q], [q, p]] / tau it is linear
    in (vx, vy), J_om = tau^2 Rot V'(omega tau) (vx, vy), and d/dpsi Rot(psi) w = Rot(psi +
    pi/2) w gives J_psi = (-F_y, F_x). Up to :data:`SMALL` periods the loop runs on Python
    floats, as in :func:`rollout`.

    Returns:
        (F, J_v, J_om, J_psi): F (L, 2) the change [m]; J_v (L, 2, 2) by (vx, vy) [s];
        J_om (L, 2) by omega [m s/rad]; J_psi (L, 2) by the heading [m/rad].
    """
    L = nus.shape[0]
    if L <= SMALL:
        try:
            rows = np.array(_linearised_small(headings.tolist(), nus.tolist(), tau, plant))
        except (ValueError, OverflowError):  # an overflow (math raises): numpy's NaN below
            rows = None
        if rows is not None:
            rows = rows.reshape(L, 10)
            return rows[:, :2], rows[:, 2:6].reshape(L, 2, 2), rows[:, 6:8], rows[:, 8:]
    c, s = np.cos(headings), np.sin(headings)
    vx, vy = nus[:, 0], nus[:, 1]
    J_om = np.zeros((L, 2))
    if plant == "exact":
        t = nus[:, 2] * tau
        a, b = arc(t)
        da, db = arc_slope(t)
        p, q = tau * (c * a - s * b), tau * (s * a + c * b)
        dwx, dwy = da * vx - db * vy, db * vx + da * vy
        J_om[:, 0] = c * dwx - s * dwy
        J_om[:, 1] = s * dwx + c * dwy
        J_om *= tau * tau
    else:
        _check_plant(plant)
        p, q = tau * c, tau * s
    J_v = np.empty((L, 2, 2))
    J_v[:, 0, 0], J_v[:, 0, 1], J_v[:, 1, 0], J_v[:, 1, 1] = p, -q, q, p
    F = np.empty((L, 2))
    F[:, 0] = p * vx - q * vy
    F[:, 1] = q * vx + p * vy
    J_psi = np.empty((L, 2))
    J_psi[:, 0], J_psi[:, 1] = -F[:, 1], F[:, 0]
    return F, J_v, J_om, J_psi


def _linearised_small(
    headings: list[float], nus: list[list[float]], tau: float, plant: str
) -> list[float]:
    """:func:`linearised_moves` on Python floats: per period F (2), J_v (4, row-major),
    J_om (2), J_psi (2), flattened."""
    exact = plant == "exact"
    if not exact:
        _check_plant(plant)
    out: list[float] = []
    for psi, (vx, vy, om) in zip(headings, nus, strict=True):
        c, s = math.cos(psi), math.sin(psi)
        jx = jy = 0.0
        if exact:
            t = om * tau
            a, b = _arc1(t)
            da, db = _arc_slope1(t)
            p, q = tau * (c * a - s * b), tau * (s * a + c * b)
            dwx, dwy = da * vx - db * vy, db * vx + da * vy
            jx = tau * tau * (c * dwx - s * dwy)
            jy = tau * tau * (s * dwx + c * dwy)
        else:
            p, q = tau * c, tau * s
        fx, fy = p * vx - q * vy, q * vx + p * vy
        out += (fx, fy, p, -q, q, p, jx, jy, -fy, fx)
    return out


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
