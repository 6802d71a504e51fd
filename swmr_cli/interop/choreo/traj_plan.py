"""A Choreo `.traj` as a plan for `swmr check`: read as the layout's robot runs it."""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ...audit.formulas import STOP_SPEED, derive_angles
from ...audit.planfile import PlanData
from ...errors import ConfigError, PlanError
from ...model.build import Model
from ...planformat import wheel_column
from ...terms import Array
from .files import CLOSE, ROUNDING
from .robot import modules_by_position
from .traj import ChoreoTrajectory, grid, read_traj, sample_at


def _own_motion_note(traj: ChoreoTrajectory) -> str:
    """How well each sample follows from the previous one by the file's own motion model."""
    s = traj.samples
    h = np.diff(s[:, 0])
    keep = h >= CLOSE
    if not np.any(keep):
        return "pose: fewer than two distinct sample times; the file's motion is not checked"
    h = h[keep][:, None]
    a, b = s[:-1][keep], s[1:][keep]
    miss = a[:, 1:4] + a[:, 4:7] * h + 0.5 * a[:, 7:10] * h * h - b[:, 1:4]
    lin = np.hypot(miss[:, 0], miss[:, 1])
    ang = np.abs(np.mod(miss[:, 2] + math.pi, 2 * math.pi) - math.pi)
    # one rounding of each of x_k, v_k, a_k and x_(k+1)
    allow = float(np.max(ROUNDING * (1 + h[:, 0] + h[:, 0] ** 2 / 2)))
    i = int(np.argmax(np.maximum(lin, ang)))
    worst = max(float(lin.max()), float(ang.max()))
    text = (
        f"pose: the file's own motion (x + v t + a t^2/2 from each sample) reaches the next "
        f"sample within {float(lin.max()):.3g} m and {float(ang.max()):.3g} rad"
    )
    if worst > 2 * allow:
        t_bad = float(b[i, 0])
        text += (
            f", more than rounding to {ROUNDING:g} explains (worst at the sample at "
            f"t = {t_bad:.6g} s)"
        )
    else:
        text += f" (rounding to {ROUNDING:g} allows {2 * allow:.3g})"
    return text + "; information only: a foreign file is not held to swmr's Euler step"


def _angles(z: Array, initial: Array | None) -> Array:
    """Wheel angles along wheel velocities z (T, N, 2), starting from ``initial`` or, when it
    is None, from each wheel's first moving sample (held before it)."""
    T, N = z.shape[0], z.shape[1]
    out = np.zeros((T, N))
    for n in range(N):
        zx, zy = z[:, n, 0], z[:, n, 1]
        if initial is not None:
            a0 = float(initial[n])
            # a virtual moving row along a0 makes the audit's own rule start from a0
            ax = derive_angles(
                np.concatenate([[math.cos(a0)], zx])[:, None],
                np.concatenate([[math.sin(a0)], zy])[:, None],
            )[:, 0]
            out[:, n] = ax[1:] + (a0 - ax[0])
            continue
        moving = np.flatnonzero(np.hypot(zx, zy) > STOP_SPEED)
        if moving.size == 0:
            continue
        f = int(moving[0])
        tail = derive_angles(zx[f:, None], zy[f:, None])[:, 0]
        out[f:, n] = tail
        out[:f, n] = tail[0]
    return out


def _steering_notes(names: Sequence[str], t: Array, angles: Array, steer_rate: float) -> list[str]:
    """Per wheel that steers faster than the limit: when, how often and by how much."""
    notes: list[str] = []
    if t.size < 2:
        return notes
    rate = np.abs(np.diff(angles, axis=0)) / np.diff(t)[:, None]
    for n, name in enumerate(names):
        over = np.flatnonzero(rate[:, n] > steer_rate)
        if over.size == 0:
            continue
        w = int(np.argmax(rate[:, n]))
        notes.append(
            f"{name}: steers faster than {steer_rate:.6g} rad/s in {over.size} of "
            f"{rate.shape[0]} periods, first in the period ending at t = {t[over[0] + 1]:.6g} s, "
            f"worst {rate[w, n]:.6g} rad/s ({rate[w, n] / steer_rate:.3g}x the limit) in the "
            f"period ending at t = {t[w + 1]:.6g} s"
        )
    return notes


def parse_angles(text: str, count: int) -> Array:
    """``--initial-angles "a,b,..."`` [rad], one per wheel in layout order.

    Raises:
        ConfigError: not ``count`` finite numbers.
    """
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        values = []
    if len(values) != count or not all(math.isfinite(v) for v in values):
        raise ConfigError(
            f"give {count} comma-separated angles in rad, one per wheel in layout order",
            field="--initial-angles",
        )
    return np.array(values)


