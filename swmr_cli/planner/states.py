"""States handed to the planner, checked: shapes, finiteness, physical bounds."""

from __future__ import annotations

import math

import numpy as np

from .. import kernels
from ..bounds import MAX_COORDINATE, MAX_HEADING, MAX_SPEED
from ..errors import StateError
from ..terms import Array

#: The bounds of a pose's (x, y, psi) [m, m, rad] and of a velocity's (vx, vy, omega)
#: [m/s, m/s, rad/s] (:mod:`swmr_cli.bounds`).
POSE_BOUNDS = np.array([MAX_COORDINATE, MAX_COORDINATE, MAX_HEADING])


VELOCITY_BOUNDS = np.full(3, MAX_SPEED)


def check_window(pose: object, reference: object, K: int) -> tuple[Array, Array]:
    """A pose (3,) and a reference window (K+1, 3) as finite float arrays within the physical
    bounds (|x|, |y| <= 1e6 m, |psi| <= 1e6 rad).

    Raises:
        StateError: a wrong shape, a value that is not finite or one beyond its bound.
    """
    try:
        p = np.asarray(pose, dtype=float)
        r = np.asarray(reference, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise StateError("pose and reference must be numbers (x, y, psi)") from None
    if p.shape != (3,) or r.shape != (K + 1, 3):
        raise StateError(
            f"pose must have shape (3,) and reference ({K + 1}, 3), got {p.shape} "
            f"and {r.shape}; pass x, y, psi and the horizon's K+1 reference poses"
        )
    # written so that NaN fails too
    if not _within(p, POSE_BOUNDS):
        raise StateError(_beyond("pose", p, POSE_BOUNDS))
    if not _within(r, POSE_BOUNDS):
        raise StateError(_beyond("reference", r, POSE_BOUNDS))
    return p, r


def _within(values: Array, bounds: Array) -> bool:
    """|v| <= bound for every entry of ``values`` (bounds per last axis); NaN fails."""
    C = kernels.compiled
    if C is not None:
        try:
            return bool(C.within(values, bounds))
        except kernels.REFUSED:  # not float64 or not contiguous: numpy below
            pass
    return bool((np.abs(values) <= bounds).all())


def _beyond(name: str, values: Array, bounds: Array) -> str:
    """What a StateError says of the first entry of ``values`` that is not finite or beyond
    its bound (``bounds`` per last axis)."""
    bad = ~(np.abs(values) <= bounds)
    at = tuple(int(i) for i in np.argwhere(bad)[0])
    where = name + "".join(f"[{i}]" for i in at)
    value = float(values[at])
    if not math.isfinite(value):
        return f"{where} is not finite; pass finite values"
    limit = float(np.broadcast_to(bounds, values.shape)[at])
    return f"{where} = {value:.6g} is beyond the physical bound {limit:g}; check the units"


def _vector(value: object, size: int, name: str, bound: float | Array) -> Array:
    """A finite float vector of ``size`` entries within ``bound`` (per entry), or a
    StateError naming ``name``."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise StateError(f"{name} must be {size} numbers") from None
    if arr.shape != (size,):
        raise StateError(f"{name} must have shape ({size},), got {arr.shape}")
    bounds = np.broadcast_to(np.asarray(bound, dtype=float), (size,))
    if not (np.abs(arr) <= bounds).all():
        raise StateError(_beyond(name, arr, bounds))
    return arr


def continued_yaw(pose: Array, last: float) -> Array:
    """``pose`` (x [m], y [m], psi [rad]) with its yaw continued from ``last`` [rad]: odometry
    wraps it to (-pi, pi], the planner needs it continuous. The pose itself is returned, bits
    untouched, when there is nothing to unwrap (a jump of at most pi)."""
    psi = float(pose[2])
    if abs(psi - last) > math.pi:
        pose = pose.copy()
        pose[2] = psi + 2.0 * math.pi * round((last - psi) / (2.0 * math.pi))
    return pose
