"""What every reference generator shares: its options checked (one-line errors naming the
option), the time grid, and the heading profiles (fixed, tangent, spinning)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..errors import SwmrError
from ..kinematics import Array

HEADINGS = ("fixed", "tangent", "spinning")
"""Heading profiles every generator accepts (``paper_bezier`` also accepts ``"paper"``)."""


MAX_SAMPLES = 10_000_000
"""Upper bound on the number of samples of one reference (guards against a tiny ``dt``)."""


DEFAULT_DT = 0.01


DEFAULT_SPIN_RATE = math.pi / 2


# A final interval shorter than this fraction of dt is merged into the previous one, so that
# duration/dt that is an integer up to rounding does not produce a near-duplicate last sample.
_SNAP = 1e-6


# Speeds below this fraction of the path's peak speed count as "stationary" for ``tangent``.
_STATIONARY = 1e-9


def _number(field: str, value: object) -> float:
    """A finite float from an int/float/numpy scalar or a numeric string (as the CLI passes)."""
    if isinstance(value, bool):
        raise SwmrError(f"expected a number, got {value!r}; pass e.g. {field}=1.0", field=field)
    if isinstance(value, str):
        try:
            out = float(value.strip())
        except ValueError:
            raise SwmrError(
                f"{value!r} is not a number; pass e.g. {field}=1.0", field=field
            ) from None
    elif isinstance(value, int | float | np.integer | np.floating):
        out = float(value)
    else:
        raise SwmrError(
            f"expected a number, got {type(value).__name__}; pass e.g. {field}=1.0", field=field
        )
    if not math.isfinite(out):
        raise SwmrError(f"{out} is not finite; pass a finite number", field=field)
    return out


def _positive(field: str, value: object, unit: str) -> float:
    """A finite, strictly positive float."""
    out = _number(field, value)
    if out <= 0:
        raise SwmrError(f"must be > 0 {unit}, got {out:g}; pass a positive value", field=field)
    return out


def _count(field: str, value: object, minimum: int) -> int:
    """An integer >= ``minimum`` (an integral float or numeric string is accepted)."""
    out = _number(field, value)
    if not out.is_integer():
        raise SwmrError(f"must be a whole number, got {out:g}", field=field)
    if out < minimum:
        raise SwmrError(f"must be at least {minimum}, got {int(out)}", field=field)
    if out > MAX_SAMPLES:
        raise SwmrError(f"must be at most {MAX_SAMPLES}, got {int(out)}", field=field)
    return int(out)


def _heading_name(value: object, allowed: Sequence[str]) -> str:
    if not isinstance(value, str) or value.strip() not in allowed:
        raise SwmrError(
            f"unknown heading profile {value!r}; use one of {', '.join(allowed)}", field="heading"
        )
    return value.strip()


def _time_grid(duration: float, dt: float) -> Array:
    """Sample times 0, dt, 2*dt, ... and exactly ``duration`` at the end [s].

    When ``duration`` is not a multiple of ``dt`` the final interval is shorter than ``dt``.
    """
    ratio = duration / dt
    if ratio + 2 > MAX_SAMPLES:
        raise SwmrError(
            f"duration/dt = {ratio:.3g} gives more than {MAX_SAMPLES} samples; increase dt",
            field="dt",
        )
    n = math.floor(ratio + 1e-9)
    t = dt * np.arange(n + 1, dtype=float)
    if duration - t[-1] > _SNAP * dt:
        t = np.append(t, duration)
    else:
        t[-1] = duration
    if t.size < 2:  # pragma: no cover - duration > 0 always gives two samples
        t = np.array([0.0, duration])
    return t


def _tangent(vel: Array) -> Array:
    """Direction of travel, atan2 of the velocity, unwrapped [rad].

    Where the speed is (numerically) zero the previous heading is kept; stationary samples at the
    start take the first heading of motion (0 if the path never moves).
    """
    speed = np.hypot(vel[:, 0], vel[:, 1])
    peak = float(speed.max()) if speed.size else 0.0
    moving = speed > _STATIONARY * peak if peak > 0 else np.zeros(speed.shape, dtype=bool)
    if not moving.any():
        return np.zeros(speed.shape)
    ang = np.arctan2(vel[:, 1], vel[:, 0])
    # forward-fill the last moving index, then back-fill the leading stationary samples
    idx = np.where(moving, np.arange(speed.size), -1)
    idx = np.maximum.accumulate(idx)
    idx[idx < 0] = int(np.argmax(moving))
    return np.asarray(np.unwrap(ang[idx]), dtype=float)


def _apply_heading(
    t: Array,
    pos: Array,
    vel: Array,
    heading: str,
    heading_value: object,
    spin_rate: object,
) -> Array:
    """Assemble the (S, 4) reference from times, positions, velocities and a heading profile."""
    if heading == "tangent":
        if heading_value is not None:
            raise SwmrError(
                "only used by the fixed and spinning headings; drop it or choose one of those",
                field="heading_value",
            )
        psi = _tangent(vel)
    else:
        psi0 = 0.0 if heading_value is None else _number("heading_value", heading_value)
        if heading == "fixed":
            psi = np.full(t.shape, psi0)
        else:  # spinning
            rate = DEFAULT_SPIN_RATE if spin_rate is None else _number("spin_rate", spin_rate)
            psi = psi0 + rate * t
    if heading != "spinning" and spin_rate is not None:
        raise SwmrError(
            "only used by the spinning heading; drop it or pass heading=spinning",
            field="spin_rate",
        )
    return np.column_stack([t, pos, psi]).astype(float)


def _waypoints(value: object) -> Array:
    """Waypoints as an (N, 2) float array from pairs, an array, or a ``"x,y;x,y;..."`` string."""
    field = "waypoints"
    example = "e.g. [(0, 0), (1, 0), (1, 1)] or '0,0;1,0;1,1'"
    if isinstance(value, str):
        try:
            rows: object = [[float(c) for c in p.split(",")] for p in value.split(";") if p.strip()]
        except ValueError:
            raise SwmrError(
                f"cannot parse {value!r}; write x,y pairs, {example}", field=field
            ) from None
    else:
        rows = value
    try:
        P = np.asarray(rows, dtype=float)
    except (TypeError, ValueError):
        raise SwmrError(f"expected a list of (x, y) pairs, {example}", field=field) from None
    if P.ndim != 2 or P.shape[1] != 2:
        raise SwmrError(f"expected a list of (x, y) pairs, {example}", field=field)
    if P.shape[0] < 2:
        raise SwmrError(f"needs at least 2 waypoints, got {P.shape[0]}; {example}", field=field)
    if not np.all(np.isfinite(P)):
        bad = int(np.argmax(~np.all(np.isfinite(P), axis=1)))
        raise SwmrError(f"waypoint {bad} is not finite; replace NaN/inf", field=field)
    seg = np.hypot(*np.diff(P, axis=0).T)
    if np.any(seg == 0):
        bad = int(np.argmax(seg == 0))
        raise SwmrError(
            f"waypoints {bad} and {bad + 1} are the same point; remove the repeat", field=field
        )
    return P