def load_traj_plan(path: str | Path, model: Model, initial_angles: Array | None = None) -> PlanData:
    """A ``.traj`` as a plan for ``swmr check``, as a robot at the layout's tau would run it.

    Each period t_0 + k*tau is sampled as ChoreoLib's ``sample_at`` does (a sample itself at
    its own time, see :func:`sample_at`); the field-frame
    velocity is rotated into the chassis frame by the sampled heading; wheel angles follow the
    audit's rule (heading modulo pi nearest the previous one, held while stopped) from
    ``initial_angles`` or, without them, from each wheel's first moving sample. The audit's
    Euler pose check is replaced by a note on the file's own motion (x + v t + a t^2/2).

    Raises:
        PlanError: see :func:`read_traj`.
    """
    traj = read_traj(path, PlanError)
    state = sample_at(traj, grid(traj, model.tau, PlanError), own_samples=True)
    cols, angles, start = plan_columns(state, model, initial_angles)
    t = cols["t"]
    notes = [
        f"{Path(path).name}: {traj.samples.shape[0]} Choreo samples read every tau = "
        f"{model.tau:g} s as ChoreoLib's sample_at interpolates them, a sample itself at its "
        f"own time ({t.size} rows)",
        "wheel angles derived from the field-frame velocities rotated into the chassis frame, "
        f"starting {start}",
        *_steering_notes(model.wheel_names, t, angles, model.steer_rate),
        _own_motion_note(traj),
    ]
    return PlanData(
        path=str(path),
        columns=cols,
        header={"choreo": traj.name},
        notes=tuple(notes),
        pose_check=False,
        samples=_own_samples(traj, model),
    )


def _own_samples(traj: ChoreoTrajectory, model: Model) -> dict[str, Array]:
    """The file's own samples for the force test (see ``PlanData.samples``): accelerations
    rotated into the chassis frame by each sample's heading, and the forces (field frame, FL,
    BL, BR, FR) rotated likewise into layout order where the layout has one wheel per
    quadrant."""
    psi = traj.column("heading")
    c, s = np.cos(psi), np.sin(psi)
    ax, ay = traj.column("ax"), traj.column("ay")
    out = {
        "k": np.arange(psi.size, dtype=float),
        "t": traj.column("t"),
        "ax": c * ax + s * ay,
        "ay": -s * ax + c * ay,
        "alpha": traj.column("alpha"),
    }
    modules = modules_by_position(np.asarray(model.positions, dtype=float))
    if traj.forces is not None and modules is not None:
        fx = np.zeros((psi.size, model.N))
        fy = np.zeros((psi.size, model.N))
        for j, name in enumerate(("FL", "BL", "BR", "FR")):
            gx, gy = traj.forces[:, j, 0], traj.forces[:, j, 1]
            fx[:, modules[name]] = c * gx + s * gy
            fy[:, modules[name]] = -s * gx + c * gy
        out["fx"], out["fy"] = fx, fy
    return out


def plan_columns(
    state: Array, model: Model, initial_angles: Array | None
) -> tuple[dict[str, Array], Array, str]:
    """A sampled trajectory's plan columns, as ``swmr check`` reads a plan: ``state`` rows are
    (t [s], x, y [m], psi [rad], vx, vy [m/s] in the field frame, omega [rad/s]); the velocity
    is rotated into the chassis frame by the sampled heading, and the wheel angles follow the
    audit's rule from ``initial_angles`` or each wheel's first moving sample. Also returns
    the angles [rad] (rows, wheels) and where they start, for the notes (Choreo's and
    PathPlanner's plans alike)."""
    t, psi = state[:, 0], state[:, 3]
    c, s = np.cos(psi), np.sin(psi)
    vx = c * state[:, 4] + s * state[:, 5]
    vy = -s * state[:, 4] + c * state[:, 5]
    om = state[:, 6]
    d = np.asarray(model.positions, dtype=float)
    zx = vx[:, None] - om[:, None] * d[None, :, 1]
    zy = vy[:, None] + om[:, None] * d[None, :, 0]
    angles = _angles(np.stack([zx, zy], axis=2), initial_angles)
    cols: dict[str, Array] = {
        "k": np.arange(t.size, dtype=float),
        "t": t,
        "x": state[:, 1],
        "y": state[:, 2],
        "psi": psi,
        "vx": vx,
        "vy": vy,
        "omega": om,
    }
    for n, name in enumerate(model.wheel_names):
        cols[wheel_column(name, "angle")] = angles[:, n]
    start = (
        "from --initial-angles"
        if initial_angles is not None
        else "at t = 0 from each wheel's first moving sample"
    )
    return cols, angles, start
