"""Choreo `.traj` trajectories as references: read, and sampled as ChoreoLib's `sample_at` does."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ...bounds import MAX_STEPS
from ...errors import ReferenceFileError, SwmrError
from ...terms import Array
from .files import CLOSE, FIELDS, SNAP, _check_version, _finite, _read_json


@dataclass(frozen=True)
class ChoreoTrajectory:
    """The swerve samples of a ``.traj`` file.

    Attributes:
        name: The file's ``name``.
        samples: One row per sample, columns :data:`FIELDS` (t [s], x, y [m], heading [rad],
            vx, vy [m/s, field frame], omega [rad/s], ax, ay [m/s^2], alpha [rad/s^2]); the
            heading is unwrapped (continuous), t does not decrease.
        config: ``trajectory.config`` as read (numbers), or None.
        source: The file it came from.
        forces: The samples' module forces fx, fy, shape (S, 4, 2) [N], field frame, Choreo's
            order FL, BL, BR, FR; None unless every sample has four finite of each.
    """

    name: str
    samples: Array
    config: dict[str, Any] | None
    source: str
    forces: Array | None = None

    def column(self, name: str) -> Array:
        """One of :data:`FIELDS` as an array."""
        return np.asarray(self.samples[:, FIELDS.index(name)], dtype=float)


def read_traj(path: str | Path, error: type[SwmrError] = ReferenceFileError) -> ChoreoTrajectory:
    """Read a Choreo swerve trajectory (``.traj``, schema version 3).

    Args:
        path: The ``.traj`` file.
        error: The error class to raise (the caller's kind of input).

    Raises:
        SwmrError: of class ``error``: unreadable or malformed file, another schema version, a
            differential trajectory, no samples, a missing or non-finite sample field, or
            decreasing times; naming the file and the field.
    """
    p = Path(path)
    src = str(p)
    doc = _read_json(p, error)
    _check_version(doc, src, error)
    traj = doc.get("trajectory")
    if not isinstance(traj, dict):
        raise error("trajectory must be an object", source=src, field="trajectory")
    kind = traj.get("sampleType")
    if kind == "Differential":
        raise error(
            "a Differential (tank drive) trajectory; swmr reads Swerve trajectories only",
            source=src,
            field="trajectory.sampleType",
        )
    samples = traj.get("samples")
    if not isinstance(samples, list) or not samples:
        raise error(
            "no samples; generate the trajectory in Choreo first",
            source=src,
            field="trajectory.samples",
        )
    if kind not in ("Swerve", None):
        raise error(
            f'sampleType {kind!r}; expected "Swerve"', source=src, field="trajectory.sampleType"
        )
    data = np.empty((len(samples), len(FIELDS)))
    for i, sample in enumerate(samples):
        where = f"trajectory.samples[{i}]"
        if not isinstance(sample, dict):
            raise error("each sample must be an object", source=src, field=where)
        if "vl" in sample and "vx" not in sample:
            raise error(
                "a differential sample (vl, vr); swmr reads Swerve trajectories only",
                source=src,
                field=where,
            )
        for j, name in enumerate(FIELDS):
            v = _finite(sample.get(name))
            if v is None:
                raise error(
                    f"{name} is {sample.get(name)!r}; every sample needs a finite number {name}",
                    source=src,
                    field=f"{where}.{name}",
                )
            data[i, j] = v
        if i and data[i, 0] < data[i - 1, 0]:
            raise error(
                f"t = {float(data[i, 0])!r} follows t = {float(data[i - 1, 0])!r}; sample times "
                "must not decrease",
                source=src,
                field=f"{where}.t",
            )
    data[:, 3] = np.unwrap(data[:, 3])
    title = doc.get("name")
    forces = _forces(samples)
    config = traj.get("config")
    return ChoreoTrajectory(
        name=title if isinstance(title, str) else p.stem,
        samples=data,
        config=config if isinstance(config, dict) else None,
        source=src,
        forces=forces,
    )


def _forces(samples: list[Any]) -> Array | None:
    """fx, fy of every sample, shape (S, 4, 2), or None where one lacks four finite numbers of
    each (``forcesAvailable`` is no guide: Choreo writes balanced forces without it)."""
    out = np.empty((len(samples), 4, 2))
    for i, sample in enumerate(samples):
        for j, key in enumerate(("fx", "fy")):
            values = sample.get(key)
            if not isinstance(values, list) or len(values) != 4:
                return None
            numbers = [_finite(v) for v in values]
            if any(v is None for v in numbers):
                return None
            out[i, :, j] = numbers
    return out


def sample_at(traj: ChoreoTrajectory, times: Array, own_samples: bool = False) -> Array:
    """The trajectory at ``times``, interpolated as ChoreoLib's ``sample_at`` does.

    Before the first sample or after the last the sample itself is held; otherwise the state
    moves from the sample before t with its own acceleration (x + v tau + a tau^2 / 2,
    v + a tau), except that of two samples closer than :data:`CLOSE` the later is returned.
    At a sample's own time ChoreoLib moves there from the previous sample (the state at the
    end of the previous period); with ``own_samples`` the sample itself is taken there (and
    within :data:`SNAP` after it), the state just after that time. The two agree for a
    trajectory whose velocity is continuous (Choreo's, up to rounding); for a plan whose
    velocity steps at its samples, the sample is what a robot runs in that period.

    Args:
        traj: The trajectory.
        times: Times [s], any shape (flattened).
        own_samples: Take a sample itself at its own time (see above).

    Returns:
        Array of shape (len(times), 7): t, x, y, heading (unwrapped), vx, vy, omega (field
        frame) [s, m, m, rad, m/s, m/s, rad/s].
    """
    t = np.asarray(times, dtype=float).ravel()
    s = traj.samples
    ts = s[:, 0]
    out = np.empty((t.size, 7))
    out[:, 0] = t
    if own_samples:
        behind = np.clip(np.searchsorted(ts, t + SNAP, side="right") - 1, 0, ts.size - 1)
        h = np.where((t < ts[0]) | (t >= ts[-1] - SNAP), 0.0, np.maximum(t - ts[behind], 0.0))
        moving = np.ones(t.size, dtype=bool)
    else:
        low = np.searchsorted(ts, t, side="left")  # first sample at or after t
        ahead = np.minimum(low, ts.size - 1)
        behind = np.maximum(low - 1, 0)
        # the sample itself before the start, at the start, after the end, and when too close
        pick = np.where(t > ts[-1], ts.size - 1, np.where(low == 0, 0, ahead))
        out[:, 1:7] = s[pick][:, 1:7]
        gap = ts[ahead] - ts[behind]
        moving = (low > 0) & (t <= ts[-1]) & (gap >= CLOSE) & (ts.size > 1)
        h = t - ts[behind]
    b = s[behind[moving]]
    hh = h[moving][:, None]
    pos, vel, acc = b[:, 1:4], b[:, 4:7], b[:, 7:10]
    out[moving, 1:4] = pos + vel * hh + 0.5 * acc * hh * hh
    out[moving, 4:7] = vel + acc * hh
    return out


def grid(traj: ChoreoTrajectory, tau: float, error: type[SwmrError]) -> Array:
    """Times t_0 + k*tau from the first sample to the last (the last at or before it) [s]."""
    t0, t1 = float(traj.samples[0, 0]), float(traj.samples[-1, 0])
    steps = (t1 - t0) / tau
    if not steps <= MAX_STEPS:
        raise error(
            f"spans {steps:.3g} steps of planner.tau; at most {MAX_STEPS} per run",
            source=traj.source,
        )
    return np.asarray(t0 + tau * np.arange(math.floor(steps + 1e-9) + 1), dtype=float)


def reference_samples(path: str | Path, tau: float) -> Array:
    """A ``.traj`` as a reference for ``swmr plan``: (t, x, y, psi) every tau.

    The heading is unwrapped; samples of any spacing are interpolated at t_0 + k*tau as
    ChoreoLib's ``sample_at`` does (with each sample's acceleration).

    Returns:
        Array of shape (T+1, 4) [s, m, m, rad].

    Raises:
        ReferenceFileError: see :func:`read_traj`.
    """
    return traj_reference(read_traj(path, ReferenceFileError), tau)


def traj_reference(traj: ChoreoTrajectory, tau: float) -> Array:
    """A trajectory already read as a reference: (t, x, y, psi) every tau, as
    :func:`reference_samples`.

    Raises:
        ReferenceFileError: more than ``MAX_STEPS`` steps of tau.
    """
    state = sample_at(traj, grid(traj, tau, ReferenceFileError), own_samples=True)
    return np.asarray(state[:, 0:4], dtype=float)
