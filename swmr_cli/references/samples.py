"""Reference trajectories: read and resample ``t,x,y,psi`` CSV files; windows of the
planner's grid."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from ..bounds import MAX_COORDINATE, MAX_HEADING, MAX_SPEED, MAX_STEPS
from ..errors import ReferenceFileError
from ..kinematics import Array

COLUMNS = ("t", "x", "y", "psi")


def unwrap_psi(data: Array) -> tuple[Array, list[int]]:
    """Unwrap the heading of (t, x, y, psi) rows: a jump above pi between two samples is a
    wrap (as ROS and WPILib export yaw in (-pi, pi]) and is taken the short way.

    Returns:
        The rows with psi unwrapped (a copy), and the indices of the rows after each wrap.
    """
    psi = data[:, 3]
    jumps = np.flatnonzero(np.abs(np.diff(psi)) > math.pi) + 1
    out = np.array(data, dtype=float, copy=True)
    if jumps.size:
        out[:, 3] = np.unwrap(psi)
    return out, jumps.tolist()


def read_reference(path: str | Path, unwrap: bool = True) -> Array:
    """Read a reference CSV with header ``t,x,y,psi`` (world frame).

    Args:
        path: The file.
        unwrap: Read a heading jump above pi between samples as a wrap and unwrap it
            (:func:`unwrap_psi`); False keeps psi as written (a reference that really turns
            more than pi per sample).

    Returns:
        Array of shape (S, 4): t [s], x [m], y [m], psi [rad].

    Raises:
        ReferenceFileError: naming the file, the row/column and the fix (also for values
            beyond the physical bounds ``MAX_COORDINATE`` and ``MAX_HEADING``, or a speed
            above ``MAX_SPEED`` between two samples).
    """
    src = str(Path(path))
    data = _numbers(_rows(Path(path)), src)
    _check_motion(data, src)
    return unwrap_psi(data)[0] if unwrap else data


def _rows(p: Path) -> list[list[str]]:
    """The non-blank CSV rows of a reference file (the header first)."""
    src = str(p)
    try:
        text = p.read_text(encoding="utf-8-sig")  # a spreadsheet's byte-order mark is fine
    except FileNotFoundError:
        raise ReferenceFileError("file not found; check the path", source=src) from None
    except (OSError, UnicodeDecodeError) as err:
        raise ReferenceFileError(f"cannot read: {err}", source=src) from None
    rows = [r for r in csv.reader(text.splitlines()) if r and any(c.strip() for c in r)]
    if not rows:
        raise ReferenceFileError("empty file; write a t,x,y,psi header and rows", source=src)
    return rows


def _numbers(rows: list[list[str]], src: str) -> Array:
    """The t, x, y, psi columns (found by the header's names) as finite numbers within the
    physical bounds, shape (S, 4)."""
    header = [c.strip() for c in rows[0]]
    twice = sorted({c for c in header if header.count(c) > 1 and c in COLUMNS})
    if twice:
        raise ReferenceFileError(
            f"column(s) {', '.join(twice)} appear twice; keep one of each",
            source=src,
            field="header",
        )
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise ReferenceFileError(
            f"missing column(s) {', '.join(missing)}; the header must include t,x,y,psi",
            source=src,
            field="header",
        )
    idx = [header.index(c) for c in COLUMNS]
    data = np.empty((len(rows) - 1, 4))
    for i, r in enumerate(rows[1:], start=2):
        for j, (col, name) in enumerate(zip(idx, COLUMNS, strict=True)):
            where = f"line {i}, column {name}"
            try:
                v = float(r[col])
            except (IndexError, ValueError):
                raise ReferenceFileError(
                    "not a number; every row needs numeric t,x,y,psi", source=src, field=where
                ) from None
            if not math.isfinite(v):
                raise ReferenceFileError(
                    f"{v} is not finite; replace NaN/inf with a value", source=src, field=where
                )
            bound, unit = _BOUNDS.get(name, (math.inf, ""))
            if abs(v) > bound:
                raise ReferenceFileError(
                    f"{v!r} is beyond the physical bound |{name}| <= {bound:g} {unit}; check "
                    "the units and the file",
                    source=src,
                    field=where,
                )
            data[i - 2, j] = v
    return data


def _check_motion(data: Array, src: str) -> None:
    """At least 2 samples, t increasing strictly, no speed above ``MAX_SPEED``."""
    if data.shape[0] < 2:
        raise ReferenceFileError("needs at least 2 samples", source=src)
    dt = np.diff(data[:, 0])
    if np.any(dt <= 0):
        bad = int(np.argmax(dt <= 0)) + 3
        raise ReferenceFileError(
            "t must increase strictly; sort the rows or remove duplicates",
            source=src,
            field=f"line {bad}, column t",
        )
    step = np.hypot(np.diff(data[:, 1]), np.diff(data[:, 2]))
    fast = np.flatnonzero(step > MAX_SPEED * dt)
    if fast.size:
        at = int(fast[0])
        dx, dy = np.abs(data[at + 1, 1:3] - data[at, 1:3])
        column = "x" if dx >= dy else "y"
        raise ReferenceFileError(
            f"moves {step[at]:.6g} m in {dt[at]:.6g} s from the line before, faster than "
            f"{MAX_SPEED:g} m/s; check the units, the times and the file",
            source=src,
            field=f"line {at + 3}, column {column}",
        )


_BOUNDS = {
    "x": (MAX_COORDINATE, "m"),
    "y": (MAX_COORDINATE, "m"),
    "psi": (MAX_HEADING, "rad"),
}


def resample(data: Array, tau: float) -> Array:
    """Resample (t, x, y, psi) rows onto t_0 + k*tau by linear interpolation.

    Returns:
        Array of shape (T+1, 4) covering [t_0, t_end] (the last sample at or before t_end).

    Raises:
        ReferenceFileError: when it would take more than ``MAX_STEPS`` steps.
    """
    t0, t1 = float(data[0, 0]), float(data[-1, 0])
    steps = (t1 - t0) / tau
    if not steps <= MAX_STEPS:
        raise ReferenceFileError(
            f"spans {steps:.3g} steps of planner.tau; at most {MAX_STEPS} per run: plan a "
            "shorter reference or use a larger tau",
            field="t",
        )
    T = math.floor(steps + 1e-9)
    t = t0 + tau * np.arange(T + 1)
    cols = [np.interp(t, data[:, 0], data[:, j]) for j in (1, 2, 3)]
    return np.column_stack([t, *cols])


def window(samples: Array, k: int, K: int) -> Array:
    """Reference poses at steps k..k+K, held at the last pose beyond the end, shape (K+1, 3)."""
    idx = np.minimum(np.arange(k, k + K + 1), samples.shape[0] - 1)
    return samples[idx, 1:4]


BEZIER_POINTS = ((0.0, 0.0), (0.75, 0.25), (0.25, 0.75), (1.25, -1.0), (1.0, 0.0))


def bezier(points: Array, s: Array) -> tuple[Array, Array]:
    """Bezier curve and its derivative with respect to s in [0, 1]."""
    P = np.asarray(points, dtype=float)
    n = P.shape[0] - 1
    s = np.asarray(s, dtype=float)[:, None]
    pos = sum(math.comb(n, i) * (1 - s) ** (n - i) * s**i * P[i] for i in range(n + 1))
    dP = n * np.diff(P, axis=0)
    vel = sum(math.comb(n - 1, i) * (1 - s) ** (n - 1 - i) * s**i * dP[i] for i in range(n))
    return np.asarray(pos), np.asarray(vel)


def arc_length(points: Array, s: Array, nodes: int = 20) -> Array:
    """Arc length of the Bezier curve from 0 to each s (Gauss-Legendre per interval) [m]."""
    x, w = np.polynomial.legendre.leggauss(nodes)
    s = np.asarray(s, dtype=float)
    lo, hi = s[:-1], s[1:]
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    pts = (mid[:, None] + half[:, None] * x[None, :]).ravel()
    _, vel = bezier(points, pts)
    speed = np.hypot(vel[:, 0], vel[:, 1]).reshape(lo.size, nodes)
    pieces = half * (speed @ w)
    return np.concatenate([[0.0], np.cumsum(pieces)])


def paper_bezier(duration: float = 1.0, samples: int = 101, turns: float = 1.0) -> Array:
    """The reference of Section IV-A.

    Five control points, ``samples`` samples uniform in the Bezier parameter over ``duration``,
    heading rising from 0 to 2*pi*turns with the square of the normalised arc length.

    Returns:
        Array of shape (samples, 4): t [s], x [m], y [m], psi [rad].
    """
    s = np.linspace(0.0, 1.0, samples)
    pos, _ = bezier(np.array(BEZIER_POINTS), s)
    L = arc_length(np.array(BEZIER_POINTS), s)
    psi = 2 * math.pi * turns * (L / L[-1]) ** 2
    return np.column_stack([duration * s, pos, psi])


def load_samples(
    path: Path,
    tau: float,
    unwrap: bool = True,
    notes: list[str] | None = None,
    pathplanner_settings: Path | None = None,
) -> Array:
    """A reference file on the planner's grid: a CSV resampled to ``tau``, a Choreo ``.traj``
    sampled every ``tau`` as ChoreoLib does, or a PathPlanner ``.path`` as the trajectory
    PathPlannerLib generates for it, sampled every ``tau`` by the library.

    A CSV's heading is unwrapped unless ``unwrap`` is False; where it wrapped is appended to
    ``notes`` (for the caller to print once its input checks pass, so that unusable input
    still ends in one line).

    Args:
        pathplanner_settings: A ``.path``'s robot config; default: the ``settings.json`` of
            the path's project (beside its ``paths`` folder).

    Raises:
        ReferenceFileError: naming the file, the line and the column.
    """
    try:
        if path.suffix.lower() == ".traj":
            from ..interop.choreo.traj import reference_samples

            return reference_samples(path, tau)
        if path.suffix.lower() == ".path":
            from ..interop.pathplanner.path import settings_for
            from ..interop.pathplanner.reference import reference_samples as path_samples

            settings = settings_for(path, pathplanner_settings, ReferenceFileError)
            return path_samples(path, tau, settings)
        return resample(load_rows(path, unwrap, notes), tau)
    except ReferenceFileError as e:
        e.source = e.source or str(path)
        raise


def load_rows(path: Path, unwrap: bool = True, notes: list[str] | None = None) -> Array:
    """A reference CSV's (t, x, y, psi) rows as written, the heading unwrapped unless
    ``unwrap`` is False (where it wrapped is appended to ``notes``, see :func:`load_samples`).

    Raises:
        ReferenceFileError: naming the file, the line and the column.
    """
    data = read_reference(path, unwrap=False)
    if unwrap:
        data, wraps = unwrap_psi(data)
        if wraps and notes is not None:
            notes.append(
                f"{path}: psi jumps by more than pi between samples at {len(wraps)} line(s) "
                f"(first: line {wraps[0] + 2}); read as a wrapped yaw and unwrapped "
                "(--no-unwrap keeps it as written)"
            )
    return data


def heading_in_degrees(samples: Array, spin_ceiling: float) -> str | None:
    """A warning when a reference's heading turns so fast all along that it reads as degrees:
    its turn rate beyond three times what the robot can spin (``spin_ceiling`` [rad/s], e.g.
    from its wheel-speed limit) in nine of ten periods, and within it once read as degrees.

    Args:
        samples: The reference on the planner's grid, rows (t, x, y, psi).
    """
    if samples.shape[0] < 3 or not math.isfinite(spin_ceiling) or spin_ceiling <= 0.0:
        return None
    rate = np.abs(np.diff(samples[:, 3]) / np.diff(samples[:, 0]))
    if float(np.mean(rate > 3.0 * spin_ceiling)) < 0.9:
        return None
    median = float(np.median(rate))
    if not median * math.pi / 180.0 <= spin_ceiling:
        return None
    return (
        f"the reference's heading turns at a median {median:.4g} rad/s, beyond what the robot "
        f"can spin ({spin_ceiling:.4g} rad/s) in {100 * float(np.mean(rate > spin_ceiling)):.0f} "
        "% of its periods: is psi in degrees? swmr reads radians (multiply by pi/180)"
    )
