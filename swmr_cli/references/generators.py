"""Reference generators of `swmr ref`: line, circle, lemniscate, polyline, moving-icr,
paper-bezier."""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Sequence

import numpy as np

from ..errors import SwmrError
from ..kinematics import Array
from .profiles import (
    DEFAULT_DT,
    HEADINGS,
    MAX_SAMPLES,
    _apply_heading,
    _count,
    _heading_name,
    _number,
    _positive,
    _time_grid,
    _waypoints,
)
from .samples import BEZIER_POINTS, bezier
from .samples import paper_bezier as bezier_samples

__all__ = [
    "ALIASES",
    "GENERATORS",
    "HEADINGS",
    "MAX_SAMPLES",
    "circle",
    "generate",
    "lemniscate",
    "line",
    "moving_icr",
    "paper_bezier",
    "polyline",
    "to_csv_text",
]


def line(
    length: float = 1.0,
    heading_angle: float = 0.0,
    duration: float = 2.0,
    dt: float = DEFAULT_DT,
    heading: str = "fixed",
    heading_value: float | None = None,
    spin_rate: float | None = None,
) -> Array:
    """Straight line from the origin at constant speed ``length / duration``.

    Args:
        length: Distance travelled [m], > 0.
        heading_angle: Direction of the line in the world frame [rad], counter-clockwise from x.
        duration: Time to travel it [s], > 0.
        dt: Sample period [s], > 0.
        heading: Heading profile: ``fixed``, ``tangent`` or ``spinning``.
        heading_value: ``fixed``: the heading; ``spinning``: the initial heading [rad]; default 0.
        spin_rate: ``spinning`` only: heading rate [rad/s], default pi/2.

    Returns:
        Array of shape (S, 4): t [s], x [m], y [m], psi [rad].

    Raises:
        SwmrError: for an invalid option, ``field`` naming it.
    """
    L = _positive("length", length, "m")
    a = _number("heading_angle", heading_angle)
    T = _positive("duration", duration, "s")
    h = _heading_name(heading, HEADINGS)
    t = _time_grid(T, _positive("dt", dt, "s"))
    u = np.array([math.cos(a), math.sin(a)])
    pos = (L * t / T)[:, None] * u
    vel = np.tile(L / T * u, (t.size, 1))
    return _apply_heading(t, pos, vel, h, heading_value, spin_rate)


def circle(
    radius: float = 0.5,
    duration: float = 8.0,
    turns: float = 1.0,
    dt: float = DEFAULT_DT,
    heading: str = "tangent",
    heading_value: float | None = None,
    spin_rate: float | None = None,
) -> Array:
    """Circle through the origin, centre (0, radius), counter-clockwise at constant speed.

    The position is ``(r sin(phi), r (1 - cos(phi)))`` with ``phi = 2 pi turns t / duration``, so
    the ``tangent`` heading equals ``phi`` (it starts at 0 and rises by 2*pi per turn).

    Args:
        radius: Radius [m], > 0.
        duration: Time for all the turns [s], > 0.
        turns: Number of revolutions, > 0 (fractions allowed).
        dt: Sample period [s], > 0.
        heading: Heading profile: ``fixed``, ``tangent`` or ``spinning``.
        heading_value: ``fixed``: the heading; ``spinning``: the initial heading [rad]; default 0.
        spin_rate: ``spinning`` only: heading rate [rad/s], default pi/2.

    Returns:
        Array of shape (S, 4): t [s], x [m], y [m], psi [rad].

    Raises:
        SwmrError: for an invalid option, ``field`` naming it.
    """
    r = _positive("radius", radius, "m")
    T = _positive("duration", duration, "s")
    n = _positive("turns", turns, "turns")
    h = _heading_name(heading, HEADINGS)
    t = _time_grid(T, _positive("dt", dt, "s"))
    w = 2 * math.pi * n / T
    phi = w * t
    pos = np.column_stack([r * np.sin(phi), r * (1 - np.cos(phi))])
    vel = np.column_stack([r * w * np.cos(phi), r * w * np.sin(phi)])
    return _apply_heading(t, pos, vel, h, heading_value, spin_rate)


def lemniscate(
    size: float = 1.0,
    duration: float = 16.0,
    dt: float = DEFAULT_DT,
    heading: str = "tangent",
    heading_value: float | None = None,
    spin_rate: float | None = None,
) -> Array:
    """Figure eight (lemniscate of Gerono), one full loop starting and ending at the origin.

    The position is ``(a sin(theta), a sin(theta) cos(theta))`` with ``a = size`` and
    ``theta = 2 pi t / duration``: the curve spans x in [-size, size] and y in [-size/2, size/2],
    crosses itself at the origin (at t = 0, duration/2 and duration), leaves it at +45 degrees
    (the right lobe is run counter-clockwise, the left one clockwise), and its speed never
    vanishes. The parameter is uniform in time, so the speed is not constant.

    Args:
        size: Half-width of the figure along x [m], > 0.
        duration: Time for the loop [s], > 0.
        dt: Sample period [s], > 0.
        heading: Heading profile: ``fixed``, ``tangent`` or ``spinning``.
        heading_value: ``fixed``: the heading; ``spinning``: the initial heading [rad]; default 0.
        spin_rate: ``spinning`` only: heading rate [rad/s], default pi/2.

    Returns:
        Array of shape (S, 4): t [s], x [m], y [m], psi [rad].

    Raises:
        SwmrError: for an invalid option, ``field`` naming it.
    """
    a = _positive("size", size, "m")
    T = _positive("duration", duration, "s")
    h = _heading_name(heading, HEADINGS)
    t = _time_grid(T, _positive("dt", dt, "s"))
    w = 2 * math.pi / T
    th = w * t
    pos = np.column_stack([a * np.sin(th), 0.5 * a * np.sin(2 * th)])
    vel = np.column_stack([a * w * np.cos(th), a * w * np.cos(2 * th)])
    return _apply_heading(t, pos, vel, h, heading_value, spin_rate)


def polyline(
    waypoints: Sequence[tuple[float, float]] | Array | str = ((0.0, 0.0), (1.0, 0.0)),
    speed: float = 0.5,
    dt: float = DEFAULT_DT,
    heading: str = "tangent",
    heading_value: float | None = None,
    spin_rate: float | None = None,
) -> Array:
    """Piecewise-linear path through the waypoints at constant speed.

    The duration is the total length divided by ``speed``. Samples are at t = 0, dt, 2*dt, ...
    plus one final sample exactly at the last waypoint at t = duration, so the final interval may
    be shorter than ``dt`` (t still increases strictly). Interior waypoints are sampled only when
    they fall on the dt grid; otherwise the nearest samples are within ``speed * dt / 2`` of them
    along the path. At a sample exactly on an interior waypoint the ``tangent`` heading is that of
    the outgoing segment; the heading steps at the corners (by the turn angle, in (-pi, pi]).

    Args:
        waypoints: At least 2 (x, y) points [m], consecutive points distinct; a sequence of pairs,
            an (N, 2) array, or a string ``"x0,y0;x1,y1;..."``.
        speed: Path speed [m/s], > 0.
        dt: Sample period [s], > 0.
        heading: Heading profile: ``fixed``, ``tangent`` or ``spinning``.
        heading_value: ``fixed``: the heading; ``spinning``: the initial heading [rad]; default 0.
        spin_rate: ``spinning`` only: heading rate [rad/s], default pi/2.

    Returns:
        Array of shape (S, 4): t [s], x [m], y [m], psi [rad].

    Raises:
        SwmrError: for an invalid option, ``field`` naming it.
    """
    P = _waypoints(waypoints)
    v = _positive("speed", speed, "m/s")
    h = _heading_name(heading, HEADINGS)
    step = _positive("dt", dt, "s")
    d = np.diff(P, axis=0)
    seg = np.hypot(d[:, 0], d[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    t = _time_grid(float(cum[-1]) / v, step)
    s = np.minimum(v * t, cum[-1])
    i = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, seg.size - 1)
    frac = (s - cum[i]) / seg[i]
    pos = P[i] + frac[:, None] * d[i]
    pos[-1] = P[-1]
    vel = v * d[i] / seg[i][:, None]
    return _apply_heading(t, pos, vel, h, heading_value, spin_rate)


#: Sub-steps per sample of moving-icr's integration (trapezoid rule on the exact heading).
_ICR_SUBSTEPS = 64


def moving_icr(
    waypoints: Sequence[tuple[float, float]] | Array | str = (
        (-0.6275, -0.1675),
        (-0.0275, -0.1675),
    ),
    spin_rate: float = 1.5,
    duration: float = 1.5,
    dt: float = DEFAULT_DT,
    heading_value: float | None = None,
) -> Array:
    """A turn whose instantaneous centre of rotation (ICR) sweeps along a line in the chassis.

    The robot turns at the constant rate omega = ``spin_rate`` about the point c(t) of the
    chassis frame, which moves at constant speed from the first waypoint to the second: the
    body velocity is (vx, vy) = (omega * c_y, -omega * c_x), integrated into world poses from
    the origin. A wheel at d_n on that line has the velocity omega * (c_y - d_y, d_x - c_x),
    which passes through zero as c crosses it and comes out reversed along the same line: the
    case for reversing a drive instead of steering it through pi. The default sweeps 0.6 m
    along the chassis x axis through the rear-right wheel of ``layouts/imoro.toml``
    (-0.3275, -0.1675) m at 1.5 rad/s in 1.5 s.

    Args:
        waypoints: The ICR's start and end in the chassis frame (x forward, y left) [m]; two
            distinct points, as for ``polyline``.
        spin_rate: omega [rad/s], nonzero.
        duration: Time for the ICR's travel [s], > 0.
        dt: Sample period [s], > 0.
        heading_value: Initial heading [rad]; default 0.

    Returns:
        Array of shape (S, 4): t [s], x [m], y [m], psi [rad].

    Raises:
        SwmrError: for an invalid option, ``field`` naming it.
    """
    P = _waypoints(waypoints)
    if P.shape[0] != 2:
        raise SwmrError(
            f"the ICR moves along one line: give 2 points (start and end), got {P.shape[0]}",
            field="waypoints",
        )
    omega = _number("spin_rate", spin_rate)
    if omega == 0.0:
        raise SwmrError("must be nonzero (the robot turns about the ICR)", field="spin_rate")
    T = _positive("duration", duration, "s")
    t = _time_grid(T, _positive("dt", dt, "s"))
    psi0 = 0.0 if heading_value is None else _number("heading_value", heading_value)
    # a fine grid between samples; the heading is exact, the position a trapezoid sum
    fine = t[:-1, None] + np.diff(t)[:, None] * np.linspace(0.0, 1.0, _ICR_SUBSTEPS + 1)[None]
    s = np.concatenate([fine[:, :-1].ravel(), t[-1:]])
    c = P[0] + (s / T)[:, None] * (P[1] - P[0])
    psi = psi0 + omega * s
    vx, vy = omega * c[:, 1], -omega * c[:, 0]
    world = np.column_stack(
        [np.cos(psi) * vx - np.sin(psi) * vy, np.sin(psi) * vx + np.cos(psi) * vy]
    )
    steps = 0.5 * (world[1:] + world[:-1]) * np.diff(s)[:, None]
    pos = np.concatenate([np.zeros((1, 2)), np.cumsum(steps, axis=0)])[::_ICR_SUBSTEPS]
    return np.column_stack([t, pos, psi0 + omega * t]).astype(float)


def paper_bezier(
    duration: float = 1.0,
    samples: int | None = None,
    dt: float | None = None,
    turns: float | None = None,
    heading: str = "paper",
    heading_value: float | None = None,
    spin_rate: float | None = None,
) -> Array:
    """The reference of Section IV-A (:func:`.samples.paper_bezier`) with headings.

    Samples are uniform in the Bezier parameter (so the path speed is not constant). With no
    options this is exactly ``bezier_samples()``: 101 samples over 1 s.

    Args:
        duration: Time for the curve [s], > 0.
        samples: Number of samples, >= 2; default 101 (or from ``dt``). Not with ``dt``.
        dt: Sample period [s], > 0; ``duration`` must be a whole multiple of it. Not with
            ``samples``.
        turns: ``paper`` only: total heading rotation in turns (2*pi*turns rad), default 1.
        heading: ``paper`` (heading rising from 0 to 2*pi*turns with the square of the normalised
            arc length), ``fixed``, ``tangent`` or ``spinning``.
        heading_value: ``fixed``: the heading; ``spinning``: the initial heading [rad]; default 0.
        spin_rate: ``spinning`` only: heading rate [rad/s], default pi/2.

    Returns:
        Array of shape (S, 4): t [s], x [m], y [m], psi [rad].

    Raises:
        SwmrError: for an invalid option, ``field`` naming it.
    """
    T = _positive("duration", duration, "s")
    h = _heading_name(heading, ("paper", *HEADINGS))
    if samples is not None and dt is not None:
        raise SwmrError("give either samples or dt, not both", field="dt")
    if dt is not None:
        step = _positive("dt", dt, "s")
        ratio = T / step
        if abs(ratio - round(ratio)) > 1e-6 * max(1.0, ratio) or round(ratio) < 1:
            raise SwmrError(
                f"duration {T:g} s is not a whole multiple of dt; pick a dt that divides it "
                "(the curve is sampled uniformly in its parameter) or pass samples",
                field="dt",
            )
        n = _count("dt", round(ratio) + 1, 2)
    else:
        n = 101 if samples is None else _count("samples", samples, 2)
    if h != "paper" and turns is not None:
        raise SwmrError(
            "only used by the paper heading; drop it or leave heading unset", field="turns"
        )
    k = 1.0 if turns is None else _number("turns", turns)
    ref = bezier_samples(duration=T, samples=n, turns=k)
    if h == "paper":
        for name, val in (("heading_value", heading_value), ("spin_rate", spin_rate)):
            if val is not None:
                raise SwmrError(
                    "not used by the paper heading; drop it or choose another heading",
                    field=name,
                )
        return ref
    _, dpos = bezier(np.array(BEZIER_POINTS), ref[:, 0] / T)
    return _apply_heading(ref[:, 0], ref[:, 1:3], dpos / T, h, heading_value, spin_rate)


GENERATORS: dict[str, Callable[..., Array]] = {
    "paper-bezier": paper_bezier,
    "line": line,
    "circle": circle,
    "lemniscate": lemniscate,
    "polyline": polyline,
    "moving-icr": moving_icr,
}
"""Generator name (as the CLI spells it) -> function taking keyword options."""


#: Old generator names that still work for a release: old name -> current name. ``sweep``
#: became ``moving-icr`` when ``swmr sweep`` became the parameter sweep.
ALIASES: dict[str, str] = {"sweep": "moving-icr"}


def generate(name: str, **options: object) -> Array:
    """Run the generator ``name`` with keyword ``options``.

    Args:
        name: A key of :data:`GENERATORS` (or an old name of :data:`ALIASES`).
        **options: The generator's keyword options (numbers may be numeric strings).

    Returns:
        Array of shape (S, 4): t [s], x [m], y [m], psi [rad].

    Raises:
        SwmrError: ``field="NAME"`` for an unknown generator; ``field=<option>`` for an unknown
            option or an invalid value.
    """
    fn = GENERATORS.get(ALIASES.get(name, name))
    if fn is None:
        raise SwmrError(
            f"unknown generator {name!r}; use one of {', '.join(GENERATORS)}", field="NAME"
        )
    known = list(inspect.signature(fn).parameters)
    for key in options:
        if key not in known:
            raise SwmrError(
                f"unknown option for {name}; known options: {', '.join(known)}", field=key
            )
    return fn(**options)


def to_csv_text(ref: Array) -> str:
    """Render a reference as CSV text: header ``t,x,y,psi``, 9 decimals, newline-terminated.

    Args:
        ref: Array of shape (S, 4): t [s], x [m], y [m], psi [rad].

    Returns:
        The CSV text, byte-identical to what ``swmr ref`` writes.
    """
    data = np.asarray(ref, dtype=float)
    if data.ndim != 2 or data.shape[1] != 4:
        raise SwmrError(f"expected an (S, 4) array of t,x,y,psi, got shape {data.shape}")
    lines = ["t,x,y,psi"] + [",".join(f"{v:.9f}" for v in row) for row in data]
    return "\n".join(lines) + "\n"
